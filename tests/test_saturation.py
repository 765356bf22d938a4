"""Velocity loop with actuator saturation and transport delay (Sec. 2.6, Eq. 12, Eq. 14).

Paper, Sec. 2.6: "To prevent integral windup due to actuator saturation, the following
conditional integration (CI) algorithm is used."  and Eq. 12: "Gv(s) = 6e^-0.15s/(0.85s + 1)".
"""

import json

import pytest

from windrower_verify.analysis import saturation


@pytest.fixture(scope="module")
def res(params):
    return saturation.analyze_velocity_saturation(params)


def test_circle_criterion_regional_not_global(res):
    for d in ("none", "exact"):
        c = res["circle"][d]
        assert c["linear_loop_stable"] and c["certified"]
        assert c["every_eps_above_zero"] and c["min_real_1_plus_H"] > 0
        # the PID integrator keeps a pole at z = 1 at gain 0: sector [0, 1] is never certified
        assert c["sector_0_1_certified"] is False
        assert c["gain_zero_spectral_radius"] == pytest.approx(1.0, abs=1e-6)
    assert any("[0, 1]" in s for s in res["not_proved"])
    assert "Conditional integration" in res["anti_windup"]


def test_circle_criterion_fails_when_the_loop_is_unstable(params):
    c = saturation.circle_criterion(params.with_overrides({"velocity.kp": 0.35}), "exact")
    assert c["certified"] is False and c["linear_loop_stable"] is False and c["eps_min"] > 0


def test_delay_margin_and_eigen_cross_check(params, res):
    dm = res["delay_margin"]
    total = dm["largest_total_delay_s"]
    assert total > dm["delay_s"] * (1 + params.velocity.delay_rel_uncertainty)
    assert dm["delay_range_within_margin"]
    # python-control stability_margins agrees with the grid of all crossovers
    assert dm["without_delay"]["delay_margin_s"] == pytest.approx(total, rel=1e-6)
    # the 0.15 s delay is 3 whole samples: the remaining margin is the total minus it
    assert dm["remaining_margin_s"] == pytest.approx(total - dm["delay_s"], abs=1e-6)
    ec = dm["eigen_check"]
    assert ec["agrees_within_one_sample"]
    assert abs(ec["critical_delay_s"] - total) < params.velocity.sample_time


def test_deterministic(params, res):
    again = saturation.analyze_velocity_saturation(params)
    assert json.dumps(again, sort_keys=True) == json.dumps(res, sort_keys=True)


def test_circle_frequency_condition_is_certified_and_can_fail(params):
    """Issue 22: min Re(1 + H) > 0 proved as positivity of a polynomial in cos(wT) (root
    isolation), agreeing with the frequency grid; at Kp = 0.5 (outside the stable interval
    0 < Kp < 0.3334, Sec. 2.6 design) Re(1 + H) < 0 somewhere and the certificate fails."""
    from windrower_verify.analysis import saturation as sat
    for delay in ("none", "exact"):
        c = sat.circle_criterion(params, delay)
        assert c["certified"] and c["checked_numerically"] and c["min_real_1_plus_H"] > 0
        assert c["certificate_method"].startswith("certified: R1(x)")
        bad = params.with_overrides({"velocity.kp": 0.5})
        assert not sat.certify_frequency_condition(bad, delay, 0.0)["certified"]
        cb = sat.circle_criterion(bad, delay)
        assert not cb["certified"]


def test_saturation_lists_only_certified_items_as_proved(params):
    from windrower_verify.analysis import saturation as sat
    s = sat.analyze_velocity_saturation(params, eigen_check=False)
    assert s["proved"] and all("circle criterion, certified: R1(x)" in t for t in s["proved"])
    assert any("delay margin" in t for t in s["checked_numerically"])
    assert not any("delay margin" in t for t in s["proved"])
