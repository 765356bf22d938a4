"""Assumption sensitivity (windrower_verify.sensitivity): perturbation ranges, the
bisection of a flip, real flips of the shipped design, the committed study, bad files."""

import json
from pathlib import Path

import pytest

from windrower_verify import sensitivity as S
from windrower_verify.cli import main
from windrower_verify.config import assumptions, default_params

REPORTS = Path(__file__).resolve().parents[1] / "reports"


@pytest.fixture(scope="module")
def nominal_items(shipped_checked):
    return S.items_of(shipped_checked)


def test_every_assumption_outside_the_skipped_tables_has_a_stated_range():
    spec = S.load_spec()
    perts = S.perturbations(default_params(), list(assumptions()), spec)
    keys = {p.key for p in perts}
    expected = {k for k in assumptions() if k.split(".", 1)[0] not in spec.skip_tables}
    assert keys == expected
    for p in perts:
        assert p.ends(), p.key
        if p.kind == "relative":
            assert p.low != p.nominal != p.high, p.key
    pg = next(p for p in perts if p.key == "current.plant_gain")
    assert (pg.low, pg.high) == pytest.approx((0.05 * 0.8, 0.05 * 1.2), rel=1e-12)   # the default +/-20 %
    assert next(p for p in perts if p.key == "specs.model").values == ("paper",)   # the default is "hardware"
    assert next(p for p in perts if p.key == "sim.switching").values == (False,)


def test_bisection_brackets_a_flip_to_the_stated_resolution():
    """A fake evaluator with a known threshold: check x flips at current.plant_gain = 0.0537."""
    def fake(config_path, base, override):
        if override is None:
            return {"check x": "pass", "claim Y": "reproduced"}
        key, value = override.split("=")
        v = float(value)
        return {"check x": "fail" if v >= 0.0537 else "pass", "claim Y": "reproduced"}

    res = S.run_sensitivity(None, keys=["current.plant_gain"], evaluate=fake).to_dict()
    (a,) = res["assumptions"]
    (f,) = a["flips"]
    assert f["item"] == "check x" and f["nominal"] == "pass" and f["flipped"] == "fail" and f["end"] == "high"
    step = (0.06 - 0.05) / 2 ** S.load_spec().bisection_steps
    assert f["holds_to"] < 0.0537 <= f["at"] and f["at"] - f["holds_to"] <= step * (1 + 1e-6)
    assert f["margin"] == pytest.approx((f["at"] - 0.05) / 0.05, rel=1e-3)
    assert res["items_flipped"] == ["check x"]
    assert res["evaluations"] == 3 + S.load_spec().bisection_steps   # nominal, two ends, one bisection per step


def test_a_flip_nobody_sees_is_not_reported():
    res = S.run_sensitivity(None, keys=["cylinder.plant.stroke"],
                            evaluate=lambda c, b, o: {"check x": "pass"}).to_dict()
    assert res["assumptions"][0]["flips"] == [] and res["items_flipped"] == []


def test_specs_model_flips_the_hardware_current_specs(nominal_items):
    """The real evaluation: with specs.model = "hardware" (the default) the filtered current
    loop's damping (0.375) is gated and waived by the shipped policy; moved to "paper", it
    becomes information and the paper model's damping is gated, and passes."""
    res = S.run_sensitivity(None, keys=["specs.model"], nominal=nominal_items).to_dict()
    flips = {f["item"]: (f["nominal"], f["flipped"]) for f in res["assumptions"][0]["flips"]}
    assert flips["check spec.current.with_filter.damping"] == ("waived", "info")
    assert flips["check spec.current.damping"] == ("info", "pass")
    assert res["evaluations"] == 1
    assert res["config_hash"] == S.study_hash(default_params().to_dict(), res["skip_tables"])


def test_skipped_tables_change_no_verdict(nominal_items):
    """The falsify and montecarlo tables are left out because no claim or check reads them
    unless a search or a campaign runs."""
    assert set(S.load_spec().skip_tables) == {"falsify", "montecarlo"}
    perturbed = S.decide_items(S.load_config(None, ("falsify.warmup=40", "falsify.sigma0=0.25",
                                                    "montecarlo.runs=128")))
    assert perturbed == nominal_items


def test_committed_study_is_for_the_shipped_design():
    """A committed study (reports/sensitivity.json, which the committed report attaches) is the
    shipped design's; without one the committed report says that no study is attached."""
    path = REPORTS / "sensitivity.json"
    if not path.exists():
        pytest.skip("no committed sensitivity study (reports/sensitivity.json): the committed report states it is "
                    "not attached; `windrower-verify sensitivity --scheduler local --out reports/sensitivity.json` "
                    "and `report --sensitivity` attach one")
    doc = S.load_sensitivity(path)
    assert doc["config_hash"] == S.study_hash(default_params().to_dict(), doc["skip_tables"]), (
        "reports/sensitivity.json was computed for another configuration: rerun `windrower-verify sensitivity "
        "--scheduler local --out reports/sensitivity.json`")
    assert {a["key"] for a in doc["assumptions"]} == {
        k for k in assumptions() if k.split(".", 1)[0] not in doc["skip_tables"]}


@pytest.mark.parametrize("text, words", [
    ("{", "is not JSON"),
    ('{"schema": 9}', "'schema': expected an integer in [1, 1], found 9"),
    ('{"schema": 1, "config_hash": "x", "assumptions": {}, "evaluations": 1, "items_decided": 1, "items_flipped": []}',
     "assumptions"),
    ('{"schema": 1, "config_hash": "x", "assumptions": [], "evaluations": 1, "items_flipped": []}', "items_decided"),
])
def test_bad_sensitivity_file_is_exit_2(tmp_path, capsys, text, words):
    bad = tmp_path / "s.json"
    bad.write_text(text)
    assert main(["report", "--sensitivity", str(bad), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and words in err and "Traceback" not in err
    assert not (tmp_path / "rep").exists()


def test_unknown_assumption_key_is_exit_2(capsys):
    assert main(["sensitivity", "--key", "current.kpi"]) == 2
    assert "not an assumption" in capsys.readouterr().err


def test_attach_marks_a_study_of_another_configuration_stale(tmp_path, shipped_results):
    doc = {"schema": 1, "config_hash": "0" * 64, "assumptions": [], "evaluations": 0, "items_decided": 0,
           "items_flipped": []}
    p = tmp_path / "s.json"
    p.write_text(json.dumps(doc))
    assert S.attach(dict(shipped_results), p)["sensitivity"]["stale"] is True
    doc["config_hash"] = S.study_hash(shipped_results["config"], [])
    p.write_text(json.dumps(doc))
    assert S.attach(dict(shipped_results), p)["sensitivity"]["stale"] is False
    doc["skip_tables"] = ["falsify"]   # compared without the tables the study leaves out
    doc["config_hash"] = S.study_hash({k: v for k, v in shipped_results["config"].items() if k != "falsify"}, [])
    p.write_text(json.dumps(doc))
    assert S.attach(dict(shipped_results), p)["sensitivity"]["stale"] is False


def _threshold(config_path, base, override):
    """A fake evaluation: check x flips at stroke 45 mm, claim Y at 35 mm."""
    v = float(override.split("=")[1]) if override else 40.0
    return {"check x": "fail" if v >= 45 else "pass", "claim Y": "discrepancy" if v <= 35 else "reproduced"}


def test_dask_gives_the_same_study_as_a_local_run():
    distributed = pytest.importorskip("distributed")
    local = S.run_sensitivity(None, keys=["cylinder.plant.stroke"], evaluate=_threshold).to_dict()
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as client:
        on_dask = S.run_sensitivity(None, keys=["cylinder.plant.stroke"], evaluate=_threshold,
                                    scheduler=client).to_dict()
    assert on_dask == local
    flips = {f["item"]: f for f in local["assumptions"][0]["flips"]}
    assert flips["check x"]["end"] == "high" and flips["claim Y"]["end"] == "low"
    assert flips["check x"]["holds_to"] < 45 <= flips["check x"]["at"]
    assert flips["claim Y"]["at"] <= 35 < flips["claim Y"]["holds_to"]


from hypothesis import HealthCheck, given, settings, strategies as st

_json = st.recursive(st.none() | st.booleans() | st.integers(-5, 5) | st.floats(allow_nan=False, allow_infinity=False)
                     | st.text(max_size=6), lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c,
                                                                                             max_size=4), max_leaves=12)
_flip = st.fixed_dictionaries({"item": st.sampled_from(["check x", "claim Y", "check"]), "nominal": st.text(max_size=5),
                               "flipped": st.text(max_size=5)},
                              optional={"margin": _json, "at": _json, "holds_to": _json, "end": _json})
_assumption = st.fixed_dictionaries({"key": st.text(max_size=8), "flips": st.lists(_flip | _json, max_size=3)},
                                    optional={"tried": _json, "limited": _json, "nominal": _json, "stated": _json})


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=st.fixed_dictionaries({"schema": st.just(1), "config_hash": st.text(max_size=4),
                                  "assumptions": st.lists(_assumption | _json, max_size=3),
                                  "evaluations": st.integers(0, 9), "items_decided": st.integers(0, 9),
                                  "items_flipped": st.lists(_json, max_size=2)},
                                 optional={"skip_tables": _json, "relative": _json, "bisection_steps": _json}))
def test_fuzz_sensitivity_files_are_refused_or_shown(tmp_path_factory, doc):
    """Any JSON shaped roughly like a study is either refused (exit-2 error naming the key) or
    rendered by the report's view and the sign-off without an exception."""
    from windrower_verify.config import ConfigError
    from windrower_verify.report.render import _sensitivity_view
    from windrower_verify.report.signoff import sign_off
    p = tmp_path_factory.mktemp("s") / "s.json"
    p.write_text(json.dumps(doc))
    try:
        loaded = S.load_sensitivity(p)
    except ConfigError as exc:
        assert str(p) in str(exc)
        return
    results = {"sensitivity": dict(loaded, stale=False), "assumptions": {"a": "why"}}
    _sensitivity_view(results["sensitivity"])
    so = sign_off(results)          # the public sign-off (its nearest flips and assumptions read the study)
    assert isinstance(so["nearest"], list) and [a["key"] for a in so["assumed"]] == ["a"]
    S.format_table(loaded)


def test_analyze_refuses_a_bad_study_before_the_work(tmp_path, capsys, monkeypatch):
    """`analyze --sensitivity FILE` reads the file before any analysis runs."""
    import windrower_verify.results as results_mod

    def no_work(*a, **k):
        raise AssertionError("the analyses ran before the file was checked")
    monkeypatch.setattr(results_mod, "build_results", no_work)
    bad = tmp_path / "s.json"
    bad.write_text("[]")
    assert main(["analyze", "--sensitivity", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err


@pytest.mark.parametrize("option", ["--sensitivity", "--falsification"])
@pytest.mark.parametrize("kind", ["fifo", "directory", "nan", "huge integer"])
def test_hostile_report_inputs_are_exit_2_without_waiting(tmp_path, capsys, option, kind):
    """A FIFO is refused without waiting for a writer; a directory, NaN or a 5000-digit integer
    is an error naming the file, never a traceback."""
    import os
    p = tmp_path / "in.json"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "directory":
        p.mkdir()
    elif kind == "nan":
        p.write_text('{"schema": 1, "config_hash": "x", "assumptions": [], "evaluations": NaN, '
                     '"items_decided": 1, "items_flipped": []}')
    else:
        p.write_text('{"schema": 1, "evaluations": ' + "9" * 5000 + "}")
    assert main(["report", option, str(p), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and "Traceback" not in err
    assert not (tmp_path / "rep").exists()


def test_replay_of_a_fifo_is_exit_2(tmp_path, capsys):
    import os
    p = tmp_path / "cex.json"
    os.mkfifo(p)
    assert main(["simulate", "--replay", str(p)]) == 2
    assert "FIFO" in capsys.readouterr().err
