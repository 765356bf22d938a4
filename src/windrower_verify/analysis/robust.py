"""Robust stability: the stable interval of a loop's gain that holds for every plant in the
declared uncertainty box, with the parameter values at which it is reached.

For each catalogue entry the box is ``value * (1 +/- rel)`` of each ``(key, rel_key)`` in
:attr:`~windrower_verify.catalogue.LoopEntry.uncertain`, each end the exact product of the
two configured decimals (:func:`box_exact`; 0.06961 * 1.2 is 0.083532, not the float
product).  The robust interval is the intersection over the box of the exact stable
intervals (:mod:`windrower_verify.analysis.exact_range`).  ``method`` names how each
parameter was treated; ``certified`` is False when any step is numerical.

* **gain scalings** (the cylinder's ka1 / kb1, the current loop's DC gain Kc): the plant
  parameter multiplies the loop gain, ``c(z) = D(z) + (K k) N0(z)``, so the stable set in
  ``K`` for a plant gain ``k > 0`` is the nominal set times ``k_nom / k``: the upper bound
  at ``k_hi``, a non-negative lower bound at ``k_lo``, each the nominal exact bound times an
  exact rational (no sampling, no re-solve).
* **a parameter inside an exponential** (the transport delay through
  ``e1 = exp(-(1 - f) T / tau)`` of its fraction f; the solenoid pole of the paper's current
  loop through ``a = exp(-p T)``): ``c(z)`` is linear in two unknowns (alpha, beta) from which
  the gain and the atom follow rationally (:class:`_Family`).  On ``z = e^{i theta}`` Cramer's
  rule gives the complex-pair boundary as a curve ``K(x) = Pk/Qk``, ``u(x) = Pu/Qu`` in
  ``x = cos(theta)`` (polynomials with exact or ball coefficients).  The projection of the
  boundary set onto K can begin or end only at (i) a boundary of a plant at an end of the
  range, (ii) a real critical point of K(x) (roots of ``Pk' Qk - Pk Qk'``, isolated with
  python-flint and tightened by certified sign changes) whose atom lies in the range,
  (iii) x = +-1; the z = +-1 boundaries are linear-fractional, hence monotone, in the atom,
  so their extremes are at the ends.  The delay's range is split at every whole number of
  samples (the cusps of the bound, where the polynomial's degree changes), each piece's ends
  are plants of the box.  Between consecutive candidates the robust stability is constant;
  each gap is classified at one rational gain: no plant of the range has a root on the
  circle there (certified: no real root of ``Pk - k Qk`` with its atom in the range, the
  z = +-1 lines excluded) and an end plant is stable there (exact interval).  Undecided
  steps are repeated at doubled precision; the bound is a ball or the end plant's exact form.
* **otherwise** (the filtered current loop's pole, where the ZOH's residues are not linear
  in one atom): a numerical grid minimum, labelled "numerical, not proved", ``certified``
  False.

The worst-case margins are taken at the worst-case plant: the gain margin is
``upper / K`` of the robust interval, the phase margin the smallest over the vertices and
the minimiser (numerical, from python-control's frequency response).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
import flint
import sympy as sp
from flint import arb, arb_poly, fmpq, fmpq_poly, fmpz_poly
from fractions import Fraction

from .. import catalogue
from ..config import Params
from . import boxcert, exact_range, poles as pa
from . import exact_range as er

#: Grid points over a non-scaling uncertain parameter.
GRID = 25
#: Gain points of the bisection scan per grid point.
GAIN_POINTS = 513
#: Plant keys that multiply the loop gain (the vertex argument applies).
SCALING_KEYS = frozenset({"cylinder.plant.ka1", "cylinder.plant.kb1", "current.plant_gain",
                          "velocity.plant_gain"})
#: Velocity plant keys the certified branch and bound (:mod:`.boxcert`) takes as dimensions.
BOX_KEYS = frozenset({"velocity.time_constant", "velocity.delay"})
#: Relative tolerance of the branch and bound's window ends.
BOX_TOL = 1e-9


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
    certified: bool = True                    # False: a numerical step (the method names it)
    certificate: Mapping | None = None        # the checker's robust_interval certificate (curve analysis)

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
                "certified": self.certified,
                **({"certificate": dict(self.certificate)} if self.certificate else {}),
                "worst_case_margins": {"gain_margin": self.gain_margin, "gain_margin_db": gm_db,
                                       "phase_margin_deg": self.phase_margin_deg,
                                       "phase_margin_at": dict(self.phase_margin_at)}}


def box(params: Params, entry: catalogue.LoopEntry) -> dict[str, tuple[float, float]]:
    """The declared uncertainty box of an entry: ``key -> (lo, hi)``, the nearest floats of
    :func:`box_exact`'s exact decimal products."""
    return {k: (float(a), float(b)) for k, (a, b) in box_exact(params, entry).items()}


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
    # a parameter declared with zero uncertainty is a fixed plant value, not a dimension
    bxe = {k: v for k, v in box_exact(params, entry).items() if v[0] != v[1]}
    bx = {k: (float(a), float(b)) for k, (a, b) in sorted(bxe.items())}
    k0 = float(params.get_path(entry.gain_key))
    nominal = nominal or _interval(params, entry, {})
    if nominal.empty:
        return RobustInterval(entry.gain_key, None, None, None, None, {}, "the nominal plant is unstable at every "
                              "gain: the robust set is empty", bx, True)
    k_ref = _reference_gain(nominal, k0)
    if not bxe:
        return RobustInterval(entry.gain_key, nominal.lower, nominal.upper, nominal.lower_exact,
                              nominal.upper_exact, {}, "no declared uncertainty: the nominal exact interval",
                              {}, _is_empty(nominal), *_margins_at(params, entry, [{}], nominal.upper, k0))
    scal = {k: v for k, v in bxe.items() if k in SCALING_KEYS}
    other = {k: v for k, v in bxe.items() if k not in SCALING_KEYS}
    methods = []
    # the bounds at the nominal scaling: (value, exact, method) per side, and where reached
    lo_b = (nominal.lower, nominal.lower_exact, nominal.methods[0])
    hi_b = (nominal.upper, nominal.upper_exact, nominal.methods[1])
    worst_hi: dict = {}
    worst_lo: dict = {}
    empty = False
    certified = True
    cert = None
    boxed = None
    if other and (len(other) > 1 or entry.name == "velocity") and set(other) <= BOX_KEYS and entry.family == "velocity":
        try:
            boxed = _box_robust(params, entry, bxe, Fraction(repr(float(k_ref))))
        except (boxcert.NotDecided, NotCertified) as exc:
            boxed = _corner_fallback(params, entry, other, {k: float(v[1]) for k, v in scal.items()}, str(exc))
            certified = False
    if boxed is not None:
        lo_b, hi_b, worst_lo, worst_hi, cert, meth, empty = boxed
        methods.append(meth)
    elif len(other) > 1:
        raise NotImplementedError("more than one non-scaling uncertain parameter")
    elif other:
        (key, (plo, phi)), = other.items()
        try:
            got = certified_robust(params, entry, key, plo, phi, k_ref)
        except NotCertified as exc:
            got, certified = None, False
            methods.append(f"{key}: the boundary-curve analysis did not decide ({exc})")
        if got is not None:
            a, b, empty, fams = got
            cert = {"kind": "robust_interval", "check": f"robust_stability.{entry.check_id}",
                    "families": [_family_dict(f) for f in fams],
                    "lower": None if a is None else [str(x) for x in er.bound_enclosure(a.exact, a.method)],
                    "upper": None if b is None else [str(x) for x in er.bound_enclosure(b.exact, b.method)]}
            lo_b = (None, None, None) if a is None else (a.value, a.exact, a.method)
            hi_b = (None, None, None) if b is None else (b.value, b.exact, b.method)
            if b is not None and b.at is not None:
                worst_hi[key] = b.at
            if a is not None and a.at is not None:
                worst_lo[key] = a.at
            segs = " (split at every whole number of samples: the cusps)" if key == "velocity.delay" else ""
            methods.append(f"{key}: certified minimum over the continuous range [{float(plo):.6g}, {float(phi):.6g}]"
                           f"{segs}: the ends' exact intervals, the real critical points of the boundary gain "
                           f"K(cos theta) (isolated in ball arithmetic, python-flint), every gap between them "
                           f"classified by certified root exclusion")
        else:
            certified = False
            lo_b, hi_b, worst_lo, worst_hi, gmeth = _grid_minimum(params, entry, key, float(plo), float(phi),
                                                                  {k: float(v[1]) for k, v in scal.items()},
                                                                  nominal, k_ref)
            methods.append(gmeth)
    if not other and scal:
        nom = er.interval_certificate(er.entry_char(entry, params), nominal, f"stability.{entry.check_id}")
        if nom is not None:
            cert = {"kind": "robust_interval", "check": f"robust_stability.{entry.check_id}", "nominal": nom}
    if cert is not None:
        cert["scaling"] = [{"key": k, "value": repr(float(params.get_path(k))),
                            "rel": repr(float(params.get_path(dict(entry.uncertain)[k])))} for k in scal]
    if scal:
        # c = D + (K k) N0: the stable set in K at plant gain k is the nominal set times k_nom / k
        s_hi = min(_dec(params.get_path(k)) / v[1] for k, v in scal.items())
        s_lo = max(_dec(params.get_path(k)) / v[0] for k, v in scal.items())
        if other and not certified:
            s_hi = s_lo = Fraction(1)   # the grid path already used the high vertex
        if boxed is not None and certified:
            hi_b = (hi_b[0], hi_b[1], "exact-rational") if hi_b[0] is not None else hi_b
            lo_b = (lo_b[0], lo_b[1], "exact-rational") if lo_b[0] is not None else lo_b
        up = _scale_text(hi_b[0], hi_b[1], hi_b[2], s_hi) if hi_b[0] is not None else (None, None)
        low_s = s_lo if (lo_b[0] is not None and lo_b[0] >= 0) else s_hi
        low = _scale_text(lo_b[0], lo_b[1], lo_b[2], low_s) if lo_b[0] is not None else (None, None)
        hi_b = (up[0], up[1], hi_b[2])
        lo_b = (low[0], low[1], lo_b[2])
        if cert is not None:
            cert.update(scale_upper=str(s_hi), scale_lower=str(low_s))
        worst_hi.update({k: float(v[1]) for k, v in scal.items()})
        worst_lo.update({k: float(v[0]) for k, v in scal.items()})
        methods.insert(0, "gain scaling " + ", ".join(scal) + ": vertex, exact (the parameter multiplies K: the "
                       "bounds times the exact ratio nominal / vertex)")
    lower, lower_exact = lo_b[0], lo_b[1]
    upper, upper_exact = hi_b[0], hi_b[1]
    empty = bool(empty or _is_empty(nominal) or (lower is not None and upper is not None and lower >= upper))
    hi_vertex = {k: float(v[1]) for k, v in scal.items()}
    lo_vertex = {k: float(v[0]) for k, v in scal.items()}
    points = [worst_hi, lo_vertex, hi_vertex] + ([{**hi_vertex, k: float(v[0])} for k, v in other.items()] +
                                                  [{**hi_vertex, k: float(v[1])} for k, v in other.items()])
    gm, pm, pm_at = _margins_at(params, entry, points, upper, k0)
    rob = RobustInterval(entry.gain_key, lower, upper, lower_exact, upper_exact,
                         {k: float(v) for k, v in sorted(worst_hi.items())}, "; ".join(methods), bx, empty,
                         gm, pm, pm_at, certified)
    if cert is not None and certified and not empty:
        cert.update(gain=repr(k0), contains=bool(rob.contains(k0)))
        rob = dataclasses.replace(rob, certificate=cert)
    return rob


def _family_dict(f: _Family) -> dict:
    """A family as the checker reads it (certcheck's robust_interval)."""
    return {"kind": f.kind, "a0": [sp.sstr(c) for c in f.a0], "a1": [sp.sstr(c) for c in f.a1],
            "a2": [sp.sstr(c) for c in f.a2], "kc": None if f.kc is None else sp.sstr(f.kc),
            "u_lo": sp.sstr(f.u_ends[0]), "u_hi": sp.sstr(f.u_ends[1]),
            "range": [str(f.ends[0]), str(f.ends[1])]}


def _grid_minimum(params, entry, key, lo, hi, hi_vertex, nominal, k_ref):
    """The numerical fallback where no curve analysis exists (the filtered current loop's
    solenoid pole): a grid minimum, exact intervals at the minimiser and both ends.  Not a
    proof; the method says so and ``certified`` is False."""
    thetas = np.linspace(lo, hi, GRID)
    top = (nominal.upper if nominal.upper is not None else 10 * max(k_ref, 1e-12)) * 2.0
    ups = _upper_scan(params, entry, key, thetas, 0.0, top, hi_vertex, k_ref)
    i = int(np.argmin(ups))
    theta = float(thetas[i])
    if math.isfinite(ups[i]) and ups[i] > k_ref:
        fine = np.linspace(thetas[max(i - 1, 0)], thetas[min(i + 1, GRID - 1)], GRID)
        k_lo = max(0.0, ups[i] * (1 - 4.0 / GAIN_POINTS * top / ups[i]))
        ups2 = _upper_scan(params, entry, key, fine, k_lo, min(top, ups[i] * 1.01), hi_vertex, k_ref)
        j = int(np.argmin(ups2))
        if ups2[j] <= ups[i]:
            theta = float(fine[j])
    bounds = []
    for t in sorted({theta, float(lo), float(hi)}):
        gi = _interval(params, entry, {**hi_vertex, key: t})
        bounds.append((math.inf if gi.upper is None else gi.upper, t, gi))
    _, theta, gi = min(bounds, key=lambda b: b[:2])
    worst = {**hi_vertex, key: theta}
    lower = (gi.lower, gi.lower_exact, gi.methods[0])
    if nominal.lower is not None and (gi.lower is None or nominal.lower > gi.lower):
        lower = (nominal.lower, nominal.lower_exact, nominal.methods[0])
    upper = (gi.upper, gi.upper_exact, gi.methods[1])
    meth = (f"{key}: numerical, not proved: minimum of the upper bound over [{lo:.6g}, {hi:.6g}] located on a "
            f"{GRID}-point grid (batched eigenvalues, {GAIN_POINTS} gains), refined between its neighbours; exact "
            f"intervals at the minimiser and both ends, the smallest taken")
    return lower, upper, dict(worst), worst, meth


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


# --------------------------------------------------------------------------- the certified boundary curve

class NotCertified(Exception):
    """The curve analysis met a case it does not decide (named in the message)."""


@dataclass(frozen=True)
class _Family:
    """One uncertain parameter entering through one exponential atom ``u``, on a closed
    range of the parameter where the polynomial's shape is fixed (a delay segment between
    whole samples).  ``c(z) = A0(z) + alpha A1(z) + beta A2(z)`` is linear in two unknowns
    (alpha, beta) from which the gain and the atom follow rationally:

    * the delay (modified z-transform, ``u = e1 = exp(-(1 - f) T / tau)``):
      ``alpha = K``, ``beta = K e1``, so ``K = alpha`` and ``u = beta / alpha``;
    * the solenoid pole (``u = a = exp(-p T)``): ``alpha = a``, ``beta = g = K Kc (1 - a)``,
      so ``u = alpha`` and ``K = beta / (Kc (1 - alpha))``.

    ``kind`` is ``"delay"`` or ``"pole"``; ``a0, a1, a2`` ascending sympy coefficients;
    ``kc`` the current loop's DC gain (pole only); ``ends`` the parameter's exact ends (s or
    rad/s) and ``u_ends`` the atom's exact expressions there; ``line`` for z = +-1: the
    coefficients (p0, p1, q0, q1) of ``K = (p0 + p1 u) / (q0 + q1 u)``, as sympy."""

    kind: str
    a0: tuple
    a1: tuple
    a2: tuple
    kc: object
    ends: tuple
    u_ends: tuple
    d: int | None = None


def _ball_list(coeffs) -> list:
    return [er._arb_of(sp.sympify(c)) for c in coeffs]


def _w(p: list, q: list) -> list:
    """W(P, Q)(x): P(z) Q(1/z) - P(1/z) Q(z) = 2 i sin(theta) W(x) on z = e^{i theta},
    x = cos(theta) (exact_range's G of the pair)."""
    return er._circle_polys(p, q, arb(0), lambda a, b: a + b, lambda a, b: a * b, lambda c, a: c * a)[0]


def _curve(fam: _Family):
    """(Pk, Qk, Pu, Qu, W12): K(x) = Pk/Qk and u(x) = Pu/Qu along the complex-pair boundary,
    with W12 the determinant (arb_poly in x)."""
    a0, a1, a2 = (_ball_list(c) for c in (fam.a0, fam.a1, fam.a2))
    w01, w02, w12 = (arb_poly(_w(p, q)) for p, q in ((a0, a1), (a0, a2), (a1, a2)))
    if fam.kind == "delay":       # K = -W02/W12, u = -W01/W02... (beta/alpha)
        return -w02, w12, -w01, w02, w12, w01, w02
    kc = er._arb_of(sp.sympify(fam.kc))   # a = -W02/W12, g = W01/W12, K = g / (Kc (1 - a))
    return w01, (w12 + w02) * kc, -w02, w12, w12, w01, w02


def _ratio(p: arb_poly, q: arb_poly, x: arb):
    qv = q(x)
    if qv.contains(0):
        return None
    return p(x) / qv


def _overlaps(u: arb, lo: arb, hi: arb) -> bool:
    return not (u < lo or u > hi)


def _k_line(fam: _Family, z0: int, u: arb):
    """K at which a root sits at z0 = +-1 for the plant of atom u (None: no such gain)."""
    ev = lambda cs: er._arb_of(sp.expand(sum(sp.sympify(c) * z0 ** i for i, c in enumerate(cs))))  # noqa: E731
    A0, A1, A2 = ev(fam.a0), ev(fam.a1), ev(fam.a2)
    if fam.kind == "delay":
        num, den = -A0, A1 + u * A2
    else:
        num, den = -(A0 + u * A1), er._arb_of(sp.sympify(fam.kc)) * (1 - u) * A2
    return num, den


def _curve_candidates(fam: _Family, final: bool) -> list:
    """Every gain at which the projection of the boundary set onto K may begin or end,
    besides the end plants' own boundaries: K at the real critical points of K(x) whose
    atom lies (possibly) in the range, and K at x = +-1."""
    Pk, Qk, Pu, Qu, w12, w01, w02 = _curve(fam)
    ulo, uhi = sorted((er._arb_of(e) for e in fam.u_ends), key=lambda b: float(b.mid()))
    # a whole line of solutions at a root of the determinant (the hyperbola K(u) of a
    # degenerate theta) is not handled: refuse rather than miss it
    for x in er._real_roots(w12, final) if w12.degree() > 0 else []:
        if x.contains(1) or x.contains(-1):
            continue
        if w01(x).contains(0) and w02(x).contains(0):
            raise NotCertified("the boundary's linear system is singular at a point of the circle")
    crit = Pk.derivative() * Qk - Pk * Qk.derivative()
    out = []
    if _crit_exactly_zero(fam):
        # K is constant along the curve (the paper's current loop: g / (1 - a) fixed): that
        # constant is the one candidate the curve adds
        for x0 in (arb(0), arb(fmpq(1, 3)), arb(fmpq(-1, 3))):
            k = _ratio(Pk, Qk, x0)
            if k is not None:
                out.append((k, "the boundary gain, constant along the curve", x0, _ratio(Pu, Qu, x0) or arb(0)))
                break
        else:
            raise NotCertified("a constant boundary gain that could not be evaluated")
        return out
    xs = er._real_roots(crit, final) if crit.degree() > 0 else []
    for x in xs + [arb(-1), arb(1)]:
        if x.contains(1) or x.contains(-1):
            if not (x == 1 or x == -1):
                continue  # a critical point at z = +-1 is a z = +-1 boundary (the ends' lines)
        k = _ratio(Pk, Qk, x)
        u = _ratio(Pu, Qu, x)
        if k is None or u is None:
            # K or the atom infinite there (its numerator is not 0): no plant of the box
            if (k is None and not Pk(x).contains(0)) or (u is None and not Pu(x).contains(0)):
                continue
            if x == 1 or x == -1:
                continue
            if not final:
                raise er._Undecided
            raise NotCertified("a critical point of the boundary gain where it is not defined")
        if _overlaps(u, ulo, uhi):
            out.append((k, "critical point of the boundary" if x.rad() > 0 or abs(x) < 1 else "z = +-1 limit", x, u))
    return out


def _curve_exact(fam: _Family):
    """(Pk, Qk, Pu, Qu) as exact fmpq_poly when every coefficient is rational (the current
    loop's pole family: the atom a is the unknown), else None."""
    cs = [sp.sympify(c) for c in fam.a0 + fam.a1 + fam.a2] + ([sp.sympify(fam.kc)] if fam.kc is not None else [])
    if not all(c.is_Rational for c in cs):
        return None
    fq = lambda cc: [Fraction(int(sp.Rational(c).p), int(sp.Rational(c).q)) for c in cc]  # noqa: E731
    a0, a1, a2 = fq(fam.a0), fq(fam.a1), fq(fam.a2)
    W = lambda p, q: fmpq_poly([fmpq(c.numerator, c.denominator) for c in er._circle_polys(  # noqa: E731
        p, q, Fraction(0), lambda a, b: a + b, lambda a, b: a * b, lambda c, a: c * a)[0]])
    w01, w02, w12 = W(a0, a1), W(a0, a2), W(a1, a2)
    if fam.kind == "delay":
        return -w02, w12, -w01, w02
    kc = sp.Rational(fam.kc)
    return w01, (w12 + w02) * fmpq(int(kc.p), int(kc.q)), -w02, w12


def _crit_exactly_zero(fam: _Family) -> bool:
    """Whether K(x) is exactly constant along the curve (decided only for rational families)."""
    ex = _curve_exact(fam)
    if ex is None:
        return False
    pk, qk = ex[0], ex[1]
    return (pk.derivative() * qk - pk * qk.derivative()).is_zero()


def _exact_real_roots(f: fmpq_poly) -> list | None:
    """The real roots in (-1, 1) of a rational polynomial, x = +-1 divided out exactly
    (those are the z = +-1 lines); None when f is identically 0."""
    if f.is_zero():
        return None
    for r in (1, -1):
        lin = fmpq_poly([-r, 1])
        while f.degree() > 0 and f(r) == 0:
            f = f // lin
    if f.degree() < 1:
        return []
    fz = fmpz_poly([int(c) for c in (f * f.denom()).coeffs()])
    return [x.real for x, _m in fz.complex_roots() if x.imag.is_zero() and not (x.real < -1 or x.real > 1)]


def _hit(fam: _Family, k: Fraction, final: bool) -> bool:
    """Whether some plant of the family's range has a root on the unit circle at gain k
    (True also when it cannot be excluded: conservative)."""
    Pk, Qk, Pu, Qu, w12, _, _ = _curve(fam)
    kb = arb(fmpq(k.numerator, k.denominator))
    ulo, uhi = sorted((er._arb_of(e) for e in fam.u_ends), key=lambda b: float(b.mid()))
    ex = _curve_exact(fam)
    if ex is not None:
        xs = _exact_real_roots(ex[0] - ex[1] * fmpq(k.numerator, k.denominator))
        if xs is None:
            return True       # K = k along the whole curve
    else:
        xs = er._real_roots(Pk - Qk * kb, final)
    for x in xs:
        if Qk(x).contains(0):
            return True
        u = _ratio(Pu, Qu, x)
        if u is None or _overlaps(u, ulo, uhi):
            return True
    for z0 in (1, -1):
        # K(u) = (p0 + p1 u)/(q0 + q1 u) is monotone on the range when its denominator keeps
        # its sign there: the range of K is the hull of its two ends
        ubox = ulo.union(uhi)
        num, den = _k_line(fam, z0, ubox)
        if num.is_zero() and den.is_zero():
            continue
        n0, d0 = _k_line(fam, z0, ulo)
        n1, d1 = _k_line(fam, z0, uhi)
        if den.is_zero():
            continue              # no gain puts a root at z0
        if d0.contains(0) or d1.contains(0):
            return True
        k0, k1 = n0 / d0, n1 / d1
        hull = k0.union(k1)
        if (d0 > 0) == (d1 > 0):
            # the denominator is linear in u: one sign on the range, K(u) runs over the hull
            if _overlaps(kb, hull.lower(), hull.upper()):
                return True
        else:
            # a pole inside the range: K(u) runs over everything outside the open hull
            if not (kb > hull.lower() and kb < hull.upper()) or kb.overlaps(k0) or kb.overlaps(k1):
                return True
    return False


# --------------------------------------------------------------------------- exact reading of the box

def _dec(x) -> Fraction:
    return Fraction(repr(float(x)))


def box_exact(params: Params, entry: catalogue.LoopEntry) -> dict[str, tuple[Fraction, Fraction]]:
    """The box with each end the exact product of the two configured decimals."""
    out = {}
    for key, rel_key in entry.uncertain:
        v, r = _dec(params.get_path(key)), _dec(params.get_path(rel_key))
        out[key] = (v * (1 - r), v * (1 + r))
    return out


def _boundary_ball(b) -> arb:
    """A certified ball holding a reported boundary (from its exact text)."""
    if b.method == "exact-rational":
        q = Fraction(b.exact)
        return arb(fmpq(q.numerator, q.denominator))
    if b.method == "exact-closed-form":
        return er._arb_of(sp.sympify(b.exact))
    if b.method == "exact-algebraic":
        lo, hi = b.exact.rsplit("[", 1)[1].rstrip("]").split(",")
        lo, hi = Fraction(lo.strip()), Fraction(hi.strip())
        return arb(fmpq(lo.numerator, lo.denominator)).union(arb(fmpq(hi.numerator, hi.denominator)))
    mid, rad = b.exact.strip("[]").split("+/-")
    return arb(mid.strip(), rad.strip())


def _scale_text(value, exact: str | None, method: str | None, s: Fraction):
    """A bound multiplied by the exact rational s > 0 (the vertex of a gain scaling)."""
    if value is None:
        return None, None
    sr = sp.Rational(s.numerator, s.denominator)
    if method == "exact-rational":
        q = Fraction(exact) * s
        return float(q), str(sp.Rational(q.numerator, q.denominator))
    if method == "exact-closed-form":
        e = sp.sympify(exact) * sr
        return float(sp.N(e, 30)), sp.sstr(e)
    if method == "exact-algebraic":
        head, iv = exact.rsplit(" in [", 1)
        lo, hi = (Fraction(t.strip()) * s for t in iv.rstrip("]").split(","))
        poly = sp.Poly(sp.sympify(head.removeprefix("root of ").removesuffix(" = 0")), er.K)
        scaled = sp.Poly(poly.as_expr().subs(er.K, er.K / sr), er.K)
        _, prim = scaled.clear_denoms()
        prim = prim.primitive()[1]
        return float(value) * float(s), f"root of {sp.sstr(prim.as_expr())} = 0 in [{lo}, {hi}]"
    with flint.ctx.workprec(256):
        bb = _boundary_ball(er.Boundary(value, "", "certified-interval", exact)) * arb(fmpq(s.numerator, s.denominator))
        return float(bb.mid()), er._ball_text(bb)


# --------------------------------------------------------------------------- the certified minimum

@dataclass(frozen=True)
class _Bound:
    ball: arb
    value: float
    exact: str
    method: str
    at: float | None          # the uncertain parameter's value where it is reached
    source: str


def _families(params: Params, entry: catalogue.LoopEntry, key: str, lo: Fraction, hi: Fraction):
    """The families and end plants of the curve analysis over [lo, hi] of ``key``:
    ([_Family], [(value, CharPoly)]).  The delay's range is split at every whole number
    of samples (the cusps of the bound); each piece's ends are plants of the box."""
    if key == "velocity.delay":
        T = _dec(params.velocity.sample_time)
        rlo, rhi = lo / T, hi / T
        fams, plants = [], []
        d = math.floor(rlo)
        while d < rhi or (d == rlo == rhi):
            fa, fb = max(rlo - d, Fraction(0)), min(rhi - d, Fraction(1))
            ends = ((d + fa) * T, (d + fb) * T)
            a0, a1, a2 = er.velocity_delay_family(params, d)
            fams.append(_Family("delay", a0, a1, a2, None, ends,
                                (er.delay_atom(params, fa), er.delay_atom(params, fb)), d))
            for t in ends:
                plants.append((t, er.velocity_char(params, delay="exact", delay_value=sp.Rational(t.numerator, t.denominator))))
            d += 1
        return fams, plants
    if key == "current.solenoid_pole" and entry.name == "current":
        T = sp.Rational(_dec(params.current.sample_time))
        a0, a1, a2 = er.current_pole_family(params)
        atom = lambda p: sp.exp(-sp.Rational(p.numerator, p.denominator) * T)  # noqa: E731
        fam = _Family("pole", a0, a1, a2, er.R(params.current.plant_gain), (lo, hi), (atom(lo), atom(hi)))
        return [fam], [(t, er.current_char(params, solenoid_pole=sp.Rational(t.numerator, t.denominator))) for t in (lo, hi)]
    return None, None


def _param_of(fam: _Family, u: arb, params: Params) -> float:
    """The parameter value (s or rad/s) of an atom value (nearest float)."""
    uf = float(u.mid())
    if fam.kind == "delay":
        T, tau = float(params.velocity.sample_time), float(params.velocity.time_constant)
        return (fam.d + 1 + tau * math.log(uf) / T) * T
    return -math.log(uf) / float(params.current.sample_time)


def _attempt_curve(params, fams, plants, k0: Fraction, final: bool):
    gis = []
    for t, cp in plants:
        gi = er._interval_cached(cp, float(k0))
        if gi.unstable_at_every_gain or (gi.empty and not gi.stable_intervals):
            return None, None, gis, True
        gis.append((t, gi))
    cands = []
    for t, gi in gis:
        for b in gi.boundaries:
            cands.append(_Bound(_boundary_ball(b), b.value, b.exact, b.method, float(t),
                                f"boundary of the plant at {float(t):.12g} ({b.kind})"))
    for fam in fams:
        for k, kind, x, u in _curve_candidates(fam, final):
            cands.append(_Bound(k, float(k.mid()), er._ball_text(k), "certified-interval",
                                _param_of(fam, u, params), kind))
    cands.sort(key=lambda c: float(c.ball.mid()))
    merged: list[_Bound] = []
    for c in cands:
        if merged and c.ball.overlaps(merged[-1].ball):
            m = merged[-1]
            if not (m.ball.rad() == 0 and c.ball.rad() == 0) and not final and not (
                    m.ball.contains(c.ball) or c.ball.contains(m.ball)):
                raise er._Undecided
            keep = m if (m.method != "certified-interval" or c.method == "certified-interval") else c
            merged[-1] = _Bound(m.ball.union(c.ball) if keep.method == "certified-interval" else keep.ball,
                                keep.value, keep.exact if keep.method != "certified-interval" else
                                er._ball_text(m.ball.union(c.ball)), keep.method, keep.at, keep.source)
        else:
            merged.append(c)
    ends = [None] + merged + [None]
    t_ref, gi_ref = gis[0]
    verdicts = []
    for a, b in zip(ends[:-1], ends[1:]):
        lo = None if a is None else er._frac(a.ball.upper())
        hi = None if b is None else er._frac(b.ball.lower())
        if lo is not None and hi is not None and not lo < hi:
            raise er._Undecided
        k = er._simple_between(lo, hi)
        ok = any((l is None or l < float(k)) and (h is None or float(k) < h) for l, h in gi_ref.stable_intervals)
        if ok:
            ok = not any(_hit(fam, k, final) for fam in fams)
        verdicts.append((a, b, ok, k))
    # maximal runs of robustly stable gaps
    runs = []
    for a, b, ok, k in verdicts:
        if not ok:
            continue
        if runs and runs[-1][1] is a:
            runs[-1] = (runs[-1][0], b)
        else:
            runs.append((a, b))
    if not runs:
        return None, None, gis, True
    k0b = arb(fmpq(k0.numerator, k0.denominator))
    chosen = None
    for a, b in runs:
        if (a is None or a.ball < k0b) and (b is None or k0b < b.ball):
            chosen = (a, b)
    if chosen is None:
        above = [(a, b) for a, b in runs if b is None or b.ball > 0]
        chosen = above[0] if above else runs[-1]
    return chosen[0], chosen[1], gis, False


def certified_robust(params: Params, entry: catalogue.LoopEntry, key: str, lo: Fraction, hi: Fraction,
                     k0: float):
    """The robust interval over ``key`` in [lo, hi] by the boundary curve (see the module
    docstring): (lower _Bound | None, upper _Bound | None, empty), or None when the key has
    no curve analysis.  Raises NotCertified when it cannot decide."""
    fams, plants = _families(params, entry, key, lo, hi)
    if fams is None:
        return None
    kq = Fraction(repr(float(k0)))
    for i, prec in enumerate(er.PRECISIONS):
        with flint.ctx.workprec(prec):
            try:
                a, b, _gis, empty = _attempt_curve(params, fams, plants, kq, i == len(er.PRECISIONS) - 1)
                return a, b, empty, fams
            except er._Undecided:
                if i == len(er.PRECISIONS) - 1:
                    raise NotCertified("undecided at the last working precision") from None
    raise NotCertified("unreachable")


# --------------------------------------------------------------------------- the certified branch and bound

def _box_pieces(params: Params, entry: catalogue.LoopEntry, bxe: Mapping) -> list:
    """The velocity loop's box as :class:`~.boxcert.Piece` s: the time constant and (with the
    delay kept) the delay, split at every whole number of samples (the cusps: the
    polynomial's degree changes there).  A key without declared uncertainty is fixed."""
    tau = bxe.get("velocity.time_constant") or (_dec(params.velocity.time_constant),) * 2
    if entry.name == "velocity":
        d1, n = er.velocity_box_family(params, None)
        return [boxcert.Piece(("tau",), (tuple(tau),), d1, n, 1)]
    T = _dec(params.velocity.sample_time)
    lo, hi = bxe.get("velocity.delay") or (_dec(params.velocity.delay),) * 2
    out = []
    d = math.floor(lo / T)
    while True:
        a, b = max(lo, d * T), min(hi, (d + 1) * T)
        if a < b or (a == b == lo == hi):
            if a == b and a == (d + 1) * T:      # a whole number of samples: the next piece's start
                d += 1
                continue
            d1, n = er.velocity_box_family(params, d)
            out.append(boxcert.Piece(("tau", "delay"), (tuple(tau), (a, b)), d1, n, 1))
        if (d + 1) * T >= hi:
            break
        d += 1
    return out


def _plant_overrides(piece: boxcert.Piece, point: Sequence[Fraction]) -> dict:
    keys = {"tau": "velocity.time_constant", "delay": "velocity.delay"}
    return {keys[n]: float(x) for n, x in zip(piece.names, point)}


def _box_reference_gain(params: Params, entry: catalogue.LoopEntry, pieces: list, k0: Fraction) -> Fraction:
    """A gain at which the box's corner plants are all stable: ``k0`` when it is, else a short
    rational inside the intersection of their exact intervals (the search needs a gain with
    no boundary of the box on it; a configured gain outside the robust interval has one)."""
    import itertools
    lo, hi = None, None
    for pc in pieces:
        for corner in itertools.product(*pc.box):
            gi = _interval(params, entry, _plant_overrides(pc, corner))
            if _is_empty(gi):
                raise NotCertified(f"the plant at {_plant_overrides(pc, corner)} has no stable gain")
            a, b = gi.lower, gi.upper
            lo = a if lo is None or (a is not None and a > lo) else lo
            hi = b if hi is None or (b is not None and b < hi) else hi
    if (lo is None or lo < float(k0)) and (hi is None or float(k0) < hi):
        return k0
    if lo is not None and hi is not None and lo < hi:
        return Fraction(repr(0.5 * (lo + hi)))
    raise NotCertified("the corner plants have no common stable gain")


def _box_robust(params: Params, entry: catalogue.LoopEntry, bxe: Mapping, k0: Fraction):
    """The robust interval over the velocity plant's time constant and delay by the certified
    branch and bound (:func:`.boxcert.search`) per piece, at the nominal plant gain (the
    gain scaling is applied by the caller): (lower, upper, worst_lo, worst_hi, certificate,
    method, empty), lower/upper as (value, exact text, method) triples."""
    pieces = _box_pieces(params, entry, bxe)
    k0 = _box_reference_gain(params, entry, pieces, k0)
    results, refs = [], []
    for pc in pieces:
        # the reference plant: the piece's midpoint, read as the nearest short decimals
        mid = tuple(Fraction(repr(float((a + b) / 2))) for a, b in pc.box)
        mid = tuple(min(max(x, a), b) for x, (a, b) in zip(mid, pc.box))
        gi = _interval(params, entry, _plant_overrides(pc, mid))
        if not gi.contains(float(k0)):
            raise NotCertified(f"the plant at {_plant_overrides(pc, mid)} is not stable at K = {float(k0):.6g}")
        hull_lo = Fraction(0) if gi.lower is None else er.bound_enclosure(gi.lower_exact, gi.methods[0])[0]
        hull_hi = None if gi.upper is None else er.bound_enclosure(gi.upper_exact, gi.methods[1])[1]
        if not boxcert.checked_stable(pc, mid, k0, er._schur_stable):
            raise NotCertified("the reference plant's Schur-Cohn test in balls did not decide")
        s = boxcert.search(pc, k0, None if hull_hi is None else (hull_lo, hull_hi), tol=BOX_TOL,
                           exact_lower=Fraction(0) if k0 > 0 else None)
        results.append(s)
        refs.append(mid)
    uppers = [(s.upper, i) for i, s in enumerate(results) if s.upper is not None]
    lowers = [(s.lower, i) for i, s in enumerate(results) if s.lower is not None]
    up, iu = min(uppers) if uppers else (None, None)
    lo, il = max(lowers) if lowers else (None, None)
    up = boxcert.shrink(up, Fraction(1, 10 ** 12), down=True)
    lo = boxcert.shrink(lo, Fraction(1, 10 ** 12), down=False)
    names = {"tau": "velocity.time_constant", "delay": "velocity.delay"}

    def at(i, pt):
        if i is None:
            return {}
        pc = pieces[i]
        pt = pt or tuple(a for a, _ in pc.box)
        return {names[n]: float(x) for n, x in zip(pc.names, pt[1:])}
    worst_hi = at(iu, results[iu].upper_at) if iu is not None else {}
    worst_lo = at(il, results[il].lower_at) if il is not None else {}
    witness = None
    if iu is not None and results[iu].upper_at is not None:
        wgi = _interval(params, entry, worst_hi)
        if wgi.upper is not None:
            witness = {"plant": dict(worst_hi), "upper": wgi.upper, "upper_exact": wgi.upper_exact}
    leaves = sum(s.leaves for s in results)
    cert = {"kind": "robust_box", "check": f"robust_stability.{entry.check_id}",
            "declared": [{"key": k, "value": repr(float(params.get_path(k))),
                          "rel": repr(float(params.get_path(dict(entry.uncertain)[k])))}
                         for k in sorted(bxe) if k in BOX_KEYS and bxe[k][0] != bxe[k][1]],
            "names": {n: names[n] for n in pieces[0].names},
            "pieces": [{"box": [[str(a), str(b)] for a, b in pc.box], "m": pc.m,
                        "d1": [[sp.sstr(c) for c in f] for f in pc.d1],
                        "num": [[sp.sstr(c) for c in f] for f in pc.num],
                        "tree": s.tree, "ref": [str(x) for x in ref], "ref_gain": str(k0)}
                       for pc, s, ref in zip(pieces, results, refs)],
            "lower": None if lo is None else str(lo), "upper": None if up is None else str(up)}
    if witness is not None:
        cert["witness"] = witness
    tight = ""
    if witness is not None and up is not None:
        tight = (f"; the plant at {', '.join(f'{k} = {v:.9g}' for k, v in sorted(worst_hi.items()))} is unstable "
                 f"from {witness['upper']:.12g} on (the bound is tight to {abs(witness['upper'] / float(up) - 1):.1e})")
    dims = ", ".join(sorted(names[n] for n in pieces[0].names if any(pc.box[pieces[0].names.index(n)][0] !=
                                                                     pc.box[pieces[0].names.index(n)][1] for pc in pieces)))
    meth = (f"{dims}: certified branch and bound over the continuous box in ball arithmetic (python-flint; "
            f"{len(pieces)} piece(s) split at every whole number of delay samples, {leaves} leaves covering "
            f"theta in [0, pi] x the box, each excluding a root on the unit circle for every gain of the window "
            f"by mean-value enclosures; not a grid){tight}")
    lo_t = None if lo is None else (float(lo), str(lo), "exact-rational")
    hi_t = None if up is None else (float(up), str(up), "exact-rational")
    empty = lo is not None and up is not None and lo >= up
    return (lo_t or (None, None, None), hi_t or (None, None, None), worst_lo, worst_hi, cert, meth, empty)


def _corner_fallback(params: Params, entry: catalogue.LoopEntry, other: Mapping, hi_vertex: Mapping, why: str):
    """Where the branch and bound does not decide: the exact intervals at the box's corners
    (at the gain scalings' high vertex), the tightest taken -- numerical, not proved, and
    labelled so (``certified`` False)."""
    import itertools
    keys = sorted(other)
    gis = []
    for corner in itertools.product(*[other[k] for k in keys]):
        pt = {**hi_vertex, **{k: float(v) for k, v in zip(keys, corner)}}
        gis.append((pt, _interval(params, entry, pt)))
    empty = any(_is_empty(gi) for _, gi in gis)
    live = [(pt, gi) for pt, gi in gis if not _is_empty(gi)]
    ups = [(gi.upper, pt, gi) for pt, gi in live if gi.upper is not None]
    los = [(gi.lower, pt, gi) for pt, gi in live if gi.lower is not None]
    hi_t, worst_hi = (None, None, None), {}
    lo_t, worst_lo = (None, None, None), {}
    if ups:
        u, worst_hi, g = min(ups, key=lambda x: x[0])
        hi_t = (u, g.upper_exact, g.methods[1])
    if los:
        lo, worst_lo, g = max(los, key=lambda x: x[0])
        lo_t = (lo, g.lower_exact, g.methods[0])
    meth = (f"{', '.join(keys)}: numerical, not proved: the certified branch and bound did not decide ({why}); "
            f"the exact intervals at the box's {len(gis)} corners, the tightest taken")
    return lo_t, hi_t, dict(worst_lo), dict(worst_hi), None, meth, empty
