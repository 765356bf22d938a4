"""The admissible interval of a gain: where every gated check of the loops it enters passes.

For a gain key (``current.kpi``, ``cylinder.branchN.kcp``, ``velocity.kp``) whose
configured value fails a gated check, :func:`admissible_intervals` finds the interval of
that gain, every other key fixed, in which every gated check of the loops the gain enters
passes, decided by the gate's own checks (:mod:`windrower_verify.gate.checks`) and the
policy's waivers at each gain tried:

* the loops' nominal and robust stable intervals are exact (the results document's
  ``gain_interval`` and ``robust.gain_interval``, which do not depend on the gain): the
  search runs inside their intersection;
* the margins, damping, settling time and overshoot of each loop are the suite's loop
  analysis (:func:`windrower_verify.analysis.poles.analyze_poles`) at the gain tried, the
  worst-case margins at the plants of the box where the configured gain has its worst
  margins (``robust.worst_case``, ``robust.worst_case_margins.phase_margin_at``);
* the lifted cascade's stability checks (``stability.cascade.*``, ``robust_stability.cascade.*``)
  of the combinations the gain enters: eigenvalues of the lifted matrix at the gain tried,
  at the nominal plant and on the robust check's grid of the box (checked numerically);
* the limit-cycle checks of the reference cascade (``spec.cascade.limit_cycle.*``) blaming
  the key are simulated at the gain tried (the speed step of
  :func:`windrower_verify.validation.oscillation_metrics`).

The search: :data:`GRID` points across the exact interval, the passing run of points
nearest the configured gain, each end refined by :data:`BISECTIONS` bisection steps
between its last passing and first failing point (an end that passes up to the exact
bound keeps the exact bound).  ``method`` says which parts were exact, which bisected on
the analysis and which bisected on the cascade.  A pass between two failing grid points
can be missed (a grid, not a proof).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from . import catalogue
from .config import Params

GRID = 16
BISECTIONS = 8

__all__ = ["Admissible", "admissible_intervals", "gain_passes", "GRID", "BISECTIONS"]


@dataclass(frozen=True)
class Admissible:
    key: str
    interval: tuple            # (lo, hi), None for an unbounded side; () when no value passes
    method: str                # short: "exact", "exact + bisection on the analysis", "... + on the cascade"
    evaluations: int
    detail: str = ""           # what was exact, what bisected, on which loops and checks

    def to_dict(self) -> dict:
        return {"key": self.key, "interval": list(self.interval), "method": self.method,
                "evaluations": self.evaluations, "detail": self.detail}


def _num(x):
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _loops_of(doc: Mapping, key: str) -> list[tuple[str, Mapping]]:
    from .gate.checks import gated_loops
    return [(lid, L) for lid, L in gated_loops(doc) if L.get("gain_key") == key and not L.get("error")]


def _exact_bounds(loops: Sequence[tuple[str, Mapping]]) -> tuple[float | None, float | None, bool]:
    """The intersection of the loops' nominal and robust stable intervals: (lo, hi, empty)."""
    lo, hi = None, None
    for _lid, L in loops:
        for itv in (L.get("gain_interval"), (L.get("robust") or {}).get("gain_interval")):
            if isinstance(itv, (list, tuple)) and len(itv) == 0:
                return None, None, True
            if not isinstance(itv, (list, tuple)) or len(itv) != 2:
                continue
            a, b = _num(itv[0]), _num(itv[1])
            if a is not None:
                lo = a if lo is None else max(lo, a)
            if b is not None:
                hi = b if hi is None else min(hi, b)
        if (L.get("robust") or {}).get("empty"):
            return None, None, True
    empty = lo is not None and hi is not None and lo >= hi
    return lo, hi, empty


def _loop_at(params: Params, lid: str, L: Mapping, k: float) -> dict:
    """The loop object ``L`` with the figures that depend on the gain recomputed at ``k``."""
    from .analysis import poles as pa
    e = catalogue.by_check_id(lid)
    pk = params.with_overrides({e.gain_key: float(k)})
    a = pa.analyze_poles(e.loop_model(pk))
    m = a.margins
    out = dict(L)
    out.update({
        "gain": float(k), "stable": bool(a.stable), "spectral_radius": a.spectral_radius,
        "damping_ratio": a.damping_ratio, "natural_frequency": a.natural_frequency,
        "settling_time_5pct": a.settling_time_5pct,
        "step": ({"overshoot": a.step.overshoot, "settling_time_5pct": a.step.settling_time_5pct,
                  "steady_state_error": a.step.steady_state_error} if a.stable else
                 {"diverges": True, "overshoot": None, "settling_time_5pct": None}),
        "margins": {"gain_margin": _num(m.gain_margin), "gain_margin_db": _num(m.gain_margin_db),
                    "phase_margin_deg": _num(m.phase_margin_deg), "wpc": _num(m.wpc), "wgc": _num(m.wgc)},
    })
    rob = L.get("robust")
    if isinstance(rob, Mapping) and not rob.get("empty"):
        wm = dict(rob.get("worst_case_margins") or {})
        gm_at = {kk: float(v) for kk, v in (rob.get("worst_case") or {}).items()}
        pm_at = {kk: float(v) for kk, v in (wm.get("phase_margin_at") or {}).items()}
        mg = pa.margins(e.loop_model(pk.with_overrides(gm_at) if gm_at else pk))
        mp = mg if pm_at == gm_at else pa.margins(e.loop_model(pk.with_overrides(pm_at) if pm_at else pk))
        wm.update({"gain_margin": _num(mg.gain_margin), "gain_margin_db": _num(mg.gain_margin_db),
                   "phase_margin_deg": _num(mp.phase_margin_deg)})
        out["robust"] = dict(rob, worst_case_margins=wm)
    return out


def _predicate(params: Params, doc: Mapping, key: str, loops, waivers, simulate: bool,
               cascade: bool = True) -> Callable[[float], bool]:
    from .gate.blame import Blame
    from .gate.checks import (LIMIT_CYCLE, _limit_cycle_checks, _margin_check, _robust_check, _robust_margin_check,
                              _spec_checks, _stability_check)
    from .gate.records import FAIL, INCONCLUSIVE
    from .gate.waivers import apply_waivers
    specs = params.specs
    blame = Blame(None, None)
    signals = [n for n, (keys, _w) in LIMIT_CYCLE.items() if key in keys] if simulate else []

    cascade_ok = _cascade_predicate(params, doc, key) if cascade else (lambda k: True)

    def passes(k: float) -> bool:
        checks = []
        for lid, L in loops:
            Lk = _loop_at(params, lid, L, k)
            checks.append(_stability_check(lid, Lk, blame))
            checks.append(_robust_check(lid, Lk, blame))
            checks.append(_margin_check(lid, Lk, blame, specs, "gain"))
            checks.append(_margin_check(lid, Lk, blame, specs, "phase"))
            checks.extend(_robust_margin_check(lid, Lk, blame, specs))
            checks.extend(_spec_checks(lid, Lk, blame, specs))
        ids = {c.id for c in checks}
        if any(c.status in (FAIL, INCONCLUSIVE) for c in apply_waivers(checks, [w for w in waivers if w.check in ids])):
            return False
        if not cascade_ok(k):
            return False
        if not signals:
            return True
        from .sim import scenarios
        from .validation import oscillation_metrics, runs_for
        pk = params.with_overrides({key: float(k)})
        osc = oscillation_metrics(runs_for(pk), scenarios.VELOCITY_SCHEDULE[1][0])
        lc = [c for c in _limit_cycle_checks({"cascade": {"oscillation": osc}}, blame, specs)
              if c.id.rsplit(".", 1)[-1] in signals]
        ids = {c.id for c in lc}
        return all(c.status not in (FAIL, INCONCLUSIVE) for c in apply_waivers(lc, [w for w in waivers if w.check in ids]))
    return passes


def _cascade_combinations(doc: Mapping, key: str) -> list:
    """(id, branch, side) of the lifted cascade's combinations (``cascade.linear``) the gain enters."""
    from .analysis import cascade as C
    lin = (doc.get("cascade") or {}).get("linear") if isinstance(doc.get("cascade"), Mapping) else None
    combos = lin.get("combinations") if isinstance(lin, Mapping) else None
    if not isinstance(combos, Mapping):
        return []
    return [(cid, b, s) for cid, b, s in C.combinations() if cid in combos and key in C.gain_keys(b)]


def _cascade_predicate(params: Params, doc: Mapping, key: str) -> Callable[[float], bool]:
    """Whether the gate's ``stability.cascade.*`` and ``robust_stability.cascade.*`` checks of
    the combinations the gain enters pass at a gain: the spectral radius of the lifted cascade
    (:func:`windrower_verify.analysis.cascade.matrix_of_gain`) below 1 at the nominal plant and
    at the grid of the declared box (the robust check's grid, ``ROBUST_GRID`` points per key);
    eigenvalues, checked numerically (the gate's checks prove them at the configured gains)."""
    import itertools

    import numpy as np

    from .analysis import cascade as C
    combos = _cascade_combinations(doc, key)
    if not combos:
        return lambda k: True
    mats: list = []

    def build():   # on the first call: the plant maps (about 0.2 s per combination)
        for _cid, b, s in combos:
            mats.append(C.matrix_of_gain(params, b, s, key))
            box, _left = C.robust_box(params, b, s)
            keys = sorted(box)
            for point in itertools.product(*[np.linspace(box[k][0], box[k][1], C.ROBUST_GRID) for k in keys]):
                values = dict(zip(keys, (float(x) for x in point)))
                if values:
                    mats.append(C.matrix_of_gain(params.with_overrides(values, check_domain=False), b, s, key))

    def ok(k: float) -> bool:
        if not mats:
            build()
        return all(float(np.max(np.abs(np.linalg.eigvals(at(k))))) < 1.0 for at in mats)
    return ok


def _cascade_blames(params: Params, doc: Mapping, key: str) -> bool:
    """Whether a lifted-cascade check of the results document fails at the configured gains
    (``cascade.linear``: ``stable`` or ``robust.stable`` false) and blames ``key`` (the first
    of the combination's keys the configuration changes, as the gate blames)."""
    from .gate.blame import Blame
    combos = ((doc.get("cascade") or {}).get("linear") or {}).get("combinations") if isinstance(
        doc.get("cascade"), Mapping) else None
    if not isinstance(combos, Mapping):
        return False
    blame = Blame(params, None)
    for cid, _b, _s in _cascade_combinations(doc, key):
        c = combos.get(cid)
        if not isinstance(c, Mapping):
            continue
        rob = c.get("robust") if isinstance(c.get("robust"), Mapping) else {}
        if c.get("stable") is False or rob.get("stable") is False:
            keys = [k for k in (c.get("keys") or []) if isinstance(k, str)]
            if blame.pick(keys)[0] == key:
                return True
    return False
def gain_passes(params: Params, doc: Mapping, key: str, *, waivers=(), simulate: bool = True) -> Callable[[float], bool]:
    """The predicate :func:`admissible_interval` searches with: do the gate's checks pass at a gain?

    Parameters
    ----------
    params : Params
        The design (its ``specs`` give the thresholds).
    doc : Mapping
        A results document: its gated loops whose gain key is ``key`` are re-analysed.
    key : str
        The gain key varied (e.g. ``"current.kpi"``).
    waivers : sequence of Waiver
        The policy's waivers (:func:`windrower_verify.gate.waivers.load_waivers`).
    simulate : bool
        Also require the limit-cycle checks of the reference cascade where ``key`` enters them.

    Returns
    -------
    callable
        ``passes(k) -> bool``: True when every stability, robustness, margin and spec check of
        those loops (and, with ``simulate``, the limit-cycle checks) passes or is waived at
        ``key = k``; with no loop of ``key`` every gain passes.
    """
    return _predicate(params, doc, key, _loops_of(doc, key), waivers, simulate)


def admissible_interval(params: Params, doc: Mapping, key: str, *, waivers=(), simulate: bool = True) -> Admissible | None:
    """The admissible interval of ``key`` (None when the key enters no gated loop)."""
    loops = _loops_of(doc, key)
    if not loops:
        return None
    lo, hi, empty = _exact_bounds(loops)
    names = ", ".join(lid for lid, _ in loops)
    exact_txt = f"exact stable intervals (nominal and robust) of {names}"
    if empty:
        return Admissible(key, (), "exact", 0, f"{exact_txt}: they do not intersect")
    k0 = float(params.get_path(key))
    passes = _predicate(params, doc, key, loops, waivers, simulate)
    a = lo if lo is not None else 0.0
    b = hi if hi is not None else max(4.0 * abs(k0), 4.0 * a, 1e-6)
    pts = [a + (b - a) * (i + 0.5) / GRID for i in range(GRID)]
    ok = [passes(x) for x in pts]
    n = GRID
    runs, cur = [], None
    for i, good in enumerate(ok):
        if good and cur is None:
            cur = i
        if not good and cur is not None:
            runs.append((cur, i - 1)); cur = None
    if cur is not None:
        runs.append((cur, GRID - 1))
    from .gate.checks import LIMIT_CYCLE
    sims = [name for name, (keys, _w) in LIMIT_CYCLE.items() if key in keys] if simulate else []
    searched = "" if hi is not None else f", searched up to {b:.6g}"
    combos = [cid for cid, _b, _s in _cascade_combinations(doc, key)]
    parts = ["the loop analysis"] + (["the lifted cascade"] if combos else []) + (["the simulated cascade"] if sims
                                                                                 else [])
    method = ("exact stable intervals, bisection on " + (", ".join(parts[:-1]) + " and " + parts[-1]
                                                         if len(parts) > 1 else parts[0]))
    detail = (f"{exact_txt}; the gate's margin, damping, settling and overshoot checks of those loops bisected on "
              f"the loop analysis ({GRID}-point grid, {BISECTIONS} bisection steps per end{searched})"
              + (f"; the lifted cascade's stability ({', '.join(combos)}: spectral radius below 1 at the nominal "
                 "plant and on the robust check's grid of the box) bisected by eigenvalues, checked numerically"
                 if combos else "")
              + (f"; the limit-cycle checks ({', '.join('spec.cascade.limit_cycle.' + s for s in sims)}) bisected on "
                 "the reference cascade" if sims else ""))
    if not runs:
        return Admissible(key, (), method, n, detail + ": no gain of the grid passes")

    def dist(r):
        x0, x1 = pts[r[0]], pts[r[1]]
        return 0.0 if x0 <= k0 <= x1 else min(abs(k0 - x0), abs(k0 - x1))
    i0, i1 = min(runs, key=dist)

    def refine(good: float, bad: float) -> float:
        nonlocal n
        for _ in range(BISECTIONS):
            mid = 0.5 * (good + bad)
            n += 1
            if passes(mid):
                good = mid
            else:
                bad = mid
        return good
    if i0 > 0:
        left = refine(pts[i0], pts[i0 - 1])
    else:
        n += 1
        left = a if _end_passes(passes, a, pts[0]) else refine(pts[0], a)
    if i1 < GRID - 1:
        right = refine(pts[i1], pts[i1 + 1])
    else:
        n += 1
        right = b if _end_passes(passes, b, pts[-1]) else refine(pts[-1], b)
    return Admissible(key, (left, right), method, n, detail)


def _end_passes(passes, end: float, inner: float) -> bool:
    """Whether the checks pass right up to an exact end (tried just inside it)."""
    return passes(end + 1e-6 * (inner - end))


def gain_keys(doc: Mapping) -> list[str]:
    from .gate.checks import gated_loops
    out = []
    for _lid, L in gated_loops(doc):
        k = L.get("gain_key")
        if isinstance(k, str) and k not in out:
            out.append(k)
    return out


def admissible_intervals(params: Params, doc: Mapping, *, waivers=None, simulate: bool = True) -> dict:
    """``{gain key: Admissible.to_dict()}`` for every gain key whose configured value fails
    a gated check of its loops, or a lifted-cascade check that blames it (keys that pass are
    left out: nothing to advise)."""
    from .gate.waivers import load_waivers
    waivers = load_waivers() if waivers is None else tuple(waivers)
    out = {}
    for key in gain_keys(doc):
        loops = _loops_of(doc, key)
        k0 = float(params.get_path(key))
        # the lifted cascade's checks at the configured gains are the document's (proved)
        if (_predicate(params, doc, key, loops, waivers, simulate, cascade=False)(k0)
                and not _cascade_blames(params, doc, key)):
            continue
        adm = admissible_interval(params, doc, key, waivers=waivers, simulate=simulate)
        if adm is not None:
            out[key] = adm.to_dict()
    return out
