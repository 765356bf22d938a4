"""Deadzone inversions of Eqs. 6-8: each map at each breakpoint and beyond each limit,
and the flaw of each printed map (sim/deadzone.py)."""

import math

import numpy as np
import pytest

from windrower_verify.config import default_params
from windrower_verify.sim import current_pi, deadzone
from windrower_verify.sim import layout as L


@pytest.fixture(scope="module")
def params():
    return default_params()


@pytest.fixture(scope="module")
def v(params):
    return params.cylinder.valve


@pytest.fixture(scope="module")
def d(params):
    return params.cylinder


EPS = 1e-9


def test_eq6_breakpoints_and_limits(params, v):
    f = lambda u: deadzone.eq6(u, params)
    assert f(0.0) == pytest.approx(v.i_ap)                        # 0 <= uc: A side, crack current
    assert f(v.uc_max) == pytest.approx(v.i_ap_max)
    assert f(v.uc_max + 100) == pytest.approx(v.i_ap_max)         # saturation above
    assert f(0.5 * v.uc_max) == pytest.approx(v.i_ap + 0.5 * (v.i_ap_max - v.i_ap))
    assert f(-EPS) == pytest.approx(-v.i_bp)                      # B side, signed negative
    assert f(v.uc_min) == pytest.approx(-v.i_bp_max)
    assert f(v.uc_min - 100) == pytest.approx(-v.i_bp_max)        # saturation below
    assert f(0.5 * v.uc_min) == pytest.approx(-(v.i_bp + 0.5 * (v.i_bp_max - v.i_bp)))


def test_eq7_A_breakpoints_and_limits(params, v, d):
    f = lambda u: deadzone.eq7(u, params, "A")
    mid = 0.5 * (v.i_ap + v.i_at)
    assert f(d.delta2) == pytest.approx(v.i_ap)
    assert f(d.delta2 - EPS) == pytest.approx(mid)                # blocking band, midpoint
    assert f(0.0) == pytest.approx(mid)
    assert f(-d.delta2 + EPS) == pytest.approx(mid)
    assert f(-d.delta2) == pytest.approx(v.i_at)                  # continuous into region 3A
    assert f(v.uc_min) == pytest.approx(v.i_at_min)               # reaches its saturation value
    assert f(v.uc_min - 50) == pytest.approx(v.i_at_min)
    assert f(v.uc_max) == pytest.approx(v.i_ap_max)
    assert f(v.uc_max + 50) == pytest.approx(v.i_ap_max)
    lower = [f(u) for u in np.linspace(-d.delta2, v.uc_min, 20)]
    assert np.all(np.diff(lower) < 0)                             # more negative uc -> wider opening to tank
    assert all(v.i_at_min - 1e-12 <= x <= v.i_at + 1e-12 for x in lower)


def test_eq7_B_is_the_mirror(params, v, d):
    f = lambda u: deadzone.eq7(u, params, "B")
    assert f(-d.delta2) == pytest.approx(-v.i_bp)                 # region 1B: retract further
    assert f(0.0) == pytest.approx(-0.5 * (v.i_bp + v.i_bt))
    assert f(d.delta2) == pytest.approx(-v.i_bt)                  # region 3B: spring returns
    assert f(v.uc_max) == pytest.approx(-v.i_bt_min)
    assert f(v.uc_max + 50) == pytest.approx(-v.i_bt_min)
    assert f(v.uc_min) == pytest.approx(-v.i_bp_max)
    assert f(v.uc_min - 50) == pytest.approx(-v.i_bp_max)


def test_eq8_breakpoints_and_limits(params, v, d):
    f = lambda u: deadzone.eq8(u, params)
    assert f(d.delta3) == pytest.approx(v.i_ap)
    assert f(d.delta3 - EPS) == 0.0
    assert f(0.0) == 0.0
    assert f(-d.delta3 + EPS) == 0.0
    assert f(-d.delta3) == pytest.approx(-v.i_bp)
    assert f(v.uc_min) == pytest.approx(-v.i_bp_max)              # meets its saturation value
    assert f(v.uc_min - 1) == pytest.approx(-v.i_bp_max)
    assert f(v.uc_max) == pytest.approx(v.i_ap_max)
    assert f(v.uc_max + 1) == pytest.approx(v.i_ap_max)


def test_printed_iax_outside_the_blocked_band(params, v):
    printed = deadzone.blocking_current(params, "A", printed=True)
    assert printed == pytest.approx((v.i_ap - v.i_at) / 2)
    assert not (v.i_at <= printed <= v.i_ap)                      # the caption's value is not blocking
    assert v.i_at <= deadzone.blocking_current(params, "A") <= v.i_ap


def test_printed_eq7_moves_the_wrong_way_and_jumps_at_ucmin(params, v, d):
    f = lambda u: deadzone.printed_eq7(u, params, "A")
    assert f(-d.delta2) == pytest.approx(v.i_at)
    # as uc falls below -delta2 the printed piece raises the current (into the blocked band 2A)
    assert f(-d.delta2 - 50) > v.i_at
    at_min = f(v.uc_min)
    assert abs(at_min - v.i_at_min) > 0.1                         # not the saturation value ...
    assert abs(f(v.uc_min - EPS) - at_min) > 0.1                  # ... so it jumps at ucmin


def test_printed_eq8_wrong_denominator_and_sign(params, v, d):
    f = lambda u: deadzone.printed_eq8(u, params)
    assert f(-d.delta3) == pytest.approx(-v.i_bp)
    assert f(v.uc_min) > 0.0                                      # crosses to the A side before ucmin
    assert abs(f(v.uc_min) - f(v.uc_min - EPS)) > 0.5             # and jumps to +iBpmax beyond it
    assert f(v.uc_min - 1) == pytest.approx(v.i_bp_max)


def test_printed_eq6_is_unsigned_on_B(params, v):
    assert deadzone.printed_eq6(-100.0, params) > 0               # same sign as the A side
    assert deadzone.printed_eq6(v.uc_min - 1, params) == pytest.approx(v.i_bp_max)
    # under a signed circuit switch the printed B piece would drive solenoid A
    assert current_pi.circuit_of(deadzone.printed_eq6(-100.0, params)) == 1
    assert current_pi.circuit_of(deadzone.eq6(-100.0, params)) == -1


def test_sec31_pairing_contradicts_eqs_6_to_8(params):
    i = deadzone.eq6(100.0, params)      # positive uc: the cylinder must extend (port A to P)
    assert i > 0
    assert deadzone.sec31_circuit(i) == -1           # Sec. 3.1 would drive solenoid B
    assert current_pi.circuit_of(i) == 1             # the implementation drives A


def test_inversion_row_dispatch(params):
    p = L.param_row(params)
    for uc in (-500.0, -10.0, 0.0, 10.0, 500.0):
        assert deadzone.inversion_row(1, uc, p) == deadzone.eq6(uc, params)
        assert deadzone.inversion_row(2, uc, p) == deadzone.eq7(uc, params, "A")
        assert deadzone.inversion_row(3, uc, p) == deadzone.eq7(uc, params, "B")
        assert deadzone.inversion_row(4, uc, p) == deadzone.eq8(uc, params)


def test_array_input_and_bad_side(params):
    out = deadzone.eq6(np.array([-1.0, 1.0]), params)
    assert out.shape == (2,) and out[0] < 0 < out[1]
    with pytest.raises(ValueError):
        deadzone.eq7(0.0, params, "C")
    assert [n for n, _ in deadzone.breakpoints(params, "eq7")] == ["ucmin", "-delta2", "delta2", "ucmax"]
    assert math.isfinite(deadzone.eq8(0.0, params))


def test_deadzone_claims_decide_from_the_checks(params):
    from windrower_verify.claims import deadzone as dzc
    from windrower_verify.claims.deadzone import deadzone_claims
    c = deadzone_claims(params)
    assert c["DZ-EQ6"]["verdict"] == "reproduced-with-interpretation"   # unsigned B, else sound
    assert c["DZ-EQ7"]["verdict"] == "discrepancy" and "region 3A" in c["DZ-EQ7"]["computed"]
    assert c["DZ-EQ8"]["verdict"] == "discrepancy" and "ucmin" in c["DZ-EQ8"]["computed"]
    p = L.param_row(params)
    # the checker passes the consistent maps and fails a map with a defect
    assert dzc.inversion_checks(lambda u: deadzone.eq7a_row(u, p), p, "eq7", True)["ok"]
    assert dzc.inversion_checks(lambda u: deadzone.eq8_row(u, p), p, "eq8", True)["ok"]
    assert dzc.inversion_checks(lambda u: deadzone.eq6_row(u, p), p, "eq6", True)["ok"]
    assert not dzc.inversion_checks(lambda u: deadzone.eq6_row(u, p) + 0.01, p, "eq6", True)["ok"]
