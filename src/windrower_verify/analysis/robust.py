"""Robust stability: the stable interval of a loop's gain that holds for every plant in the
declared uncertainty box, with the parameter values at which it is reached.

For each catalogue entry the box is ``value * (1 +/- rel)`` of each ``(key, rel_key)`` in
:attr:`~windrower_verify.catalogue.LoopEntry.uncertain`.  The robust interval is the
intersection over the box of the exact stable intervals
(:func:`windrower_verify.analysis.exact_range.gain_interval`).  Two cases:

* **gain scalings** (the cylinder's ka1 / kb1, the current loop's DC gain Kc): the plant
  parameter multiplies the loop gain, ``c(z) = D(z) + (K k) N0(z)``, so the stable set in
  ``K`` for a plant gain ``k > 0`` is the product's stable set divided by ``k``.  The
  intersection over ``[k_lo, k_hi]`` is therefore reached at a vertex: the upper bound at
  ``k_hi`` and a positive lower bound at ``k_lo``.  This is exact (no sampling).
* **other parameters** (the solenoid pole, the transport delay): a one-dimensional minimum
  of the upper bound over the parameter's range.  It is located on a grid of
  :data:`GRID` points, at each the first unstable gain of a :data:`GAIN_POINTS` gain grid
  from batched companion-matrix eigenvalues of the python-control model, refined by a second
  grid between the worst point's neighbours; the bound is computed exactly at the
  minimiser and at both ends of the range, and the smallest is taken.  Between grid points this is a numerical minimum, not a proof; the
  ``method`` says so, and the tests cross-check it against an independent eigenvalue scan.

The worst-case margins are taken at the worst-case plant: the gain margin is
``upper / K`` of the robust interval, the phase margin the smallest over the vertices and
the minimiser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .. import catalogue
from ..config import Params
from . import exact_range, poles as pa

#: Grid points over a non-scaling uncertain parameter.
GRID = 25
#: Gain points of the bisection scan per grid point.
GAIN_POINTS = 513
#: Plant keys that multiply the loop gain (the vertex argument applies).
SCALING_KEYS = frozenset({"cylinder.plant.ka1", "cylinder.plant.kb1", "current.plant_gain"})


@dataclass(frozen=True)
class RobustInterval:
    """The gain interval stable for every plant of the box."""

    gain_key: str
    lower: float | None
    upper: float | None
    lower_exact: str | None
    upper_exact: str | None
    worst_case: Mapping[str, float]           # config key -> value at which the binding bound is reached
    method: str
    box: Mapping[str, tuple] = field(default_factory=dict)   # config key -> (lo, hi)
    empty: bool = False
    gain_margin: float | None = None          # upper / configured gain (worst-case plant)
    phase_margin_deg: float | None = None     # smallest over the vertices and the minimiser
    phase_margin_at: Mapping[str, float] = field(default_factory=dict)

    def contains(self, k: float) -> bool:
        if self.empty:
            return False
        return (self.lower is None or k > self.lower) and (self.upper is None or k < self.upper)

    def to_dict(self) -> dict:
        gm_db = (20 * math.log10(self.gain_margin) if self.gain_margin is not None and self.gain_margin > 0
                 else None)
        return {"gain_interval": [self.lower, self.upper], "gain_interval_exact": [self.lower_exact, self.upper_exact],
                "worst_case": dict(self.worst_case), "method": self.method,
                "box": {k: list(v) for k, v in self.box.items()}, "empty": self.empty,
                "worst_case_margins": {"gain_margin": self.gain_margin, "gain_margin_db": gm_db,
                                       "phase_margin_deg": self.phase_margin_deg,
                                       "phase_margin_at": dict(self.phase_margin_at)}}


def box(params: Params, entry: catalogue.LoopEntry) -> dict[str, tuple[float, float]]:
    """The declared uncertainty box of an entry: ``key -> (lo, hi)``."""
    out = {}
    for key, rel_key in entry.uncertain:
        v = float(params.get_path(key))
        r = float(params.get_path(rel_key))
        out[key] = (v * (1 - r), v * (1 + r))
    return out


def _interval(params: Params, entry: catalogue.LoopEntry, values: Mapping[str, float]):
    p = params.with_overrides(dict(values)) if values else params
    return exact_range.gain_interval(entry.params_for(p), entry.model_name)


def _unit_char(params: Params, entry: catalogue.LoopEntry) -> tuple[np.ndarray, np.ndarray]:
    """(D, N) of ``c(z) = D(z) + K N(z)``, the loop's numerator and denominator at unit gain
    from its python-control model (highest power first, same length)."""
    import control as ct
    num, den = ct.tfdata(ct.tf(entry.loop_model(params).open_loop(1.0)))
    num = np.trim_zeros(np.atleast_1d(np.squeeze(num)).astype(float), "f")
    den = np.atleast_1d(np.squeeze(den)).astype(float)
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    return den, num


def _upper_scan(params: Params, entry: catalogue.LoopEntry, key: str, thetas: np.ndarray, k_bottom: float,
                k_top: float, fixed: Mapping[str, float], k0: float) -> np.ndarray:
    """The upper stability bound in K at each theta: the first gain of a grid of GAIN_POINTS
    from ``k_bottom`` to ``k_top``, above the configured gain, at which the batched
    eigenvalues of ``D + K N``'s companion matrices leave the unit disc."""
    k0 = float(params.get_path(entry.gain_key))
    ks = np.linspace(k_bottom, k_top, GAIN_POINTS)
    start = int(np.searchsorted(ks, max(k0, k_bottom)))
    out = np.full(len(thetas), np.inf)
    for i, th in enumerate(thetas):
        # the box lies inside the keys' declared domains (checked by the loader): no re-validation
        D, N = _unit_char(params.with_overrides({**fixed, key: float(th)}, check_domain=False), entry)
        C = D[None, :] + ks[start:, None] * N[None, :]
        n = C.shape[1] - 1
        comp = np.zeros((len(C), n, n))
        comp[:, 0, :] = -C[:, 1:] / C[:, :1]
        comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        rho = np.max(np.abs(np.linalg.eigvals(comp)), axis=1)
        bad = np.nonzero(rho >= 1.0)[0]
        out[i] = ks[start + bad[0]] if len(bad) else np.inf
    return out


def robust_interval(params: Params, entry: catalogue.LoopEntry,
                    nominal: exact_range.GainInterval | None = None) -> RobustInterval:
    """The robust stable interval of ``entry`` over its declared uncertainty box."""
    bx = box(params, entry)
    k0 = float(params.get_path(entry.gain_key))
    nominal = nominal or _interval(params, entry, {})
    if nominal.empty:
        return RobustInterval(entry.gain_key, None, None, None, None, {}, "the nominal plant is unstable at every "
                              "gain: the robust set is empty", {k: (float(a), float(b)) for k, (a, b) in bx.items()},
                              True)
    k_ref = _reference_gain(nominal, k0)
    if not bx:
        return RobustInterval(entry.gain_key, nominal.lower, nominal.upper, nominal.lower_exact,
                              nominal.upper_exact, {}, "no declared uncertainty: the nominal exact interval",
                              {}, _is_empty(nominal), *_margins_at(params, entry, [{}], nominal.upper, k0))
    scal = {k: v for k, v in bx.items() if k in SCALING_KEYS}
    other = {k: v for k, v in bx.items() if k not in SCALING_KEYS}
    hi_vertex = {k: v[1] for k, v in scal.items()}
    lo_vertex = {k: v[0] for k, v in scal.items()}
    methods = []
    if scal:
        methods.append("gain scaling " + ", ".join(scal) + ": vertex, exact (the parameter multiplies K)")
    worst_hi = dict(hi_vertex)
    worst_lo = dict(lo_vertex)
    if other:
        if len(other) > 1:
            raise NotImplementedError("more than one non-scaling uncertain parameter")
        (key, (lo, hi)), = other.items()
        thetas = np.linspace(lo, hi, GRID)
        top = (nominal.upper if nominal.upper is not None else 10 * max(k_ref, 1e-12)) * 2.0
        ups = _upper_scan(params, entry, key, thetas, 0.0, top, hi_vertex, k_ref)
        i = int(np.argmin(ups))
        theta = float(thetas[i])
        if math.isfinite(ups[i]) and ups[i] > k_ref:
            # second level: the neighbourhood of the worst grid point, gains near its bound
            fine = np.linspace(thetas[max(i - 1, 0)], thetas[min(i + 1, GRID - 1)], GRID)
            k_lo = max(0.0, ups[i] * (1 - 4.0 / GAIN_POINTS * top / ups[i]))
            ups2 = _upper_scan(params, entry, key, fine, k_lo, min(top, ups[i] * 1.01), hi_vertex, k_ref)
            j = int(np.argmin(ups2))
            if ups2[j] <= ups[i]:
                theta = float(fine[j])
        # the exact bound at the located minimiser and at both ends of the range: the smallest wins
        cands = sorted({theta, float(lo), float(hi)})
        bounds = []
        for t in cands:
            gi = _interval(params, entry, {**hi_vertex, key: t})
            bounds.append((math.inf if gi.upper is None else gi.upper, t))
        theta = min(bounds)[1]
        worst_hi[key] = theta
        worst_lo[key] = theta
        methods.append(f"{key}: minimum of the upper bound over [{lo:.6g}, {hi:.6g}] located on a {GRID}-point grid "
                       f"(batched eigenvalues, {GAIN_POINTS} gains), refined on a second grid between its neighbours; "
                       f"exact intervals at the minimiser and both ends, the smallest taken (numerical between grid points)")
    gi_hi = _interval(params, entry, worst_hi)
    gi_lo = _interval(params, entry, worst_lo) if worst_lo != worst_hi else gi_hi
    upper, upper_exact = gi_hi.upper, gi_hi.upper_exact
    lower = gi_lo.lower if gi_lo.lower is not None else gi_hi.lower
    lower_exact = gi_lo.lower_exact if gi_lo.lower is not None else gi_hi.lower_exact
    if nominal.lower is not None and (lower is None or nominal.lower > lower):
        lower, lower_exact = nominal.lower, nominal.lower_exact
    if upper is not None and nominal.upper is not None and nominal.upper < upper:
        upper, upper_exact = nominal.upper, nominal.upper_exact
        worst_hi = {}
    empty = _is_empty(gi_hi) or _is_empty(nominal) or (lower is not None and upper is not None and lower >= upper)
    points = [worst_hi, lo_vertex, hi_vertex] + ([{**hi_vertex, k: v[0]} for k, v in other.items()] +
                                                  [{**hi_vertex, k: v[1]} for k, v in other.items()])
    gm, pm, pm_at = _margins_at(params, entry, points, upper, k0)
    return RobustInterval(entry.gain_key, lower, upper, lower_exact, upper_exact,
                          {k: float(v) for k, v in sorted(worst_hi.items())}, "; ".join(methods),
                          {k: (float(a), float(b)) for k, (a, b) in sorted(bx.items())}, bool(empty), gm, pm, pm_at)


def _reference_gain(gi, k0: float) -> float:
    """A gain inside the nominal interval: the configured one when it is inside, else the
    interval's midpoint (or a point beyond its finite end)."""
    if gi.contains(k0):
        return k0
    lo, hi = gi.lower, gi.upper
    if lo is not None and hi is not None:
        return 0.5 * (lo + hi)
    if lo is not None:
        return lo + max(1.0, abs(lo))
    if hi is not None:
        return hi - max(1.0, abs(hi))
    return 0.0


def _is_empty(gi) -> bool:
    return bool(gi.unstable_at_every_gain or gi.empty)


def _margins_at(params: Params, entry, points: Sequence[Mapping[str, float]], upper, k0: float):
    gm = (upper / k0) if (upper is not None and k0 > 0 and math.isfinite(k0)) else None
    pm, at = None, {}
    seen = set()
    for pt in points:
        key = tuple(sorted(pt.items()))
        if key in seen:
            continue
        seen.add(key)
        p = params.with_overrides(dict(pt)) if pt else params
        model = entry.loop_model(p)
        try:
            if float(np.max(np.abs(model.poles()))) >= 1:
                return gm, None, dict(pt)
            m = pa.margins(model)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return gm, None, dict(pt)
        if m.phase_margin_deg is not None and math.isfinite(m.phase_margin_deg) and (pm is None or m.phase_margin_deg < pm):
            pm, at = float(m.phase_margin_deg), dict(pt)
    return gm, pm, at


def intersect(items: Sequence[RobustInterval]) -> RobustInterval:
    """The robust interval of a branch: the intersection over the regions it drives."""
    items = list(items)
    lo_item = max(items, key=lambda r: -math.inf if r.lower is None else r.lower)
    hi_item = min(items, key=lambda r: math.inf if r.upper is None else r.upper)
    gms = [r.gain_margin for r in items if r.gain_margin is not None]
    pms = [r for r in items if r.phase_margin_deg is not None]
    pm_item = min(pms, key=lambda r: r.phase_margin_deg) if pms else None
    return RobustInterval(hi_item.gain_key, lo_item.lower, hi_item.upper, lo_item.lower_exact, hi_item.upper_exact,
                          dict(hi_item.worst_case), hi_item.method, dict(hi_item.box), any(r.empty for r in items),
                          min(gms) if gms else None, pm_item.phase_margin_deg if pm_item else None,
                          dict(pm_item.phase_margin_at) if pm_item else {})
