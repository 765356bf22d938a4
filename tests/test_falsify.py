"""Falsification: STL monitors on hand-made traces, the search space, the search, replay, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from windrower_verify.cli import main
from windrower_verify.config import ConfigError, default_params
from windrower_verify.falsify import requirements as R
from windrower_verify.falsify import experiments, search, space
from windrower_verify.falsify.replay import read_counterexamples, replay, write_counterexamples

REQS = {r.id: r for r in R.load_requirements()}


def _rob(rid, trace, period, windows):
    return R.robustness(REQS[rid], {k: np.asarray(v, float) for k, v in trace.items()}, period, windows)


def _const(x, n):
    return np.full(n, float(x))


# --------------------------------------------------------------------------- monitors (hand-made traces)

def test_every_requirement_of_the_paper_is_there_with_its_section():
    want = {"VEL-OVERSHOOT": "3.3", "VEL-SSE": "3.3", "CYL-TRACK": "3.2", "CYL-SMOOTH": "3.2",
            "CYL-CHATTER": "2.4", "CUR-SETTLE": "2.3", "VEL-FIELD-BAND": "3.3"}
    assert {k: REQS[k].section for k in want} == want
    for r in REQS.values():
        assert len(r.sentence) > 20


@pytest.mark.parametrize("peak,direction,expected", [
    (10.5, 1.0, (0.3 - 0.5) / 0.3),     # overshoot 0.5 km/h against 3 % of a 10 km/h step
    (10.15, 1.0, (0.3 - 0.15) / 0.3),   # met with half the tolerance to spare
    (9.9, -1.0, (0.3 - 0.1) / 0.3),     # a step down overshoots below the setpoint
])
def test_overshoot_monitor(peak, direction, expected):
    n = 25                                   # 1.2 s at 20 Hz
    v = np.full(n, 10.0)
    v[8] = peak
    tr = {"v": v, "v_ref": _const(10, n), "dir": _const(direction, n), "overshoot_allowed": _const(0.3, n),
          "ss_allowed": _const(0.03, n)}
    assert _rob("VEL-OVERSHOOT", tr, 0.05, {"hold": 1.0, "ss_from": 0.5}) == pytest.approx(expected, abs=1e-12)


def test_steady_state_monitor_looks_at_its_window_only():
    n = 25
    v = np.full(n, 10.0)
    v[4] = 11.0                              # t = 0.2 s: before the window, ignored
    v[14] = 10.02                            # t = 0.7 s: inside [0.5, 1.0]
    tr = {"v": v, "v_ref": _const(10, n), "dir": _const(1, n), "overshoot_allowed": _const(0.3, n),
          "ss_allowed": _const(0.03, n)}
    assert _rob("VEL-SSE", tr, 0.05, {"hold": 1.0, "ss_from": 0.5}) == pytest.approx(1 / 3, abs=1e-9)
    v[20] = 9.9                              # 0.1 km/h off: violated by 0.07 / 0.03
    assert _rob("VEL-SSE", tr, 0.05, {"hold": 1.0, "ss_from": 0.5}) == pytest.approx(-0.07 / 0.03, abs=1e-9)


def _cyl(y, y_ref, i_ref, chg, n):
    dy = np.zeros(n)
    dy[:-1] = np.diff(y)
    return {"y": y, "y_ref": y_ref, "i_ref": i_ref, "dy": dy, "chg": chg, "res": _const(0.05, n),
            "i_on": _const(0.35, n), "track_band": _const(1.0, n)}


CYL_WIN = {"hold": 1.0, "settle": 0.5, "skip": 0.1}


def test_cylinder_tracking_monitor():
    n = 25
    y = np.full(n, 5.0)
    y[4] = 8.0                                # before settling: ignored
    y[14] = 6.5                               # 1.5 mm off once settled
    tr = _cyl(y, _const(5, n), _const(0.4, n), _const(-1000, n), n)
    assert _rob("CYL-TRACK", tr, 0.05, CYL_WIN) == pytest.approx(-0.5, abs=1e-12)
    y[14] = 5.25
    assert _rob("CYL-TRACK", _cyl(y, _const(5, n), _const(0.4, n), _const(-1000, n), n), 0.05, CYL_WIN) == \
        pytest.approx(0.75, abs=1e-12)


def test_smoothness_monitor_flags_a_jump_at_a_branch_change_only():
    n = 25
    y = np.cumsum(np.full(n, 0.1))
    y[9:] += 0.4                              # the increment from sample 8 to 9 is 0.5 mm, 0.1 on either side
    chg = _const(-1000, n)
    no_change = _rob("CYL-SMOOTH", _cyl(y, _const(0, n), _const(0, n), chg, n), 0.05, CYL_WIN)
    assert no_change == pytest.approx(1000 / 0.05)     # vacuous: no branch change
    chg[8] = 1000.0                           # a branch change at sample 8
    rob = _rob("CYL-SMOOTH", _cyl(y, _const(0, n), _const(0, n), chg, n), 0.05, CYL_WIN)
    assert rob == pytest.approx((0.05 - 0.4) / 0.05, abs=1e-9)
    y2 = np.cumsum(np.full(n, 0.1))           # the same change without the jump
    rob2 = _rob("CYL-SMOOTH", _cyl(y2, _const(0, n), _const(0, n), chg, n), 0.05, CYL_WIN)
    assert rob2 == pytest.approx(1.0, abs=1e-9)


def test_chatter_monitor():
    n = 25
    i_ref = np.full(n, 0.5)
    one_side = _rob("CYL-CHATTER", _cyl(_const(5, n), _const(5, n), i_ref, _const(-1000, n), n), 0.05, CYL_WIN)
    assert one_side == pytest.approx(0.85 / 0.35, abs=1e-12)
    i_ref[15] = -0.5                          # solenoid B while holding: both sides driven
    both = _rob("CYL-CHATTER", _cyl(_const(5, n), _const(5, n), i_ref, _const(-1000, n), n), 0.05, CYL_WIN)
    assert both == pytest.approx(-0.15 / 0.35, abs=1e-12)


def test_current_settling_monitor():
    n = 23
    i = np.full(n, 0.8)
    i[2] = 0.3                                # t = 0.02 s: before the settling time
    i[5] = 0.86                               # t = 0.05 s: 0.06 A off, band 5 % of a 1 A step
    tr = {"i": i, "i_ref": _const(0.8, n), "cur_band": _const(0.05, n)}
    assert _rob("CUR-SETTLE", tr, 0.01, {"hold": 0.2, "settle": 0.04}) == pytest.approx(-0.2, abs=1e-9)


@pytest.mark.parametrize("width,expected", [(6, -0.6), (2, 1.0)])
def test_field_band_monitor_tolerates_short_excursions(width, expected):
    n = 31                                    # 1.5 s at 20 Hz; span 1.0 s + excursion 0.2 s
    v = np.full(n, 10.0)
    v[5:5 + width] = 10.8                     # outside the 0.5 km/h band for `width` samples
    tr = {"v": v, "v_ref": _const(10, n), "field_band": _const(0.5, n)}
    assert _rob("VEL-FIELD-BAND", tr, 0.05, {"span": 1.0, "excursion": 0.2}) == pytest.approx(expected, abs=1e-9)


def test_diverged_trace_is_a_violation():
    n = 25
    v = np.full(n, 10.0)
    v[3] = np.nan
    tr = {"v": v, "v_ref": _const(10, n), "dir": _const(1, n), "overshoot_allowed": _const(0.3, n),
          "ss_allowed": _const(0.03, n)}
    assert _rob("VEL-OVERSHOOT", tr, 0.05, {"hold": 1.0, "ss_from": 0.5}) == -np.inf


def test_requirement_file_errors_name_line_and_key():
    with pytest.raises(ConfigError, match=r"req.toml:1: key 'X.formula': missing 'formula'"):
        R.parse_requirements('[X]\nsection = "1"\nsentence = "s"\nexperiment = "field"\nscale = 1\nreading = "r"\n',
                             "req.toml")
    with pytest.raises(ConfigError, match=r"did you mean 'field'"):
        R.parse_requirements('[X]\nsection = "1"\nsentence = "s"\nexperiment = "feld"\nformula = "a"\n'
                             'scale = 1\nreading = "r"\n', "req.toml")
    with pytest.raises(ConfigError, match="did you mean 'VEL-SSE'"):
        R.select(["VEL-SEE"])


# --------------------------------------------------------------------------- search space

def test_centre_of_the_key_columns_is_the_configured_plant():
    p = default_params()
    sp = space.search_space(p, "speed-step")
    u = np.full(len(sp.dims), 0.5)
    d = space.decode(p, sp, u)
    assert d["overrides"]["cylinder.plant.ka1"] == p.cylinder.plant.ka1
    assert d["overrides"]["sim.vehicle.can_delay"] == p.sim.vehicle.can_delay
    lo = space.decode(p, sp, np.zeros(len(sp.dims)))
    field = space.search_space(p, "field")
    ts = next(d for d in field.dims if d.name == "terrain_scale")
    assert (ts.low, ts.high) == (1 - p.montecarlo.terrain_scale_rel_uncertainty, 1 + p.montecarlo.terrain_scale_rel_uncertainty)
    cur = space.search_space(p, "current-step")
    assert {d.range_key for d in cur.dims if d.key} == {"current.plant_gain_rel_uncertainty",
                                                        "current.solenoid_pole_rel_uncertainty"}
    assert lo["overrides"]["cylinder.plant.ka1"] == pytest.approx(p.cylinder.plant.ka1 * (1 - 0.2))
    assert lo["values"]["delay"] == pytest.approx(-p.velocity.delay * p.velocity.delay_rel_uncertainty)
    # a step down from the lowest speed is reflected upwards
    assert lo["scenario"]["to"] > lo["scenario"]["from"]


def test_every_declared_uncertainty_is_searched():
    """Every ``*_rel_uncertainty`` key of the configuration bounds some searched dimension."""
    p = default_params()

    def flat(d, prefix=""):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else k
            yield from flat(v, key) if isinstance(v, dict) else [key]
    declared = {k for k in flat(p.to_dict()) if k.endswith("_rel_uncertainty")}
    assert len(declared) >= 8
    # Eq. 12's gain and time constant are the identified model Gv's (the robust intervals of the
    # velocity loop, issue 22); the reference cascade does not read them (its drivetrain is
    # sim.vehicle.*), so the falsifier has nothing to search for them.  The delay is searched,
    # realised on the cascade as CAN samples and sensor lag.
    not_simulated = {"velocity.plant_gain_rel_uncertainty", "velocity.time_constant_rel_uncertainty"}
    from pathlib import Path
    import windrower_verify.sim as sim_pkg
    for f in Path(sim_pkg.__file__).parent.glob("*.py"):
        text = f.read_text()
        assert "velocity.plant_gain" not in text and "velocity.time_constant" not in text, f.name
    declared -= not_simulated
    searched = {d.range_key for e in R.EXPERIMENTS for d in space.search_space(p, e).dims if d.range_key}
    assert declared <= searched, sorted(declared - searched)
    # the current loop's plant acts inside the cylinder and velocity cascades too
    for e in R.EXPERIMENTS:
        keys = {d.key for d in space.search_space(p, e).dims}
        assert {"current.plant_gain", "current.solenoid_pole"} <= keys, e


def test_sensor_noise_is_searched_replays_exactly_and_zero_adds_nothing():
    p = default_params()
    sp = space.search_space(p, "speed-step")
    names = sp.names
    assert {"speed_noise", "position_noise"} <= set(names)
    assert "speed_noise" in space.search_space(p, "field").names
    assert "position_noise" in space.search_space(p, "cylinder-step").names
    u = np.full(len(names), 0.5)
    u[names.index("v_size")] = 0.0             # a 1 km/h step: the noise matters against it
    quiet_u = u.copy()
    quiet_u[names.index("speed_noise")] = quiet_u[names.index("position_noise")] = 0.0
    quiet = space.decode(p, sp, quiet_u)
    assert quiet["scenario"]["speed_noise"] == 0.0 and quiet["scenario"]["noise_seed"] == 0
    loud = space.decode(p, sp, u)
    assert loud["scenario"]["speed_noise"] == pytest.approx(0.025)
    bare = {"overrides": quiet["overrides"],
            "scenario": {k: v for k, v in quiet["scenario"].items() if "noise" not in k}}
    a, b, c, d = experiments.run_points(p, "speed-step", [quiet, loud, bare, loud])
    for k in a.trace:                            # zero amplitude: bit for bit no noise
        assert np.array_equal(a.trace[k], c.trace[k])
    assert not np.array_equal(a.trace["v"], b.trace["v"])      # the noise acts through the loop
    for k in b.trace:                            # deterministic: the same point, the same bits
        assert np.array_equal(b.trace[k], d.trace[k])
    (e,) = experiments.run_points(p, "speed-step", [loud])      # alone or in a batch: the same bits
    assert all(np.array_equal(e.trace[k], b.trace[k]) for k in b.trace)
    other = experiments.run_points(p.with_overrides({"falsify.noise_seed": 1}), "speed-step",
                                   [space.decode(p.with_overrides({"falsify.noise_seed": 1}), sp, u)])[0]
    assert not np.array_equal(other.trace["v"], b.trace["v"])


def test_bad_search_space_is_a_config_error():
    with pytest.raises(ConfigError, match="falsify.space.v_from.high"):
        p = default_params().with_overrides({"falsify.space.v_from.low": 20.0})
        space.search_space(p, "speed-step")


# --------------------------------------------------------------------------- search, replay, checks

@pytest.fixture(scope="module")
def small_section():
    p = default_params().with_overrides({"falsify.warmup": 4})     # 4 uniform points, then CMA-ES
    return search.falsification_section(p, ["CYL-TRACK"], 14, 0)


def test_search_reports_the_contract_keys(small_section):
    e = small_section["CYL-TRACK"]
    for k in ("falsified", "min_robustness", "simulations_to_violation", "counterexample", "random"):
        assert k in e
    for k in ("falsified", "min_robustness", "simulations_to_violation"):
        assert k in e["random"]
    assert len(e["history"]["cma-es"]) == 14 and len(e["history"]["random"]) == 14
    assert e["min_robustness"] == min(e["history"]["cma-es"])
    if e["falsified"]:
        assert e["history"]["cma-es"][e["simulations_to_violation"] - 1] < 0
        assert all(x >= 0 for x in e["history"]["cma-es"][:e["simulations_to_violation"] - 1])


def test_closest_point_replays_to_1e9(small_section, tmp_path):
    path = write_counterexamples(small_section, tmp_path / "cex.json", budget=14, seed=0)
    assert small_section["CYL-TRACK"]["closest"]["config_overrides"] == {"falsify.warmup": 4.0}
    entries = read_counterexamples(path)
    rep = replay(entries["CYL-TRACK"], "CYL-TRACK")
    assert rep.config_hash_matches
    assert abs(rep.robustness - small_section["CYL-TRACK"]["min_robustness"]) <= 1e-9
    assert rep.agrees
    # a tampered file does not replay: exit 1; one that contradicts itself is not read: exit 2
    doc = json.loads(path.read_text())
    e = doc["requirements"]["CYL-TRACK"]
    pt = e["counterexample"] or e["closest"]
    pt["robustness"] += 1e-6
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["simulate", "--replay", str(bad)]) == 2          # the point's robustness is not the least
    for p in (e["counterexample"], e["closest"]):
        if p is not None:
            p["robustness"] = pt["robustness"]
    e["min_robustness"] = pt["robustness"]
    bad.write_text(json.dumps(doc))
    assert main(["simulate", "--replay", str(bad)]) == 1
    assert main(["simulate", "--replay", str(path), "--out", str(tmp_path / "r.csv")]) == 0
    head = (tmp_path / "r.csv").read_text().splitlines()[0]
    assert head.startswith("t,y_ref,y")


def test_one_replay_writes_one_file_unless_asked_otherwise(small_section, tmp_path, capsys):
    """issue 25: `--out r.csv` silently wrote one r.REQ.csv per requirement of the file."""
    two = dict(small_section, **{"CYL-SMOOTH": small_section["CYL-TRACK"]})
    path = write_counterexamples(two, tmp_path / "cex.json", budget=14, seed=0)
    out = tmp_path / "r.csv"
    assert main(["simulate", "--replay", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds 2 requirements" in err and "--requirement" in err and "--each" in err, err
    assert not list(tmp_path.glob("r*.csv"))
    assert main(["simulate", "--replay", str(path), "--requirement", "CYL-TRACK", "--out", str(out)]) == 0
    assert sorted(p.name for p in tmp_path.glob("r*.csv")) == ["r.csv"]
    assert main(["simulate", "--replay", str(path), "--requirement", "CYL-TRAK", "--out", str(out)]) == 2
    assert "did you mean 'CYL-TRACK'" in capsys.readouterr().err
    assert main(["simulate", "--replay", str(path), "--each", "--out", str(out)]) in (0, 1)
    assert {"r.CYL-TRACK.csv", "r.CYL-SMOOTH.csv"} <= {p.name for p in tmp_path.glob("r*.csv")}
    assert main(["simulate", "velocity-step", "--each"]) == 2


def _entry(falsified, rob, first):
    return {"falsified": falsified, "min_robustness": rob, "simulations_to_violation": first, "budget": 50,
            "random": {"falsified": False, "min_robustness": 0.5, "simulations_to_violation": None}}


def test_gate_checks_fail_pass_inconclusive():
    sec = {"A": _entry(True, -0.2, 7), "B": _entry(False, 0.4, None), "C": _entry(False, 0.0, None),
           "D": _entry(True, None, 1)}
    checks = search.falsify_checks(sec, replay_file="cex.json")
    assert [(c[0], c[1]) for c in checks] == [("falsify.A", "fail"), ("falsify.B", "pass"),
                                               ("falsify.C", "inconclusive"), ("falsify.D", "fail")]
    assert "simulate --replay cex.json" in checks[0][2]


def test_search_result_figures():
    r = search.SearchResult("x", (0.5, 0.2, -0.1, -0.3, 0.1), ((0.0,),) * 5)
    assert r.falsified and r.simulations_to_violation == 3 and r.min_robustness == -0.3 and r.min_index == 3
    r = search.SearchResult("x", (0.5, 0.2), ((0.0,),) * 2)
    assert not r.falsified and r.simulations_to_violation is None


def test_a_run_without_progress_restarts_with_twice_the_population():
    """After RESTART_AFTER generations without a new best the run restarts (IPOP); with no
    warm-up the first run starts at the centre of the cube."""
    calls = []

    def evaluate(U, ids):
        rng = np.random.default_rng(len(calls))
        calls.append(np.array(U))
        base = 1.0 if len(calls) == 1 else 5.0      # nothing after the first generation beats it
        return {ids[0]: base + rng.random(len(U))}

    pop = 4 + int(3 * np.log(15))
    res = search.cma_search(evaluate, "R", 15, 6 * pop + 2 * 2 * pop, 0, 0.3, 0)
    sizes = [len(c) for c in calls]
    assert sizes == [pop] * (search.RESTART_AFTER + 1) + [2 * pop] * 2
    assert len(res.robustness) == len(res.points) == sum(sizes)
    assert abs(float(np.mean(calls[0])) - 0.5) < 0.15      # about the centre
    calls.clear()
    search.cma_search(evaluate, "R", 15, 8 * pop, 0, 0.3, 0, stall=0)
    assert [len(c) for c in calls] == [pop] * 8             # 0: no stall restart


# --------------------------------------------------------------------------- CLI

def test_cli_list_prints_ids_first(capsys):
    assert main(["falsify", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == list(REQS)


@pytest.mark.parametrize("argv,message", [
    (["falsify", "VEL-SEE", "--budget", "3", "--out", "x.json"], "did you mean 'VEL-SSE'"),
    (["falsify", "--all", "--budget", "0", "--out", "x.json"], "--budget"),
    (["falsify", "--all", "--budget", "3", "--out", "x.txt"], "--out"),
    (["falsify", "--budget", "3", "--out", "x.json"], "--all"),
    (["falsify", "--all", "--budget", "3", "--out", "x.json", "--set", "falsify.sigma0=2.0"], "sigma0"),
    (["simulate", "--replay", "missing.json"], "missing.json: falsification file not found"),
])
def test_cli_errors_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_replay_of_a_foreign_json_exits_2(tmp_path, capsys):
    f = tmp_path / "x.json"
    f.write_text('{"schema": "other"}')
    assert main(["simulate", "--replay", str(f)]) == 2
    assert "schema" in capsys.readouterr().err


def test_dask_gives_the_same_search():
    distributed = pytest.importorskip("distributed")
    p = default_params().with_overrides({"falsify.warmup": 2})
    here = search.falsification_section(p, ["CYL-TRACK"], 5, 3)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        there = search.falsification_section(p, ["CYL-TRACK"], 5, 3, scheduler=client)
    assert there == here


def test_bad_scheduler_is_a_config_error():
    with pytest.raises(ConfigError, match="scheduler"):
        search.falsification_section(default_params(), ["CYL-TRACK"], 2, 0, scheduler="nowhere")


# --------------------------------------------------------------------------- issue 21

def test_falsify_exits_1_when_a_requirement_is_falsified(tmp_path, capsys):
    """`falsify VEL-OVERSHOOT --budget 5 --seed 0` finds the shipped design's 2.97 % overshoot
    at the nominal point (Sec. 3.3: less than 3 %, read per setpoint step): exit 1, the
    violation in km/h and its time; `simulate --replay --plot` draws the band and the time."""
    out = tmp_path / "x.json"
    assert main(["falsify", "VEL-OVERSHOOT", "--budget", "5", "--seed", "0", "--out", str(out)]) == 1
    got = capsys.readouterr()
    text = got.out
    assert "violated at the nominal point" in text and " km/h at t = " in text
    # the progress lines (stderr) name the command once (issue 25: "falsify: falsify: ...")
    assert "] falsify: falsification search, " in got.err and "falsify: falsify" not in got.err, got.err
    e = json.loads(out.read_text())["requirements"]["VEL-OVERSHOOT"]
    v = e["counterexample"]["violation"]
    assert v["unit"] == "km/h" and v["amount"] > 0 and v["time_s"] is not None
    assert e["violated_at_nominal_point"] and e["nominal"]["violation"]["amount"] > 0
    fig = tmp_path / "x.png"
    assert main(["simulate", "--replay", str(out), "--plot", str(fig)]) == 0
    assert "violated by" in capsys.readouterr().out and fig.stat().st_size > 0


def test_violation_in_units_and_time():
    """The violation of always[0:h] (v - v_ref <= tol) is max(v - v_ref) - tol, in km/h, at
    the sample of the maximum (tolerance 1e-9 on the amount, exact on the time)."""
    req = next(r for r in R.load_requirements() if r.id == "VEL-OVERSHOOT")
    n = 101
    t = np.arange(n) * 0.05
    v_ref = np.full(n, 10.0)
    v = v_ref + 0.3 * np.exp(-((t - 2.0) ** 2))
    trace = {"v": v, "v_ref": v_ref, "dir": np.ones(n), "overshoot_allowed": np.full(n, 0.1),
             "ss_allowed": np.full(n, 0.01)}
    out = R.violation(req, trace, 0.05, {"hold": 4.0, "ss_from": 2.0})
    assert out["unit"] == "km/h" and out["amount"] == pytest.approx(0.2, abs=1e-9)
    assert out["time_s"] == pytest.approx(2.0, abs=1e-9)
    trace["v"] = v_ref + 0.05
    met = R.violation(req, trace, 0.05, {"hold": 4.0, "ss_from": 2.0})
    assert met["amount"] == pytest.approx(-0.05, abs=1e-9)


def test_describe_says_nominal_point():
    e = {"falsified": True, "simulations_to_violation": 1, "violated_at_nominal_point": True,
         "nominal": {"violation": {"amount": 0.05, "unit": "km/h", "time_s": 3.95}}}
    assert search.describe(e).startswith("FALSIFIED: violated at the nominal point")
    assert "0.05 km/h at t = 3.950 s" in search.describe(e)
    assert search.describe({"falsified": False}) == "not falsified"
