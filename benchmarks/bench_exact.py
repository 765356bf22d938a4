"""Benchmark: the stability gain interval of each loop for random full-precision configurations.

``bench()`` draws 50 seeded random configurations per loop (every parameter of the loop a
full-precision float, e.g. 2.0662404681453306; the delay loop with fractional and whole
delays up to 20 samples), times ``exact_range.gain_interval(params, loop)`` (model
construction included, configuration validation excluded) and returns, per loop, the
median and worst seconds (``exact_interval_<loop>_median_s`` / ``_worst_s``), the worst
over all loops as ``exact_interval_worst_s`` (goal: under 2 s on the 2-core machine),
and how many intervals needed the time-budget fallback (``exact_interval_budget_fallbacks``,
goal 0).
"""

from __future__ import annotations

import json
import statistics
import time

N_CONFIGS = 50
LOOPS = ("current", "current.with_filter", "cylinder.branch1.A", "cylinder.branch1.B", "velocity",
         "velocity.with_delay")


def random_overrides(rng, loop: str) -> dict:
    """Overrides drawing every parameter of ``loop`` as a full-precision float (sample
    times kept whole multiples of each other, as the configuration requires)."""
    u = lambda a, b: float(rng.uniform(a, b))  # noqa: E731
    tc = u(0.002, 0.02)
    o = {"current.sample_time": tc, "sim.fine_step": tc / 4,
         "cylinder.sample_time": tc * int(rng.integers(1, 11)), "velocity.sample_time": tc * int(rng.integers(1, 11))}
    o["sim.vehicle.can_delay"] = o["velocity.sample_time"]
    if loop.startswith("current"):
        o.update({"current.kpi": u(1, 40), "current.zero": u(-0.9, 0.9), "current.plant_gain": u(0.02, 0.1),
                  "current.solenoid_pole": u(200, 900)})
        if loop == "current.with_filter":
            o["current.filter_num"] = [u(20, 80), u(2e4, 6e4)]
            o["current.filter_den"] = [1.0, u(500, 1000), u(3e4, 6e4)]
    elif loop.startswith("cylinder"):
        b = loop.split(".")[1]
        zc = u(-0.9, 0.9)
        o.update({"cylinder.plant.ka1": u(0.02, 0.1), "cylinder.plant.kb1": u(0.02, 0.12),
                  f"cylinder.{b}.kcp": u(1, 60), f"cylinder.{b}.zero": zc, f"cylinder.{b}.pole": u(zc + 0.01, 0.995)})
    else:
        o.update({"velocity.kp": u(0.02, 0.4), "velocity.tau_i": u(0.3, 3), "velocity.tau_d": u(0, 0.8),
                  "velocity.plant_gain": u(2, 10), "velocity.time_constant": u(0.3, 3)})
        if loop == "velocity.with_delay":
            frac = u(0.05, 0.95) if rng.random() < 0.6 else 0.0
            o["velocity.delay"] = o["velocity.sample_time"] * (int(rng.integers(0, 21)) + frac)
    return o


def bench(n: int = N_CONFIGS) -> dict:
    import numpy as np

    from windrower_verify.analysis import exact_range
    from windrower_verify.config import default_params

    base = default_params()
    exact_range.gain_interval(base, "current")  # imports and first-call set-up are not timed
    out: dict = {}
    worst_all, fallbacks = 0.0, 0
    for loop in LOOPS:
        rng = np.random.default_rng(sum(map(ord, loop)) + 15)
        times = []
        for _ in range(n):
            params = base.with_overrides(random_overrides(rng, loop))
            t0 = time.perf_counter()
            gi = exact_range.gain_interval(params, loop)
            times.append(time.perf_counter() - t0)
            fallbacks += bool(gi.budget_exceeded)
        key = loop.replace(".", "_")
        out[f"exact_interval_{key}_median_s"] = statistics.median(times)
        out[f"exact_interval_{key}_worst_s"] = max(times)
        worst_all = max(worst_all, max(times))
    out["exact_interval_worst_s"] = worst_all
    out["exact_interval_budget_fallbacks"] = fallbacks
    return out


if __name__ == "__main__":
    print(json.dumps(bench(), indent=1, sort_keys=True))
