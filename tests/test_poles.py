"""Damping, settling and margins: cross-checks of the metric machinery."""

import math

import control as ct
import numpy as np
import pytest

from windrower_verify.analysis import exact_range as er
from windrower_verify.analysis import poles as pa
from windrower_verify.analysis.rootlocus import model_for

import textbook


def test_damping_from_known_continuous_pole():
    # s = -3 + 4j at T = 0.05 -> z = e^{sT}; zeta = 3/5, wn = 5 (|s| = 5, cos(angle) = 3/5;
    # Franklin-Powell-Emami-Naeini Sec. 3.3); the 5 % envelope e^{-zeta wn t} = 0.05 at ln(20)/3
    s = complex(-3, 4)
    z = np.exp(s * 0.05)
    assert math.isclose(pa.damping_ratio(z, 0.05), 0.6, rel_tol=1e-12)
    assert math.isclose(pa.natural_frequency(z, 0.05), 5.0, rel_tol=1e-12)
    assert math.isclose(pa.envelope_settling(z, 0.05), math.log(20) / 3, rel_tol=1e-12)


def test_step_metrics_of_known_second_order():
    # discretised wn = 5, zeta = 0.5 (ZOH keeps the poles exact: z = e^{sT}): overshoot ~16.3 %,
    # exp(-pi zeta/sqrt(1 - zeta^2)) (tests/textbook.py, [FPE] Sec. 3.3)
    wn, zeta, T = 5.0, 0.5, 0.001
    sysd = ct.c2d(ct.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2]), T, method="zoh")
    m = pa.step_metrics(sysd, 5.0)
    assert abs(m.overshoot - textbook.second_order_overshoot(zeta)) < 2e-3
    assert abs(m.steady_state_error) < 1e-9


@pytest.mark.parametrize("name", ["current", "current.with_filter", "cylinder.branch1.A", "cylinder.branch1.B",
                                  "cylinder.branch2.A", "velocity", "velocity.with_delay"])
def test_gain_margin_equals_bound_over_gain(params, name):
    """For loops stable on (0, Kmax), GM = Kmax/K (the exact interval and the frequency response agree)."""
    m = model_for(params, name)
    gi = er.gain_interval(params, name)
    gm = pa.margins(m).gain_margin
    assert math.isclose(gm, gi.upper / m.gain, rel_tol=1e-6), (gm, gi.upper / m.gain)


@pytest.mark.parametrize("name", ["current.with_filter", "velocity.with_delay"])
def test_margins_match_python_control_where_it_finds_them(params, name):
    m = model_for(params, name)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(m.open_loop(m.gain))
    mine = pa.margins(m)
    assert math.isclose(mine.gain_margin, gm, rel_tol=1e-6)
    assert math.isclose(mine.phase_margin_deg, pm, rel_tol=1e-6)
    assert math.isclose(mine.wgc, wgc, rel_tol=1e-6)


def test_phase_margin_matches_python_control_everywhere(params):
    for name in ["current", "cylinder.branch1.A", "velocity"]:
        m = model_for(params, name)
        _, pm, _, _, wgc, _ = ct.stability_margins(m.open_loop(m.gain))
        mine = pa.margins(m)
        assert math.isclose(mine.phase_margin_deg, pm, rel_tol=1e-6), name


def test_damping_matches_pole_in_results(params):
    from windrower_verify.results import loop_object
    o = loop_object(params, "cylinder.branch1.A")
    re, im = o["dominant_pole"]
    assert math.isclose(o["damping_ratio"], pa.damping_ratio(complex(re, im), 0.05), rel_tol=1e-9)


def test_step_settling_close_to_envelope(params):
    """The two settling estimates (poles vs simulated step) agree within one sample plus 15 %."""
    for name in ["current", "cylinder.branch1.A"]:
        a = pa.analyze_poles(model_for(params, name))
        assert abs(a.step.settling_time_5pct - a.settling_time_5pct) <= 0.15 * a.settling_time_5pct + model_for(params, name).dt
