"""Loop models: python-control objects, discretisation, delay handling, cross-checks."""

import control as ct
import numpy as np

from windrower_verify import catalogue
import pytest

from windrower_verify.models import loops, plants

from test_exact_range import same_roots
import textbook


def test_zoh_first_order_matches_closed_form(params):
    # ZOH of Kc*500/(s+500) (Eq. 1, Sec. 2.3) at 10 ms (100 Hz, Sec. 2.1): Kc (1 - e^-5)/(z - e^-5)
    # (tests/textbook.py, [FPW] Ch. 4); Kc = current.plant_gain
    g = plants.zoh(plants.solenoid(params), 0.01)
    ref_num, ref_den = textbook.zoh_first_order(params.current.plant_gain, params.current.solenoid_pole, 0.01)
    num, den = ct.tfdata(g)
    assert np.allclose(np.squeeze(den), ref_den, atol=1e-12)
    assert np.allclose(np.atleast_1d(np.squeeze(num))[-1], ref_num[-1], atol=1e-12)


def test_integrator_zoh(params):
    # ZOH of ka1/s (Eq. 9) at 50 ms (20 Hz, Sec. 2.4): ka1 T/(z - 1) (tests/textbook.py, [FPW] Ch. 4)
    g = plants.zoh(plants.cylinder_plant(params, "A"), 0.05)
    ref_num, ref_den = textbook.zoh_integrator(params.cylinder.plant.ka1, 0.05)
    num, den = ct.tfdata(g)
    assert np.allclose(np.squeeze(den), ref_den) and np.isclose(np.atleast_1d(np.squeeze(num))[-1], ref_num[-1])


def test_double_integrator_zoh():
    # ZOH of 1/s^2 at T: T^2 (z + 1)/(2 (z - 1)^2) (tests/textbook.py, [FPW] Ch. 4)
    T = 0.05
    num, den = ct.tfdata(plants.zoh(ct.tf([1], [1, 0, 0]), T))
    ref_num, ref_den = textbook.zoh_double_integrator(T)
    assert np.allclose(np.squeeze(den), ref_den, atol=1e-12)
    assert np.allclose(np.trim_zeros(np.atleast_1d(np.squeeze(num)), "f"), ref_num, atol=1e-12)


def test_closed_loop_poles_equal_feedback_poles(params):
    """The hand-closed state-space loop and python-control's feedback(K L, 1) agree."""
    models = [loops.current_loop(params), loops.current_loop(params, with_filter=True),
              loops.velocity_loop(params), loops.velocity_loop(params, delay="exact")]
    models += [loops.cylinder_loop(params, b, s) for b in range(1, 5) for s in catalogue.BRANCH_REGIONS[b]]
    for m in models:
        assert same_roots(m.poles(), m.char_poles(), 1e-7), m.name


def test_closed_loop_unit_dc_gain(params):
    # every loop has an integrator: zero steady-state error to a step
    for m in (loops.current_loop(params), loops.cylinder_loop(params, 1, "A"), loops.velocity_loop(params)):
        assert np.isclose(ct.dcgain(m.closed_loop()), 1.0, atol=1e-9), m.name


def test_tachometric_derivative_not_in_reference_path(params):
    """Sec. 2.6: the derivative acts on the measured output only, so the closed loop from
    the reference has one zero fewer than with the derivative on the error."""
    m = loops.velocity_loop(params)
    ctrl, deriv = loops.pid_units(params)
    k = params.velocity.kp
    on_error = ct.feedback(k * ct.parallel(ctrl, deriv) * m.plant, 1)
    # discretely the derivative's memory adds a zero at z = 0 in both; the finite zeros
    # away from the origin are one fewer with the derivative on the measurement
    z_tach = [z for z in ct.tf(m.closed_loop()).minreal().zeros() if abs(z) > 1e-9]
    z_err = [z for z in ct.tf(on_error).minreal().zeros() if abs(z) > 1e-9]
    assert len(z_tach) == 1 and len(z_err) == 2
    assert same_roots(m.poles(), on_error.poles(), 1e-9)


def test_whole_sample_delay_equals_shift(params):
    g = plants.velocity_plant(params)
    exact = plants.zoh_with_delay(g, 0.05, 0.15)
    shifted = plants.zoh(g, 0.05) * plants.shift(3, 0.05)
    w = np.linspace(0.1, 60, 50)
    z = np.exp(1j * w * 0.05)
    assert np.allclose(exact(z), shifted(z), atol=1e-12)


@pytest.mark.parametrize("delay", [0.12, 0.17, 0.151, 0.03])
def test_fractional_delay_matches_fine_simulation(params, delay):
    """Modified z-transform vs. a fine-step simulation of the delayed continuous plant."""
    T = 0.05
    g = plants.velocity_plant(params)
    gd = plants.zoh_with_delay(g, T, delay)
    rng = np.random.default_rng(1)
    u = rng.normal(size=60)
    yd = ct.forced_response(gd, T=np.arange(60) * T, U=u).outputs
    # continuous: y' = (-y + 6 u(t - delay))/0.85, u held over each period
    n_sub = 2000
    h = T / n_sub
    y, out = 0.0, []
    for k in range(60):
        out.append(y)
        for j in range(n_sub):
            t = k * T + j * h + h / 2 - delay
            idx = int(np.floor(t / T + 1e-12))
            uu = u[idx] if idx >= 0 else 0.0
            y += h * (-y + 6.0 * uu) / 0.85
    assert np.allclose(yd, out, atol=2e-3 * np.max(np.abs(out)))


def test_fractional_delay_continuous_in_delay(params):
    g = plants.velocity_plant(params)
    z = np.exp(1j * np.linspace(0.1, 60, 20) * 0.05)
    a = plants.zoh_with_delay(g, 0.05, 0.15 - 1e-7)(z)
    b = plants.zoh_with_delay(g, 0.05, 0.15)(z)
    assert np.allclose(a, b, atol=1e-5)
