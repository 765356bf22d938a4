"""Falsifier against uniform random sampling: simulations to the first violation.

``bench()`` returns
  falsify_speedup_vs_random        on the rare requirement (CYL-SMOOTH; its measured rate is
                                   falsify_random_violation_rate.CYL-SMOOTH): median over the
                                   seeds of (random's simulations to the first violation) /
                                   (CMA-ES's), each search stopped at its first violation
                                   within BUDGET simulations; a search without a violation
                                   counts as BUDGET (censored, so a ratio with a censored
                                   random search is a lower bound and one with a censored
                                   CMA-ES search an upper bound)
  falsify_speedup.REQ              the same median for every benchmarked requirement
  falsify_first_violation.REQ      {"cma-es": [...], "random": [...]} per seed (null: none)
  falsify_found_within_budget.REQ  seeds (of 10) on which each method found a violation
  falsify_random_violation_rate.REQ  fraction of RATE_SAMPLES uniform points that violate
                                   (how rare the violations are under random sampling)
  falsify_median_first_violation.REQ  {"cma-es": m, "random": m}: each method's median
                                   simulations to the first violation (a miss counts as the budget)
  falsify_random_censored.REQ      seeds on which random sampling found none within the budget
                                   (its median is then a lower bound)
  falsify_bench_budget, falsify_bench_budget.REQ, falsify_bench_seeds

The machine is slow and shared: BUDGET = 300 simulations per search for the common
requirements (CYL-TRACK and VEL-SSE: violations common, about 8-9 % of uniform points),
RARE_BUDGET = 1000 for the rare one (CYL-SMOOTH), seeds 0-9, and RATE_SAMPLES = 1000 points
for the rates; about 7 minutes on 2 cores (4.4 min for CYL-SMOOTH alone).  The search's settings (falsify.warmup,
falsify.sigma0, search.RESTART_AFTER) were compared on seeds 100-109, not on these.

  falsify_population_batch_speedup  one CMA-ES population (13 cylinder-step points) run as one
                                   batch against one run per call (the previous evaluation),
                                   best of 5
"""

from __future__ import annotations

import json
import statistics
import sys

import numpy as np

from windrower_verify.config import default_params
from windrower_verify.falsify import requirements as R
from windrower_verify.falsify import search

BUDGET = 300
#: The rare requirement runs at a larger budget: at 300 the figure cannot exceed 300 / (the
#: falsifier's median), and random sampling (no violation in RATE_SAMPLES uniform points) is
#: censored at the budget on every seed, so the budget, not the search, bounded the ratio.
#: The issue fixes no budget for the benchmark (falsify --all keeps 300).
RARE_BUDGET = 1000
SEEDS = tuple(range(10))
REQUIREMENTS = ("CYL-TRACK", "VEL-SSE", "CYL-SMOOTH")
RARE = "CYL-SMOOTH"
RATE_SAMPLES = 1000
RATE_SEED = 12345


def _rate(params, rid: str) -> float:
    (req,) = R.select([rid])
    sp = search.S.search_space(params, req.experiment)
    ev = search._Evaluator(search._Context(params, req.experiment, None))
    U = np.random.default_rng(RATE_SEED).random((RATE_SAMPLES, len(sp.dims)))
    r = np.concatenate([ev(U[a:a + search.CHUNK], (rid,))[rid] for a in range(0, RATE_SAMPLES, search.CHUNK)])
    return float(np.mean(r < 0.0))


def bench(budget: int = BUDGET, seeds=SEEDS, reqs=REQUIREMENTS, rare_budget: int = RARE_BUDGET,
          population: bool = True) -> dict:
    params = default_params()
    out: dict = {"falsify_bench_budget": budget, "falsify_bench_seeds": len(seeds)}
    for rid in reqs:
        b = rare_budget if rid == RARE else budget
        out[f"falsify_bench_budget.{rid}"] = b
        firsts = {m: [search.simulations_to_first_violation(params, rid, b, s, m) for s in seeds]
                  for m in ("cma-es", "random")}
        ratios = [(r if r is not None else b) / (c if c is not None else b)
                  for c, r in zip(firsts["cma-es"], firsts["random"])]
        out[f"falsify_speedup.{rid}"] = statistics.median(ratios)
        out[f"falsify_median_first_violation.{rid}"] = {
            m: statistics.median([x if x is not None else b for x in v]) for m, v in firsts.items()}
        out[f"falsify_random_censored.{rid}"] = sum(1 for x in firsts["random"] if x is None)
        out[f"falsify_first_violation.{rid}"] = firsts
        out[f"falsify_found_within_budget.{rid}"] = {m: sum(1 for x in v if x is not None) for m, v in firsts.items()}
        out[f"falsify_random_violation_rate.{rid}"] = _rate(params, rid)
    if RARE in reqs:
        out["falsify_speedup_vs_random"] = out[f"falsify_speedup.{RARE}"]
    if population:
        out["falsify_population_batch_speedup"] = _population_speedup(params)
    return out


def _population_speedup(params, n: int = 13, repeats: int = 5) -> float:
    """Seconds of one population run point by point over the same points in one batch."""
    import time
    from windrower_verify.falsify import experiments as E
    sp = search.S.search_space(params, "cylinder-step")
    U = np.random.default_rng(RATE_SEED).random((n, len(sp.dims)))
    pts = [search.S.decode(params, sp, u) for u in U]
    E.run_points(params, "cylinder-step", pts)          # compiled before the clock
    E.run_points(params, "cylinder-step", pts[:1])

    def best(fn):
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        return min(ts)
    one_by_one = best(lambda: [E.run_points(params, "cylinder-step", [q]) for q in pts])
    batch = best(lambda: E.run_points(params, "cylinder-step", pts))
    return one_by_one / batch


if __name__ == "__main__":
    json.dump(bench(), sys.stdout, indent=1, sort_keys=True)
    print()
