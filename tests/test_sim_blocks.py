"""Controller blocks of the reference implementation against hand-computed steps."""

import numpy as np
import pytest

from windrower_verify.config import default_params
from windrower_verify.sim import current_pi, deadzone, switching, velocity_pid
from windrower_verify.sim import layout as L


@pytest.fixture()
def p():
    return L.param_row(default_params())


# --------------------------------------------------------------------------- current PI

def test_current_pi_hand_steps(p):
    s = np.zeros(current_pi.N_STATE)
    # Kpi = 9.4, zero = -0.276: u[k] = u[k-1] + 9.4 (e[k] + 0.276 e[k-1])
    ua, ub = current_pi.current_pi_step(s, p, 0.5, 0.0, 0.0)
    assert (ua, ub) == (pytest.approx(4.7), 0.0)
    ua, ub = current_pi.current_pi_step(s, p, 0.5, 0.2, 0.0)
    assert ua == pytest.approx(4.7 + 9.4 * (0.3 + 0.276 * 0.5))
    assert ub == 0.0


def test_circuit_switch_at_zero_and_sign_change(p):
    assert current_pi.circuit_of(0.0) == 0
    assert current_pi.circuit_of(1e-12) == 1
    assert current_pi.circuit_of(-1e-12) == -1
    s = np.zeros(current_pi.N_STATE)
    current_pi.current_pi_step(s, p, 0.5, 0.0, 0.0)
    current_pi.current_pi_step(s, p, 0.5, 0.1, 0.0)
    # zero reference: neither driver, state reset
    assert current_pi.current_pi_step(s, p, 0.0, 0.4, 0.0) == (0.0, 0.0)
    assert s[current_pi.S_U] == 0.0 and s[current_pi.S_CIRCUIT] == 0.0
    # negative reference: solenoid B from a fresh state, error on B's return line
    ua, ub = current_pi.current_pi_step(s, p, -0.4, 0.3, 0.1)
    assert ua == 0.0 and ub == pytest.approx(9.4 * (0.4 - 0.1))
    # direct A -> B change also resets
    s2 = np.zeros(current_pi.N_STATE)
    current_pi.current_pi_step(s2, p, 0.8, 0.0, 0.0)
    ua, ub = current_pi.current_pi_step(s2, p, -0.2, 0.0, 0.0)
    assert ua == 0.0 and ub == pytest.approx(9.4 * 0.2)


def test_current_pi_duty_limits(p):
    s = np.zeros(current_pi.N_STATE)
    ua, _ = current_pi.current_pi_step(s, p, 10.0, 0.0, 0.0)
    assert ua == p[L.UMAX_I]
    s = np.zeros(current_pi.N_STATE)
    current_pi.current_pi_step(s, p, 0.1, 0.0, 0.0)
    ua, _ = current_pi.current_pi_step(s, p, 0.1, 2.0, 0.0)     # measured far above: duty floor 0
    assert ua == 0.0


def test_dither_and_pwm(p):
    amp = p[L.DITHER_U]
    f = p[L.DITHER_F]
    assert current_pi.dither(0.0, amp, f) == amp
    assert current_pi.dither(0.6 / f, amp, f) == -amp
    assert current_pi.dither(0.3, 0.0, f) == 0.0
    assert current_pi.pwm_output(5.0, False, 0.0, p) == 0.0            # driver off: no dither
    assert current_pi.pwm_output(5.0, True, 0.0, p) == pytest.approx(5.0 + amp)
    assert current_pi.pwm_output(0.0, True, 0.6 / f, p) == 0.0         # never below the floor


def test_electrical_step_reaches_steady_state(p):
    x = np.zeros(3)
    for _ in range(2000):      # 1 s >> the 2 ms solenoid and the 15 ms filter pole
        current_pi.electrical_step(x, 10.0, p)
    # plant_gain 0.05 A per unit, Gf has unit DC gain
    assert x[0] == pytest.approx(0.5, rel=1e-9)
    assert current_pi.measured_current(x, p) == pytest.approx(0.5, rel=1e-6)


def test_current_controller_object_batches():
    rows = np.stack([L.param_row(default_params()), L.param_row(default_params().with_overrides({"current.kpi": 5.0}))])
    c = current_pi.CurrentController(rows)
    ua, ub = c.step(0.5, 0.0, 0.0)
    assert ua == pytest.approx([4.7, 2.5]) and np.all(ub == 0)
    assert c.state.shape == (2, current_pi.N_STATE)


# --------------------------------------------------------------------------- switching

def test_branch_selection_at_each_threshold(p):
    d1 = p[L.DELTA1]
    sel = switching.select_branch
    assert sel(5.0, d1, d1, True) == 2                  # exactly at delta1: the fine branch
    assert sel(5.0, -d1, d1, True) == 2
    assert sel(5.0, d1 + 1e-9, d1, True) == 1
    assert sel(5.0, -d1 - 1e-9, d1, True) == 1
    assert sel(-5.0, d1, d1, True) == 3
    assert sel(-5.0, d1 + 1e-9, d1, True) == 1
    assert sel(0.0, 10.0, d1, True) == 4                # r == 0 wins over a large error
    assert sel(0.0, 0.0, d1, True) == 4
    assert sel(1e-12, 0.0, d1, True) == 2
    assert sel(-1e-12, 0.0, d1, True) == 3
    assert sel(0.0, 0.0, d1, False) == 1                # switching disabled: branch 1 only
    assert sel(5.0, 0.1, d1, False) == 1


def test_lag_step_hand(p):
    s = np.zeros(2)
    assert switching.lag_step(s, 0, 35.1, 0.6, 0.8, 1.0) == pytest.approx(35.1)
    assert switching.lag_step(s, 0, 35.1, 0.6, 0.8, 1.0) == pytest.approx(0.8 * 35.1 + 35.1 * 0.4)


def test_cylinder_controller_bank_and_inversion(p):
    s = np.zeros(switching.N_STATE)
    i_ref, n, uc = switching.cylinder_controller_step(s, p, 10.0, 0.0)     # e = 10 > delta1
    assert n == 1 and uc == pytest.approx(p[L.KCP1] * 10.0)
    assert i_ref == pytest.approx(deadzone.eq6_row(uc, p))
    # every compensator of the bank ran on the same error
    assert s[2] == pytest.approx(p[L.KCP2] * 10.0) and s[6] == pytest.approx(p[L.KCP4] * 10.0)
    i_ref, n, uc = switching.cylinder_controller_step(s, p, 10.0, 9.0)     # e = 1: branch 2
    assert n == 2
    assert uc == pytest.approx(p[L.PC2] * p[L.KCP2] * 10.0 + p[L.KCP2] * (1.0 - p[L.ZC2] * 10.0))
    assert i_ref == pytest.approx(deadzone.eq7a_row(uc, p))
    i_ref, n, _ = switching.cylinder_controller_step(s, p, 0.0, 0.5)
    assert n == 4 and s[switching.S_BRANCH] == 4.0


# --------------------------------------------------------------------------- velocity PID

def test_velocity_pid_hand_steps(p):
    s = np.zeros(velocity_pid.N_STATE)
    # Kp 0.15, Ts 0.05, tau_i 1, tau_d 0.4
    u = velocity_pid.velocity_pid_step(s, p, 10.0, 0.0)
    assert u == pytest.approx(1.5 + 0.15 * 0.05 / 2 * 10.0)             # no derivative kick on the first sample
    u = velocity_pid.velocity_pid_step(s, p, 10.0, 1.0)
    ui = 0.0375 + 0.00375 * (9.0 + 10.0)
    assert s[velocity_pid.S_UI] == pytest.approx(ui)
    assert u == pytest.approx(0.15 * 9.0 + ui - 0.15 * 0.4 / 0.05 * 1.0)  # tachometric: on y only
    # a setpoint change alone does not move the derivative term
    s2 = s.copy()
    u_r = velocity_pid.velocity_pid_step(s2, p, 20.0, 1.0)
    assert u_r == pytest.approx(0.15 * 19.0 + ui + 0.00375 * (19.0 + 9.0))


def _saturated_state(p, ui, un, us):
    s = np.zeros(velocity_pid.N_STATE)
    s[velocity_pid.S_UI], s[velocity_pid.S_UN], s[velocity_pid.S_US] = ui, un, us
    s[velocity_pid.S_STARTED] = 1.0
    s[velocity_pid.S_Y] = 0.0
    s[velocity_pid.S_E] = 0.5
    return s


def test_conditional_integration_on(p):
    umax, uimax = p[L.U_MAX], p[L.UI_MAX]
    s = _saturated_state(p, uimax + 0.5, umax + 1.0, umax)
    u = velocity_pid.velocity_pid_step(s, p, 2.0, 0.0)        # ev = 2 pushes further up: e = 0
    assert s[velocity_pid.S_E] == 0.0
    assert s[velocity_pid.S_UI] == pytest.approx(uimax + 0.5 + 0.00375 * (0.0 + 0.5))
    assert u == pytest.approx(min(s[velocity_pid.S_UN], umax))
    assert s[velocity_pid.S_UN] == pytest.approx(s[velocity_pid.S_UI])    # up = Kp e = 0 too (as printed)


def test_conditional_integration_off_cases(p):
    umax, uimax = p[L.U_MAX], p[L.UI_MAX]
    cases = [
        (uimax + 0.5, umax + 1.0, umax, -2.0),     # error pulls back from saturation
        (uimax - 0.5, umax + 1.0, umax, 2.0),      # integral within its limits
        (uimax + 0.5, umax - 1.0, umax - 1.0, 2.0),  # not saturated: un == us
    ]
    for ui, un, us, ev in cases:
        s = _saturated_state(p, ui, un, us)
        velocity_pid.velocity_pid_step(s, p, ev, 0.0)
        assert s[velocity_pid.S_E] == ev
    # CI disabled: the same saturated state integrates
    q = p.copy()
    q[L.CI_ON] = 0.0
    s = _saturated_state(q, uimax + 0.5, umax + 1.0, umax)
    velocity_pid.velocity_pid_step(s, q, 2.0, 0.0)
    assert s[velocity_pid.S_E] == 2.0


def test_ci_condition_uses_ubar_not_zero(p):
    q = p.copy()
    q[L.U_MIN], q[L.U_MAX] = 1.0, 5.0        # ubar = 3
    q[L.UI_MIN], q[L.UI_MAX] = 1.0, 5.0
    # un = 0.5 < umin: saturated low, ui below its limit, ev < 0 with un - ubar < 0: active
    assert velocity_pid.ci_active(0.5, 1.0, 0.8, -1.0, q)
    # the same with ev > 0 (pulling back up): inactive, although un > 0 would say otherwise for ubar = 0
    assert not velocity_pid.ci_active(0.5, 1.0, 0.8, 1.0, q)


def test_output_saturation(p):
    s = np.zeros(velocity_pid.N_STATE)
    assert velocity_pid.velocity_pid_step(s, p, 1000.0, 0.0) == p[L.U_MAX]
    s = np.zeros(velocity_pid.N_STATE)
    assert velocity_pid.velocity_pid_step(s, p, -1000.0, 0.0) == p[L.U_MIN]


def test_pid_object_batch(p):
    pid = velocity_pid.VelocityPID(np.stack([p, p]))
    out = pid.step([10.0, 0.0], 0.0)
    assert out[0] == pytest.approx(1.5375) and out[1] == 0.0
