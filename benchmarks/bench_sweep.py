"""Stability-map throughput, measured side by side with python-control in one run.

sweep_points_per_s        2-D map of the current loop (2nd order): Kpi x PI zero
sweep_points_per_s_delay  2-D map of the velocity loop with its 0.15 s delay kept
                          (Kp x tau_d; degree 6 at 20 Hz), the whole ``sweep`` call
sweep_delay_speedup_vs_eigvals
                          the same map with the spectral radius from batched
                          ``numpy.linalg.eigvals`` (the plain path, as without numba) over the
                          map above: per-point time ratio, measured in the same run
sweep_delay_fallback_fraction
                          share of the delay map's points that took the eigenvalue path
sweep_ratio_vs_python_control
                          per-point time of a loop of ``ct.feedback(L, 1).poles()`` over a
                          subset of the same current-loop grid, divided by the sweep's
                          per-point time
"""

from __future__ import annotations

import time

import numpy as np


def _best_rate(fn, points: int, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return points / best


def _delay_fallbacks(params, grid) -> float:
    from windrower_verify.analysis import spectral_radius as SR
    from windrower_verify.analysis import sweep as S
    (k0, lo0, hi0, n0), (k1, lo1, hi1, n1) = grid
    v = dict(S.fixed_values(params, "velocity.with_delay"))
    v[k0], v[k1] = np.linspace(lo0, hi0, n0)[:, None], np.linspace(lo1, hi1, n1)[None, :]
    with np.errstate(all="ignore"):
        poly = S.char_coefficients("velocity.with_delay", v)
    A = np.stack([np.broadcast_to(np.asarray(x, float), (n0, n1)) for x in poly.c])
    _, fb = SR.spectral_radius_rows(A, return_fallbacks=True)
    return fb.sum() / (n0 * n1)


def bench() -> dict:
    import control as ct

    from windrower_verify.analysis.sweep import sweep
    from windrower_verify.config import default_params
    from windrower_verify.models import loops

    params = default_params()
    grid2 = [("current.kpi", 0.0, 80.0, 2000), ("current.zero", -0.9, 0.9, 2000)]
    n2 = 2000 * 2000
    sweep(params, "current", [("current.kpi", 0.0, 80.0, 10), ("current.zero", -0.9, 0.9, 10)])  # warm-up
    rate2 = _best_rate(lambda: sweep(params, "current", grid2), n2)

    gridd = [("velocity.kp", 0.01, 1.5, 400), ("velocity.tau_d", 0.0, 1.0, 250)]
    nd = 400 * 250
    sweep(params, "velocity.with_delay", [("velocity.kp", 0.01, 1.5, 4), ("velocity.tau_d", 0.0, 1.0, 5)])
    rated = _best_rate(lambda: sweep(params, "velocity.with_delay", gridd), nd, repeats=3)
    from windrower_verify.analysis import spectral_radius as SR
    plain = SR.HAVE_NUMBA
    try:
        SR.HAVE_NUMBA = False
        rated_eig = _best_rate(lambda: sweep(params, "velocity.with_delay", gridd), nd, repeats=1)
    finally:
        SR.HAVE_NUMBA = plain
    fallback = _delay_fallbacks(params, gridd)

    # python-control, one point at a time, over a subset of the same current-loop grid
    model = loops.current_loop(params)
    plant, dt = model.plant, model.dt
    ks = np.linspace(0.0, 80.0, 2000)[::100]
    zs = np.linspace(-0.9, 0.9, 2000)[::100]
    t0 = time.perf_counter()
    count = 0
    for k in ks:
        for z0 in zs:
            L = k * ct.series(ct.tf([1.0, -z0], [1.0, -1.0], dt), plant)
            ct.feedback(L, 1).poles()
            count += 1
    per_point_ct = (time.perf_counter() - t0) / count
    return {"sweep_points_per_s": float(rate2),
            "sweep_points_per_s_delay": float(rated),
            "sweep_delay_speedup_vs_eigvals": float(rated / rated_eig),
            "sweep_delay_fallback_fraction": float(fallback),
            "sweep_ratio_vs_python_control": float(per_point_ct * rate2),
            "sweep_python_control_points": count}


if __name__ == "__main__":
    import json
    print(json.dumps(bench(), indent=2, sort_keys=True))
