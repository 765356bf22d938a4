"""Exact stability intervals (sympy) against independent numerics, and textbook systems."""

import control as ct
import numpy as np
import pytest
import sympy as sp

from windrower_verify.analysis import exact_range as er
from windrower_verify.analysis.rootlocus import model_for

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


@pytest.mark.parametrize("name", LOOPS)
def test_bound_is_a_numeric_sign_change(params, name):
    """Largest pole magnitude < 1 just inside each bound and > 1 just outside."""
    gi = er.gain_interval(params, name)
    m = model_for(params, name)
    rho = lambda k: np.max(np.abs(m.char_poles(k)))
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


def test_current_bound_closed_form(params):
    # 0 < Kpi < 2 (1 + a) / (0.724 Kc (1 - a)), a = e^-5: the Jury condition c(-1) > 0
    gi = er.gain_interval(params, "current")
    a = np.exp(-5)
    assert np.isclose(gi.upper, 2 * (1 + a) / (0.724 * 0.05 * (1 - a)), rtol=1e-12)
    assert gi.lower == 0
    assert np.isclose(float(sp.sympify(gi.upper_exact)), gi.upper, rtol=1e-14)


def test_cylinder_bound_closed_form(params):
    # (z-1)(z-0.8) + K g (z-0.6): c(-1) = 3.6 - 1.6 K g > 0  =>  K < 2.25/g, g = KA1 T
    gi = er.gain_interval(params, "cylinder.branch1.A")
    assert np.isclose(gi.upper, 2.25 / (params.cylinder.plant.ka1 * 0.05), rtol=1e-12)
    assert gi.upper_exact == str(sp.Rational(2.25) / (sp.Rational("0.05569") * sp.Rational("0.05")))


# --- textbook systems with known answers (the machinery apart from the windrower) ---

def _interval_for(den, num, k0):
    cp = er.CharPoly("textbook", "k", sp.expand(den), sp.expand(num))
    return er._interval_cached(cp, k0)


def test_textbook_integrator_with_unit_delay():
    # 1 + K/(z(z-1)) : z^2 - z + K, stable for 0 < K < 1 (|a0| < 1)
    gi = _interval_for(er.z * (er.z - 1), sp.Integer(1), 0.5)
    assert gi.lower == 0 and np.isclose(gi.upper, 1.0) and gi.upper_exact == "1"


def test_textbook_first_order():
    # z - 0.5 + K: stable for -0.5 < K < 1.5
    gi = _interval_for(er.z - sp.Rational(1, 2), sp.Integer(1), 0.0)
    assert np.isclose(gi.lower, -0.5) and np.isclose(gi.upper, 1.5)


def test_textbook_triple_pole_gain_margin_8():
    """1/(s+1)^3 has gain margin 8: the continuous Routh bound, checked through the
    bilinear machinery at a tiny sample time (Tustin keeps the j-axis crossing)."""
    s = sp.symbols("s")
    T = sp.Rational(1, 1000)
    # Tustin s = 2/T (z-1)/(z+1): (s+1)^3 + K = 0  ->  polynomial in z
    den = sp.expand(((2 / T) * (er.z - 1) + (er.z + 1)) ** 3)
    num = sp.expand((er.z + 1) ** 3)
    gi = _interval_for(den, num, 1.0)
    assert np.isclose(gi.upper, 8.0, rtol=1e-9) and np.isclose(gi.lower, -1.0, rtol=1e-9)
    gm, *_ = ct.stability_margins(ct.tf([1], [1, 3, 3, 1]))
    assert np.isclose(gm, 8.0)


def test_hurwitz_matrix_known_cubic():
    # a3 s^3 + a2 s^2 + a1 s + a0: Delta_2 = a2 a1 - a3 a0
    a3, a2, a1, a0 = sp.symbols("a3 a2 a1 a0")
    H = er.hurwitz_matrix([a3, a2, a1, a0])
    assert sp.expand(H[:2, :2].det() - (a2 * a1 - a3 * a0)) == 0
