"""Valve, cylinder, drivetrain and terrain of the reference implementation."""

import math

import pytest

from windrower_verify.config import ConfigError, assumptions, default_params, load_config
from windrower_verify.sim import cylinder, deadzone, valve, vehicle
from windrower_verify.sim import layout as L


@pytest.fixture(scope="module")
def params():
    return default_params()


@pytest.fixture()
def p(params):
    return L.param_row(params)


def test_regions_at_each_cracking_current(p):
    v = valve.region_of
    assert v(p[L.I_AP], p) == valve.REGION_1A
    assert v(p[L.I_AP] - 1e-9, p) == valve.REGION_2A
    assert v(p[L.I_AT], p) == valve.REGION_2A
    assert v(p[L.I_AT] - 1e-9, p) == valve.REGION_3A
    assert v(0.0, p) == valve.REGION_3A
    assert v(-1e-9, p) == valve.REGION_3B
    assert v(-p[L.I_BT], p) == valve.REGION_2B
    assert v(-p[L.I_BP] + 1e-9, p) == valve.REGION_2B
    assert v(-p[L.I_BP], p) == valve.REGION_1B


def test_region1_speed_matches_eq9_through_the_inversion(params, p):
    ka1, kb1 = params.cylinder.plant.ka1, params.cylinder.plant.kb1
    for uc in (10.0, 200.0, 400.0):
        assert valve.region1_speed(deadzone.eq6(uc, params), 0.0, p) == pytest.approx(ka1 * uc)
        assert valve.region1_speed(deadzone.eq6(-uc, params), 0.0, p) == pytest.approx(kb1 * -uc)
    # blocked band and region 3 give no region-1 flow
    assert valve.region1_speed(0.45, 5.0, p) == 0.0
    # the spring's load pressure slows extension away from neutral, helps toward it
    s = deadzone.eq6(200.0, params)
    assert valve.region1_speed(s, 20.0, p) < ka1 * 200 < valve.region1_speed(s, -20.0, p)


def test_region3_rate_eq11(params, p):
    ka3 = params.cylinder.plant.ka3
    # full opening at i_at_min is uc = ucmin: rate = ka3 |ucmin|
    assert valve.region3_rate(p[L.I_AT_MIN], 10.0, p) == pytest.approx(ka3 * -p[L.UC_MIN])
    assert valve.region3_rate(p[L.I_AT], 10.0, p) == 0.0
    assert valve.region3_rate(0.45, 10.0, p) == 0.0
    # the rod side returns faster by the area ratio
    assert valve.region3_rate(p[L.I_AT_MIN], -10.0, p) == pytest.approx(
        ka3 * -p[L.UC_MIN] * params.cylinder.plant.area_ratio)


def test_cylinder_step_exact_region3_and_stroke(p):
    y = cylinder.cylinder_step(10.0, p[L.I_AT_MIN], p)
    assert y == pytest.approx(10.0 * math.exp(-valve.region3_rate(p[L.I_AT_MIN], 10.0, p) * p[L.H]))
    assert cylinder.cylinder_step(10.0, 0.45, p) == 10.0                 # blocked
    y = p[L.STROKE] - 1e-6
    assert cylinder.cylinder_step(y, p[L.I_AP_MAX], p) == p[L.STROKE]    # stroke limit
    assert cylinder.cylinder_step(-y, -p[L.I_BP_MAX], p) == -p[L.STROKE]


def test_position_quantisation(p):
    q = p[L.POS_RES]
    assert cylinder.measure_position(0.26 * q * 10, p) == pytest.approx(q * round(2.6))
    r = p.copy()
    r[L.POS_RES] = 0.0
    assert cylinder.measure_position(1.23456, r) == 1.23456


def test_spool_lag(p):
    s = valve.spool_step(0.0, 1.0, p)
    assert s == pytest.approx(1.0 - p[L.SPOOL_DECAY])


def test_drivetrain_steady_state(params, p):
    v = 0.0
    for _ in range(40000):
        v = vehicle.drivetrain_step(v, 10.0, 0.1, p)
    assert v == pytest.approx(params.sim.vehicle.speed_per_mm * 10.0 * 0.9)
    assert vehicle.sensor_step(0.0, 1.0, p) == pytest.approx(1.0 - p[L.SENSOR_DECAY])


def test_terrain_table(params):
    table, ds = vehicle.terrain_table(params)
    Lp = vehicle.path_length(params)
    assert table[0] == pytest.approx(params.sim.terrain.segment_resistance[0])
    # the hill climbs on the way out and descends on the way back
    x_hill = sum(params.sim.terrain.segment_length[:4]) + 0.5 * params.sim.terrain.segment_length[4]
    up = table[int(x_hill / ds)]
    down = table[int((2 * Lp - x_hill) / ds)]
    assert up > 0.1 and down < 0.0
    assert vehicle.terrain_load(table, ds, -5.0) == table[0]
    assert vehicle.terrain_load(table, ds, 1e9) == table[-1]
    assert vehicle.hold_position(params, 0.0, 6.0) == pytest.approx(10.0)


def test_sim_keys_and_assumptions():
    a = assumptions()
    params = default_params()
    from windrower_verify.config.shipped import flatten
    sim_keys = [k for k in flatten(params.to_dict()) if k.startswith("sim.")]
    assert sim_keys
    for k in sim_keys:
        assert k in a, k


@pytest.mark.parametrize("key,value", [
    ("sim.fine_step", 0.003),                 # does not divide 0.01 s
    ("sim.fine_step", -1.0),
    ("sim.valve.spring_pressure", 500.0),     # above the supply
    ("sim.vehicle.can_delay", 0.07),          # not a whole number of samples
    ("sim.terrain.segment_grade", [0.0, 0.1]),  # lengths differ
    ("sim.terrain.settle_time", 500.0),
    ("sim.current.dither_amplitude", -0.1),
])
def test_sim_domain_errors(key, value):
    with pytest.raises(ConfigError) as exc:
        default_params().with_overrides({key: value})
    assert exc.value.key == key


def test_sim_keys_from_set():
    p = load_config(None, ["sim.switching=false"])
    assert p.sim.switching is False
