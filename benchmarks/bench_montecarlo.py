"""Speed of the Monte-Carlo campaign (issue 6): simulated seconds per wall second.

``bench()`` returns
  montecarlo_sim_seconds_per_s  a campaign of 256 runs (each: the 31 s velocity step and the
                                120 s field path), simulated seconds of all runs per wall second
                                of the whole ``campaign()`` call (draws, parameter rows, both
                                batches, metrics, the nominal run and the spec limits), one
                                process, one run per thread (numba prange)
  montecarlo_runs               the number of runs timed
  montecarlo_wall_s             wall seconds of the timed campaign (best of the repeats)
Compilation (numba, cached) and the terrain calibration are done before timing.  The
target of issue 6 is 1e5 on a 2-core machine.
"""

from __future__ import annotations

import json
import sys
import time

from windrower_verify.analysis import montecarlo
from windrower_verify.config import default_params
from windrower_verify.sim import scenarios


def bench(runs: int = 256, repeats: int = 2) -> dict:
    params = default_params()
    scale = float(scenarios.calibrate_terrain(params)["scale"])
    montecarlo.campaign(params, 32, seed=1, terrain_scale=scale)   # compile / load the caches
    best = float("inf")
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = montecarlo.campaign(params, runs, seed=0, terrain_scale=scale, progress=False)
        best = min(best, time.perf_counter() - t0)
    return {"montecarlo_sim_seconds_per_s": result.simulated_seconds / best,
            "montecarlo_runs": runs, "montecarlo_wall_s": best}


if __name__ == "__main__":
    json.dump(bench(), sys.stdout, indent=2, sort_keys=True)
    print()
