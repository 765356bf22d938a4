"""Speed of the Monte-Carlo campaign: simulated seconds per wall second.

``bench()`` returns
  montecarlo_sim_seconds_per_s  a campaign of 256 runs (each: the 31 s velocity step and the
                                120 s field path), simulated seconds of all runs per wall second
                                of the whole ``campaign()`` call (draws, parameter rows, both
                                batches, metrics, the nominal run and the spec limits), one
                                process, one run per thread (numba prange)
  montecarlo_runs               the number of runs timed
  montecarlo_wall_s             wall seconds of the timed campaign (best of the repeats)
  montecarlo_speedup_vs_per_run the same campaign with every batch on the per-run kernel
                                (``cascade.LANES_MIN_BATCH`` raised), wall-time ratio, measured
                                interleaved in the same run; ``montecarlo_kernels_identical``:
                                both campaigns give the same JSON
Compilation (numba, cached) and the terrain calibration are done before timing.  The
target is 1e5 on a 2-core machine.
"""

from __future__ import annotations

import json
import sys
import time

from windrower_verify.analysis import montecarlo
from windrower_verify.config import default_params
from windrower_verify.sim import cascade, scenarios


def _timed(params, runs, scale):
    t0 = time.perf_counter()
    result = montecarlo.campaign(params, runs, seed=0, terrain_scale=scale, progress=False)
    return time.perf_counter() - t0, result


def bench(runs: int = 256, repeats: int = 2) -> dict:
    params = default_params()
    scale = float(scenarios.calibrate_terrain(params)["scale"])
    montecarlo.campaign(params, 2 * cascade.lanes.W + 1, seed=1, terrain_scale=scale)   # compile / load caches
    best, best_per_run = float("inf"), float("inf")
    result = result_per_run = None
    threshold = cascade.LANES_MIN_BATCH
    try:
        for _ in range(repeats):     # interleaved: both kernels see the same load
            t, result = _timed(params, runs, scale)
            best = min(best, t)
            cascade.LANES_MIN_BATCH = 1 << 62
            t, result_per_run = _timed(params, runs, scale)
            best_per_run = min(best_per_run, t)
            cascade.LANES_MIN_BATCH = threshold
    finally:
        cascade.LANES_MIN_BATCH = threshold
    same = json.dumps(result.to_dict(), sort_keys=True) == json.dumps(result_per_run.to_dict(), sort_keys=True)
    return {"montecarlo_sim_seconds_per_s": result.simulated_seconds / best,
            "montecarlo_speedup_vs_per_run": best_per_run / best,
            "montecarlo_kernels_identical": bool(same),
            "montecarlo_runs": runs, "montecarlo_wall_s": best}


if __name__ == "__main__":
    json.dump(bench(), sys.stdout, indent=2, sort_keys=True)
    print()
