"""Speed of the reference implementation: simulated seconds per wall second.

``bench()`` returns
  sim_realtime_factor      one 120 s field-path run (closed loop, calibrated terrain), one process
  batch_sim_seconds_per_s  a Monte-Carlo batch of 64 field-path runs with the region-1 gains
                           perturbed, simulated seconds of all runs per wall second (the
                           default kernel: lanes, two groups of 32 runs, one per thread)
  batch_lanes_speedup_vs_per_run
                           the same batch on the per-run kernel (one run per thread) over the
                           lanes kernel, wall-time ratio measured in the same run; both give
                           the same bits (checked here too: batch_kernels_identical)
Compilation (numba, cached), the terrain calibration and building the batch's parameter rows
are done before timing.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from windrower_verify.config import default_params
from windrower_verify.sim import cascade, scenarios
from windrower_verify.sim._jit import HAVE_NUMBA


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench(batch: int = 64) -> dict:
    params = default_params()
    duration = float(params.sim.terrain.duration)
    n = int(round(duration / params.current.sample_time))
    scale = scenarios.calibrate_terrain(params)["scale"]
    ref = np.full(n, float(params.sim.terrain.reference_speed))
    one = lambda: cascade.run_batch(params, "velocity", ref, terrain_scale=scale)
    one()  # compile / load the cache
    t_one = _best(one, 5)
    rng = np.random.default_rng(1)
    ka1 = float(params.cylinder.plant.ka1)
    members = [params.with_overrides({"cylinder.plant.ka1": ka1 * (1 + 0.2 * (2 * rng.random() - 1)),
                                      "cylinder.plant.kb1": ka1 * params.cylinder.plant.area_ratio
                                      * (1 + 0.2 * (2 * rng.random() - 1))}) for _ in range(batch)]
    from windrower_verify.sim import layout, vehicle
    rows = layout.param_rows(members)
    rows[:, layout.TERRAIN_SCALE] = scale
    table, ds = vehicle.terrain_table(params)
    def many(kernel="auto"):
        return cascade.run_rows(rows, "velocity", ref, table=table, table_ds=ds, decimate=10, kernel=kernel)

    same = np.array_equal(many().data, many("per-run").data)
    t_many, t_per_run = float("inf"), float("inf")
    for _ in range(2):           # interleaved: both kernels see the same load
        t_many = min(t_many, _best(many, 1))
        t_per_run = min(t_per_run, _best(lambda: many("per-run"), 1))
    return {"sim_realtime_factor": duration / t_one,
            "batch_sim_seconds_per_s": batch * duration / t_many,
            "batch_lanes_speedup_vs_per_run": t_per_run / t_many,
            "batch_kernels_identical": bool(same),
            "batch_size": batch, "numba": HAVE_NUMBA}


if __name__ == "__main__":
    json.dump(bench(), sys.stdout, indent=2, sort_keys=True)
    print()
