"""Stability gain intervals (exact_range.py) against independent numerics, and textbook systems.

The independent check is python-control's loop model (models/, a separate derivation):
numpy roots of c(z, K) = den_L(z) + K num_L(z) on a dense K grid and bisection on the
spectral radius.
"""

import math

import control as ct
import numpy as np
import pytest
import sympy as sp

from windrower_verify.analysis import exact_range as er
from windrower_verify.analysis.rootlocus import model_for

import textbook


def same_roots(a, b, atol):
    """Multisets of roots equal within atol (greedy nearest matching)."""
    a, b = list(np.asarray(a, complex)), list(np.asarray(b, complex))
    if len(a) != len(b):
        return False
    for x in a:
        j = int(np.argmin([abs(x - y) for y in b]))
        if abs(x - b[j]) > atol:
            return False
        b.pop(j)
    return True


LOOPS = ["current", "current.with_filter", "cylinder.branch1.A", "cylinder.branch1.B", "cylinder.branch2.A",
         "cylinder.branch3.B", "cylinder.branch4.A", "velocity", "velocity.with_delay"]


# --------------------------------------------------------------------------- independent numerics

def _numeric_char(params, name):
    """(den, num) of 1 + K L(z) from the python-control model, descending floats."""
    L = ct.tf(model_for(params, name).open_loop(1.0))
    return np.asarray(L.num[0][0], float), np.asarray(L.den[0][0], float)


def _rho_fn(params, name):
    num, den = _numeric_char(params, name)

    def rho(k):
        c = np.polyadd(den, k * num)
        return float(np.max(np.abs(np.roots(c))))
    return rho


def _bisect_boundary(rho, a, b, steps=60):
    """A gain in [a, b] where rho(k) - 1 changes sign (rho(a) < 1 <= rho(b) or reverse)."""
    sa = rho(a) < 1
    for _ in range(steps):
        m = 0.5 * (a + b)
        if (rho(m) < 1) == sa:
            a = m
        else:
            b = m
    return 0.5 * (a + b)


def check_against_scan(params, name, gi, n=401):
    """Scan K on a grid around the interval: the grid's stable run through the configured
    gain must be the reported interval, its ends (by bisection) the reported bounds."""
    rho = _rho_fn(params, name)
    k0 = float(params.get_path(gi.gain_key))
    pts = [b.value for b in gi.boundaries] + [k0]
    span = 2.5 * max(abs(x) for x in pts) + 1e-3
    ks = np.linspace(-span, span, n)
    stable = np.array([rho(k) < 1 for k in ks])
    if gi.empty:
        assert gi.unstable_at_every_gain and not gi.stable_intervals
        # the grid may graze the circle within rounding: demand a clear margin
        assert all(rho(k) > 1 - 1e-9 for k in ks), name
        assert not any(gi.contains(k) for k in ks)
        return
    inside = np.array([gi.contains(k) for k in ks])
    near = lambda k: any(abs(k - b) <= 1e-6 * max(1.0, abs(b)) + 2 * span / n for b in pts)  # noqa: E731
    in_any = lambda k: any((lo is None or lo < k) and (hi is None or k < hi)  # noqa: E731
                           for lo, hi in gi.stable_intervals)
    for k, s, i in zip(ks, stable, inside):
        if near(k):
            continue
        assert s == in_any(k), (name, k, s)
        if i:
            assert s, (name, k)
    for b, inward in ((gi.lower, +1), (gi.upper, -1)):
        if b is None:
            continue
        eps = 1e-6 * max(1.0, abs(b))
        if b == 0:
            assert rho(inward * eps) < 1, (name, b)
            continue
        assert rho(b + inward * eps) < 1, (name, b)
        if rho(b - inward * eps) > 1:
            kb = _bisect_boundary(rho, b + inward * eps, b - inward * eps)
            assert math.isclose(kb, b, rel_tol=1e-8, abs_tol=1e-12), (name, kb, b)


# --------------------------------------------------------------------------- the shipped design

@pytest.mark.parametrize("name", LOOPS)
def test_bound_is_a_numeric_sign_change(params, name):
    """Largest pole magnitude < 1 just inside each bound and > 1 just outside."""
    gi = er.gain_interval(params, name)
    m = model_for(params, name)
    rho = lambda k: np.max(np.abs(m.char_poles(k)))  # noqa: E731
    assert gi.contains(m.gain) and rho(m.gain) < 1
    for b, inward in ((gi.lower, +1), (gi.upper, -1)):
        if b is None:
            continue
        eps = 1e-6 * max(1.0, abs(b))
        if b == 0:
            # at K = 0 the integrator pole sits on z = 1; just below it leaves the circle
            assert rho(eps) < 1 and rho(-eps) > 1
        else:
            assert rho(b + inward * eps) < 1 < rho(b - inward * eps), (name, b)
    check_against_scan(params, name, gi)


@pytest.mark.parametrize("name", LOOPS)
def test_exact_char_poly_matches_python_control(params, name):
    """The sympy-derived characteristic polynomial has the python-control model's roots."""
    cp = er.char_for(params, name)
    m = model_for(params, name)
    k = m.gain
    coeffs = [complex(sp.N(c, 30)) for c in sp.Poly(cp.expr().subs(er.K, sp.Float(k, 30)), er.z).all_coeffs()]
    roots = np.roots(coeffs)
    pc = m.char_poles(k)
    assert same_roots(roots, pc, 1e-6), name


def test_shipped_numbers_and_methods(params):
    cur = er.gain_interval(params, "current")
    assert cur.lower == 0 and cur.lower_exact == "0" and cur.methods == ("exact-rational", "exact-closed-form")
    assert cur.upper_exact == "10000/(181*tanh(5/2))"
    assert math.isclose(cur.upper, float(sp.N(sp.sympify(cur.upper_exact), 30)), rel_tol=1e-15)
    assert math.isclose(cur.upper, 55.998, rel_tol=1e-4)
    cyl = er.gain_interval(params, "cylinder.branch1.A")
    assert cyl.methods == ("exact-rational", "exact-rational") and cyl.upper_exact == "4500000/5569"
    fil = er.gain_interval(params, "current.with_filter")
    assert fil.methods[1] == "certified-interval" and math.isclose(fil.upper, 44.151, rel_tol=1e-4)
    # the certified text is an enclosure of the bound
    lo, hi = _ball_ends(fil.upper_exact)
    assert lo <= fil.upper <= hi and hi - lo < 1e-20
    vel = er.gain_interval(params, "velocity")
    assert vel.upper_exact == "1/(102*tanh(1/34))"
    for gi in (cur, cyl, fil, vel):
        assert not gi.empty and not gi.unstable_at_every_gain and not gi.budget_exceeded


def _ball_ends(text):
    mid, rad = text.strip("[]").split("+/-")
    return float(mid) - float(rad), float(mid) + float(rad)


def test_current_bound_closed_form(params):
    # 0 < Kpi < 2 (1 + a) / (0.724 Kc (1 - a)), a = e^-5: the Jury condition c(-1) > 0
    gi = er.gain_interval(params, "current")
    a = np.exp(-5)
    assert np.isclose(gi.upper, 2 * (1 + a) / (0.724 * 0.05 * (1 - a)), rtol=1e-12)
    assert gi.lower == 0


def test_cylinder_bound_closed_form(params):
    # (z-1)(z-0.8) + K g (z-0.6): c(-1) = 3.6 - 1.6 K g > 0  =>  K < 2.25/g, g = KA1 T
    gi = er.gain_interval(params, "cylinder.branch1.A")
    assert np.isclose(gi.upper, 2.25 / (params.cylinder.plant.ka1 * 0.05), rtol=1e-12)
    assert gi.upper_exact == str(sp.Rational(2.25) / (sp.Rational("0.05569") * sp.Rational("0.05")))


# --------------------------------------------------------------------------- the reported failures

def test_full_precision_time_constant_is_fast_and_right(params):
    p = params.with_overrides({"velocity.time_constant": 2.0662404681453306})
    for name in ("velocity", "velocity.with_delay"):
        gi = er.gain_interval(p, name)
        assert gi.contains(p.velocity.kp) and not gi.budget_exceeded
        check_against_scan(p, name, gi)
    assert er.gain_interval(p, "velocity").methods[1] == "exact-closed-form"


@pytest.mark.parametrize("samples", [6.6, 7.4, 10.0, 20.0])
def test_long_fractional_and_whole_delays(params, samples):
    p = params.with_overrides({"velocity.delay": samples * params.velocity.sample_time})
    gi = er.gain_interval(p, "velocity.with_delay")
    assert not gi.budget_exceeded
    check_against_scan(p, "velocity.with_delay", gi)


def test_no_derivative_with_fractional_delay(params):
    """tau_d = 0 makes z a common factor of D and N (the old nroots crashed here)."""
    p = params.with_overrides({"velocity.tau_d": 0.0, "velocity.delay": 0.17})
    for name in ("velocity", "velocity.with_delay"):
        gi = er.gain_interval(p, name)
        assert not gi.empty
        check_against_scan(p, name, gi)


def test_root_isolation_when_acb_roots_gives_up(params):
    """A 14.45-sample delay whose boundary polynomial G defeats acb_poly.roots (simple
    roots, but no convergence): the midpoint polynomial's exact isolation plus certified
    enclosures take over, with nothing left unproved."""
    o = {"current.sample_time": 0.015505939684741498, "sim.fine_step": 0.0038764849211853744,
         "cylinder.sample_time": 0.0775296984237075, "velocity.sample_time": 0.09303563810844899,
         "sim.vehicle.can_delay": 0.09303563810844899, "velocity.kp": 4.0755535644133545,
         "velocity.tau_i": 2.5321761919803247, "velocity.tau_d": 0.6407209367859166,
         "velocity.plant_gain": 4.661948229001264, "velocity.time_constant": 1.2187613975438214,
         "velocity.delay": 1.3444519441380463}
    p = params.with_overrides(o)
    gi = er.gain_interval(p, "velocity.with_delay")
    assert gi.note == "" and not gi.empty and not gi.contains(p.velocity.kp)  # the configured Kp is unstable
    check_against_scan(p, "velocity.with_delay", gi)


def test_unstable_at_every_gain_is_empty(params):
    p = params.with_overrides({"cylinder.branch2.pole": 1.0, "cylinder.branch2.zero": -0.5,
                               "cylinder.branch3.pole": 1.0, "cylinder.branch3.zero": -0.5})
    for name in ("cylinder.branch2.A", "cylinder.branch3.B"):  # the regions each branch drives
        gi = er.gain_interval(p, name)
        assert gi.empty and gi.unstable_at_every_gain and gi.stable_intervals == ()
        assert gi.lower is None and gi.upper is None and gi.methods == (None, None)
        assert not gi.contains(p.cylinder.branch2.kcp) and not gi.contains(0.0) and not gi.contains(-1e3)
        check_against_scan(p, name, gi)
    d = er.gain_interval(p, "cylinder.branch2.A").as_dict()
    assert d["gain_interval_empty"] and d["unstable_at_every_gain"] and d["stable_intervals"] == []
    # a non-empty interval is not flagged
    gi = er.gain_interval(params, "cylinder.branch2.A")
    assert not gi.empty and not gi.unstable_at_every_gain
    assert gi.as_dict()["gain_interval_methods"] == ["exact-rational", "exact-rational"]


# --------------------------------------------------------------------------- random configurations

def _random_overrides(rng, loop):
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


RANDOM_LOOPS = ["current", "current.with_filter", "cylinder.branch1.A", "cylinder.branch3.B", "velocity",
                "velocity.with_delay"]


@pytest.mark.parametrize("name", RANDOM_LOOPS)
def test_random_full_precision_configurations(params, name):
    rng = np.random.default_rng(sum(map(ord, name)))
    for _ in range(3):
        p = params.with_overrides(_random_overrides(rng, name))
        gi = er.gain_interval(p, name)
        assert not gi.budget_exceeded
        assert all(b.method in er.METHODS for b in gi.boundaries)
        check_against_scan(p, name, gi)
        # the independent checker (certcheck, no code shared with this module) accepts its certificate
        from windrower_verify import catalogue, certcheck
        cert = er.interval_certificate(er.entry_char(catalogue.get(name), p), gi, f"stability.{name}")
        if cert is not None:
            verdict, = certcheck.check_document({"certificate": cert})
            assert verdict.ok, (name, verdict.detail)


def test_budget_fallback_is_reported(params):
    """With no time at all the exact forms are skipped and the bounds stay certified."""
    p = params.with_overrides({"velocity.time_constant": 1.2345678901234567})
    er.cache_clear()
    gi = er.gain_interval(p, "velocity", budget_s=0.0)
    assert gi.budget_exceeded and gi.methods[1] == "certified-interval"
    ref = er.gain_interval(p, "velocity")
    assert not ref.budget_exceeded and ref.methods[1] == "exact-closed-form"
    assert math.isclose(gi.upper, ref.upper, rel_tol=1e-15)


# --------------------------------------------------------------------------- textbook systems (interval_of)

def test_textbook_integrator_with_unit_delay():
    # 1 + K/(z(z-1)) : z^2 - z + K, stable for 0 < K < 1 (|a0| < 1)
    gi = er.interval_of([1, -1, 0], [1], 0.5)
    assert gi.lower == 0 and gi.upper == 1.0 and gi.upper_exact == "1"
    assert gi.methods == ("exact-rational", "exact-rational")
    assert gi.boundary_kinds == ("z=1", "complex pair on |z| = 1")


def test_textbook_first_order():
    # z - 0.5 + K: stable for -0.5 < K < 1.5
    gi = er.interval_of([1, -0.5], [1], 0.0)
    assert gi.lower == -0.5 and gi.upper == 1.5
    assert gi.boundary_kinds == ("z=1", "z=-1")


@pytest.mark.parametrize("num, expected", [([1], (-0.5, 0.5)), ([1, 0], (-0.5, 2.5))])
def test_textbook_jury_degree_two(num, expected):
    """z^2 - z + 0.5 + K N(z); Jury ([AW] Sec. 3.2): |a0| < 1, 1 + a1 + a0 > 0, 1 - a1 + a0 > 0.
    N = 1: a0 = 0.5 + K, a1 = -1 -> -0.5 < K < 0.5.  N = z: a1 = K - 1 -> -0.5 < K < 2.5."""
    gi = er.interval_of([1, -1, 0.5], num, 0.0)
    assert (gi.lower, gi.upper) == expected
    # the shared Jury test (tests/textbook.py) agrees just inside and just outside each end
    coeffs = lambda K: np.polyadd([1, -1, 0.5], K * np.array(num, float))[1:]
    for end, inward in ((expected[0], 1), (expected[1], -1)):
        assert textbook.jury_second_order(*coeffs(end + inward * 1e-6))
        assert not textbook.jury_second_order(*coeffs(end - inward * 1e-6))


def test_textbook_ogata_type1():
    """Ogata's ZOH K/(s(s+1)) at T = 1 s ([Oga] Ch. 4, tests/textbook.py): stable for
    0 < K < (1 - e^-1)/(1 - 2 e^-1) = 2.3922."""
    gi = er.interval_of(*textbook.ogata_type1(sp.exp(-1)), 1.0)
    assert gi.lower == 0 and math.isclose(gi.upper, textbook.OGATA_TYPE1_K_MAX, rel_tol=1e-12)
    assert gi.boundary_kinds[0] == "z=1"


def test_textbook_algebraic_bound():
    """z^3 + K (z + 1): Schur-Cohn for a monic cubic, complex pair on the circle where
    1 - a0^2 - a1 + a0 a2 = 0 -> 1 - K^2 - K = 0, K = (sqrt 5 - 1)/2; z = 1 at K = -1/2."""
    gi = er.interval_of([1, 0, 0, 0], [1, 1], 0.0)
    assert gi.lower == -0.5
    assert math.isclose(gi.upper, (math.sqrt(5) - 1) / 2, rel_tol=1e-15)
    assert gi.methods == ("exact-rational", "exact-algebraic")
    assert gi.upper_exact.startswith("root of K**2 + K - 1 = 0 in [")


def test_textbook_triple_pole_gain_margin_8():
    """1/(s+1)^3 has gain margin 8 ([FPE] Sec. 3.6, tests/textbook.py): the continuous Routh
    bound, checked through the machinery at a tiny sample time (Tustin keeps the j-axis crossing)."""
    T = sp.Rational(1, 1000)
    zz = sp.Symbol("zz")
    den = sp.Poly(sp.expand(((2 / T) * (zz - 1) + (zz + 1)) ** 3), zz).all_coeffs()
    num = sp.Poly(sp.expand((zz + 1) ** 3), zz).all_coeffs()
    gi = er.interval_of(den, num, 1.0)
    lo, hi = textbook.TRIPLE_POLE_K_RANGE
    assert math.isclose(gi.upper, hi, rel_tol=1e-12) and math.isclose(gi.lower, lo, rel_tol=1e-12)
    gm, *_ = ct.stability_margins(ct.tf([1], textbook.TRIPLE_POLE_DEN))
    assert np.isclose(gm, hi)


def test_textbook_never_stable_reciprocal_roots():
    """z^2 + K z + 1: the roots' product is 1, so never both inside: empty at every K."""
    gi = er.interval_of([1, 0, 1], [1, 0], 0.0)
    assert gi.empty and gi.unstable_at_every_gain and not gi.contains(0.0)


def test_textbook_common_root_on_the_circle():
    """D and N share z = 1: a root on the circle at every gain."""
    gi = er.interval_of([1, -1.5, 0.5], [1, -1], 0.1)
    assert gi.empty and gi.unstable_at_every_gain


def test_textbook_transcendental_coefficients_are_certified():
    """(z - 1)(z - a) + K (1 - a)(z + 1/4), a = e^-5 (the current loop's shape): z = 1 at
    K = 0, z = -1 at 2 (1 + a) = K (1 - a) 3/4, K = 8/(3 tanh(5/2)) ~ 2.68."""
    a = sp.exp(-5)
    gi = er.interval_of([1, -(1 + a), a], [1 - a, (1 - a) / 4], 0.5)
    assert gi.lower == 0 and math.isclose(gi.upper, 8 / (3 * math.tanh(2.5)), rel_tol=1e-15)
    assert gi.methods == ("exact-rational", "exact-closed-form") and gi.upper_exact == "8/(3*tanh(5/2))"
    # at K = 4 the roots are a real reciprocal pair: no root on the circle, no boundary
    assert [b.kind for b in gi.boundaries] == ["z=1", "z=-1"]


def test_configured_gain_unstable_reports_first_interval_above_zero():
    gi = er.interval_of([1, -1, 0], [1], 3.0)
    assert (gi.lower, gi.upper) == (0.0, 1.0) and not gi.contains(3.0) and not gi.empty


# --------------------------------------------------------------------------- one reading of numbers

def test_delay_fraction_is_the_configured_decimal(params):
    """The delay's fraction is the exact decimal (issue 22): 0.1333333333333333 s at 0.05 s is
    2 + 666666666666666/10^15 samples, and its certified ball holds the bound of the issue's
    independent high-precision audit, 0.36143908476959776244620970736, read at its printed
    precision (+/- half a unit of its 29th decimal: the bound is 0.3614390847695977624462097073620...,
    checked here with mpmath's polyroots at 60 digits when writing the test); the ball's radius is below 1e-25."""
    from windrower_verify.models.plants import delay_split
    from fractions import Fraction
    assert delay_split(0.1333333333333333, 0.05) == (2, Fraction(666666666666666, 10 ** 15))
    assert delay_split(0.15000000004, 0.05) == (3, Fraction(8, 10 ** 10))
    assert delay_split(0.15, 0.05) == (3, 0)
    p = params.with_overrides({"velocity.delay": 0.1333333333333333})
    gi = er.gain_interval(p, "velocity.with_delay")
    import flint
    from flint import arb
    with flint.ctx.workprec(256):
        ball = arb(gi.upper_exact.strip("[]").replace("+/-", "+/-"))
        printed = arb("0.36143908476959776244620970736", arb(10) ** -29 / 2)
        assert ball.overlaps(printed) and ball.contains(arb("0.361439084769597762446209707362"))
        assert ball.rad() < 1e-25
    # a fraction below 1e-9 of a sample is kept, not snapped to 3 whole samples
    p = params.with_overrides({"velocity.delay": 0.15000000004})
    cp = er.char_for(p, "velocity.with_delay")
    assert "3 + 8e-10 samples" in cp.note
    whole = er.gain_interval(params, "velocity.with_delay").upper
    up = er.gain_interval(p, "velocity.with_delay").upper
    assert up != whole and abs(up - whole) < 1e-9   # the 4.4e-10 difference


@pytest.mark.parametrize("over, upper", [
    # issue 22's expected bounds (filters of unit DC gain; tolerance 1e-12 relative)
    ({"current.filter_den": [1.0, 200.0, 10000.0], "current.filter_num": [10000.0]}, 19.05340127401713),
    ({"current.filter_den": [1.0, 500.0], "current.filter_num": [500.0]}, 60.04411847596868),
    # the shipped numerator over the same repeated / shared poles (no published value: the scan decides)
    ({"current.filter_den": [1.0, 200.0, 10000.0]}, None),
    ({"current.filter_den": [1.0, 500.0]}, None),
])
def test_filter_with_repeated_or_shared_poles(params, over, upper):
    """A double filter pole and a filter pole equal to the solenoid pole: the ZOH by the
    certified matrix exponential, cross-checked against python-control's model."""
    p = params.with_overrides(over)
    gi = er.gain_interval(p, "current.with_filter")
    assert not gi.empty and gi.methods[1] == "certified-interval"
    if upper is not None:
        assert gi.upper == pytest.approx(upper, rel=1e-12)
    check_against_scan(p, "current.with_filter", gi)


def test_filter_integrator_and_zero_numerator_are_empty(params):
    """A filter integrator (filter_den = [1, 0]) with the PI's integrator: unstable at every
    gain; a zero numerator: c(z, K) = D(z), which has the PI's root at z = 1."""
    for over in ({"current.filter_den": [1.0, 0.0]}, {"current.filter_num": [0.0]}):
        p = params.with_overrides(over)
        gi = er.gain_interval(p, "current.with_filter")
        assert gi.empty and gi.unstable_at_every_gain, over
        if "current.filter_num" in over:   # no gain path: the PI's z - 1 is a root at every gain
            den = [float(c) for c in sp.Poly(er.current_char(p, with_filter=True).den, er.z).all_coeffs()]
            assert min(abs(np.roots(den) - 1)) < 1e-9
            assert "a root on |z| = 1 at every gain" in gi.note
        else:
            check_against_scan(p, "current.with_filter", gi)


def test_certified_margins_match_python_control(params):
    """Issue 22: gain margin = certified upper bound / K, phase margin at the crossovers isolated
    as roots of K^2|N|^2 - |D|^2 in cos(wT); python-control's stability_margins (frequency
    response) agrees within 1e-9 relative on every loop of the shipped design."""
    from windrower_verify import catalogue
    from windrower_verify.analysis import poles as pa
    for e in catalogue.active(params):
        gi = er.gain_interval(e.params_for(params), e.model_name)
        m = e.loop_model(params)
        c = er.certified_margins(er.entry_char(e, params), gi, float(m.gain))
        nm = pa.margins(m)
        assert c["certified"] and c["crossovers"] >= 1, e.name
        assert c["gain_margin"] == pytest.approx(nm.gain_margin, rel=1e-9), e.name
        assert c["phase_margin_deg"] == pytest.approx(nm.phase_margin_deg, rel=1e-9), e.name
        lo, hi = (float(sp.Rational(x)) for x in c["gain_margin_enclosure"])
        assert lo <= c["gain_margin"] <= hi


def test_certified_margins_without_crossover():
    """|L| < 1 everywhere (K = 0.1 on 1/(z - 0.5) ... |L| <= 0.2): no gain crossover, no phase margin."""
    gi = er.interval_of([1, -0.5], [1], 0.1)
    c = er.certified_margins(er.CharPoly("t", "K", er.z - sp.Rational(1, 2), sp.Integer(1)), gi, 0.1)
    assert c["certified"] and c["crossovers"] == 0 and c["phase_margin_deg"] is None


def test_long_fractional_delay_balls_are_tight(params):
    """Issue 22: a decided but wide enclosure (cancellation at 26.6 samples gave 2e-9 relative)
    is recomputed at a higher precision: every certified bound within 1e-24 relative."""
    import flint
    from flint import arb
    p = params.with_overrides({"velocity.delay": 1.33, "velocity.delay_rel_uncertainty": 0.0})
    gi = er.gain_interval(p, "velocity.with_delay")
    with flint.ctx.workprec(256):
        mid, rad = gi.upper_exact.strip("[]").split("+/-")
        b = arb(mid.strip(), rad.strip())
        assert b.rad() < 1e-24 * abs(b.mid())
    check_against_scan(p, "velocity.with_delay", gi)


# --------------------------------------------------------------------------- polynomial in K (issue 23)

def test_polynomial_gain_textbook_quadratic_in_k():
    """z^2 + K^2/4: roots +-i K/2, stable exactly for |K| < 2, a complex pair on the circle
    at both bounds (exact rationals)."""
    gi = er.interval_of_polynomial([[1, 0, 0], [0, 0, 0], [0, 0, sp.Rational(1, 4)]], 0.5)
    assert (gi.lower, gi.upper) == (-2.0, 2.0) and gi.lower_exact == "-2" and gi.upper_exact == "2"
    assert gi.methods == ("exact-rational", "exact-rational")
    assert gi.boundary_kinds == ("complex pair", "complex pair")


def test_polynomial_gain_textbook_algebraic_bound():
    """z + K^2 - 1/2: the root 1/2 - K^2 leaves through z = -1 at K^2 = 3/2: +-sqrt(3/2),
    exact algebraic (minimal polynomial 2 K^2 - 3)."""
    gi = er.interval_of_polynomial([[1, -0.5], [0, 0], [0, 1]], 0.5)
    assert math.isclose(gi.upper, math.sqrt(1.5), rel_tol=1e-15) and math.isclose(gi.lower, -math.sqrt(1.5),
                                                                                   rel_tol=1e-15)
    assert gi.methods == ("exact-algebraic", "exact-algebraic") and gi.boundary_kinds == ("z=-1", "z=-1")
    assert gi.upper_exact.startswith("root of 2*K**2 - 3 = 0 in [")


@pytest.mark.parametrize("den, num, k0", [([1, -1, 0], [1], 0.5), ([1, -1.5, 0.7], [0, 0.1, 0.05], 0.1),
                                          ([1, 0, 0, 0], [1, 1], 0.0), ([1, 0, 1], [1, 0], 0.0)])
def test_polynomial_gain_agrees_with_the_affine_engine(den, num, k0):
    """Degree 1 in K: the resultant path gives the affine engine's interval (textbook cases
    above, among them an empty one)."""
    a = er.interval_of(den, num, k0)
    b = er.interval_of_polynomial([den, [0] * (len(den) - len(num)) + num], k0)
    assert a.empty == b.empty and a.lower == b.lower and a.upper == b.upper
    assert [x.kind.split(" on ")[0] for x in a.boundaries] == [x.kind for x in b.boundaries] or a.empty


def test_polynomial_gain_fixed_root_on_the_circle_is_empty():
    """(z - 1)(z + K^2/4): z = 1 at every gain; the resultant vanishes identically and no gain
    is stable (as the affine engine says of a root D and N share on the circle)."""
    gi = er.interval_of_polynomial([[1, -1, 0], [0, 0, 0], [0, 0.25, -0.25]], 0.0)
    assert gi.empty and gi.unstable_at_every_gain and not gi.contains(0.0) and "every gain" in gi.note
