"""Benchmark: the whole cylinder LMI plus its exact certificate check, after imports.

``bench()`` returns {"lmi_exact_s": seconds} for one cold call of
``analyze_lmi(params, simulate=False, variants=False)`` (problem construction, Clarabel
solves, decay-rate bisection, the per-group certificates, rationalisation and the exact
rational checks) once every module is imported,
plus the best of three warm calls as ``lmi_exact_warm_s``.  Target: 0.5 s.
"""

from __future__ import annotations

import json
import time


def bench() -> dict:
    import clarabel  # noqa: F401  (imports are not timed)
    import cvxpy  # noqa: F401

    from windrower_verify.analysis import lmi
    from windrower_verify.config import default_params

    params = default_params()
    t0 = time.perf_counter()
    res = lmi.analyze_lmi(params, simulate=False, variants=False)
    cold = time.perf_counter() - t0
    if not res["certificate_verified"]:
        raise RuntimeError(f"shipped certificate not verified: {res.get('reason')}")
    warm = []
    for _ in range(3):
        t0 = time.perf_counter()
        lmi.analyze_lmi(params, simulate=False, variants=False)
        warm.append(time.perf_counter() - t0)
    return {"lmi_exact_s": cold, "lmi_exact_warm_s": min(warm)}


if __name__ == "__main__":
    print(json.dumps(bench(), indent=1))
