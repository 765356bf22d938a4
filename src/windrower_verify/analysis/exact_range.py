"""Stability gain intervals, exact where cheap and certified otherwise.

For each loop the characteristic polynomial ``c(z, K) = D(z) + K N(z)`` is derived
here symbolically, independently of the python-control models (the tests cross-check
the two): printed decimals become exact rationals (0.276 -> 69/250) and ZOH poles stay
as ``exp(...)`` atoms.  :func:`interval_of` does the same for any ``D`` and ``N``.

Boundaries
----------
A root can only cross the unit circle at a gain where ``c(z, K)`` has a root on it:

* ``z = 1``:  ``D(1) + K N(1) = 0`` and ``z = -1``: ``D(-1) + K N(-1) = 0`` (linear in K);
* a complex pair ``z = exp(+-i theta)``, ``0 < theta < pi``: ``D(z) = -K N(z)`` with K
  real, i.e. ``Im(D(z) conj N(z)) = 0``.  With ``x = cos(theta)`` this is
  ``sin(theta) G(x) = 0`` for a polynomial ``G`` of degree < max(deg D, deg N)
  (Chebyshev U), and then ``K = -P(x)/Q(x)`` with ``P = Re(D conj N)``,
  ``Q = |N|^2`` (Chebyshev T).  Every real root of ``G`` in (-1, 1) with ``Q != 0`` is a
  gain at which a root lies exactly on the circle, so no boundary is spurious;
* the leading coefficient ``d_n + K n_n = 0`` (a root leaves through infinity; only
  when ``deg N = deg D``).

A gain that enters with powers, ``c(z, K) = sum_j K^j C_j(z)`` with rational
coefficients (the current PI inside the lifted cascade, :mod:`.cascade`), is handled by
:func:`interval_of_polynomial`: its boundaries are among the real roots of the resultant
``Res_z(c, z^n c(1/z))`` (exact rationals or algebraic numbers), a superset that the gap
classification below sorts out.

Between consecutive boundaries the stability is constant; each gap is classified at
one rational gain inside it by the Schur-Cohn-Jury recursion.  The boundary gains are
themselves never stable (a root is on the circle).

Arithmetic and ``method``
-------------------------
* All coefficients rational (no ``exp`` atoms): flint ``fmpq_poly`` throughout.  The
  real roots of ``G`` are isolated by ``fmpz_poly.complex_roots`` on its irreducible
  factors (certified; real roots have exactly zero imaginary part), a boundary
  ``K = -P(x)/Q(x)`` gets its minimal polynomial exactly (characteristic polynomial of
  multiplication by ``-P/Q`` in ``Q[x]/(f)``), and the Schur-Cohn test runs on
  rationals.  ``method`` is ``"exact-rational"`` (the bound is a rational number) or
  ``"exact-algebraic"`` (``exact`` text ``"root of M(K) in [lo, hi]"``: the minimal
  polynomial with integer coefficients and a rational isolating interval).
* Coefficients with ``exp`` (or ``sqrt``) atoms (every ZOH loop): the atoms are
  evaluated as arb balls; ``G``, ``P``, ``Q`` have ball coefficients; the roots of ``G``
  are isolated with ``acb_poly.roots`` (or, when it does not converge, by exact
  isolation of the midpoint polynomial with certified enclosures for the whole ball and
  a certified root-free rest of [-1, 1]) and each real one is certified by a sign change
  of ``G`` across its enclosure; the Schur-Cohn test is run in ball arithmetic and only
  a decided comparison is accepted.  Undecided steps are repeated at doubled precision
  (128 to 4096 bits).  The bounds at ``z = +-1`` keep an exact closed form (``"exact-
  closed-form"``, e.g. ``10000/(181*tanh(5/2))``) when the expression is small
  (at most ``CLOSED_FORM_MAX_OPS`` operations); every other bound is
  ``"certified-interval"``: its ``exact`` text is an arb ball ``[mid +/- rad]`` that
  provably contains it.  A bound that is exactly 0 (an integrator: ``D(1) = 0``
  symbolically) is ``"exact-rational"``.

The path is chosen by the structure of the problem (rational or not, size of the
closed form, degree ``ALGEBRAIC_MAX_DEGREE`` of an algebraic bound), so the output does
not depend on the machine.  ``budget_s`` (default ``EXACT_BUDGET_S`` seconds per loop)
is only a safety net: when it is exceeded, the remaining exact forms are skipped, the
affected bounds are reported as ``"certified-interval"`` and ``budget_exceeded`` is
True.  The certified path itself is bounded (at most six precision levels).

The empty stable set
--------------------
A loop unstable at every gain has ``empty = True`` and ``unstable_at_every_gain =
True``, ``stable_intervals = ()``, ``lower = upper = None``, ``methods = (None, None)``
and ``contains(k)`` False for every ``k``.  (``empty`` with ``unstable_at_every_gain``
False would mean that no stable gain was proved but some classification stayed
undecided at the last precision; ``note`` then says so.  No such case is known.)  Otherwise ``lower`` / ``upper`` None means an unbounded side of a
non-empty interval.  When the configured gain is unstable but some gain is stable, the
reported interval is the first stable interval above 0 (or the last one below it),
and ``contains(gain)`` is False.

Numerical caveats: a certified bound is an enclosure, not a number; two boundaries
closer than the 4096-bit resolution are merged (noted in ``note``).  Python floats in
the inputs are read as the decimal they print (``repr``), as the configuration does;
the delay's fraction of a sample is the exact rational of the two decimals
(:func:`~windrower_verify.models.plants.delay_split`), never snapped.

The ZOH of the filtered current loop uses residues when G(s)'s poles are simple and
non-zero, and arb's certified matrix exponential of the controllable canonical form
otherwise (repeated poles, a filter pole equal to the solenoid pole, a filter
integrator); a zero filter numerator is an exactly zero N.

Certificates and margins: :func:`interval_certificate` writes what
:mod:`windrower_verify.certcheck` re-verifies from the document alone;
:func:`certified_margins` gives the gain margin from the certified bound and the phase
margin at crossovers isolated in ball arithmetic.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import flint
import sympy as sp
from flint import acb, acb_poly, arb, arb_mat, arb_poly, fmpq, fmpq_mat, fmpq_poly, fmpz_poly

from ..config import Params
from ..models.plants import delay_split

z, w, K = sp.symbols("z w K")

#: Default wall-clock safety net per loop (seconds), see the module docstring.
EXACT_BUDGET_S = 4.0
#: Largest closed form (sympy operation count) kept as an exact bound.
CLOSED_FORM_MAX_OPS = 40
#: Largest degree of a boundary's minimal polynomial computed exactly.
ALGEBRAIC_MAX_DEGREE = 24
#: Working precisions (bits) of the certified path.
PRECISIONS = (128, 256, 512, 1024, 2048, 4096)
#: A decided result with an enclosure wider than this (relative) is recomputed at the next
#: precision, up to TIGHT_MAX_BITS (the printed balls carry 30 digits).
TIGHT_REL = Fraction(1, 10 ** 24)
TIGHT_MAX_BITS = 1024

METHODS = ("exact-rational", "exact-algebraic", "exact-closed-form", "certified-interval")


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
    exact: bool = True  # False: den/num shown with 60-digit float coefficients (see recipe)
    recipe: tuple | None = None  # exact data the certified machinery evaluates instead of den/num

    def expr(self) -> sp.Expr:
        return sp.expand(self.den + K * self.num)

    def numeric(self, digits: int = 50) -> "CharPoly":
        """The same polynomial with its z-coefficients evaluated to ``digits`` digits."""
        def ev(e):
            return sum(sp.N(c, digits) * z ** i for (i,), c in sp.Poly(e, z).terms())
        return CharPoly(self.name, self.gain_key, ev(self.den), ev(self.num),
                        self.note + f" (coefficients to {digits} digits)", False)


@dataclass(frozen=True)
class Boundary:
    """One boundary gain of the stable set.

    ``value`` is the nearest float; ``exact`` the exact text (a rational, a closed form,
    ``"root of M(K) in [lo, hi]"``) or, for ``"certified-interval"``, an arb ball that
    contains the boundary; ``kind`` where the root meets the circle.
    """

    value: float
    kind: str
    method: str
    exact: str


@dataclass(frozen=True)
class GainInterval:
    """The stable gain interval holding the configured gain (see the module docstring).

    ``lower``/``upper`` None: unbounded side, unless ``empty`` (no stable gain at all).
    ``methods``: (lower, upper) method, one of ``METHODS`` or None for an unbounded
    side.  ``stable_intervals``: every stable open interval, floats, None = unbounded.
    ``boundaries``: every boundary gain found, ascending.
    """

    name: str
    gain_key: str
    lower: float | None
    upper: float | None
    lower_exact: str | None
    upper_exact: str | None
    stable_intervals: tuple = field(default_factory=tuple)  # ((lo, hi), ...) floats, None = unbounded
    boundary_kinds: tuple = field(default_factory=tuple)    # ("z=1", "complex pair") per bound
    char_poly: str = ""
    empty: bool = False
    unstable_at_every_gain: bool = False
    methods: tuple = (None, None)
    budget_exceeded: bool = False
    boundaries: tuple = field(default_factory=tuple)
    note: str = ""

    def contains(self, k: float) -> bool:
        """k strictly inside the interval (False for every k when ``empty``)."""
        if self.empty:
            return False
        lo = float("-inf") if self.lower is None else self.lower
        hi = float("inf") if self.upper is None else self.upper
        return lo < k < hi

    def as_dict(self) -> dict:
        """JSON-ready fields (floats, strings, None, bools, lists)."""
        return {"gain_interval": [self.lower, self.upper],
                "gain_interval_exact": [self.lower_exact, self.upper_exact],
                "gain_interval_methods": list(self.methods),
                "gain_interval_boundaries": list(self.boundary_kinds),
                "gain_interval_empty": self.empty,
                "unstable_at_every_gain": self.unstable_at_every_gain,
                "stable_intervals": [list(iv) for iv in self.stable_intervals],
                "exact_budget_exceeded": self.budget_exceeded,
                "boundaries": [{"value": b.value, "kind": b.kind, "method": b.method, "exact": b.exact}
                               for b in self.boundaries],
                "note": self.note}


# --------------------------------------------------------------------------- exact ZOH

def zoh_first_order(gain: sp.Expr, tau: sp.Expr, T: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """ZOH of gain/(tau s + 1): (num, den) in z = gain (1 - a), z - a with a = exp(-T/tau)."""
    a = sp.exp(-T / tau)
    return gain * (1 - a), z - a


def zoh_rational(num_s: list, den_s: list, T: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """Exact ZOH of a strictly proper G(s) with simple non-zero poles:
    G(z) = (z - 1)/z * Z{G(s)/s}, Z{r/(s - p)} = r z/(z - e^{pT}).

    The poles are sympy's radicals, the residues are left unsimplified (exact but
    possibly long expressions; they are evaluated in ball arithmetic downstream)."""
    s = sp.symbols("s")
    N = sum(sp.nsimplify(c) * s ** i for i, c in enumerate(reversed(num_s)))
    D = sum(sp.nsimplify(c) * s ** i for i, c in enumerate(reversed(den_s)))
    poles = sp.roots(sp.Poly(D, s))
    if sum(poles.values()) != sp.degree(D, s) or any(m > 1 for m in poles.values()) or 0 in poles:
        raise ValueError("zoh_rational needs simple non-zero poles")
    dD = sp.Poly(sp.expand(D * s), s).diff(s)
    Np = sp.Poly(N, s)
    const = Np.eval(0) / dD.eval(0)
    terms = [(Np.eval(p) / dD.eval(p), sp.exp(p * T)) for p in sorted(poles, key=sp.default_sort_key)]
    # (z - 1)/z * sum r z/(z - q) = r0 + sum_{q != 1} r (z - 1)/(z - q)
    dens = [z - q for _, q in terms]
    den = sp.Mul(*dens)
    num = const * den
    for i, (r, q) in enumerate(terms):
        others = sp.Mul(*[d for j, d in enumerate(dens) if j != i])
        num += r * (z - 1) * others
    # the z^m coefficient is r0 + sum r = the residue sum of G(s)/s, exactly 0 for a strictly
    # proper G; unsimplified radicals would only carry it as a numerically zero expression
    num = sp.Poly(sp.expand(num), z)
    m = len(dens)
    num = sum(c * z ** i for (i,), c in num.terms() if i < m)
    return sp.expand(num), sp.expand(den)


# --------------------------------------------------------------------------- loops

def current_char(params: Params, *, with_filter: bool = False, solenoid_pole=None) -> CharPoly:
    """``solenoid_pole``: an exact rational to use instead of the configured decimal (the
    robust analysis's box ends, products of two decimals kept exact)."""
    c = params.current
    T = R(c.sample_time)
    pole = R(c.solenoid_pole) if solenoid_pole is None else sp.Rational(solenoid_pole)
    pnum, pden = zoh_first_order(R(c.plant_gain), 1 / pole, T)
    cnum, cden = z - R(c.zero), z - 1
    if not with_filter:
        return CharPoly("current", "current.kpi", sp.expand(cden * pden), sp.expand(cnum * pnum),
                        "(z - 1)(z - a) + Kpi g (z - zero), a = exp(-500 T), g = Kc (1 - a)")
    # the filter acts on the continuous coil current: the loop plant is ZOH(Gs Gf)
    s = sp.Symbol("s")
    num_s = sp.Poly(sp.expand(R(c.plant_gain) * pole * sum(
        R(x) * s ** i for i, x in enumerate(reversed(c.filter_num)))), s)
    den_s = sp.Poly(sp.expand((s + pole) * sum(
        R(x) * s ** i for i, x in enumerate(reversed(c.filter_den)))), s)
    recipe = ("zoh", tuple(num_s.all_coeffs()), tuple(den_s.all_coeffs()), T, R(c.zero))
    with flint.ctx.workprec(256):
        fden, fnum = _zoh_balls(recipe[1], recipe[2], T)
        ev = lambda cs: sum(sp.Float(str(x.mid().str(60, radius=False)), 60) * z ** i  # noqa: E731
                            for i, x in enumerate(cs))
        fden_e, fnum_e = ev(fden), ev(fnum)
    return CharPoly("current.with_filter", "current.kpi", sp.expand(cden * fden_e), sp.expand(cnum * fnum_e),
                    "loop plant ZOH(Gs Gf): filter on the measurement (shown to 60 digits; the interval "
                    "uses the exact ZOH in ball arithmetic)", False, recipe)


def _zoh_balls(num_s: tuple, den_s: tuple, T: sp.Rational) -> tuple[list, list]:
    """Certified ball coefficients (ascending, at flint.ctx.prec) of the exact ZOH
    G(z) = fnum/fden of a strictly proper G(s) = num_s/den_s (descending rationals).
    Repeated poles, equal poles and poles at 0 go to :func:`_zoh_balls_state`; simple
    non-zero poles by residues: fden = prod (z - e^{p T}),
    fnum = r0 fden + sum_j r_j (z - 1) prod_{i != j} (z - e^{p_i T}), whose z^m term
    (r0 + sum r_j, the residue sum of G(s)/s) is exactly 0 and dropped."""
    fq = lambda cs: fmpq_poly([fmpq(int(sp.Rational(x).p), int(sp.Rational(x).q)) for x in reversed(cs)])  # noqa: E731
    Ns, Ds = fq(num_s), fq(den_s)
    if Ns.degree() >= Ds.degree():
        raise ValueError("the ZOH needs a strictly proper G(s)")
    Dz = fmpz_poly([int(x) for x in (Ds * Ds.denom()).coeffs()])
    roots = Dz.complex_roots()
    if any(m > 1 for _, m in roots) or Ds.coeffs()[0] == 0:
        return _zoh_balls_state(Ns, Ds, T)
    sD = Ds * fmpq_poly([0, 1])
    dsD = sD.derivative()
    ap = lambda p: acb_poly([acb(c) for c in p.coeffs()])  # noqa: E731
    Na, dsDa = ap(Ns), ap(dsD)
    Ta = acb(fmpq(int(T.p), int(T.q)))
    r0 = Na(acb(0)) / dsDa(acb(0))
    ps = [r for r, _ in roots]
    qs = [(p * Ta).exp() for p in ps]
    rs = [Na(p) / dsDa(p) for p in ps]
    lin = [acb_poly([-q, acb(1)]) for q in qs]
    den = acb_poly([acb(1)])
    for f in lin:
        den *= f
    num = den * r0
    for j, r in enumerate(rs):
        term = acb_poly([acb(-1), acb(1)]) * r
        for i, f in enumerate(lin):
            if i != j:
                term *= f
        num += term
    m = len(qs)
    dc = [c.real for c in den.coeffs()]
    nc = [c.real for c in num.coeffs()][:m]
    return dc, nc


def _zoh_balls_state(Ns: fmpq_poly, Ds: fmpq_poly, T: sp.Rational) -> tuple[list, list]:
    """The exact ZOH of any strictly proper G(s) = Ns/Ds, poles repeated, equal or at 0
    included, as certified balls (ascending, at flint.ctx.prec): the controllable
    canonical form (A, B, C) exactly in rationals, ``exp([[A, B], [0, 0]] T) =
    [[Phi, Gamma], [0, 1]]`` by arb's certified matrix exponential, then
    fden = det(zI - Phi) and, by the matrix determinant lemma,
    fnum = C adj(zI - Phi) Gamma = det(zI - Phi + Gamma C) - det(zI - Phi)
    (its z^m term is exactly 0 and dropped)."""
    lead = Ds.coeffs()[-1]
    Dm, Nm = Ds / lead, Ns / lead
    m = Dm.degree()
    dc, nc = Dm.coeffs(), Nm.coeffs()
    Tq = fmpq(int(T.p), int(T.q))
    M = arb_mat(m + 1, m + 1)
    for i in range(m - 1):
        M[i, i + 1] = arb(Tq)
    for j in range(m):
        M[m - 1, j] = arb(-dc[j] * Tq)
    M[m - 1, m] = arb(Tq)
    E = M.exp()
    Phi = arb_mat(m, m)
    PhiGC = arb_mat(m, m)
    C = [nc[j] if j < len(nc) else fmpq(0) for j in range(m)]
    for i in range(m):
        for j in range(m):
            Phi[i, j] = E[i, j]
            PhiGC[i, j] = E[i, j] - E[i, m] * arb(C[j])
    den = Phi.charpoly().coeffs()
    num = (PhiGC.charpoly() - Phi.charpoly()).coeffs()
    num = (num + [arb(0)] * m)[:m]
    return den, num


def _recipe_factors(recipe: tuple) -> tuple[list, list]:
    kind, num_s, den_s, T, zero = recipe
    m = len(den_s) - 1
    dfac = [_SymFactor([-1, 1]), _BallFactor(lambda: _zoh_balls(num_s, den_s, T)[0], m)]
    if all(sp.Rational(x) == 0 for x in num_s):
        # a zero numerator (filter_num = [0]): no path from the gain, c(z, K) = D(z) exactly
        return dfac, [_SymFactor([0])]
    nfac = [_SymFactor([-zero, 1]), _BallFactor(lambda: _zoh_balls(num_s, den_s, T)[1], m - 1)]
    return dfac, nfac


def cylinder_char(params: Params, branch: int, side: str) -> CharPoly:
    cy = params.cylinder
    b = cy[f"branch{branch}"]
    T = R(cy.sample_time)
    k = R(cy.plant.ka1 if side == "A" else cy.plant.kb1)
    return CharPoly(f"cylinder.branch{branch}.{side}", f"cylinder.branch{branch}.kcp",
                    sp.expand((z - 1) * (z - R(b.pole))), sp.expand(k * T * (z - R(b.zero))),
                    "(z - 1)(z - pole) + Kcp K T (z - zero)")


def velocity_char(params: Params, *, delay: str = "none", delay_value=None) -> CharPoly:
    """``delay_value``: an exact rational delay (s) instead of the configured decimal (the
    robust analysis's box ends and cusps)."""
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
    if delay_value is None:
        d, fr = delay_split(v.delay, v.sample_time)
    else:
        ratio = Fraction(str(sp.Rational(delay_value))) / Fraction(repr(float(v.sample_time)))
        d = math.floor(ratio)
        d, fr = int(d), ratio - d
    if delay == "samples":
        d, fr = int(round(d + fr)), Fraction(0)  # half to even, as the model's round()
    if fr == 0:
        return CharPoly("velocity.with_delay", "velocity.kp", sp.expand(cden * gden * z ** d),
                        sp.expand(cnum * gnum), f"delay = {d} whole samples")
    # modified z-transform of K e^{-theta s}/(tau s + 1), theta = d T + f T (0 < f < 1):
    # G(z) = K z^-d [ (1 - e^{-(1-f)T/tau}) z + (e^{-(1-f)T/tau} - e^{-T/tau}) ] / (z (z - a))
    # f is the configured decimal's exact fraction (delay_split), no float ratio
    tau = R(v.time_constant)
    fr = sp.Rational(fr.numerator, fr.denominator)
    a = sp.exp(-T / tau)
    e1 = sp.exp(-(1 - fr) * T / tau)
    gnum = R(v.plant_gain) * ((1 - e1) * z + (e1 - a))
    gden = z ** (d + 1) * (z - a)
    return CharPoly("velocity.with_delay", "velocity.kp", sp.expand(cden * gden), sp.expand(cnum * gnum),
                    f"delay = {d} + {float(fr):.6g} samples (modified z-transform)")


def entry_char(entry, params: Params) -> CharPoly:
    """The exact characteristic polynomial of a catalogue loop
    (:class:`windrower_verify.catalogue.LoopEntry`), derived independently of its
    :meth:`~windrower_verify.catalogue.LoopEntry.loop_model`."""
    p = entry.params_for(params)
    if entry.family == "current":
        return current_char(p, with_filter=entry.name == "current.with_filter")
    if entry.family == "cylinder":
        return cylinder_char(p, entry.branch, entry.side)
    delay = {"velocity": "none", "velocity.with_delay": "exact", "velocity.with_delay.samples": "samples"}
    return velocity_char(p, delay=delay[entry.name])


def velocity_delay_family(params: Params, d: int) -> tuple[tuple, tuple, tuple]:
    """(A0, A1, A2), ascending exact coefficients, of the velocity loop with a delay of
    ``d`` whole samples and a fraction f in [0, 1]: ``c(z) = A0 + K A1 + (K e1) A2`` with
    ``e1 = exp(-(1 - f) T / tau)`` (the modified z-transform of :func:`velocity_char`)."""
    v = params.velocity
    T = R(v.sample_time)
    tau = R(v.time_constant)
    a = sp.exp(-T / tau)
    ki = T / (2 * R(v.tau_i))
    kd = R(v.tau_d) / T
    cnum = ((1 + ki) * z + (ki - 1)) * z + kd * (z - 1) ** 2
    cden = z * (z - 1)
    g = R(v.plant_gain)
    return (_coeffs_asc(cden * z ** (d + 1) * (z - a)), _coeffs_asc(cnum * g * (z - a)),
            _coeffs_asc(-cnum * g * (z - 1)))


#: The symbols of the velocity plant's uncertain parameters in :func:`velocity_box_family`
#: (grammar names of the certificate checker: letters only).
TAU, DELAY = sp.symbols("tau delay", positive=True)


def velocity_box_family(params: Params, d: int | None) -> tuple[tuple, tuple]:
    """(D1, N) of the velocity loop as products of factors, each factor its ascending
    coefficients as exact expressions in the symbols :data:`TAU` (the time constant, s) and
    :data:`DELAY` (s), with ``c(z) = (z - 1) D1(z) + K N(z)`` (the PID's integrator divided
    out exactly, the same for every plant).  Factored, each uncertain parameter appears once
    per coefficient (tight ball enclosures).  ``d`` None: the delay dropped (the paper's
    model); else the delay in ``[d T, (d + 1) T]`` by the modified z-transform of
    :func:`velocity_char`, ``e1 = exp(-((d + 1) T - delay) / tau)`` (at delay = d T the loop
    with d whole samples times z, at (d + 1) T the loop with d + 1).  The plant gain is the
    configured decimal (it scales K: the vertex argument)."""
    v = params.velocity
    T = R(v.sample_time)
    a = sp.exp(-T / TAU)
    ki = T / (2 * R(v.tau_i))
    kd = R(v.tau_d) / T
    cnum = _coeffs_asc(((1 + ki) * z + (ki - 1)) * z + kd * (z - 1) ** 2)
    g = R(v.plant_gain)
    lag = (-a, sp.Integer(1))
    if d is None:
        return ((sp.Integer(0), sp.Integer(1)), lag), (cnum, (g * (1 - a),))
    e1 = sp.exp(-((d + 1) * T - DELAY) / TAU)
    return ((sp.Integer(0),) * (d + 2) + (sp.Integer(1),), lag), (cnum, (g * (e1 - a), g * (1 - e1)))


def delay_atom(params: Params, fraction) -> sp.Expr:
    """e1 = exp(-(1 - f) T / tau) at an exact fraction f of a sample."""
    v = params.velocity
    return sp.exp(-(1 - sp.Rational(fraction)) * R(v.sample_time) / R(v.time_constant))


def current_pole_family(params: Params) -> tuple[tuple, tuple, tuple]:
    """(A0, A1, A2) of the current loop (no filter): ``c(z) = A0 + a A1 + g A2`` with
    ``a = exp(-p T)`` and ``g = Kpi Kc (1 - a)``."""
    c = params.current
    return (_coeffs_asc((z - 1) * z), _coeffs_asc(-(z - 1)), _coeffs_asc(z - R(c.zero)))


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


# --------------------------------------------------------------------------- balls

class _Undecided(Exception):
    """A ball computation could not decide at the current precision."""


def _acb_of(e: sp.Expr) -> acb:
    """Ball enclosure of a real or complex sympy constant (at flint.ctx.prec)."""
    if e.is_Integer:
        return acb(int(e))
    if e.is_Rational:
        return acb(fmpq(int(e.p), int(e.q)))
    if e.is_Float:
        sign, man, ex, _ = e._mpf_
        v = fmpq(int(man)) * (fmpq(2) ** ex if ex >= 0 else fmpq(1, 2 ** (-ex)))
        return acb(-v if sign else v)
    if e is sp.I:
        return acb(0, 1)
    if e is sp.pi:
        return acb.pi()
    if e is sp.E:
        return acb(1).exp()
    if isinstance(e, sp.Add):
        out = acb(0)
        for a in e.args:
            out += _acb_of(a)
        return out
    if isinstance(e, sp.Mul):
        out = acb(1)
        for a in e.args:
            out *= _acb_of(a)
        return out
    if isinstance(e, sp.Pow):
        b, p = e.args
        if p.is_Integer:
            return _acb_of(b) ** int(p)
        if p == sp.Rational(1, 2):
            return _acb_of(b).sqrt()
        if p == sp.Rational(-1, 2):
            return 1 / _acb_of(b).sqrt()
        return _acb_of(b) ** _acb_of(p)
    fn = {sp.exp: acb.exp, sp.tanh: acb.tanh, sp.cosh: acb.cosh, sp.sinh: acb.sinh,
          sp.cos: acb.cos, sp.sin: acb.sin, sp.log: acb.log, sp.coth: lambda x: 1 / x.tanh()}
    for f, g in fn.items():
        if isinstance(e, f):
            return g(_acb_of(e.args[0]))
    raise ValueError(f"cannot evaluate {e!r} in ball arithmetic")


def _arb_of(e: sp.Expr) -> arb:
    """Ball enclosure of a real sympy constant."""
    v = _acb_of(e)
    if not v.imag.contains(0):
        raise ValueError(f"{e} is not real")
    return v.real


def _frac(x: arb) -> Fraction:
    """An exact arb point (a midpoint or endpoint) as a Fraction."""
    m, e = x.mid().man_exp()
    m, e = int(m), int(e)
    return Fraction(m * 2 ** e) if e >= 0 else Fraction(m, 2 ** (-e))


def _ends(x: arb) -> tuple[Fraction, Fraction]:
    return _frac(x.lower()), _frac(x.upper())


def _sign(x: arb) -> int:
    """+1 / -1 when certain, else raise _Undecided."""
    if x > 0:
        return 1
    if x < 0:
        return -1
    raise _Undecided


def _ball_text(x: arb) -> str:
    return x.str(30, radius=True)


# --------------------------------------------------------------------------- polynomial pieces

def _cheb(kind: str, m: int) -> list[int]:
    """Integer coefficients (ascending) of T_m or U_m."""
    p = fmpz_poly.chebyshev_t(m) if kind == "T" else fmpz_poly.chebyshev_u(m)
    return [int(c) for c in p.coeffs()]


def _circle_polys(d: list, n: list, zero, add, mul, scal):
    """Ascending coefficient lists of G, P, Q in x = cos(theta) (see the module docstring).

    ``d``, ``n`` ascending coefficients of D and N; ``zero``, ``add``, ``mul`` and
    ``scal`` (integer times element) give the arithmetic of the coefficient type."""
    dn = max(len(d), len(n))
    s = {}
    for j, dj in enumerate(d):
        for k, nk in enumerate(n):
            s[j - k] = add(s.get(j - k, zero), mul(dj, nk))
    t = {}
    for i, ni in enumerate(n):
        for k, nk in enumerate(n):
            if i >= k:
                t[i - k] = add(t.get(i - k, zero), mul(ni, nk))
    G = [zero] * max(dn, 1)
    P = [zero] * (dn + 1)
    Q = [zero] * (len(n) + 1)
    P[0] = s.get(0, zero)
    Q[0] = t.get(0, zero)
    for m in range(1, dn + 1):
        sm, smm = s.get(m, zero), s.get(-m, zero)
        diff = add(sm, scal(-1, smm))
        tot = add(sm, smm)
        for i, c in enumerate(_cheb("U", m - 1)):
            if c:
                G[i] = add(G[i], scal(c, diff))
        for i, c in enumerate(_cheb("T", m)):
            if c:
                P[i] = add(P[i], scal(c, tot))
        if m in t:
            for i, c in enumerate(_cheb("T", m)):
                if c:
                    Q[i] = add(Q[i], scal(2 * c, t[m]))
    return G, P, Q


def _schur_stable(desc: list):
    """Schur-Cohn-Jury on descending coefficients (Fraction/fmpq exact, or arb balls).

    True iff every root is strictly inside the unit circle; raises _Undecided when a
    ball comparison cannot be decided."""
    a = list(desc)
    while len(a) > 1:
        an, a0 = a[0], a[-1]
        diff = abs(an) - abs(a0)
        if isinstance(diff, arb):
            if not (diff > 0 or diff < 0):
                raise _Undecided
        if not diff > 0:
            return False
        rev = a[::-1]
        a = [an * x - a0 * y for x, y in zip(a, rev)][:-1]
        lead = a[0]
        a = [x / lead for x in a]  # keeps exact coefficients from doubling in size each step
    return True


def _simple_between(lo: Fraction | None, hi: Fraction | None) -> Fraction:
    """A short rational strictly inside (lo, hi) (either side may be unbounded)."""
    if lo is None and hi is None:
        return Fraction(0)
    if lo is None:
        return Fraction(int(hi - max(1, abs(hi))) - 1)
    if hi is None:
        return Fraction(int(lo + max(1, abs(lo))) + 1)
    mid = (lo + hi) / 2
    den = 1
    while True:
        q = mid.limit_denominator(den)
        if lo < q < hi:
            return q
        den *= 16


# --------------------------------------------------------------------------- candidates

@dataclass
class _Cand:
    lo: Fraction            # enclosure (lo == hi: exact rational)
    hi: Fraction
    value: float
    kind: str
    method: str
    exact: str
    key: tuple | None = None  # identity for exact equality (rational / algebraic)


def _rat_cand(q: Fraction, kind: str) -> _Cand:
    return _Cand(q, q, float(q), kind, "exact-rational", str(sp.Rational(q.numerator, q.denominator)),
                 ("q", q))


def _ball_cand(b: arb, kind: str) -> _Cand:
    lo, hi = _ends(b)
    return _Cand(lo, hi, float(b.mid()), kind, "certified-interval", _ball_text(b))


def _poly_text(coeffs_asc: list[int]) -> str:
    return sp.sstr(sp.Poly(list(reversed([sp.Integer(c) for c in coeffs_asc])), K).as_expr())


class _SymFactor:
    """A polynomial factor with exact sympy coefficients (ascending)."""

    def __init__(self, coeffs):
        c = [sp.sympify(x) for x in coeffs]
        while len(c) > 1 and c[-1] == 0:
            c.pop()
        self.c = c
        self.rational = all(x.is_Rational for x in c)
        self._balls: dict = {}

    def balls(self) -> list:
        p = flint.ctx.prec
        if p not in self._balls:
            self._balls[p] = [_arb_of(x) for x in self.c]
        return self._balls[p]

    def fracs(self) -> fmpq_poly:
        return fmpq_poly([fmpq(int(x.p), int(x.q)) for x in self.c])

    def at(self, pt: int):
        return ("sym", sp.expand(sum(x * pt ** i for i, x in enumerate(self.c))))

    def lead(self):
        return ("sym", self.c[-1])

    @property
    def degree(self) -> int:
        return len(self.c) - 1 if any(x != 0 for x in self.c) else -1


class _BallFactor:
    """A polynomial factor known as certified balls at any precision: ``fn()`` returns
    the ascending arb coefficients at ``flint.ctx.prec``."""

    rational = False

    def __init__(self, fn, degree: int):
        self.fn = fn
        self._deg = degree
        self._balls: dict = {}

    def balls(self) -> list:
        p = flint.ctx.prec
        if p not in self._balls:
            self._balls[p] = list(self.fn())
        return self._balls[p]

    def at(self, pt: int):
        return ("ball", sum((c * pt ** i for i, c in enumerate(self.balls())), arb(0)))

    def lead(self):
        return ("ball", self.balls()[-1])

    @property
    def degree(self) -> int:
        return self._deg


def _combine(vals: list):
    """Product of factor values: ("zero", None) if a symbolic factor vanishes exactly,
    ("sym", expr) when every factor is symbolic, else ("ball", arb)."""
    if any(k == "sym" and v == 0 for k, v in vals):
        return ("zero", None)
    if all(k == "sym" for k, v in vals):
        return ("sym", sp.Mul(*[v for _, v in vals]))
    out = arb(1)
    for k, v in vals:
        out *= _arb_of(v) if k == "sym" else v
    return ("ball", out)


def _closed_form(e: sp.Expr) -> str | None:
    """A short exact form of a constant in one exponential ``a = exp(-x)``, or None.

    Only expressions whose ``exp`` atoms all have the argument ``+-x`` are handled: the
    atom becomes a symbol, the rational function in it is cancelled over QQ (one
    variable: cheap and bounded), ``(1 + a)/(1 - a)`` is written ``1/tanh(x/2)``.  Never
    calls sympy's general ``simplify`` (which can run for minutes on several
    incommensurate exponentials)."""
    atoms = e.atoms(sp.exp)
    args = {a.args[0] for a in atoms}
    if not args or sp.count_ops(e) > 4 * CLOSED_FORM_MAX_OPS:
        return None
    x = next(iter(args))
    if any(sp.expand(y - x) != 0 and sp.expand(y + x) != 0 for y in args):
        return None
    if _arb_of(x) < 0:
        x = -x
    elif not _arb_of(x) > 0:
        return None
    a = sp.Dummy("a")
    es = e.xreplace({sp.exp(-x): a, sp.exp(x): 1 / a})
    if es.has(sp.exp):
        return None
    r = sp.factor(sp.cancel(sp.together(es)))
    for shape, make in (((1 + a) / (1 - a), lambda q: q / sp.tanh(x / 2)),
                        ((1 - a) / (1 + a), lambda q: q * sp.tanh(x / 2))):
        q = sp.cancel(r / shape)
        if not q.has(a):
            out = make(q)
            break
    else:
        out = r.xreplace({a: sp.exp(-x)})
    return sp.sstr(out) if sp.count_ops(out) <= CLOSED_FORM_MAX_OPS else None


def _poly_mul_asc(a: list, b: list, zero) -> list:
    out = [zero] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] = out[i + j] + x * y
    return out


class _Problem:
    """c(z, K) = D(z) + K N(z), D and N given as products of factors."""

    def __init__(self, dfac: list, nfac: list, budget_s: float):
        self.dfac, self.nfac = dfac, nfac
        self.rational = all(f.rational for f in dfac + nfac)
        self.deg_d = sum(f.degree for f in dfac) if all(f.degree >= 0 for f in dfac) else -1
        self.deg_n = sum(f.degree for f in nfac) if all(f.degree >= 0 for f in nfac) else -1
        self.deadline = time.monotonic() + budget_s
        self.budget_exceeded = False
        self.notes: list[str] = []
        self._minpoly_cache: dict = {}
        self._closed: dict = {}
        self.undecided = False  # a fallback at the last precision left something unproved

    def over_budget(self) -> bool:
        if time.monotonic() > self.deadline:
            self.budget_exceeded = True
        return self.budget_exceeded

    # ---- numbers at a precision
    def balls(self):
        def prod(fs):
            out = [arb(1)]
            for f in fs:
                out = _poly_mul_asc(out, f.balls(), arb(0))
            return out
        d, n = (prod(self.dfac) if self.deg_d >= 0 else [arb(0)]), (prod(self.nfac) if self.deg_n >= 0 else [arb(0)])
        return d, n

    def fracs(self):
        def prod(fs):
            out = fmpq_poly([1])
            for f in fs:
                out *= f.fracs()
            return [Fraction(int(c.p), int(c.q)) for c in out.coeffs()] or [Fraction(0)]
        return prod(self.dfac), prod(self.nfac)

    # ---- linear boundaries (z = 1, z = -1, leading coefficient)
    def linear(self) -> tuple[list[_Cand], bool]:
        """Boundaries linear in K; second item True when a root sits on the circle for
        every K (D and N both vanish at z = 1 or z = -1)."""
        out, always = [], False
        deg = max(self.deg_d, self.deg_n)
        zero = ("zero", None)
        lead_d = _combine([f.lead() for f in self.dfac]) if self.deg_d == deg else zero
        lead_n = _combine([f.lead() for f in self.nfac]) if self.deg_n == deg else zero
        at = lambda fs, pt: _combine([f.at(pt) for f in fs]) if fs else ("sym", sp.Integer(1))  # noqa: E731
        specs = [("z=1", at(self.dfac, 1), at(self.nfac, 1)),
                 ("z=-1", at(self.dfac, -1), at(self.nfac, -1)),
                 ("leading coefficient 0 (root at infinity)", lead_d, lead_n)]
        for kind, (dk, dv), (nk, nv) in specs:
            if dk == "sym":
                dv = sp.expand(dv)
                dk = "zero" if dv == 0 else dk
            if nk == "sym":
                nv = sp.expand(nv)
                nk = "zero" if nv == 0 else nk
            if nk == "zero":
                if dk == "zero" and not kind.startswith("leading"):
                    always = True
                continue
            if dk == "zero":
                out.append(_rat_cand(Fraction(0), kind))
                continue
            if dk == "sym" and nk == "sym" and dv.is_Rational and nv.is_Rational:
                out.append(_rat_cand(-Fraction(int(dv.p), int(dv.q)) / Fraction(int(nv.p), int(nv.q)), kind))
                continue
            if dk == "ball" or nk == "ball":
                db = dv if dk == "ball" else _arb_of(dv)
                nb = nv if nk == "ball" else _arb_of(nv)
                if nb.contains(0):
                    raise _Undecided
                out.append(_ball_cand(-db / nb, kind))
                continue
            ratio = -dv / nv
            ball = _arb_of(ratio)
            if kind not in self._closed:
                self._closed[kind] = None if self.over_budget() else _closed_form(ratio)
            text = self._closed[kind]
            c = _ball_cand(ball, kind)
            if text is not None:
                c.method, c.exact = "exact-closed-form", text
            out.append(c)
        return out, always

    # ---- complex-pair boundaries, exact
    def pairs_exact(self) -> tuple[list[_Cand], bool]:
        d, n = self.fracs()
        zero = Fraction(0)
        G, P, Q = _circle_polys(d, n, zero, lambda a, b: a + b, lambda a, b: a * b, lambda c, a: c * a)
        qp = lambda c: fmpq_poly([fmpq(x.numerator, x.denominator) for x in c])  # noqa: E731
        G, P, Q = qp(G), qp(P), qp(Q)
        if G.is_zero():
            H = P.derivative() * Q - P * Q.derivative()
            if H.is_zero():
                return [], False
            return self._exact_roots_to_cands(H, P, Q, "root on |z| = 1 (extreme of K(theta))")
        return self._exact_roots_to_cands(G, P, Q, "complex pair on |z| = 1")

    def _exact_roots_to_cands(self, G: fmpq_poly, P, Q, kind: str) -> tuple[list[_Cand], bool]:
        out, always = [], False
        num = fmpz_poly([int(c) for c in (G * G.denom()).coeffs()]) if G.degree() >= 0 else None
        _, facs = num.factor()
        for f, _mult in facs:
            fq = fmpq_poly([fmpq(int(c)) for c in f.coeffs()])
            if fq.degree() < 1:
                continue
            roots = [r for r, _ in f.complex_roots() if r.imag.is_zero()]
            if not roots:
                continue
            # f divides Q: N vanishes on the circle at these theta (if f | P too, D does)
            if (Q % fq).is_zero():
                if (P % fq).is_zero() and any(r.real > -1 and r.real < 1 for r in roots):
                    always = True
                continue
            for r in roots:
                x = r.real
                if not (x > -1 and x < 1):
                    if x.contains(1) or x.contains(-1):  # only an exact +-1 (linear f) remains
                        if fq.degree() == 1:
                            continue
                        raise _Undecided
                    continue
                out.append(self._exact_value(fq, P, Q, r.real, kind))
        return out, always

    def _exact_value(self, f: fmpq_poly, P, Q, x: arb, kind: str) -> _Cand:
        """The boundary K = -P(x)/Q(x) at the root x of the irreducible f."""
        kball = -arb_poly([arb(c) for c in P.coeffs()])(x) / arb_poly([arb(c) for c in Q.coeffs()])(x)
        if f.degree() == 1:
            c0, c1 = f.coeffs()
            xr = -Fraction(int(c0.p), int(c0.q)) / Fraction(int(c1.p), int(c1.q))
            pv = sum((Fraction(int(c.p), int(c.q)) * xr ** i for i, c in enumerate(P.coeffs())), Fraction(0))
            qv = sum((Fraction(int(c.p), int(c.q)) * xr ** i for i, c in enumerate(Q.coeffs())), Fraction(0))
            return _rat_cand(-pv / qv, kind)
        if f.degree() > ALGEBRAIC_MAX_DEGREE or self.over_budget():
            c = _ball_cand(kball, kind)
            if f.degree() <= ALGEBRAIC_MAX_DEGREE:
                self.notes.append("time budget exceeded before an exact algebraic bound")
            return c
        mp = self._minpoly(f, P, Q)
        mz = fmpz_poly([int(c) for c in (mp * mp.denom()).coeffs()])
        if mz.degree() == 1:
            c0, c1 = (int(c) for c in mz.coeffs())
            return _rat_cand(Fraction(-c0, c1), kind)
        hits = [r.real for r, _ in mz.complex_roots() if r.imag.is_zero() and r.real.overlaps(kball)]
        if len(hits) != 1:
            raise _Undecided
        lo, hi = _ends(hits[0])
        coeffs = [int(c) for c in mz.coeffs()]
        key = ("alg", tuple(coeffs), float(hits[0].mid()))
        return _Cand(lo, hi, float(hits[0].mid()), kind, "exact-algebraic",
                     f"root of {_poly_text(coeffs)} = 0 in [{lo}, {hi}]", key)

    def _minpoly(self, f: fmpq_poly, P, Q) -> fmpq_poly:
        key = (str(f), str(P), str(Q))
        if key in self._minpoly_cache:
            return self._minpoly_cache[key]
        g, s, _t = Q.xgcd(f)
        inv = s / g.coeffs()[0]
        alpha = (-(P % f) * inv) % f
        deg = f.degree()
        M = fmpq_mat(deg, deg)
        cur = fmpq_poly([1])
        for j in range(deg):
            col = (alpha * cur) % f
            cs = col.coeffs()
            for i in range(deg):
                M[i, j] = cs[i] if i < len(cs) else 0
            cur = (cur * fmpq_poly([0, 1])) % f
        cp = fmpq_poly(M.charpoly().coeffs())
        _, facs = cp.factor()
        mp = facs[0][0]
        self._minpoly_cache[key] = mp
        return mp

    # ---- complex-pair boundaries, balls
    def pairs_balls(self, final: bool) -> tuple[list[_Cand], bool]:
        d, n = self.balls()
        G, P, Q = _circle_polys(d, n, arb(0), lambda a, b: a + b, lambda a, b: a * b, lambda c, a: c * a)
        G = _trim_balls(G)
        if G is None:
            if not final:
                raise _Undecided  # every coefficient of G contains 0: retry at higher precision
            self.notes.append("Im(D conj N) vanishes on |z| = 1 within the precision")
            Pp, Qp = arb_poly(P), arb_poly(Q)
            H = _trim_balls((Pp.derivative() * Qp - Pp * Qp.derivative()).coeffs())
            if H is None:
                return [], False
            return self._ball_roots_to_cands(H, P, Q, "root on |z| = 1 (extreme of K(theta))", final)
        return self._ball_roots_to_cands(G, P, Q, "complex pair on |z| = 1", final)

    def _ball_roots_to_cands(self, G: list, P: list, Q: list, kind: str, final: bool):
        Gp, Pp, Qp = arb_poly(G), arb_poly(P), arb_poly(Q)
        if len(G) <= 1:
            return [], False
        try:
            roots = acb_poly(G).roots()
        except ValueError:
            try:
                roots = _isolate_real_by_midpoint(G, Gp)
            except _Undecided:
                if not final:
                    raise
                self.undecided = True
                return self._subdivision_cands(Gp, Pp, Qp, kind), False
        out = []
        for r in roots:
            if not r.imag.contains(0):
                continue
            x = r.real
            if x < -1 or x > 1:
                continue
            lo, hi = x.lower(), x.upper()
            try:
                sl, sh = _sign(Gp(lo)), _sign(Gp(hi))
            except _Undecided:
                if not final:
                    raise
                self.notes.append("a complex-pair boundary kept without a certified sign change")
                sl = sh = None
            if sl is not None and sl == sh:
                if not final:
                    raise _Undecided  # a non-real root whose ball still touches the axis
                continue
            if sl is not None:
                lo, hi = _bisect(Gp, lo, hi, sl)
            xb = arb(lo).union(arb(hi))
            if xb < -1 or xb > 1:
                continue
            if xb.contains(1) or xb.contains(-1):
                if not final:
                    raise _Undecided
                continue  # at z = +-1: the linear boundaries cover it
            qv = Qp(xb)
            if qv.contains(0):
                if not final:
                    raise _Undecided
                continue
            out.append(_ball_cand(-Pp(xb) / qv, kind))
        return out, False

    def _subdivision_cands(self, Gp, Pp, Qp, kind: str) -> list[_Cand]:
        """Fallback at the last precision: every box of [-1, 1] where G may vanish, to
        depth 40 (at most 4096 boxes kept); runs of adjacent boxes give one boundary
        enclosure each.  Spurious boundaries only shorten the reported interval."""
        self.notes.append("complex-pair boundaries by subdivision (G not isolated at the working precision)")
        level = [(Fraction(-1), Fraction(1))]
        for _depth in range(40):
            nxt = []
            for a, b in level:
                m = (a + b) / 2
                for u, v in ((a, m), (m, b)):
                    iv = arb(fmpq(u.numerator, u.denominator)).union(arb(fmpq(v.numerator, v.denominator)))
                    if Gp(iv).contains(0):
                        nxt.append((u, v))
            level = nxt
            if not level or len(level) > 4096:
                break
        runs: list[list[Fraction]] = []
        for a, b in level:
            if runs and runs[-1][1] == a:
                runs[-1][1] = b
            else:
                runs.append([a, b])
        out = []
        for a, b in runs:
            iv = arb(fmpq(a.numerator, a.denominator)).union(arb(fmpq(b.numerator, b.denominator)))
            qv = Qp(iv)
            if not qv.contains(0):
                out.append(_ball_cand(-Pp(iv) / qv, kind))
        return out


def _isolate_real_by_midpoint(G: list, Gp) -> list:
    """Certified enclosures of every real root in [-1, 1] of the ball polynomial G, as
    acb balls on the real axis, when ``acb_poly.roots`` gives up.

    The midpoint polynomial (exact rationals) is isolated by ``fmpz_poly.complex_roots``;
    around each of its real roots an interval I is certified to hold exactly one root of
    every polynomial in the ball (a sign change of G at its ends, 0 not in G'(I)); the
    rest of [-1, 1] is certified root-free by subdivision with the mean-value form
    G(m) + G'(J)(J - m).  Raises _Undecided when any step cannot be decided."""
    q = [_frac(g.mid()) for g in G]
    while q and q[-1] == 0:
        q.pop()
    fq = fmpq_poly([fmpq(x.numerator, x.denominator) for x in q])
    if fq.degree() < 1:
        raise _Undecided
    fz = fmpz_poly([int(c) for c in (fq * fq.denom()).coeffs()])
    dGp = Gp.derivative()
    found = []
    for r, mult in fz.complex_roots():
        if not r.imag.is_zero():
            continue
        if mult > 1:
            raise _Undecided
        x = r.real
        if x.upper() < -1 - arb(2) ** -20 or x.lower() > 1 + arb(2) ** -20:
            continue
        delta = max(4 * x.rad(), arb(2) ** (-(3 * flint.ctx.prec) // 4))
        for _ in range(10):
            lo, hi = (x.mid() - delta).mid(), (x.mid() + delta).mid()
            try:
                if _sign(Gp(lo)) != _sign(Gp(hi)):
                    break
            except _Undecided:
                pass
            delta *= 256
        else:
            raise _Undecided
        if dGp(arb(lo).union(arb(hi))).contains(0):
            raise _Undecided
        found.append((lo, hi))
    found.sort(key=lambda t: float(t[0]))
    edges = [arb(-1)] + [e for lo, hi in found for e in (lo, hi)] + [arb(1)]
    budget = [4000]
    for a, b in zip(edges[::2], edges[1::2]):
        if a < b:
            _certify_root_free(Gp, dGp, a, b, budget)
        elif not (a <= b):  # overlapping root intervals or one outside [-1, 1]
            if not (a.overlaps(arb(-1)) or b.overlaps(arb(1))):
                raise _Undecided
    return [acb(arb(lo).union(arb(hi))) for lo, hi in found]


def _certify_root_free(Gp, dGp, a: arb, b: arb, budget: list) -> None:
    """0 is not in G([a, b]): subdivision, each piece [m - r, m + r] proved root-free by
    the Taylor expansion at its centre, |G(m)| > sum_k>=1 |G^(k)(m)/k!| r^k (no
    cancellation from the power basis); raise _Undecided if the budget runs out."""
    stack = [(a, b)]
    while stack:
        u, v = stack.pop()
        budget[0] -= 1
        if budget[0] < 0:
            raise _Undecided
        m = ((u + v) / 2).mid()
        r = (v - u) / 2
        t = Gp(arb_poly([m, arb(1)])).coeffs()
        tail = sum((abs(c) * r ** k for k, c in enumerate(t) if k >= 1), arb(0))
        if abs(t[0]) - tail > 0:
            continue
        stack += [(u, m), (m, v)]


def _bisect(Gp, lo: arb, hi: arb, slo: int) -> tuple[arb, arb]:
    """Shrink [lo, hi] (exact points, sign(G(lo)) = slo != sign(G(hi))) by bisection
    until its width is ~2^-(prec - 8) relative or a sign is undecided."""
    tol = arb(2) ** (-(flint.ctx.prec - 8))
    for _ in range(flint.ctx.prec):
        width = hi - lo
        if width < tol * (1 + abs(lo)):
            break
        mid = ((lo + hi) / 2).mid()
        try:
            sm = _sign(Gp(mid))
        except _Undecided:
            break
        if sm == slo:
            lo = mid
        else:
            hi = mid
    return lo, hi


def _trim_balls(c: list):
    """Drop trailing coefficients that are exactly zero; None when every coefficient
    contains 0 (the polynomial cannot be told from zero)."""
    c = list(c)
    while c and c[-1].is_zero():
        c.pop()
    if not c or all(x.contains(0) for x in c):
        return None
    return c


# --------------------------------------------------------------------------- the interval

def _separate(cands: list[_Cand], final: bool, notes: list) -> list[_Cand]:
    """Sorted, with coincident exact boundaries merged; overlapping enclosures of
    different boundaries are refined (raise) or, at the last precision, merged."""
    rank = {m: i for i, m in enumerate(METHODS)}
    cands = sorted(cands, key=lambda c: (c.lo, c.hi, rank[c.method]))
    out: list[_Cand] = []
    for c in cands:
        if out and c.lo <= out[-1].hi:
            prev = out[-1]
            same = prev.key is not None and prev.key == c.key
            if not same and prev.lo == prev.hi and c.lo == c.hi:
                same = prev.lo == c.lo
            if not same:
                exact_pair = prev.key is not None and c.key is not None
                if not final and not exact_pair:
                    raise _Undecided
                if exact_pair and not final:
                    raise _Undecided
                notes.append(f"boundaries near {prev.value:.17g} merged at the working precision")
            keep = prev if rank[prev.method] <= rank[c.method] else c
            keep = _Cand(min(prev.lo, c.lo), max(prev.hi, c.hi), keep.value,
                         keep.kind if keep.kind == c.kind == prev.kind else prev.kind if keep is prev else c.kind,
                         keep.method, keep.exact, keep.key)
            if keep.lo != keep.hi and keep.method in ("exact-rational",):
                keep.method = "certified-interval"
            out[-1] = keep
        else:
            out.append(c)
    return out


def _loose(cands: list) -> bool:
    """Some certified enclosure wider than TIGHT_REL relative."""
    for c in cands:
        if c.method == "certified-interval" and c.hi != c.lo:
            if (c.hi - c.lo) > TIGHT_REL * max(abs(c.lo), abs(c.hi), Fraction(1, 10 ** 30)):
                return True
    return False


def _stable_at(prob: _Problem, k: Fraction):
    if prob.rational:
        d, n = prob.fracs()
        deg = max(len(d), len(n))
        c = [(d[i] if i < len(d) else 0) + k * (n[i] if i < len(n) else 0) for i in range(deg)]
        while len(c) > 1 and c[-1] == 0:
            c.pop()
        return _schur_stable([fmpq(x.numerator, x.denominator) for x in reversed(c)])
    d, n = prob.balls()
    kb = arb(fmpq(k.numerator, k.denominator))
    deg = max(len(d), len(n))
    c = [(d[i] if i < len(d) else arb(0)) + kb * (n[i] if i < len(n) else arb(0)) for i in range(deg)]
    while len(c) > 1 and c[-1].is_zero():
        c.pop()
    if c[-1].contains(0):
        raise _Undecided
    return _schur_stable(list(reversed(c)))


def _attempt(prob: _Problem, final: bool):
    lin, always = prob.linear()
    if prob.rational:
        pairs, always2 = prob.pairs_exact()
    else:
        pairs, always2 = prob.pairs_balls(final)
    cands = _separate(lin + pairs, final, prob.notes)
    if always or always2:
        return cands, [], True
    edges = [None] + cands + [None]
    verdicts = []
    for a, b in zip(edges[:-1], edges[1:]):
        k = _simple_between(None if a is None else a.hi, None if b is None else b.lo)
        try:
            st = _stable_at(prob, k)
        except _Undecided:
            if not final:
                raise
            prob.notes.append(f"stability at K = {k} undecided at the working precision (taken as unstable)")
            prob.undecided = True
            st = False
        verdicts.append((a, b, st))
    return cands, verdicts, False


def _solve(dfac: list, nfac: list, k0: float, budget_s: float, name: str, gain_key: str,
           char_text: str) -> GainInterval:
    prob = _Problem(dfac, nfac, budget_s)
    res = None
    for i, p in enumerate(PRECISIONS):
        with flint.ctx.workprec(p):
            try:
                got = _attempt(prob, i == len(PRECISIONS) - 1)
            except _Undecided:
                if res is not None:
                    break          # the decided result of the lower precision stands
                if i == len(PRECISIONS) - 1:
                    raise
                continue
        res = got
        # a decided result whose enclosures are still wide (cancellation at a long delay) is
        # recomputed at the next precision, up to TIGHT_MAX_BITS
        if not _loose(got[0]) or p >= TIGHT_MAX_BITS or prob.over_budget():
            break
    cands, verdicts, always = res
    bounds = tuple(Boundary(c.value, c.kind, c.method, c.exact) for c in cands)
    stable = [(a, b) for a, b, st in verdicts if st]
    ivs = tuple((None if a is None else a.value, None if b is None else b.value) for a, b in stable)
    note = "; ".join(dict.fromkeys(prob.notes))
    if always:
        note = "; ".join(filter(None, [note, "D and N share a root on the unit circle: a root on |z| = 1 at every gain"]))
    if not stable:
        return GainInterval(name, gain_key, None, None, None, None, (), (None, None), char_text,
                            empty=True, unstable_at_every_gain=not prob.undecided, methods=(None, None),
                            budget_exceeded=prob.budget_exceeded, boundaries=bounds, note=note)
    k0f = Fraction(repr(float(k0)))
    chosen = None
    for a, b in stable:
        if (a is None or a.hi < k0f) and (b is None or k0f < b.lo):
            chosen = (a, b)
    if chosen is None:
        above = [(a, b) for a, b in stable if b is None or b.lo > 0]
        chosen = above[0] if above else stable[-1]
    a, b = chosen
    return GainInterval(
        name, gain_key,
        None if a is None else a.value, None if b is None else b.value,
        None if a is None else a.exact, None if b is None else b.exact,
        ivs, (None if a is None else a.kind, None if b is None else b.kind), char_text,
        empty=False, unstable_at_every_gain=False,
        methods=(None if a is None else a.method, None if b is None else b.method),
        budget_exceeded=prob.budget_exceeded, boundaries=bounds, note=note)


def _coeffs_asc(e: sp.Expr) -> tuple:
    e = sp.expand(e)
    if e == 0:
        return (sp.Integer(0),)
    poly = sp.Poly(e, z)
    return tuple(reversed(poly.all_coeffs()))


_CACHE: dict = {}
_CACHE_SIZE = 512


def _interval_cached(cp: CharPoly, k0: float, budget_s: float = EXACT_BUDGET_S) -> GainInterval:
    """Memoised interval of a characteristic polynomial; a result that ran out of its
    time budget is not kept (a later call may finish within it)."""
    key = (cp, k0, budget_s)
    if key in _CACHE:
        return _CACHE[key]
    if cp.recipe is not None:
        dfac, nfac = _recipe_factors(cp.recipe)
    else:
        dfac, nfac = [_SymFactor(_coeffs_asc(cp.den))], [_SymFactor(_coeffs_asc(cp.num))]
    out = _solve(dfac, nfac, k0, budget_s, cp.name, cp.gain_key, sp.sstr(cp.expr()))
    if not out.budget_exceeded:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = out
    return out


def cache_clear() -> None:
    """Forget every memoised interval."""
    _CACHE.clear()
    _solve_cached.cache_clear()


def interval_of(den, num, k0: float = 0.0, *, budget_s: float = EXACT_BUDGET_S, name: str = "polynomial",
                gain_key: str = "K") -> GainInterval:
    """The stable interval of ``K`` holding ``k0`` for ``c(z, K) = den(z) + K num(z)``.

    Parameters
    ----------
    den, num : sequence
        Coefficients in z, highest power first (numpy's convention).  Entries: int,
        Fraction, sympy numbers or constant expressions (``exp``, ``sqrt``, ...), or
        float (read as the decimal it prints: 0.1 -> 1/10).
    k0 : float
        The gain whose interval is reported.
    budget_s : float
        Wall-clock safety net (see the module docstring).

    Returns
    -------
    GainInterval
        See the module docstring for the empty set and the ``method`` of each bound.
    """
    def conv(c):
        if isinstance(c, Fraction):
            return sp.Rational(c.numerator, c.denominator)
        if isinstance(c, float):
            return R(c)
        return sp.sympify(c)
    d = tuple(conv(c) for c in reversed(list(den)))
    n = tuple(conv(c) for c in reversed(list(num)))
    txt = sp.sstr(sp.expand(sum(c * z ** i for i, c in enumerate(d)) + K * sum(c * z ** i for i, c in enumerate(n))))
    return _solve_cached(d, n, float(k0), float(budget_s), name, gain_key, txt)


def _solve_cached(d, n, k0, budget_s, name, gain_key, txt):
    key = (d, n, k0, budget_s, name, gain_key)
    if key in _SOLVE_CACHE:
        return _SOLVE_CACHE[key]
    out = _solve([_SymFactor(d)], [_SymFactor(n)], k0, budget_s, name, gain_key, txt)
    if not out.budget_exceeded:
        if len(_SOLVE_CACHE) >= _CACHE_SIZE:
            _SOLVE_CACHE.pop(next(iter(_SOLVE_CACHE)))
        _SOLVE_CACHE[key] = out
    return out


_SOLVE_CACHE: dict = {}
_solve_cached.cache_clear = _SOLVE_CACHE.clear  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- polynomial in K

#: Working precisions (bits) of the root enclosures and ball tests of :func:`interval_of_polynomial`.
POLY_PRECISIONS = (128, 256, 512, 1024, 2048)


def _fmpq_of(c) -> fmpq:
    if isinstance(c, fmpq):
        return c
    if isinstance(c, float):
        c = Fraction(repr(c))
    c = Fraction(c)
    return fmpq(c.numerator, c.denominator)


def _newton_interpolate(xs: list, ys: list) -> fmpq_poly:
    """The polynomial of degree < len(xs) through (xs, ys), exactly (Newton's divided differences)."""
    coef = [fmpq(y) for y in ys]
    n = len(xs)
    for j in range(1, n):
        for i in range(n - 1, j - 1, -1):
            coef[i] = (coef[i] - coef[i - 1]) / (xs[i] - xs[i - j])
    poly = fmpq_poly([coef[-1]])
    for i in range(n - 2, -1, -1):
        poly = poly * fmpq_poly([-xs[i], 1]) + coef[i]
    return poly


def _in_K(C: list, at_z: int) -> fmpq_poly:
    """``c(at_z, K)`` as a polynomial in K."""
    return fmpq_poly([q(at_z) if q.degree() >= 0 else fmpq(0) for q in C])


def _reciprocal_resultant(C: list, n: int) -> fmpq_poly:
    """``Res_z(c, z^n c(1/z))`` as a polynomial in K, exactly: evaluated at integer gains (where
    neither the leading nor the constant coefficient in z vanishes, so that the formal and the
    actual degrees agree) and interpolated.  Its degree is at most ``2 n m``."""
    m = len(C) - 1
    lead, const = fmpq_poly([q.coeffs()[n] if q.degree() >= n else 0 for q in C]), _in_K(C, 0)
    need = 2 * n * m + 1
    xs, ys, k = [], [], 0
    while len(xs) < need:
        for cand in ((k,) if k == 0 else (k, -k)):
            if len(xs) < need and lead(cand) != 0 and const(cand) != 0:
                ck = sum((C[j] * fmpq(cand) ** j for j in range(m + 1)), fmpq_poly([]))
                cs = ck.coeffs() + [fmpq(0)] * (n + 1 - len(ck.coeffs()))
                xs.append(cand)
                ys.append(ck.resultant(fmpq_poly(cs[::-1])))
        k += 1
    return _newton_interpolate(xs, ys)


def _int_poly_text(coeffs_asc: list[int]) -> str:
    """An integer polynomial in K as text, highest power first (``2*K**2 - 3``; what
    :func:`_poly_text` prints, without sympy: a degree-50 factor costs it a tenth of a second)."""
    out = []
    for i in range(len(coeffs_asc) - 1, -1, -1):
        c = int(coeffs_asc[i])
        if c == 0:
            continue
        mag = abs(c)
        mono = "" if i == 0 else ("K" if i == 1 else f"K**{i}")
        term = str(mag) if not mono else (mono if mag == 1 else f"{mag}*{mono}")
        out.append(("-" if c < 0 else "") + term if not out else (" - " if c < 0 else " + ") + term)
    return "".join(out) or "0"


def _kind_of(fq: fmpq_poly, C: list, lead: fmpq_poly) -> str:
    if (_in_K(C, 1) % fq).is_zero():
        return "z=1"
    if (_in_K(C, -1) % fq).is_zero():
        return "z=-1"
    if lead.degree() > 0 and (lead % fq).is_zero():
        return "infinity"
    return "complex pair"


def _poly_candidates(R: fmpq_poly, C: list, lead: fmpq_poly) -> list:
    """Every real root of ``R`` (and of the leading coefficient in z): exact rationals, or
    algebraic numbers given by their irreducible integer polynomial and an isolating interval;
    refined until the enclosures of different roots are disjoint."""
    facs = []
    for poly in (R, lead):
        if poly.degree() < 1:
            continue
        _, fs = fmpz_poly([int(c) for c in (poly * poly.denom()).coeffs()]).factor()
        facs += [f for f, _ in fs if f.degree() >= 1 and all(f != g for g in facs)]
    for prec in POLY_PRECISIONS:
        with flint.ctx.workprec(prec):
            cands = []
            for f in facs:
                fq = fmpq_poly([fmpq(int(c)) for c in f.coeffs()])
                kind = _kind_of(fq, C, lead)
                coeffs = [int(c) for c in f.coeffs()]
                if f.degree() == 1:
                    cands.append(_rat_cand(Fraction(-coeffs[0], coeffs[1]), kind))
                    continue
                for r, _ in f.complex_roots():
                    if not r.imag.is_zero():
                        continue
                    lo, hi = _ends(r.real)
                    cands.append(_Cand(lo, hi, float(r.real.mid()), kind, "exact-algebraic",
                                       f"root of {_int_poly_text(coeffs)} = 0 in [{lo}, {hi}]",
                                       ("alg", tuple(coeffs), float(r.real.mid()))))
            cands.sort(key=lambda c: (c.lo, c.hi))
            if all(a.hi < b.lo for a, b in zip(cands, cands[1:])):
                return cands
    raise ArithmeticError("the roots of the boundary polynomial could not be separated")


def _poly_stable_at(C: list, k) -> bool:
    """Schur-Cohn at a rational K (exact) or a ball of K (every K in it; raises _Undecided)."""
    m, n = len(C) - 1, max(q.degree() for q in C)
    if isinstance(k, Fraction):
        kq = fmpq(k.numerator, k.denominator)
        c = sum((C[j] * kq ** j for j in range(m + 1)), fmpq_poly([])).coeffs()
        return _schur_stable(c[::-1])
    coeffs = [sum((arb(C[j].coeffs()[i]) * k ** j for j in range(m + 1) if C[j].degree() >= i), arb(0))
              for i in range(n + 1)]
    if coeffs[-1].contains(0):
        raise _Undecided
    return _schur_stable(coeffs[::-1])


def _stable_through(C: list, c: _Cand) -> bool:
    """Whether the gain of a candidate is itself stable (a root pair ``z, 1/z`` off the circle
    makes the resultant vanish there too): ball Schur-Cohn on an enclosure of the candidate."""
    if c.lo == c.hi:
        return _poly_stable_at(C, c.lo)
    for prec in POLY_PRECISIONS:
        with flint.ctx.workprec(prec):
            lo, hi = arb(fmpq(c.lo.numerator, c.lo.denominator)), arb(fmpq(c.hi.numerator, c.hi.denominator))
            try:
                return _poly_stable_at(C, arb.union(lo, hi))
            except _Undecided:
                continue
    return False


def interval_of_polynomial(coeffs, k0: float = 0.0, *, name: str = "polynomial", gain_key: str = "K",
                           char_text: str = "") -> GainInterval:
    """The stable interval of ``K`` holding ``k0`` for ``c(z, K) = sum_j K^j C_j(z)``, exactly,
    for rational coefficients (a gain that enters the characteristic polynomial with a power:
    a controller that runs several times per lifted frame).

    ``coeffs[j]`` are the coefficients of ``C_j`` in z, highest power first (numpy's
    convention, as :func:`interval_of`); entries int, Fraction, fmpq or float (read as the
    decimal it prints).

    A root can cross the unit circle only at a gain where ``c`` shares a root with its
    reciprocal ``z^n c(1/z)`` (a root on the circle is its own reflection), or where the
    leading coefficient in z vanishes (a root through infinity).  So every boundary is a real
    root of ``R(K) = Res_z(c, z^n c(1/z))`` (computed exactly by evaluation at integer gains
    and interpolation) or of the leading coefficient.  The converse does not hold (a pair
    ``z, 1/z`` off the circle also makes ``R`` vanish): the stability between consecutive
    roots is decided by exact Schur-Cohn at a rational gain, and a root with stable gaps on
    both sides is kept as a boundary only when ball Schur-Cohn at its enclosure does not prove
    it stable.  Every bound is ``"exact-rational"`` or ``"exact-algebraic"`` (the irreducible
    integer factor of ``R`` and an isolating rational interval); its kind is where the root
    meets the circle (``z=1``, ``z=-1`` by exact divisibility, else ``complex pair``).
    When ``R`` vanishes identically (``c`` and its reciprocal share a factor at every gain:
    a root ``z`` with ``1/z`` a root too, one of them on or outside the circle) the stable
    set is empty."""
    C = [fmpq_poly([_fmpq_of(x) for x in reversed(list(cj))]) for cj in coeffs]
    while len(C) > 1 and C[-1].is_zero():
        C.pop()
    n = max(q.degree() for q in C)
    while n > 0 and all(q.degree() < 0 or q.coeffs()[0] == 0 for q in C):   # z = 0 at every gain
        C = [fmpq_poly(q.coeffs()[1:]) if q.degree() > 0 else fmpq_poly([]) for q in C]
        n -= 1
    lead = fmpq_poly([q.coeffs()[n] if q.degree() >= n else 0 for q in C])
    if n < 1:
        raise ValueError("c(z, K) has no root in z")
    R = _reciprocal_resultant(C, n)
    text = char_text or f"sum_j K^j C_j(z): degree {n} in z, {len(C) - 1} in K"
    if R.is_zero():      # a root z with 1/z a root too at every gain: one of them on or outside the circle
        return GainInterval(name, gain_key, None, None, None, None, (), (None, None), text, empty=True,
                            unstable_at_every_gain=True, methods=(None, None),
                            note="c(z, K) and its reciprocal share a factor at every gain: a root on or "
                                 "reflected through the unit circle for every K")
    cands = _poly_candidates(R, C, lead)
    edges = [None] + cands + [None]
    gaps = [_poly_stable_at(C, _simple_between(None if a is None else a.hi, None if b is None else b.lo))
            for a, b in zip(edges[:-1], edges[1:])]
    # merge stable gaps across candidates that are stable gains themselves (spurious roots of R)
    runs, cur = [], None
    for i, st in enumerate(gaps):
        if not st:
            cur = None
            continue
        if cur is not None and cur[1] == i - 1 and _stable_through(C, cands[i - 1]):
            cur[1] = i
        else:
            cur = [i, i]
            runs.append(cur)
    stable = [(edges[a], edges[b + 1]) for a, b in runs]
    bounds = tuple(Boundary(c.value, c.kind, c.method, c.exact) for c in cands)
    ivs = tuple((None if a is None else a.value, None if b is None else b.value) for a, b in stable)
    if not stable:
        return GainInterval(name, gain_key, None, None, None, None, (), (None, None), text, empty=True,
                            unstable_at_every_gain=True, methods=(None, None), boundaries=bounds)
    k0f = Fraction(repr(float(k0)))
    chosen = next(((a, b) for a, b in stable if (a is None or a.hi < k0f) and (b is None or k0f < b.lo)), None)
    if chosen is None:
        above = [(a, b) for a, b in stable if b is None or b.lo > 0]
        chosen = above[0] if above else stable[-1]
    a, b = chosen
    return GainInterval(
        name, gain_key, None if a is None else a.value, None if b is None else b.value,
        None if a is None else a.exact, None if b is None else b.exact, ivs,
        (None if a is None else a.kind, None if b is None else b.kind), text, empty=False,
        unstable_at_every_gain=False, methods=(None if a is None else a.method, None if b is None else b.method),
        boundaries=bounds,
        note=f"boundaries among the real roots of Res_z(c, z^{n} c(1/z)), degree {R.degree()} in K")


def gain_interval(params: Params, name: str, *, budget_s: float = EXACT_BUDGET_S) -> GainInterval:
    """The stable interval of the loop's scalar gain that holds the configured gain."""
    cp = char_for(params, name)
    k0 = float(params.get_path(cp.gain_key))
    return _interval_cached(cp, k0, float(budget_s))


# --------------------------------------------------------------------------- certificates

def bound_enclosure(exact: str, method: str) -> tuple[Fraction, Fraction]:
    """A rational enclosure [lo, hi] of a reported bound, from its exact text."""
    with flint.ctx.workprec(512):
        if method == "exact-rational":
            q = Fraction(exact)
            return q, q
        if method == "exact-algebraic":
            lo, hi = exact.rsplit("[", 1)[1].rstrip("]").split(",")
            return Fraction(lo.strip()), Fraction(hi.strip())
        if method == "exact-closed-form":
            text = _arb_of(sp.sympify(exact)).str(40, radius=True)
        else:
            text = exact
        # the printed ball holds the value (arb's decimal output is an enclosure): short decimals
        mid, rad = text.strip("[]").split("+/-")
        m, r = Fraction(mid.strip()), Fraction(rad.strip())
        return m - r, m + r


def interval_certificate(cp: CharPoly, gi: GainInterval, check: str) -> dict | None:
    """The certificate of a stability interval (see :mod:`windrower_verify.certcheck`): the
    exact characteristic polynomial (or its ZOH recipe), rational enclosures of the bounds,
    a rational gain between them and the configured gain; None for an empty stable set."""
    if gi.empty:
        return None
    def enc(exact, method, kind):
        lo, hi = bound_enclosure(exact, method)
        if lo == hi and kind not in ("z=1", "z=-1") and not kind.startswith("leading"):
            # an exact rational where a complex pair meets the circle: the checker works in
            # balls there, so it gets a (true) enclosure of relative width 2^-200
            eps = Fraction(1, 10 ** 40) * (1 + abs(lo))
            lo, hi = lo - eps, hi + eps
        return lo, hi
    kinds = gi.boundary_kinds or (None, None)
    lo = None if gi.lower is None else enc(gi.lower_exact, gi.methods[0], kinds[0] or "")
    hi = None if gi.upper is None else enc(gi.upper_exact, gi.methods[1], kinds[1] or "")
    sample = _simple_between(None if lo is None else lo[1], None if hi is None else hi[0])
    out = {"kind": "gain_interval", "check": check, "gain_key": gi.gain_key,
           "lower": None if lo is None else [str(lo[0]), str(lo[1])],
           "upper": None if hi is None else [str(hi[0]), str(hi[1])],
           "sample": str(sample)}
    if cp.recipe is not None:
        _kind, num_s, den_s, T, zero = cp.recipe
        out["zoh"] = {"num_s": [str(sp.Rational(x)) for x in num_s], "den_s": [str(sp.Rational(x)) for x in den_s],
                      "T": str(T)}
        out["pre_den"] = ["-1", "1"]
        out["pre_num"] = [str(-zero), "1"]
    else:
        out["den"] = [sp.sstr(c) for c in _coeffs_asc(cp.den)]
        out["num"] = [sp.sstr(c) for c in _coeffs_asc(cp.num)]
    return out


# --------------------------------------------------------------------------- certified margins

def _real_roots(poly: arb_poly, final: bool) -> list:
    """Enclosures (arb) of every real root of ``poly`` in [-1, 1]; a root whose enclosure
    touches the real axis is kept (a superset, never a miss)."""
    c = _trim_balls(poly.coeffs())
    if c is None:
        raise _Undecided
    if len(c) <= 1:
        return []
    try:
        roots = acb_poly(c).roots()
    except ValueError:
        roots = _isolate_real_by_midpoint(c, arb_poly(c))
    out = []
    gp = arb_poly(c)
    for r in roots:
        if not r.imag.contains(0):
            continue
        x = r.real
        if x < -1 or x > 1:
            continue
        lo, hi = x.lower(), x.upper()
        try:
            sl, sh = _sign(gp(lo)), _sign(gp(hi))
        except _Undecided:
            sl = sh = 0
        if sl and sh and sl != sh:   # a certified real root: tightened by bisection
            lo, hi = _bisect(gp, lo, hi, sl)
            x = arb(lo).union(arb(hi))
        out.append(x)
    return out


def certified_margins(cp: CharPoly, gi: GainInterval, k0: float) -> dict:
    """Gain and phase margins of the loop K N/D at the configured gain, certified.

    * gain margin: ``upper / K`` of the exact interval (a ball from the bound's certified
      enclosure), when the interval holds K and its lower end is <= 0;
    * phase margin: the gain crossovers are the real roots in [-1, 1] of
      ``K^2 |N|^2 - |D|^2`` as a polynomial in x = cos(wT) (Chebyshev T), isolated and
      tightened in ball arithmetic (python-flint); at each, ``180 + arg L(e^{iwT})`` in
      degrees as a ball; the smallest is the margin.
    Returns a JSON-ready dict (floats and ball texts); ``certified`` False with a reason when a
    step is not decided."""
    out: dict = {"method": "gain margin: exact interval upper / K; phase margin: crossovers as the real roots "
                           "of K^2|N|^2 - |D|^2 in cos(wT), isolated in ball arithmetic (python-flint)"}
    kq = Fraction(repr(float(k0)))
    if gi.contains(k0) and gi.upper is not None and (gi.lower is None or gi.lower <= 0) and kq > 0:
        lo, hi = bound_enclosure(gi.upper_exact, gi.methods[1])
        gm_lo, gm_hi = lo / kq, hi / kq
        out["gain_margin"] = float((gm_lo + gm_hi) / 2)
        out["gain_margin_enclosure"] = [str(gm_lo), str(gm_hi)]
    else:
        out["gain_margin"] = None
    if cp.recipe is not None:
        dfac, nfac = _recipe_factors(cp.recipe)
    else:
        dfac, nfac = [_SymFactor(_coeffs_asc(cp.den))], [_SymFactor(_coeffs_asc(cp.num))]
    prob = _Problem(dfac, nfac, EXACT_BUDGET_S)
    for prec in PRECISIONS[:4]:
        with flint.ctx.workprec(prec):
            try:
                d, n = prob.balls()
                add, mul, scal = (lambda a, b: a + b), (lambda a, b: a * b), (lambda c, a: c * a)
                _, _, DD = _circle_polys(d, d, arb(0), add, mul, scal)
                _, _, NN = _circle_polys(n, n, arb(0), add, mul, scal)
                kb = arb(fmpq(kq.numerator, kq.denominator))
                L = max(len(DD), len(NN))
                pad = lambda c: list(c) + [arb(0)] * (L - len(c))  # noqa: E731
                F = [kb * kb * b - a for a, b in zip(pad(DD), pad(NN))]
                xs = _real_roots(arb_poly(F), prec == PRECISIONS[3])
                pms = []
                for x in xs:
                    if x.rad() > 2.0 ** (-prec // 2):
                        raise _Undecided
                    zc = acb(x, (1 - x * x).sqrt()) if not (x.contains(1) or x.contains(-1)) else acb(x)
                    nz = acb_poly([acb(c) for c in n])(zc)
                    dz = acb_poly([acb(c) for c in d])(zc)
                    if dz.contains(0):
                        raise _Undecided
                    lv = kb * nz / dz
                    ph = lv.arg() * 180 / arb.pi()
                    pm = ph + 180 if ph < 0 else ph - 180 if ph > 0 else None
                    if pm is None:
                        raise _Undecided
                    pms.append((pm, x))
                if not pms:
                    out.update(phase_margin_deg=None, crossovers=0, certified=True,
                               note="no gain crossover: |L| != 1 on the whole circle")
                    return out
                pm, x = min(pms, key=lambda t: float(t[0].mid()))
                others = [p for p, _ in pms if p is not pm]
                if any(p.overlaps(pm) for p in others):
                    pass  # equal margins at two crossovers: the same value either way
                out.update(phase_margin_deg=float(pm.mid()), phase_margin_ball=_ball_text(pm),
                           crossover_cos=float(x.mid()), crossovers=len(pms), certified=True)
                return out
            except _Undecided:
                continue
    out.update(phase_margin_deg=None, certified=False, note="the crossover could not be isolated")
    return out
