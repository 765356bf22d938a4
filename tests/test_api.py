"""The Python API (windrower_verify.analyze / load_results / gate) and its records."""

import inspect
import json
import runpy
from pathlib import Path

import pytest

import windrower_verify as wv
from windrower_verify import api
from windrower_verify.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "reports" / "results.json"


@pytest.fixture(scope="module")
def committed():
    return wv.load_results(COMMITTED)


def test_results_round_trip_exactly(committed):
    doc = json.loads(COMMITTED.read_text(encoding="utf-8"))
    assert committed.to_dict() == doc
    assert wv.Results.from_dict(committed.to_dict()) == committed
    for name, loop in committed.loops.items():
        assert api.LoopRecord.from_dict(loop.to_dict(), name).to_dict() == loop.to_dict()


def test_loops_by_catalogue_name_with_fields_as_attributes(committed):
    doc = json.loads(COMMITTED.read_text(encoding="utf-8"))
    cur = committed.loops["current"]
    # Sec. 2.3: "The system is stable when 0 < Kpi < 56" (the committed interval, read back)
    assert cur.gain_interval == tuple(doc["loops"]["current"]["gain_interval"])
    assert cur.gain_key == "current.kpi" and cur.gain == 9.4
    assert cur.poles[0] == complex(*doc["loops"]["current"]["poles"][0])
    assert cur.robust["method"] == doc["loops"]["current"]["robust"]["method"]   # any member is an attribute
    assert committed.loops["cylinder.branch1"].to_dict() == doc["loops"]["cylinder"]["branches"]["1"]
    assert committed.loops["velocity.with_delay"].to_dict() == doc["loops"]["velocity"]["with_delay"]
    assert committed.lmi["status"] == doc["lmi"]["status"]
    with pytest.raises(AttributeError, match="no member"):
        cur.no_such_member
    with pytest.raises(TypeError):
        cur.document["gain"] = 1.0  # read-only


def test_records_print_and_render(committed):
    text = repr(committed)
    assert "current.kpi = 9.4" in text and "LMI" in text
    assert committed._repr_html_().startswith("<p>") and "<table>" in committed._repr_html_()
    assert "stable for" in repr(committed.loops["current"])


def test_gate_over_results_is_the_gates(committed, shipped_checked):
    report = wv.gate(committed)
    assert report.exit_code in (0, 1) and report.passed == (report.exit_code == 0)
    ids = [c.id for c in report.checks]
    assert ids == [c["id"] for c in committed.checks]
    assert [c.status for c in report.checks] == [c["status"] for c in committed.checks]
    assert all(not c.passed for c in report.failing)
    assert "GateReport(" in repr(report) and "<table>" in report._repr_html_()


def test_analyze_through_the_api(shipped_results, retuned_gate_document):
    from windrower_verify.environment import RUN_KEYS
    r = wv.analyze(overrides={"current.kpi": 12.0}, scope="gate")  # as --set current.kpi=12
    assert r.loops["current"].gain == 12.0 and r.config["current"]["kpi"] == 12.0
    # the interval does not depend on the configured gain (Sec. 2.3, 0 < Kpi < 56)
    assert r.loops["current"].gain_interval == tuple(shipped_results["loops"]["current"]["gain_interval"])
    # the API's document is the results builder's, member for member (the run's own keys aside)
    doc = r.to_dict()
    for d in (doc, retuned_gate_document):
        d["versions"] = {k: v for k, v in d["versions"].items() if k not in RUN_KEYS}
    assert doc == json.loads(json.dumps(retuned_gate_document))


def test_bad_input_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no_such"):
        wv.analyze(overrides=["current.no_such=1"])
    bad = tmp_path / "r.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match="not JSON"):
        wv.load_results(bad)
    bad.write_text("{}")
    with pytest.raises(ConfigError, match="not a results document"):
        wv.load_results(bad)


def test_public_names_have_numpydoc_docstrings():
    for name in api.__all__:
        obj = getattr(api, name)
        doc = inspect.getdoc(obj)
        assert doc and len(doc.split()) >= 5, f"{name} has no docstring"
        if inspect.isfunction(obj):
            params = [p for p in inspect.signature(obj).parameters]
            assert "Parameters\n----------" in doc and "Returns\n-------" in doc, name
            for p in params:
                assert p in doc, f"{name}: parameter {p!r} undocumented"
    for name in ("analyze", "load_results"):
        assert inspect.getdoc(getattr(wv, name)), name
    assert callable(wv.gate) and inspect.getdoc(wv.gate)


def test_the_example_script_runs(capsys):
    mod = runpy.run_path(str(ROOT / "analyses" / "api_example.py"))
    assert mod["main"]([str(COMMITTED)]) == 0
    out = capsys.readouterr().out
    assert "current" in out and "gate:" in out
