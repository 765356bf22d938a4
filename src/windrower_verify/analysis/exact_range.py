"""Exact stability gain intervals with sympy.

For each loop the characteristic polynomial ``c(z, K) = D(z) + K N(z)`` is derived
here symbolically, independently of the python-control models (the tests cross-check
the two): printed decimals become exact rationals (0.276 -> 69/250) and ZOH poles stay
as ``exp(...)``.  Stability is decided by the bilinear map ``z = (1 + w)/(1 - w)`` and
Routh-Hurwitz: with ``P(w) = (1 - w)^n c((1 + w)/(1 - w))`` the loop is Schur stable iff
``P`` is Hurwitz.  A root can only reach the unit circle where ``a_0(K) = 0`` (z = 1),
``a_n(K) = 0`` (z = -1) or the Hurwitz minor ``Delta_{n-1}(K) = 0`` (a complex pair on
the circle, Orlando's formula).  The real roots of those polynomials in ``K`` split the
gain axis into intervals of constant stability; each interval is classified at an
interior point, and the interval holding the configured gain is the result.  Bounds are
exact sympy expressions where the defining factor has degree <= 2 in ``K`` and a
``CRootOf``-style description (the polynomial and its 30-digit root) otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import mpmath
import numpy as np
import sympy as sp

from ..config import Params
from ..models.plants import delay_samples

z, w, K = sp.symbols("z w K")


def R(x: float) -> sp.Rational:
    """The exact rational a printed decimal stands for (0.276 -> 69/250)."""
    return sp.Rational(repr(float(x)))


@dataclass(frozen=True)
class CharPoly:
    """c(z, K) = den + K * num, exact."""

    name: str
    gain_key: str
    den: sp.Expr
    num: sp.Expr
    note: str = ""
    exact: bool = True  # False: coefficients carried as 50-digit floats (too costly symbolically)

    def expr(self) -> sp.Expr:
        return sp.expand(self.den + K * self.num)

    def numeric(self, digits: int = 50) -> "CharPoly":
        """The same polynomial with its z-coefficients evaluated to ``digits`` digits."""
        def ev(e):
            return sum(sp.N(c, digits) * z ** i for (i,), c in sp.Poly(e, z).terms())
        return CharPoly(self.name, self.gain_key, ev(self.den), ev(self.num),
                        self.note + f" (coefficients to {digits} digits)", False)


@dataclass(frozen=True)
class GainInterval:
    name: str
    gain_key: str
    lower: float | None
    upper: float | None
    lower_exact: str | None
    upper_exact: str | None
    stable_intervals: tuple = field(default_factory=tuple)  # ((lo, hi), ...) floats, None = unbounded
    boundary_kinds: tuple = field(default_factory=tuple)    # ("z=1", "complex pair") per bound
    char_poly: str = ""

    def contains(self, k: float) -> bool:
        lo = -mpmath.inf if self.lower is None else self.lower
        hi = mpmath.inf if self.upper is None else self.upper
        return lo < k < hi


# --------------------------------------------------------------------------- exact ZOH

def zoh_first_order(gain: sp.Expr, tau: sp.Expr, T: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """ZOH of gain/(tau s + 1): (num, den) in z = gain (1 - a), z - a with a = exp(-T/tau)."""
    a = sp.exp(-T / tau)
    return gain * (1 - a), z - a


def zoh_rational(num_s: list, den_s: list, T: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """Exact ZOH of a strictly proper G(s) with simple non-zero poles:
    G(z) = (z - 1)/z * Z{G(s)/s}, Z{r/(s - p)} = r z/(z - e^{pT})."""
    s = sp.symbols("s")
    N = sum(sp.nsimplify(c) * s ** i for i, c in enumerate(reversed(num_s)))
    D = sum(sp.nsimplify(c) * s ** i for i, c in enumerate(reversed(den_s)))
    poles = sp.roots(sp.Poly(D, s))
    if sum(poles.values()) != sp.degree(D, s) or any(m > 1 for m in poles.values()) or 0 in poles:
        raise ValueError("zoh_rational needs simple non-zero poles")
    dD = sp.diff(D * s, s)
    terms = [(sp.simplify(N.subs(s, 0) / dD.subs(s, 0)), sp.Integer(1))]
    for p in poles:
        terms.append((sp.simplify(N.subs(s, p) / dD.subs(s, p)), sp.exp(p * T)))
    # (z - 1)/z * sum r z/(z - q) = r0 + sum_{q != 1} r (z - 1)/(z - q)
    const = terms[0][0]
    dens = [z - q for _, q in terms[1:]]
    den = sp.Mul(*dens)
    num = const * den
    for i, (r, q) in enumerate(terms[1:]):
        others = sp.Mul(*[d for j, d in enumerate(dens) if j != i])
        num += r * (z - 1) * others
    return sp.expand(num), sp.expand(den)


# --------------------------------------------------------------------------- loops

def current_char(params: Params, *, with_filter: bool = False) -> CharPoly:
    c = params.current
    T = R(c.sample_time)
    pnum, pden = zoh_first_order(R(c.plant_gain), 1 / R(c.solenoid_pole), T)
    cnum, cden = z - R(c.zero), z - 1
    if not with_filter:
        return CharPoly("current", "current.kpi", sp.expand(cden * pden), sp.expand(cnum * pnum),
                        "(z - 1)(z - a) + Kpi g (z - zero), a = exp(-500 T), g = Kc (1 - a)")
    # the filter acts on the continuous coil current: the loop plant is ZOH(Gs Gf)
    gs_num = [R(c.plant_gain) * R(c.solenoid_pole)]
    num_s = sp.Poly(sp.expand(gs_num[0] * sum(R(x) * sp.Symbol("s") ** i
                                              for i, x in enumerate(reversed(c.filter_num)))), sp.Symbol("s"))
    den_s = sp.Poly(sp.expand((sp.Symbol("s") + R(c.solenoid_pole)) * sum(
        R(x) * sp.Symbol("s") ** i for i, x in enumerate(reversed(c.filter_den)))), sp.Symbol("s"))
    fnum, fden = zoh_rational(num_s.all_coeffs(), den_s.all_coeffs(), T)
    fnum, fden = (sp.N(e, 60) for e in (fnum, fden))
    return CharPoly("current.with_filter", "current.kpi", sp.expand(cden * fden),
                    sp.expand(cnum * fnum), "loop plant ZOH(Gs Gf): filter on the measurement").numeric()


def cylinder_char(params: Params, branch: int, side: str) -> CharPoly:
    cy = params.cylinder
    b = cy[f"branch{branch}"]
    T = R(cy.sample_time)
    k = R(cy.plant.ka1 if side == "A" else cy.plant.kb1)
    return CharPoly(f"cylinder.branch{branch}.{side}", f"cylinder.branch{branch}.kcp",
                    sp.expand((z - 1) * (z - R(b.pole))), sp.expand(k * T * (z - R(b.zero))),
                    "(z - 1)(z - pole) + Kcp K T (z - zero)")


def velocity_char(params: Params, *, delay: str = "none") -> CharPoly:
    v = params.velocity
    T = R(v.sample_time)
    gnum, gden = zoh_first_order(R(v.plant_gain), R(v.time_constant), T)
    ki = T / (2 * R(v.tau_i))
    kd = R(v.tau_d) / T
    # Kp * [ ((1+ki) z + (ki - 1)) / (z - 1)  +  kd (z - 1)/z ]  over a common z (z - 1)
    cnum = ((1 + ki) * z + (ki - 1)) * z + kd * (z - 1) ** 2
    cden = z * (z - 1)
    if delay == "none":
        return CharPoly("velocity", "velocity.kp", sp.expand(cden * gden), sp.expand(cnum * gnum),
                        "z (z - 1)(z - a) + Kp b [((1 + ki) z + ki - 1) z + kd (z - 1)^2]")
    d, frac = delay_samples(float(v.delay), float(v.sample_time))
    if delay == "samples":
        d, frac = int(round(float(v.delay) / float(v.sample_time))), 0.0
    if frac == 0.0:
        return CharPoly("velocity.with_delay", "velocity.kp", sp.expand(cden * gden * z ** d),
                        sp.expand(cnum * gnum), f"delay = {d} whole samples")
    # modified z-transform of K e^{-theta s}/(tau s + 1), theta = d T + f T (0 < f < 1):
    # G(z) = K z^-d [ (1 - e^{-(1-f)T/tau}) z + (e^{-(1-f)T/tau} - e^{-T/tau}) ] / (z (z - a))
    tau = R(v.time_constant)
    fr = sp.Rational(repr(frac)).limit_denominator(10 ** 9)
    a = sp.exp(-T / tau)
    e1 = sp.exp(-(1 - fr) * T / tau)
    gnum = R(v.plant_gain) * ((1 - e1) * z + (e1 - a))
    gden = z ** (d + 1) * (z - a)
    return CharPoly("velocity.with_delay", "velocity.kp", sp.expand(cden * gden), sp.expand(cnum * gnum),
                    f"delay = {d} + {float(fr):.6g} samples (modified z-transform)").numeric()


def char_for(params: Params, name: str) -> CharPoly:
    """The exact characteristic polynomial of a loop by its results name."""
    if name == "current":
        return current_char(params)
    if name == "current.with_filter":
        return current_char(params, with_filter=True)
    if name.startswith("cylinder.branch"):
        _, b, side = name.split(".")
        return cylinder_char(params, int(b.removeprefix("branch")), side)
    if name == "velocity":
        return velocity_char(params)
    if name == "velocity.with_delay":
        return velocity_char(params, delay="exact")
    if name == "velocity.with_delay.samples":
        return velocity_char(params, delay="samples")
    raise KeyError(name)


# --------------------------------------------------------------------------- Routh-Hurwitz

def bilinear(cz: sp.Expr) -> list[sp.Expr]:
    """Coefficients a_n..a_0 (descending in w) of (1 - w)^n c((1 + w)/(1 - w))."""
    cpoly = sp.Poly(cz, z)
    n = cpoly.degree()
    Pw = sp.Integer(0)
    for (i,), ci in cpoly.terms():  # sum c_i (1 + w)^i (1 - w)^(n - i)
        Pw += ci * sp.expand((1 + w) ** i * (1 - w) ** (n - i))
    poly = sp.Poly(sp.expand(Pw), w)
    coeffs = poly.all_coeffs()
    return [sp.Integer(0)] * (n + 1 - len(coeffs)) + coeffs


def hurwitz_matrix(c: list) -> sp.Matrix:
    """Hurwitz matrix of a polynomial with descending coefficients c[0] = a_n .. c[n] = a_0."""
    n = len(c) - 1
    H = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            idx = 2 * j - i + 1
            if 0 <= idx <= n:
                H[i, j] = c[idx]
    return H


def _real_roots_in_K(expr: sp.Expr) -> list[tuple[float, str, int]]:
    """Real roots of a polynomial in K: (value, exact string, degree of its factor)."""
    expr = sp.expand(expr)
    if expr.free_symbols - {K}:
        raise ValueError(f"unexpected symbols {expr.free_symbols}")
    if not expr.has(K):
        return []
    poly = sp.Poly(expr, K)
    out = []
    if poly.degree() <= 2:
        for r in sp.solve(poly.as_expr(), K):
            val = complex(sp.N(r, 40))
            if abs(val.imag) < 1e-25 * max(1.0, abs(val.real)):
                out.append((float(val.real), sp.sstr(sp.simplify(r)), poly.degree()))
        return out
    numeric = sp.Poly([sp.N(c, 60) for c in poly.all_coeffs()], K)
    for r in numeric.nroots(n=30, maxsteps=200):
        r = complex(r)
        if abs(r.imag) < 1e-20 * max(1.0, abs(r.real)):
            out.append((r.real, f"real root near {sp.N(r.real, 30)} of the degree-{poly.degree()} polynomial in K: "
                        f"{sp.sstr(poly.as_expr())} = 0", poly.degree()))
    return out


def _schur_stable_at(cz: sp.Expr, k: float) -> bool:
    """Schur stability at one gain strictly inside a candidate interval: double-precision
    roots when every root is clearly off the unit circle, 40-digit roots otherwise."""
    coeffs = [complex(sp.N(c, 40)) for c in sp.Poly(cz.subs(K, sp.Float(k, 40)), z).all_coeffs()]
    r = np.abs(np.roots(np.array(coeffs, dtype=complex)))
    if len(r) and np.min(np.abs(r - 1.0)) > 1e-6:
        return bool(np.max(r) < 1.0)
    with mpmath.workdps(40):
        roots = mpmath.polyroots(coeffs, maxsteps=200, extraprec=80)
    return max(abs(complex(r)) for r in roots) < 1 - 1e-12


def _boundary_polys(cz: sp.Expr) -> tuple[int, sp.Expr, sp.Expr, sp.Expr | None]:
    """(n, a_0(K), a_n(K), Delta_{n-1}(K)) of the bilinear-mapped polynomial.

    The exp(...) atoms of an exact polynomial are replaced by plain symbols so that the
    expansion and the Hurwitz determinant run in a polynomial ring over QQ (sympy
    DomainMatrix), which is exact and far cheaper than expression-level expansion; the
    atoms are put back afterwards.  Float (50-digit) polynomials take the same route
    over RR's polynomial ring via expressions.
    """
    atoms = sorted(cz.atoms(sp.exp), key=sp.default_sort_key)
    syms = [sp.Symbol(f"_e{i}") for i in range(len(atoms))]
    czs = cz.xreplace(dict(zip(atoms, syms)))
    back = dict(zip(syms, atoms))
    if czs.atoms(sp.Float):
        coeffs = bilinear(czs)
        n = len(coeffs) - 1
        delta = None
        if n >= 2:
            delta = sp.expand(hurwitz_matrix(coeffs)[: n - 1, : n - 1].det(method="berkowitz"))
        return n, coeffs[-1], coeffs[0], delta
    from sympy.polys.matrices import DomainMatrix
    ring = sp.QQ[(K, *syms)]
    cpoly = sp.Poly(czs, z)
    n = cpoly.degree()
    Pw = sp.Poly(0, w, domain=ring)
    for (i,), ci in cpoly.terms():
        Pw += sp.Poly(sp.expand((1 + w) ** i * (1 - w) ** (n - i)), w, domain=ring) * sp.Poly(ci, w, domain=ring)
    coeffs = Pw.all_coeffs()
    coeffs = [ring.zero] * (n + 1 - len(coeffs)) + [ring.convert(c) for c in coeffs]
    to_expr = lambda c: ring.to_sympy(c).xreplace(back)  # noqa: E731
    delta = None
    if n >= 2:
        rows = [[ring.zero] * (n - 1) for _ in range(n - 1)]
        for i in range(n - 1):
            for j in range(n - 1):
                idx = 2 * j - i + 1
                if 0 <= idx <= n:
                    rows[i][j] = coeffs[idx]
        delta = to_expr(DomainMatrix(rows, (n - 1, n - 1), ring).det())
    return n, to_expr(coeffs[-1]), to_expr(coeffs[0]), delta


@lru_cache(maxsize=256)
def _interval_cached(cp: CharPoly, k0: float) -> GainInterval:
    cz = cp.expr()
    n, a0, an, delta = _boundary_polys(cz)
    cands: dict[float, tuple[str, str]] = {}
    found = [("z=1", r) for r in _real_roots_in_K(a0)]
    found += [("z=-1", r) for r in _real_roots_in_K(an)]
    if delta is not None:
        found += [("complex pair on |z| = 1", r) for r in _real_roots_in_K(delta)]
    for kind, (val, txt, _) in found:
        if not cp.exact and abs(val) < 1e-30:  # 50-digit arithmetic: a root at 0 within rounding
            val, txt = 0.0, "0 (within 50-digit rounding)"
        cands.setdefault(val, (txt, kind))
    pts = sorted(cands)
    # merge numerically coincident candidates
    merged: list[float] = []
    for p in pts:
        if not merged or abs(p - merged[-1]) > 1e-9 * max(1.0, abs(p)):
            merged.append(p)
    edges = [None] + merged + [None]
    intervals = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        if lo is None and hi is None:
            mid = 0.0
        elif lo is None:
            mid = hi - max(1.0, abs(hi))
        elif hi is None:
            mid = lo + max(1.0, abs(lo))
        else:
            mid = 0.5 * (lo + hi)
        if _schur_stable_at(cz, mid):
            intervals.append((lo, hi))
    # join adjacent stable intervals (a candidate that is not a real crossing)
    joined: list[list] = []
    for lo, hi in intervals:
        if joined and joined[-1][1] is not None and lo is not None and joined[-1][1] == lo and not _crosses(cz, lo):
            joined[-1][1] = hi
        else:
            joined.append([lo, hi])
    chosen = None
    for lo, hi in joined:
        if (lo is None or lo < k0) and (hi is None or k0 < hi):
            chosen = (lo, hi)
    if chosen is None:  # configured gain unstable: report the first stable interval above 0
        above = [iv for iv in joined if iv[1] is None or iv[1] > 0]
        chosen = tuple(above[0]) if above else (None, None)
    lo, hi = chosen

    def describe(v):
        if v is None:
            return None, None
        key = min(cands, key=lambda c: abs(c - v))
        return cands[key]

    (lo_txt, lo_kind), (hi_txt, hi_kind) = (describe(lo) if lo is not None else (None, None)), \
        (describe(hi) if hi is not None else (None, None))
    return GainInterval(cp.name, cp.gain_key, lo, hi, lo_txt, hi_txt,
                        tuple((a, b) for a, b in joined), (lo_kind, hi_kind), sp.sstr(cz))


def _crosses(cz: sp.Expr, k: float) -> bool:
    """True when the roots really touch |z| = 1 at k (not a spurious candidate)."""
    coeffs = [complex(sp.N(c, 40)) for c in sp.Poly(cz.subs(K, sp.Float(k, 40)), z).all_coeffs()]
    with mpmath.workdps(40):
        roots = mpmath.polyroots(coeffs, maxsteps=200, extraprec=80)
    return any(abs(abs(complex(r)) - 1) < 1e-8 for r in roots)


def gain_interval(params: Params, name: str) -> GainInterval:
    """The stable interval of the loop's scalar gain that holds the configured gain."""
    cp = char_for(params, name)
    k0 = float(params.get_path(cp.gain_key))
    return _interval_cached(cp, k0)
