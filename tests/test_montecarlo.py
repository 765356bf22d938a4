"""Monte-Carlo robustness campaign of the reference implementation.

Small campaigns (8-32 runs) with the terrain scale calibrated once per module.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from windrower_verify.analysis import montecarlo as mc
from windrower_verify.cli import run_montecarlo
from windrower_verify.figures.montecarlo import plot_campaign
from windrower_verify.config import ConfigError, default_params
from windrower_verify import validation
from windrower_verify.sim import cascade, layout, scenarios

N = 32


@pytest.fixture(scope="module")
def params():
    return default_params()


@pytest.fixture(scope="module")
def scale(params):
    return float(scenarios.calibrate_terrain(params)["scale"])


@pytest.fixture(scope="module")
def result(params, scale):
    return mc.campaign(params, N, seed=7, terrain_scale=scale)


def _same(a: mc.CampaignResult, b: mc.CampaignResult, n: int | None = None) -> None:
    for c in mc.PARAM_COLUMNS:
        assert np.array_equal(a.params[c][:n], b.params[c][:n]), c
    for m in mc.METRICS:
        assert np.array_equal(a.metrics[m][:n], b.metrics[m][:n]), m


# --------------------------------------------------------------------------- draws

def test_draws_do_not_depend_on_the_chunk():
    full = np.random.default_rng(11).random((40, len(mc.DIMS)))
    for a, m in ((0, 40), (0, 7), (13, 9), (39, 1)):
        assert np.array_equal(mc.draw_uniforms(11, a, m), full[a:a + m])


def test_configured_ranges_are_used(result, params):
    r = result.ranges
    assert r["ka1"]["range_key"] == "cylinder.plant.ka1_rel_uncertainty"
    assert r["ka1"]["rel_uncertainty"] == params.cylinder.plant.ka1_rel_uncertainty
    assert r["ka3"]["rel_uncertainty"] == params.cylinder.plant.ka3_rel_uncertainty
    assert r["delay"]["rel_uncertainty"] == params.velocity.delay_rel_uncertainty
    assert r["i_ap"]["rel_uncertainty"] == params.montecarlo.cracking_current_rel_uncertainty
    assert r["terrain_scale"]["rel_uncertainty"] == params.montecarlo.terrain_scale_rel_uncertainty
    cols = {"ka1": "cylinder.plant.ka1", "kb1": "cylinder.plant.kb1", "ka3": "cylinder.plant.ka3",
            "i_ap": "cylinder.valve.i_ap", "i_bt": "cylinder.valve.i_bt", "area_ratio": "cylinder.plant.area_ratio",
            "delay": "delay_shift", "terrain_scale": "terrain_scale"}
    for d, c in cols.items():
        x = result.params[c]
        assert np.all((x >= r[d]["low"] - 1e-15) & (x <= r[d]["high"] + 1e-15)), d
        assert np.ptp(x) > 0.5 * (r[d]["high"] - r[d]["low"]), d   # the runs spread over the range
    # the delay is realised as whole CAN samples plus the sensor lag
    tv = params.velocity.sample_time
    can = result.params["sim.vehicle.can_delay"]
    assert np.allclose(np.round(can / tv) * tv, can, atol=1e-15)
    assert len(set(np.round(can / tv))) >= 2


def test_rows_equal_the_validated_config_path(result, params, scale):
    """The fast row builder equals param_row(with_overrides(...)) bit for bit."""
    spec = mc.campaign_spec(params, scale)
    rows = mc.campaign_rows(spec, layout.param_row(params), result.params)
    for k in range(0, N, 5):
        p = params.with_overrides(mc.run_overrides(result.params, k))
        assert np.array_equal(rows[k], layout.param_row(p)), k


def test_bad_ranges_are_config_errors(params):
    with pytest.raises(ConfigError, match="cracking_current"):
        mc.campaign(params.with_overrides({"montecarlo.cracking_current_rel_uncertainty": 0.3}), 2, terrain_scale=1.0)
    with pytest.raises(ConfigError, match="runs"):
        mc.campaign(params, 0, terrain_scale=1.0)
    with pytest.raises(ConfigError, match="seed"):
        mc.campaign(params, 2, seed=-1, terrain_scale=1.0)


# --------------------------------------------------------------------------- reproducibility

def test_seeded_reproducible(params, scale, result):
    again = mc.campaign(params, N, seed=7, terrain_scale=scale)
    _same(result, again)
    assert json.dumps(result.to_dict(), sort_keys=True) == json.dumps(again.to_dict(), sort_keys=True)
    other = mc.campaign(params, 8, seed=8, terrain_scale=scale)
    assert not np.array_equal(other.params["cylinder.plant.ka1"], result.params["cylinder.plant.ka1"][:8])


def test_chunking_and_prefix_independent(params, scale, result):
    # chunk 8: serial kernel; chunk 32 (the fixture): one run per thread
    small = mc.campaign(params, N, seed=7, chunk=8, terrain_scale=scale)
    _same(result, small)
    odd = mc.campaign(params, 13, seed=7, chunk=5, terrain_scale=scale)
    _same(result, odd, 13)


def test_dask_local_cluster_identical(params, scale, result):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        on_dask = mc.campaign(params, N, seed=7, chunk=8, scheduler=client, terrain_scale=scale)
    _same(result, on_dask)
    assert on_dask.to_dict() == result.to_dict()


@pytest.mark.slow
def test_dask_default_local_cluster_processes(params, scale):
    pytest.importorskip("distributed")
    here = mc.campaign(params, 16, seed=2, chunk=4, terrain_scale=scale)
    there = mc.campaign(params, 16, seed=2, chunk=4, scheduler="local", terrain_scale=scale)
    _same(here, there)


def test_bad_scheduler_is_config_error(params, scale):
    pytest.importorskip("distributed")
    with pytest.raises(ConfigError, match="scheduler"):
        mc.campaign(params, 2, scheduler="bogus", terrain_scale=scale)


# --------------------------------------------------------------------------- metrics and specs

def test_spec_fractions_follow_the_per_run_metrics(result):
    frac = result.fraction_meeting()
    every = np.ones(N, dtype=bool)
    for s in mc.SPECS:
        lim, sense = result.specs[s]["limit"], result.specs[s]["sense"]
        x = result.metrics[s]
        ok = x < lim if sense == "<" else x <= lim
        assert np.array_equal(result.meets[s], ok), s
        assert frac[s] == np.count_nonzero(ok) / N, s
        every &= ok
        w = result.worst(s)
        assert w[0]["value"] == pytest.approx(float(np.max(x))) and w[0]["run"] == int(np.argmax(x))
        assert [e["value"] for e in w] == sorted((e["value"] for e in w), reverse=True)
        k = w[0]["run"]
        assert w[0]["params"]["cylinder.plant.ka1"] == result.params["cylinder.plant.ka1"][k]
    assert frac["all"] == np.count_nonzero(every) / N
    d = result.to_dict()
    assert d["fraction_meeting"] == frac
    for m in mc.METRICS:
        s = d["summary"][m]
        assert s["p5"] <= s["p50"] <= s["p95"] <= s["p99"] <= s["max"]
        assert s["p50"] in set(result.metrics[m].tolist())   # empirical percentiles: sample values


def test_spec_checks_can_fail_and_pass(result):
    """A check that cannot fail is a defect: move the limits and the fractions follow."""
    tight = {s: {**result.specs[s], "limit": 0.0} for s in mc.SPECS}
    loose = {s: {**result.specs[s], "limit": 1e9} for s in mc.SPECS}
    t = dataclasses.replace(result, specs=tight).fraction_meeting()
    l_ = dataclasses.replace(result, specs=loose).fraction_meeting()
    assert all(t[s] == 0.0 for s in mc.SPECS) and t["all"] == 0.0
    assert all(l_[s] == 1.0 for s in mc.SPECS) and l_["all"] == 1.0


def test_spec_limits_come_from_the_config(params):
    from windrower_verify.analysis.poles import analyze_poles
    from windrower_verify.models import loops
    lim = mc.spec_limits(params)
    t_model = analyze_poles(loops.velocity_loop(params, delay="exact")).step.settling_time_5pct
    assert mc.model_settling_time(params) == t_model
    assert lim["settling_time"]["limit"] == pytest.approx(t_model * (1 + params.specs.settling_tolerance))
    assert lim["overshoot"]["limit"] == params.specs.velocity_overshoot
    assert lim["field_band"]["limit"] == pytest.approx(params.sim.terrain.closed_loop_error
                                                      + params.sim.terrain.error_tolerance)
    p2 = params.with_overrides({"specs.settling_tolerance": 0.5})
    assert mc.spec_limits(p2)["settling_time"]["limit"] == pytest.approx(
        lim["settling_time"]["limit"] / (1 + params.specs.settling_tolerance) * 1.5)


def test_nominal_run_is_the_configured_plant(result, params, scale):
    nom = result.nominal
    for d, c in (("ka1", "cylinder.plant.ka1"), ("i_ap", "cylinder.valve.i_ap"), ("area_ratio", "cylinder.plant.area_ratio")):
        assert nom["params"][c] == result.ranges[d]["nominal"] == params.get_path(c)
    assert nom["params"]["delay_shift"] == 0.0 and nom["params"]["terrain_scale"] == scale
    # the field metric is scenarios.field_runs' own number for the shipped design
    f = scenarios.field_runs(params, scale)
    assert nom["metrics"]["field_band"] == pytest.approx(f["closed_band"], rel=1e-12, abs=1e-15)
    # the step metrics are sim.validation's for the first step of the velocity-step scenario
    c = scenarios.run_scenario(params, "velocity-step").columns
    (t0, v1), (t1, _) = scenarios.VELOCITY_SCHEDULE[:2]
    w = (c["t"] >= t0) & (c["t"] < t1)
    assert nom["metrics"]["overshoot"] == pytest.approx(validation.step_overshoot(c["v"][w], 0.0, v1), abs=1e-12)
    assert nom["metrics"]["settling_time"] == pytest.approx(validation.band_settling_time(c["t"][w] - t0, c["v"][w], 0.0, v1),
                                                            abs=1e-9)


def test_nominal_inside_the_distribution(result):
    for m in mc.METRICS:
        x = result.metrics[m]
        assert np.min(x) <= result.nominal["metrics"][m] <= np.max(x), m
    for d, r in result.ranges.items():
        assert r["low"] <= (0.0 if d == "delay" else r["nominal"]) <= r["high"]


def test_step_metrics_match_validation_helpers():
    t = np.arange(0, 10, 0.01)
    v = np.stack([np.where(t < 1, 0.0, 11.3 * (1 - np.exp(-(t - 1) / 0.5) * np.cos(3 * (t - 1)))),
                  np.where(t < 1, 0.0, 11.3 * (1 - np.exp(-(t - 1) / 0.8)))])
    m = mc.batch_step_metrics(t, v, {"t0": 1.0, "t1": 10.0, "v": 11.3})
    w = t >= 1.0
    for b in range(2):
        assert m["overshoot"][b] == pytest.approx(validation.step_overshoot(v[b][w], 0.0, 11.3), abs=1e-12)
        assert m["settling_time"][b] == pytest.approx(validation.band_settling_time(t[w] - 1.0, v[b][w], 0.0, 11.3), abs=1e-9)
    never = np.where(t < 1, 0.0, 5.0)[None, :]
    assert mc.batch_step_metrics(t, never, {"t0": 1.0, "t1": 10.0, "v": 11.3})["settling_time"][0] == np.inf


# --------------------------------------------------------------------------- output

def test_to_dict_json_ready(result):
    d = result.to_dict()
    text = json.dumps(d, sort_keys=True, allow_nan=False)
    assert json.loads(text)["runs"] == N
    assert set(d["worst"]) == set(mc.SPECS) and len(d["worst"]["overshoot"]) == mc.N_WORST
    assert len(d["per_run"]["metrics"]["field_band"]) == N
    assert result.to_dict(per_run=False)["per_run"] is None


def test_plot_deterministic(result, tmp_path):
    a, b = tmp_path / "a.svg", tmp_path / "b.svg"
    plot_campaign(result, a)
    plot_campaign(result, b)
    assert a.read_bytes() == b.read_bytes() and b"<svg" in a.read_bytes()
    p = tmp_path / "c.png"
    plot_campaign(result, p)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ConfigError):
        plot_campaign(result, tmp_path / "c.pdf")


@pytest.mark.parametrize("kw, words", [
    ({"runs": 0}, "--runs"), ({"runs": 2.5}, "--runs"), ({"seed": -3}, "--seed"),
    ({"out": "x.csv"}, ".json"), ({"plot": "x.pdf"}, ".svg"), ({"scheduler": "nowhere"}, "--scheduler"),
])
def test_cmd_bad_arguments(params, tmp_path, kw, words):
    args = {"runs": 4, "seed": 0, "out": str(tmp_path / "o.json"), "plot": None, "scheduler": None}
    args.update(kw)
    with pytest.raises(ConfigError, match=words.replace(".", r"\.")):
        run_montecarlo(params, **args)
    assert not (tmp_path / "o.json").exists()


def test_cmd_writes_sorted_deterministic_json(params, tmp_path, capsys):
    outs = []
    for name in ("a", "b"):
        out = tmp_path / f"{name}.json"
        assert run_montecarlo(params, 4, 5, str(out), str(tmp_path / f"{name}.svg"), None) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    doc = json.loads(outs[0])
    assert doc["runs"] == 4 and doc["seed"] == 5
    assert outs[0].decode() == json.dumps(doc, sort_keys=True, indent=1) + "\n"
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()
    assert "montecarlo: 4 runs" in capsys.readouterr().out


# --------------------------------------------------------------------------- replay of a worst run

def test_worst_run_replays_exactly_through_simulate(result, tmp_path, capsys):
    """The --set list a campaign records for its worst run, given to ``simulate
    montecarlo-run`` through the command line, gives the run's metrics (to 1e-12)."""
    import shlex
    from windrower_verify.cli import main
    for spec in ("field_band", "overshoot"):
        (w,) = result.worst(spec, 1)
        keys = {a.split("=", 1)[0] for a in w["replay"]}
        assert {"montecarlo.run.delay_shift", "montecarlo.run.terrain_scale"} <= keys
        cmd = mc.replay_command(result.params, w["run"])
        argv = shlex.split(cmd)[1:]
        assert argv[:2] == ["simulate", "montecarlo-run"]
        out = tmp_path / f"{spec}.csv"
        argv[argv.index("--out") + 1] = str(out)
        assert main(argv) == 0
        printed = dict(line.split(" = ", 1) for line in capsys.readouterr().out.splitlines() if " = " in line)
        assert set(printed) == set(mc.METRICS)
        for m in mc.METRICS:
            got, want = float(printed[m]), w["metrics"][m]
            assert got == pytest.approx(want, rel=1e-12, abs=1e-15), (spec, m, got, want)
        assert out.read_text().startswith("phase,t,v_ref,v\n")


def test_recorded_delay_shift_is_the_drawn_one(params):
    spec = mc.campaign_spec(params, 1.0)
    d = np.array([0.0, 0.0123456789, -0.0234567, 0.02999])
    can, tau, real = mc._delay_parts(spec, d)
    assert np.array_equal(real, d)                      # nothing clips: the drawn shift, bit for bit
    can2, tau2, real2 = mc._delay_parts(spec, real)     # replaying the record realises the same run
    assert np.array_equal(can, can2) and np.array_equal(tau, tau2)


def test_campaign_measures_sustained_oscillation():
    """Issue 21: at Kpi = 46 the reference cascade's current oscillates about 0.19 A at about
    19 Hz (the filtered current loop just beyond its 44.15 bound, bounded by the PWM); the
    campaign measures it per run and no run meets specs.limit_cycle_current_a (0.05 A), where
    the shipped design's runs all do (the dither ripple, about 0.02 A)."""
    from windrower_verify.config import default_params
    bad = mc.campaign(default_params().with_overrides({"current.kpi": 46.0}), 8, seed=0)
    ok = mc.campaign(default_params(), 8, seed=0)
    assert "current_oscillation" in mc.SPECS and "current_oscillation_hz" in mc.METRICS
    assert bad.fraction_meeting()["current_oscillation"] == 0.0 and bad.fraction_meeting()["all"] == 0.0
    assert ok.fraction_meeting()["current_oscillation"] == 1.0
    assert 15.0 < bad.percentiles("current_oscillation_hz")["p50"] < 25.0
    d = bad.to_dict()
    assert d["specs"]["current_oscillation"]["limit"] == 0.05


def test_a_diverging_step_has_no_overshoot_figure():
    """A response beyond 10x its setpoint diverges: no overshoot or settling figure (inf)."""
    t = np.arange(0, 10, 0.01)
    v = np.vstack([np.where(t >= 1, 11.3, 0.0), np.where(t >= 1, 11.3 * np.exp(t), 0.0)])
    m = mc.batch_step_metrics(t, v, {"t0": 1.0, "t1": 9.0, "v": 11.3})
    assert np.isfinite(m["overshoot"][0]) and np.isinf(m["overshoot"][1]) and np.isinf(m["settling_time"][1])
