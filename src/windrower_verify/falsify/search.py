"""Directed search for requirement violations: CMA-ES against uniform random sampling.

For one requirement the search minimises its normalised robustness
(:func:`windrower_verify.falsify.requirements.robustness`) over the unit cube of its
experiment's search space (:mod:`windrower_verify.falsify.space`):

* the falsifier: ``falsify.warmup`` uniform points (``default_rng([seed, 1])``, a stream
  apart from the baseline's; none by default), then CMA-ES (``cma``) started at the best of
  them (without a warm-up: at the centre of the cube, the configured plant and mid-range
  setpoints) with step ``falsify.sigma0``, bounded to the cube, seeded with ``seed + 1``
  (``cma`` reads seed 0 as "from the clock"); a run that stops before the budget (cma's own
  criteria, :data:`STALL_GENERATIONS` generations without progress, or
  :data:`RESTART_AFTER` generations without a new best of the run) restarts at the best
  point so far with the same step, the next seed and twice the population (IPOP).  Every generation is
  evaluated as one call of the compiled cascade (each run its own reference, terrain and
  noise, see :mod:`.experiments`), or as chunks on Dask when a scheduler is given.
* The baseline: ``budget`` uniform points, ``numpy.random.default_rng(seed).random``,
  one row per simulation.  Points do not depend on the requirement, so the requirements
  of one experiment share the baseline's simulations (each is monitored on all of them).

The budget counts simulations; the last CMA-ES generation is cut to the budget (and not
told to the optimiser).  A requirement is falsified when a simulation has robustness
< 0; robustness exactly 0 (on the boundary) is not a violation and makes the check
inconclusive.  Results are the same with or without Dask: each point's run is
independent and deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..config import ConfigError, Params, config_hash
from . import experiments as E
from . import requirements as R
from . import space as S

__all__ = ["SearchResult", "falsify", "falsification_section", "falsify_checks", "config_overrides", "describe",
           "simulations_to_first_violation",
           "CHUNK", "DIVERGED"]

CHUNK = 64            # baseline points per evaluation call (one batch: two groups of the lanes kernel)
DIVERGED = -1.0e6     # the fitness CMA-ES is told for a diverged run (robustness -inf)
STALL_GENERATIONS = 20   # cma's tolstagnation: a run without progress this long restarts
RESTART_AFTER = 5        # generations without a new best of the run before it restarts (IPOP)


@dataclass(frozen=True)
class SearchResult:
    """One method's search on one requirement (robustness per simulation, in order)."""

    method: str
    robustness: tuple[float, ...]
    points: tuple[tuple[float, ...], ...]   # unit-cube points, one per simulation

    @property
    def min_index(self) -> int:
        r = np.asarray(self.robustness)
        return int(np.argmin(np.where(np.isnan(r), np.inf, r)))

    @property
    def min_robustness(self) -> float:
        return float(self.robustness[self.min_index])

    @property
    def falsified(self) -> bool:
        return self.min_robustness < 0.0

    @property
    def simulations_to_violation(self) -> int | None:
        for k, r in enumerate(self.robustness):
            if r < 0.0:
                return k + 1
        return None


# --------------------------------------------------------------------------- evaluation

class _Context:
    """Everything an evaluation needs, as plain data (shipped to Dask workers once)."""

    def __init__(self, params: Params, experiment: str, terrain_scale: float | None):
        self.config = params.to_dict()
        self.experiment = experiment
        self.terrain_scale = terrain_scale

    def as_dict(self) -> dict:
        return {"config": self.config, "experiment": self.experiment, "terrain_scale": self.terrain_scale}


def _evaluate(shared: dict, U: np.ndarray, req_ids: tuple[str, ...]) -> dict:
    """Robustness of each requirement at each row of ``U`` (one simulation per row)."""
    params = Params(shared["config"])
    exp = shared["experiment"]
    space = S.search_space(params, exp)
    pts = [S.decode(params, space, u, shared["terrain_scale"]) for u in np.atleast_2d(U)]
    runs = E.run_points(params, exp, pts)
    win = E.windows(params, exp)
    by_id = {r.id: r for r in R.load_requirements()}
    return {rid: np.array([R.robustness(by_id[rid], run.trace, run.period, win) for run in runs])
            for rid in req_ids}


class _Evaluator:
    def __init__(self, ctx: _Context, client=None, n_workers: int = 1):
        self.shared = ctx.as_dict()
        self.client = client
        self.n_workers = max(1, n_workers)
        self._remote = None

    def __call__(self, U: np.ndarray, req_ids: tuple[str, ...]) -> dict:
        U = np.atleast_2d(np.asarray(U, dtype=float))
        if self.client is None:
            return _evaluate(self.shared, U, req_ids)
        if self._remote is None:   # the configuration goes to every worker once per search
            (self._remote,) = self.client.scatter([self.shared], broadcast=True, hash=False)
        k = min(self.n_workers, len(U))
        parts = [p for p in np.array_split(np.arange(len(U)), k) if len(p)]
        futures = [self.client.submit(_evaluate, self._remote, U[p], req_ids, pure=False) for p in parts]
        out = self.client.gather(futures)      # in the order of the parts
        return {rid: np.concatenate([o[rid] for o in out]) for rid in req_ids}


def cma_search(evaluate: Callable, req_id: str, dim: int, budget: int, seed: int, sigma0: float,
               popsize: int, stop_at_violation: bool = False, warmup: int = 0,
               restart_sigma: float | None = None, ipop: bool = True,
               stall: int | None = None) -> SearchResult:
    """Minimise one requirement's robustness over the unit cube with CMA-ES (restarts, IPOP).

    Warm-up points, then CMA-ES from the best point so far (the centre of the cube without
    a warm-up); a run that stops, or whose best does not improve for ``stall`` generations,
    restarts there with the population doubled (IPOP) when ``ipop``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(U, (req_id,))`` -> ``{req_id: robustness per row of U}``, U an (n, dim)
        array of unit-cube points (the search's evaluator, or any function of that form).
    req_id : str
        The requirement minimised.
    dim : int
        Dimension of the unit cube.
    budget : int
        Number of evaluations (simulations) at most.
    seed : int
        Seed of the warm-up points and of CMA-ES.
    sigma0 : float
        Initial CMA-ES step size (unit-cube units).
    popsize : int
        Population of the first run (0: CMA-ES's default, 4 + 3 ln dim).
    stop_at_violation : bool
        Stop at the first negative robustness.
    warmup : int
        Number of warm-up points before CMA-ES.
    restart_sigma : float, optional
        Step size of the restarts (default ``sigma0``).
    ipop : bool
        Double the population at every restart.
    stall : int, optional
        Generations without a new best before a restart (default :data:`RESTART_AFTER`;
        0: never).

    Returns
    -------
    SearchResult
        ``method`` "cma-es", the robustness and unit-cube point of every evaluation, in order.
    """
    stall = RESTART_AFTER if stall is None else stall
    import cma
    rob: list[float] = []
    pts: list[tuple[float, ...]] = []

    def done() -> bool:
        return len(rob) >= budget or (stop_at_violation and bool(rob) and min(rob) < 0.0)

    if warmup > 0:
        U = np.random.default_rng([seed, 1]).random((min(warmup, budget), dim))
        r = evaluate(U, (req_id,))[req_id]
        rob.extend(float(x) for x in r)
        pts.extend(tuple(float(v) for v in u) for u in U)
    restart = 0
    pop = popsize if popsize > 0 else 4 + int(3 * math.log(dim))
    while not done():
        if rob:
            best = int(np.argmin(np.where(np.isnan(rob), np.inf, rob)))
            x0, sig = list(pts[best]), (restart_sigma or sigma0)
        else:
            x0, sig = [0.5] * dim, sigma0
        opts = {"bounds": [0.0, 1.0], "seed": seed + 1 + restart, "popsize": pop, "verbose": -9,
                "verb_log": 0, "verb_disp": 0, "tolfun": 1e-9, "tolx": 1e-9,
                "tolstagnation": STALL_GENERATIONS}
        es = cma.CMAEvolutionStrategy(x0, sig, opts)
        run_best, since = math.inf, 0
        while not done() and not es.stop():
            X = np.clip(np.asarray(es.ask(), dtype=float), 0.0, 1.0)
            take = min(len(X), budget - len(rob))
            r = evaluate(X[:take], (req_id,))[req_id]      # the whole population: one batch
            rob.extend(float(x) for x in r)
            pts.extend(tuple(float(v) for v in x) for x in X[:take])
            if take < len(X) or done():
                break
            es.tell(list(X), [DIVERGED if not math.isfinite(x) else float(x) for x in r])
            gen_best = float(np.nanmin(np.where(np.isfinite(r), r, -np.inf))) if len(r) else math.inf
            if gen_best < run_best:
                run_best, since = gen_best, 0
            else:
                since += 1
            if stall and since >= stall:
                break
        restart += 1
        if ipop:
            pop *= 2
    return SearchResult("cma-es", tuple(rob), tuple(pts))


def _random_points(seed: int, budget: int, dim: int) -> np.ndarray:
    return np.random.default_rng(seed).random((budget, dim))


def _random_search(evaluate: _Evaluator, req_ids: tuple[str, ...], dim: int, budget: int,
                   seed: int, stop_at_violation: bool = False) -> dict[str, SearchResult]:
    U = _random_points(seed, budget, dim)
    parts = []
    for a in range(0, budget, CHUNK):
        parts.append(evaluate(U[a:a + CHUNK], req_ids))
        if stop_at_violation and all(np.min(parts[-1][r]) < 0.0 for r in req_ids):
            break
    U = U[:sum(len(p[req_ids[0]]) for p in parts)]
    pts = tuple(tuple(float(v) for v in u) for u in U)
    return {rid: SearchResult("random", tuple(float(x) for p in parts for x in p[rid]), pts) for rid in req_ids}


# --------------------------------------------------------------------------- the campaign

def _check_int(name: str, value, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)) or \
            (isinstance(value, float) and not value.is_integer()):
        raise ConfigError(f"expected a whole number, found {value!r}", file=name)
    v = int(value)
    if v < lo:
        raise ConfigError(f"expected a whole number >= {lo}, found {value!r}", file=name)
    return v


def config_overrides(params: Params) -> dict:
    """Every key whose value differs from the shipped design (so that a file replays anywhere)."""
    from ..config import default_params
    from ..config.shipped import flatten
    a, b = flatten(params.to_dict()), flatten(default_params().to_dict())
    return {k: v for k, v in sorted(a.items()) if b.get(k) != v}


def falsify(params: Params, reqs: Sequence[R.Requirement], budget: int, seed: int = 0,
            scheduler=None) -> dict:
    """Search every requirement of ``reqs``; returns ``{req_id: {"cma": SearchResult,
    "random": SearchResult, "space": SearchSpace, "terrain_scale": float | None}}``."""
    budget = _check_int("--budget", budget, 1)
    seed = _check_int("--seed", seed, 0)
    from ..config.domains import check_work_arguments
    check_work_arguments(params.get_path, {"--budget": budget})   # bounded work before any simulation
    sigma0 = float(params.falsify.sigma0)
    if not 0.0 < sigma0 <= 1.0:
        raise ConfigError(f"expected 0 < sigma0 <= 1, found {sigma0!r}", file="falsify.toml", key="falsify.sigma0")
    popsize = _check_int("falsify.popsize", params.falsify.popsize, 0)
    warmup = _check_int("falsify.warmup", params.falsify.warmup, 0)
    by_exp: dict[str, list] = {}
    for r in reqs:
        by_exp.setdefault(r.experiment, []).append(r)
    spaces = {e: S.search_space(params, e) for e in by_exp}
    for e in by_exp:
        E.windows(params, e)       # configuration errors before any simulation
    terrain = None
    if "field" in by_exp:
        from ..sim import scenarios
        terrain = float(scenarios.calibrate_terrain(params)["scale"])
    from ..progress import stage
    from contextlib import nullcontext

    from ..scaleout import dask_client
    out = {}
    with dask_client(scheduler) if scheduler is not None else nullcontext() as client:
        n_workers = 1 if client is None else max(1, len(client.scheduler_info().get("workers", {})))
        for e, rs in by_exp.items():
            stage(f"falsification search, {e} experiment, {', '.join(r.id for r in rs)} ({budget} simulations each, "
                  "random baseline then CMA-ES)")
            ev = _Evaluator(_Context(params, e, terrain if e == "field" else None), client, n_workers)
            dim = len(spaces[e].dims)
            rand = _random_search(ev, tuple(r.id for r in rs), dim, budget, seed)
            for r in rs:
                out[r.id] = {"cma": cma_search(ev, r.id, dim, budget, seed, sigma0, popsize, warmup=warmup,
                                                restart_sigma=sigma0),
                             "random": rand[r.id], "space": spaces[e],
                             "terrain_scale": terrain if e == "field" else None}
    return {r.id: out[r.id] for r in reqs}


def simulations_to_first_violation(params: Params, req_id: str, budget: int, seed: int,
                                   method: str = "cma-es") -> int | None:
    """Simulations the method needs to the first violation of ``req_id`` (None: none within
    ``budget``); the search stops there (the benchmark's figure)."""
    (req,) = R.select([req_id])
    sp = S.search_space(params, req.experiment)
    terrain = None
    if req.experiment == "field":
        from ..sim import scenarios
        terrain = float(scenarios.calibrate_terrain(params)["scale"])
    ev = _Evaluator(_Context(params, req.experiment, terrain))
    if method == "cma-es":
        sigma0 = float(params.falsify.sigma0)
        res = cma_search(ev, req.id, len(sp.dims), budget, seed, sigma0, int(params.falsify.popsize),
                          stop_at_violation=True, warmup=int(params.falsify.warmup), restart_sigma=sigma0)
    elif method == "random":
        res = _random_search(ev, (req.id,), len(sp.dims), budget, seed, stop_at_violation=True)[req.id]
    else:
        raise ValueError(f"method must be 'cma-es' or 'random', not {method!r}")
    return res.simulations_to_violation


def _num(x: float):
    x = float(x)
    return x if math.isfinite(x) else None


def _point(params: Params, space: S.SearchSpace, u, robustness: float, terrain) -> dict:
    d = S.decode(params, space, np.asarray(u), terrain)
    return {"experiment": space.experiment, "unit_point": [float(x) for x in u], "values": d["values"],
            "overrides": d["overrides"], "scenario": d["scenario"], "robustness": _num(robustness)}


def _figures(res: SearchResult) -> dict:
    return {"falsified": res.falsified, "min_robustness": _num(res.min_robustness),
            "simulations_to_violation": res.simulations_to_violation, "simulations": len(res.robustness)}


def _violation(params: Params, req: R.Requirement, space: S.SearchSpace, point: dict) -> dict:
    """The counterexample's violation in the requirement's unit and the time it occurs
    (:func:`~.requirements.violation`, on the point run again: one simulation)."""
    run = E.run_points(params, req.experiment, [{"overrides": point["overrides"], "scenario": point["scenario"]}])[0]
    v = R.violation(req, run.trace, run.period, E.windows(params, req.experiment))
    return {"robustness": v["robustness"], "amount": _num(v["amount"]) if v["amount"] is not None else None,
            "unit": v["unit"],
            "time_s": v["time_s"], "time_from": "the start of the monitored trace (the step, or the field run's "
                                                  "settle time)"}


def describe(entry: dict) -> str:
    """One line on a requirement's search: falsified or not, and a counterexample's violation
    in the requirement's unit, its time, and whether it is the nominal point."""
    if not (entry.get("falsified") or entry.get("violated_at_nominal_point")):
        return "not falsified"
    if entry.get("violated_at_nominal_point"):
        head = ("FALSIFIED: violated at the nominal point (the centre of the search space: the configured plant, "
                "mid-range setpoints)")
        v = (entry.get("nominal") or {}).get("violation") or {}
    else:
        head = f"FALSIFIED after {entry.get('simulations_to_violation')} simulations"
        v = (entry.get("counterexample") or {}).get("violation") or {}
    amt = v.get("amount")
    what = "the run diverges" if amt is None else f"violated by {amt:.4g} {v.get('unit') or ''}".rstrip()
    when = f" at t = {v['time_s']:.3f} s" if v.get("time_s") is not None else ""
    return f"{head}: {what}{when}"


def section_from(params: Params, found: dict, budget: int, seed: int) -> dict:
    """The JSON-ready section of :func:`falsification_section` from :func:`falsify`'s result."""
    by_id = {r.id: r for r in R.load_requirements()}
    base = config_overrides(params)
    out = {}
    for rid, f in found.items():
        req, cma_r, rnd = by_id[rid], f["cma"], f["random"]
        closest = _point(params, f["space"], cma_r.points[cma_r.min_index], cma_r.min_robustness, f["terrain_scale"])
        closest["config_overrides"] = base
        closest["config_hash"] = config_hash(params)
        # the nominal point: the centre of the search space (the configured plant, mid-range
        # setpoints), where CMA-ES starts without a warm-up; one simulation outside the budget
        centre = [0.5] * len(f["space"].dims)
        nominal = _point(params, f["space"], centre, math.nan, f["terrain_scale"])
        nominal["violation"] = _violation(params, req, f["space"], nominal)
        nominal["robustness"] = nominal["violation"].pop("robustness")
        if cma_r.falsified:
            closest["violation"] = _violation(params, req, f["space"], closest)
            closest["violation"].pop("robustness")
        entry = {**_figures(cma_r), "counterexample": closest if cma_r.falsified else None, "closest": closest,
                 "random": _figures(rnd), "budget": budget, "seed": seed,
                 "nominal": nominal, "violated_at_nominal_point": bool(nominal["robustness"] is not None
                                                                         and nominal["robustness"] < 0.0)
                 or nominal["robustness"] is None,
                 "method": (f"{int(params.falsify.warmup)} uniform points, then CMA-ES from the best"
                            if int(params.falsify.warmup) else "CMA-ES from the centre of the search space")
                           + f", IPOP restarts from the best after {RESTART_AFTER} generations without progress",
                 "section": req.section, "sentence": req.sentence, "formula": req.formula,
                 "reading": req.reading, "experiment": req.experiment,
                 "robustness_unit": f"multiples of {req.scale!r}" if isinstance(req.scale, str) else
                                    f"multiples of {req.scale:g}",
                 "space": f["space"].to_dict(),
                 "history": {"cma-es": [_num(x) for x in cma_r.robustness],
                             "random": [_num(x) for x in rnd.robustness]}}
        out[rid] = entry
    return out


def falsification_section(params: Params, reqs, budget: int, seed: int, scheduler=None) -> dict:
    """The results document's ``falsification`` section: one entry per requirement.

    Parameters
    ----------
    params : Params
    reqs : sequence of requirement ids or :class:`~.requirements.Requirement` (empty or None: all)
    budget : int
        Simulations per requirement and method.
    seed : int
    scheduler : None, "local", an address or a ``distributed.Client``

    Returns
    -------
    dict
        ``{REQ: {"falsified", "min_robustness", "simulations_to_violation", "counterexample",
        "random": {"falsified", "min_robustness", "simulations_to_violation", ...}, ...}}``;
        ``counterexample`` is None unless falsified (``closest`` always holds the point of
        least robustness), and replays with ``windrower-verify simulate --replay``.
        Robustness is in multiples of the requirement's tolerance; null for a diverged run.
    """
    if not reqs:
        rs = R.load_requirements()
    else:
        ids = [r.id if isinstance(r, R.Requirement) else str(r) for r in reqs]
        rs = R.select(ids)
    found = falsify(params, rs, budget, seed, scheduler)
    return section_from(params, found, budget, seed)


def falsify_checks(section: dict, replay_file: str | None = None) -> list[tuple[str, str, str]]:
    """Gate checks ``("falsify.REQ", status, detail)``: ``fail`` on a counterexample (naming
    ``replay_file``, the JSON written by :func:`write_counterexamples`), ``inconclusive``
    on robustness exactly 0 or a missing figure, ``pass`` when the search found none."""
    out = []
    for rid in section:
        e = section[rid]
        rob = e.get("min_robustness")
        budget = e.get("budget")
        if e.get("falsified") or e.get("violated_at_nominal_point"):
            where = f"; replay: windrower-verify simulate --replay {replay_file}" if replay_file else ""
            out.append((f"falsify.{rid}", "fail",
                        f"{describe(e)} (of {budget} simulations), "
                        f"robustness {rob if rob is None else format(rob, '.4g')}{where}"))
        elif rob is None or rob == 0.0:
            out.append((f"falsify.{rid}", "inconclusive",
                        f"minimum robustness {rob} after {budget} simulations (on the boundary or not computed)"))
        else:
            out.append((f"falsify.{rid}", "pass",
                        f"no violation in {budget} simulations; minimum robustness {rob:.4g} "
                        f"(random sampling: {e['random']['min_robustness']})"))
    return out
