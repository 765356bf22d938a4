"""Issue 23 (3): describing-function predictions of the mismatched deadzone inversion and of
the velocity PID's anti-windup against the reference implementation (short holds), and
their one-sided validation entries."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from windrower_verify.analysis import limit_cycles as lc
from windrower_verify.validation import OPTIMISTIC, Runs
from windrower_verify import validation as le


def test_describing_functions_textbook_values():
    """Gelb and Vander Velde (1968): a relay of height M has N = 4 M/(pi a); a deadzone of
    half width w is 1 - N_sat(a; w); the dual-input describing function of a saturation with
    the operating point at its centre is the symmetric one (bias 0); the sampled gain of a
    period-two sequence is g(a)/a."""
    assert lc.mismatch_gain(2.0, 0.0, 1.0, sampled=False) == pytest.approx(4 / (2 * math.pi), rel=1e-15)
    assert lc.mismatch_gain(2.0, 1.0, 1.0, sampled=True) == pytest.approx(1.5, rel=1e-15)
    assert lc.mismatch_gain(3.0, 1.0, -1.0, sampled=False) == pytest.approx(1 - lc.saturation_df(3.0, 1.0))
    assert lc.mismatch_gain(0.5, 1.0, -1.0, sampled=False) == 0.0
    b, n = lc.saturation_didf(3.0, 0.0, -1.0, 1.0)
    assert abs(b) < 1e-9 and n == pytest.approx(lc.saturation_df(3.0, 1.0), rel=1e-5)
    b, n = lc.saturation_didf(0.3, 3.6, -4.0, 4.0)           # inside the limits (3.9 < 4): linear, no bias
    assert b == pytest.approx(3.6, abs=1e-9) and n == pytest.approx(1.0, rel=1e-9)
    with pytest.raises(ValueError):
        lc.saturation_didf(1.0, 5.0, -4.0, 4.0)


def test_inversion_shift_moves_the_crack_only_where_set(params):
    """The row fields INV_SHIFT_A/B move Eq. 6's cracking currents (uc = 0+ gives
    i_ap + shift, uc = 0- gives -(i_bp + shift)), keep the saturation values, and are 0 in
    every row param_row builds."""
    from windrower_verify.sim import deadzone
    from windrower_verify.sim import layout as L
    row = L.param_row(params)
    assert row[L.INV_SHIFT_A] == 0.0 and row[L.INV_SHIFT_B] == 0.0
    row[L.INV_SHIFT_A], row[L.INV_SHIFT_B] = 0.03, -0.02
    v = params.cylinder.valve
    assert deadzone.eq6_row(0.0, row) == pytest.approx(v.i_ap + 0.03)
    assert deadzone.eq6_row(-1e-12, row) == pytest.approx(-(v.i_bp - 0.02))
    assert deadzone.eq6_row(v.uc_max, row) == pytest.approx(v.i_ap_max)
    assert deadzone.eq8_row(params.cylinder.delta3, row) == pytest.approx(v.i_ap + 0.03)


@pytest.mark.parametrize("sign,kcp,oscillates", [(1, 35.1, True), (1, 300.0, True), (-1, 35.1, False),
                                                  (-1, 300.0, False)])
def test_inversion_mismatch_against_the_implementation(params, sign, kcp, oscillates):
    """The declared spread of the cracking current (8 % of i_ap = 0.044 A) as a calibration
    error of the inversion, at the shipped Kcp and at 300.  Overestimated, the inversion adds
    a relay step: the implementation chatters in a period-two cycle (10 Hz, the 20 Hz loop's
    Nyquist frequency, the z = -1 crossing of the bound 808) and the sampled balance, exact
    for it, gives its amplitude within 2 %; underestimated, a deadzone: no cycle predicted,
    none measured."""
    p = params.with_overrides({"cylinder.branch1.kcp": kcp})
    shift = sign * le.mismatch_shifts(params)[0]
    pred = lc.inversion_mismatch(le.mismatch_params(p), shift)
    m = le.measured_mismatch_oscillation(p, shift)
    assert pred.exists is oscillates and m["sustained"] is oscillates
    if oscillates:
        assert pred.frequency_hz == pytest.approx(10.0, abs=1e-9)
        assert pred.amplitude == pytest.approx(m["amplitude"], rel=0.02)
        assert abs(pred.frequency_hz - m["frequency_hz"]) <= 0.1
    else:
        assert m["amplitude"] < le.LC_MIN_AMPLITUDE_MM


@pytest.mark.parametrize("kp,oscillates", [(0.15, False), (0.6, False), (1.2, True), (1.5, True)])
def test_velocity_antiwindup_against_the_implementation(params, kp, oscillates):
    """A hold at 21.6 km/h (the velocity output at 0.9 of u_max = 4).  Below the cascade's
    bound of velocity.kp (0.805) no cycle is predicted and none measured; at 1.2 and 1.5 the
    dual-input describing function on the lifted cascade predicts the fundamental of the
    implementation's speed cycle within 10 % and its frequency within 0.15 Hz (harmonic
    balance neglects the harmonics; the FFT bin is 0.1 Hz)."""
    p = params.with_overrides({"velocity.kp": kp})
    pred = lc.velocity_antiwindup(le.aw_params(p), le.aw_speed(p))
    m = le.measured_velocity_oscillation(p)
    assert pred.critical_gain == pytest.approx(0.8054, rel=1e-3)
    assert pred.exists is oscillates and m["sustained"] is oscillates
    if oscillates:
        assert pred.amplitude == pytest.approx(m["fundamental"], rel=0.10)
        assert abs(pred.frequency_hz - m["frequency_hz"]) <= 0.15


def test_entries_fail_when_the_analysis_misses_an_oscillation(params, monkeypatch):
    """One-sided, and not a check that cannot fail: a prediction of no cycle against a
    measured one is optimistic (not agreeing) in both entries."""
    p = params.with_overrides({"velocity.kp": 1.2})
    real_m, real_v = lc.inversion_mismatch, lc.velocity_antiwindup
    monkeypatch.setattr(lc, "inversion_mismatch", lambda *a, **k: replace(real_m(*a, **k), exists=False))
    monkeypatch.setattr(lc, "velocity_antiwindup", lambda *a, **k: replace(real_v(*a, **k), exists=False))
    for e in le.limit_cycle_entries(Runs(p)):
        assert e.finding == OPTIMISTIC and not e.agrees and e.gating, e.id


def test_shipped_entries(params, shipped_results):
    """The shipped design: both entries in the results, gating, agreeing, with the computed
    prediction in their text and the keys the gate blames."""
    by = {e["id"]: e for e in shipped_results["validation"]}
    mis, aw = by["LC-INVERSION-MISMATCH"], by["LC-VELOCITY-AW"]
    pred = lc.inversion_mismatch(le.mismatch_params(params), le.mismatch_shifts(params)[0])
    assert mis["agrees"] and mis["gating"] and f"{pred.amplitude:.4f} mm" in mis["analysis"]
    assert "no limit cycle" in mis["analysis"].split(";")[-1]
    assert aw["agrees"] and aw["gating"] and "no limit cycle" in aw["analysis"]
    assert "velocity.kp" in aw["keys"] and "montecarlo.cracking_current_rel_uncertainty" in mis["keys"]
    assert np.isfinite(le.aw_speed(params)) and le.aw_speed(params) == pytest.approx(21.6)


def test_both_kernels_honour_the_inversion_shift(params):
    """The lanes kernel and the per-run kernel give the same bits with a calibration error set
    (numba inlines the inversion into both: a stale cache of either would ignore the shift and
    show no cycle)."""
    from windrower_verify.sim import cascade
    p = le.mismatch_params(params)
    rows = {"IDEAL_CURRENT": 1.0, "INV_SHIFT_A": 0.044, "INV_SHIFT_B": 0.044}
    a = cascade.run_batch([p] * 8, "cylinder", np.full(400, 5.0), overrides_rows=rows, kernel="lanes")
    b = cascade.run_batch([p] * 8, "cylinder", np.full(400, 5.0), overrides_rows=rows, kernel="per-run")
    assert np.array_equal(a.data, b.data)
    assert 0.5 * np.ptp(a["y"][0][-100:]) > le.LC_MIN_AMPLITUDE_MM       # the relay step's chatter is there
