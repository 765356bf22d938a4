"""The sensitivity study on the step cache.

sensitivity_study_cpu_s          CPU seconds (this process and its children) of the whole study of
                                 the shipped design (``windrower-verify sensitivity``, the committed
                                 reports/sensitivity.json) with a step cache that starts empty;
                                 goal at most 600.  With WV_BENCH_SENSITIVITY_KEYS=K1,K2,... only
                                 those assumptions are studied, and the figure is that of the subset
                                 (``sensitivity_study_keys`` says which; "all" for the whole study).
sensitivity_configurations       configurations the study decided
sensitivity_cpu_s_per_configuration
"""

from __future__ import annotations

import json
import os
import resource
import sys
import tempfile


def _cpu() -> float:
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def bench() -> dict:
    from windrower_verify.sensitivity import run_sensitivity
    keys = [k for k in os.environ.get("WV_BENCH_SENSITIVITY_KEYS", "").split(",") if k] or None
    with tempfile.TemporaryDirectory() as tmp:
        t0 = _cpu()
        res = run_sensitivity(keys=keys, cache_dir=tmp)
        spent = _cpu() - t0
    n = res.evaluations
    return {"sensitivity_study_cpu_s": spent, "sensitivity_configurations": n,
            "sensitivity_cpu_s_per_configuration": spent / max(n, 1),
            "sensitivity_study_keys": "all" if keys is None else ",".join(keys)}


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(bench(), indent=2, sort_keys=True))
