"""The spec limits, written once (windrower_verify.specs), and the analyses that judge by them."""

import pytest

from windrower_verify import specs
from windrower_verify.sim import scenarios


def test_settling_and_damping_limits():
    # a 0.1 s settling spec (Sec. 2.4's current loop) with a 10 % tolerance: 0.11 s
    assert specs.settling_limit(0.1, 0.1) == pytest.approx(0.11, rel=1e-15)
    assert specs.settling_limit(0.1, 0.0) == 0.1
    # a damping spec of 0.707 with a 0.01 tolerance: met down to 0.697
    assert specs.damping_limit(0.707, 0.01) == pytest.approx(0.697, rel=1e-15)


def test_velocity_steady_state_limit_is_the_larger_reading(params):
    """Sec. 3.3's 'zero' steady-state error: the spec, or one position-resolution step of the
    cylinder as a speed, as a fraction of the setpoint -- whichever is larger."""
    v = float(scenarios.VELOCITY_SCHEDULE[0][1])
    step = float(params.sim.vehicle.speed_per_mm * params.sim.cylinder.position_resolution)
    lim = specs.velocity_steady_state_limit(params, v)
    assert lim == max(float(params.specs.velocity_steady_state_error), step / v)
    assert specs.velocity_steady_state_limit(params, -v) == lim     # the magnitude of the setpoint
    tight = params.with_overrides({"specs.velocity_steady_state_error": 10 * step / v})
    assert specs.velocity_steady_state_limit(tight, v) == pytest.approx(10 * step / v, rel=1e-15)


def test_the_results_judge_by_the_one_limit(shipped_results, params):
    """The validation of the reference cascade and the Monte-Carlo campaign report the limit of
    :func:`windrower_verify.specs.velocity_steady_state_limit` (the document rounds to 12 digits)."""
    vel = shipped_results["cascade"]["velocity_step"]
    lim = specs.velocity_steady_state_limit(params, vel["to"])
    assert vel["steady_state_limit"] == pytest.approx(lim, rel=1e-11)
    assert shipped_results["robustness"]["specs"]["steady_state_error"]["limit"] == pytest.approx(lim, rel=1e-11)
