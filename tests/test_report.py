"""The stability report (report/): contents, self-containment, determinism.

The end-to-end tests run ``cmd_report`` on the shipped design (every analysis and every
figure); the hand-made document at the top only unit-tests the rendering.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest

from windrower_verify.report import render
from windrower_verify.report import write_report
from windrower_verify.config import ConfigError

TEMPLATES = Path(render.__file__).resolve().parent / "templates"


@pytest.fixture(autouse=True)
def _no_epoch(monkeypatch):
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)


# --------------------------------------------------------------------------- hand-made document

def _loop(name, gain_key, gain, **kw):
    L = {"name": name, "title": f"title of {name}", "gain_key": gain_key, "gain": gain, "dt": 0.01,
         "gain_interval": [0.0, 56.123], "gain_interval_exact": ["0", "56123/1000"],
         "poles": [[0.2711, 0.2522], [0.2711, -0.2522]], "spectral_radius": 0.37031, "damping_ratio": 0.80111,
         "natural_frequency": 124.5, "settling_time_5pct": 0.0301, "step": {"settling_time_5pct": 0.03,
         "overshoot": 0.0153, "steady_state_error": 0.0}, "margins": {"gain_margin": 5.97, "gain_margin_db": 15.52,
         "phase_margin_deg": 65.77, "wgc": 59.01, "wpc": 314.2}, "stable": True, "variants": {}}
    L.update(kw)
    return L


def _doc():
    regions = {"1A": _loop("cylinder.branch1.A", "cylinder.branch1.kcp", 35.1),
               "1B": _loop("cylinder.branch1.B", "cylinder.branch1.kcp", 35.1, damping_ratio=0.66651)}
    br = dict(regions["1B"], regions=regions, worst_region="B")
    return {
        "schema_version": 1, "config": {"current": {"kpi": 9.4}, "specs": {"current_damping": 0.707}},
        "config_hash": "abc123", "assumptions": {"current.kpi": "because <reasons> & more"},
        "versions": {"python": "3.11.7", "control": "0.10.2"},
        "loops": {"current": _loop("current", "current.kpi", 9.4,
                                   variants={"with_filter": _loop("current.with_filter", "current.kpi", 9.4)}),
                  "cylinder": {"branches": {"1": br}},
                  "velocity": dict(_loop("velocity", "velocity.kp", 0.15),
                                   with_delay=_loop("velocity.with_delay", "velocity.kp", 0.15))},
        "regions": {"1A": {"verdict": "stable", "argument": "Jury conditions hold"},
                    "2A": {"verdict": "marginally-stable", "argument": "blocked"}},
        "lmi": {"status": "feasible", "certificate_verified": True, "margin": 0.000272, "decay_rate": 0.35},
        "claims": [{"id": "A-OK", "source": "Sec. 1", "kind": "model", "printed": "p", "verdict": "reproduced",
                    "paper": "1", "computed": "1.0", "note": "fine"},
                   {"id": "B-BAD", "source": "Sec. 2", "kind": "model", "printed": "p", "verdict": "discrepancy",
                    "paper": "2", "computed": "3", "note": "off by | one"}],
        "validation": [{"id": "V-1", "analysis": 0.03, "simulation": 0.031, "agrees": True, "note": "n"}],
        "checks": [],
    }


def _svg(path: Path, label: str) -> Path:
    path.write_text('<?xml version="1.0" encoding="utf-8" standalone="no"?>\n'
                    '<!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" "http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd">\n'
                    '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" width="10pt" '
                    'height="10pt" viewBox="0 0 10 10"><metadata><dc:date>2026-01-01</dc:date></metadata>'
                    f'<defs><clipPath id="p1"><rect width="5" height="5"/></clipPath></defs>'
                    f'<g clip-path="url(#p1)"><text>{label}</text></g></svg>\n')
    return path


def test_write_report_outputs_and_sections(tmp_path):
    figs = {"rlocus.current": {"path": _svg(tmp_path / "a.svg", "AAA"), "caption": "root locus of current"},
            "rlocus.cylinder.branch1.A": _svg(tmp_path / "b.svg", "BBB"),
            "sim.field-path": {"absent": "the simulator is not installed", "caption": "field path"}}
    out = tmp_path / "rep"
    write_report(_doc(), out, figs)
    html = (out / "index.html").read_text()
    md = (out / "report.md").read_text()
    assert json.loads((out / "results.json").read_text())["config_hash"] == "abc123"
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["rlocus.current.svg", "rlocus.cylinder.branch1.A.svg"]
    for title in ("Current loop", "Cylinder position loop", "Switched-system certificate", "Velocity loop",
                  "validation", "Claims ledger", "Assumptions", "Configuration", "versions"):
        assert title in html and title in md, title
    # figures inline, each with its own ids; no metadata (dates), no doctype inside the page
    assert html.count("<svg") == 2 and "AAA" in html and "BBB" in html
    assert "<metadata>" not in html and "2026-01-01" not in html and html.count("<!DOCTYPE") == 1
    assert 'id="frlocuscurrent-p1"' in html and "url(#frlocuscurrent-p1)" in html
    assert "the simulator is not installed" in html and "the simulator is not installed" in md
    assert "![root locus of current](figures/rlocus.current.svg)" in md
    # every number comes from the document
    for text in ("0 &lt; Kpi &lt; 56.123", "0.2711 ± j0.2522", "0.8011", "0.6665", "65.77°", "0.000272",
                 "abc123", "3.11.7", "Jury conditions hold", "marginally-stable"):
        assert text in html, text
    assert "because &lt;reasons&gt; &amp; more" in html
    assert "off by \\| one" in md


def test_claims_discrepancies_first(tmp_path):
    out = tmp_path / "rep"
    write_report(_doc(), out, {})
    html = (out / "index.html").read_text()
    assert html.index("B-BAD") < html.index("A-OK")
    md = (out / "report.md").read_text()
    assert md.index("`B-BAD`") < md.index("`A-OK`")


def test_html_is_self_contained(tmp_path):
    out = tmp_path / "rep"
    write_report(_doc(), out, {"rlocus.current": _svg(tmp_path / "a.svg", "A")})
    html = (out / "index.html").read_text()
    assert not re.search(r"<(script|link|img|iframe|object|embed)\b", html)
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:|//|file:)""", html)
    assert "@import" not in html and "url(http" not in html
    assert "<style>" in html and "@media print" in html


def test_missing_sections_are_said(tmp_path):
    doc = _doc()
    doc["lmi"], doc["regions"], doc["validation"] = {}, {}, []
    out = tmp_path / "rep"
    write_report(doc, out, {})
    html = (out / "index.html").read_text()
    assert "no switched-system (LMI) section" in html
    assert "no per-region verdicts" in html
    assert "no validation entries" in html


def test_numbers_follow_the_document(tmp_path):
    doc = _doc()
    doc["loops"]["current"]["damping_ratio"] = 0.123456
    doc["loops"]["current"]["gain_interval"] = [0.0, 77.77]
    out = tmp_path / "rep"
    write_report(doc, out, {})
    html = (out / "index.html").read_text()
    assert "0.1235" in html and "0 &lt; Kpi &lt; 77.77" in html and "0.8011" not in html.split("Cylinder")[0]


def test_templates_type_no_result():
    """No printed or computed result is typed into a template: the paper's numbers must
    reach the page through the results document."""
    paper_numbers = ["0.707", "56", "808", "35.1", "9.4", "0.27", "0.25", "0.85", "0.13", "0.44", "0.96",
                     "0.017", "0.03", "0.15", "0.276", "11.3", "78.9", "-15"]
    for t in TEMPLATES.glob("*.j2"):
        text = re.sub(r"\{\{.*?\}\}|\{%.*?%\}", "", t.read_text(), flags=re.S)
        for n in paper_numbers:
            assert not re.search(rf"(?<![\w.]){re.escape(n)}(?![\w.])", text), (t.name, n)


def test_date_only_with_source_date_epoch(tmp_path, monkeypatch):
    out = tmp_path / "a"
    write_report(_doc(), out, {})
    assert not re.search(r"20\d\d-\d\d-\d\d", (out / "index.html").read_text())
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    out2 = tmp_path / "b"
    write_report(_doc(), out2, {})
    assert "generated 2023-11-14 22:13 UTC" in (out2 / "index.html").read_text()


def test_write_report_is_deterministic_and_drops_stale_figures(tmp_path):
    figs = {"rlocus.current": _svg(tmp_path / "a.svg", "A"), "rlocus.velocity": _svg(tmp_path / "b.svg", "B")}
    a, b = tmp_path / "x", tmp_path / "y"
    write_report(_doc(), a, figs)
    write_report(copy.deepcopy(_doc()), b, dict(reversed(list(figs.items()))))
    for name in ("index.html", "report.md", "results.json", "figures/rlocus.current.svg"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    write_report(_doc(), a, {"rlocus.current": figs["rlocus.current"]})
    assert [p.name for p in (a / "figures").iterdir()] == ["rlocus.current.svg"]


# --------------------------------------------------------------------------- the shipped design

@pytest.fixture(scope="module")
def shipped_report(committed_render):
    """The shipped design's report as the committed one is rendered (conftest), once per session."""
    return committed_render


def test_shipped_report_contents(shipped_report):
    out = shipped_report
    doc = json.loads((out / "results.json").read_text())
    html = (out / "index.html").read_text()
    md = (out / "report.md").read_text()
    figs = sorted(p.name for p in (out / "figures").iterdir())
    # a root locus for every loop and every branch region, inline
    for name in ("current", "current.with_filter", "cylinder.branch1.A", "cylinder.branch1.B",
                 "cylinder.branch2.A", "cylinder.branch3.B", "cylinder.branch4.A", "cylinder.branch4.B",
                 "velocity", "velocity.with_delay"):
        assert f"rlocus.{name}.svg" in figs, name
    # Fig. 10: the branches that drive both valve sides, regions 1A and 1B overlaid
    for b in (1, 4):
        svg = (out / "figures" / f"rlocus.cylinder.branch{b}.svg").read_text()
        assert "region 1A" in svg and "region 1B" in svg
    # one style: every figure's text in the one font family of plotstyle
    import re
    from windrower_verify import plotstyle
    for f in figs:
        fams = set(re.findall(r"font-family: ?([^;\"]+)", (out / "figures" / f).read_text()))
        assert fams <= {f"'{plotstyle.RC['font.family']}'"}, (f, fams)
    # the field path with Sec. 3.3's band about the setpoint
    band = doc["figure_data"]["scenarios"]["field-path"]["meta"]["paper_band"]
    assert f"±{band:.0%} of the setpoint (Sec. 3.3)" in (out / "figures" / "sim.field-path.svg").read_text()
    assert html.count("<svg") == len(figs)
    for f in figs:
        assert f"figures/{f}" in md and f"figures/{f}" in html
    # every claim, every assumption, the hash and the versions
    for c in doc["claims"]:
        assert c["id"] in html and c["id"] in md
    for k in doc["assumptions"]:
        assert k in html and k in md
    assert doc["config_hash"] in html and doc["config_hash"] in md
    for pkg, ver in doc["versions"].items():
        assert pkg in html and (ver is None or str(ver) in html)
    # the gate's checks are in the shipped report's results
    assert doc["checks"] and {c["id"] for c in doc["checks"]} >= {"stability.current", "switched.certificate"}
    # numbers from the document
    cur = doc["loops"]["current"]
    assert render.interval_text(cur["gain_interval"], cur["gain_key"]).replace("<", "&lt;") in html
    assert render.poles_text(cur["poles"]) in html


def test_report_is_deterministic(shipped_report):
    """The same results document renders to the same bytes: tests/test_committed_report.py
    compares this session's render with the committed one, which an earlier process wrote
    (the document's own determinism is test_cli's).  Here: the render names no temporary path
    and no date, which would differ from process to process."""
    for f in sorted(p for p in shipped_report.rglob("*") if p.is_file() and p.suffix in (".html", ".md", ".json")):
        text = f.read_text(encoding="utf-8")
        assert "/tmp/" not in text and "pytest-of-" not in text, f.name
        assert "· generated" not in text, f.name   # a date only with SOURCE_DATE_EPOCH


# --------------------------------------------------------------------------- sign-off

def _html(tmp_path, doc) -> str:
    write_report(doc, tmp_path, {})
    return (tmp_path / "index.html").read_text()


def test_sign_off_is_first_and_names_every_failing_item(tmp_path, shipped_checked):
    """A failing check, a disagreeing claim and a disagreeing validation entry are each named
    in the sign-off with a link to the row that reports them, and that row has the anchor."""
    from windrower_verify.report.signoff import sign_off

    doc = copy.deepcopy(shipped_checked)
    ok = sign_off(doc)
    assert ok["verdict"]["ok"] and ok["verdict"]["counts"]["fail"] == 0
    doc["checks"][0] = dict(doc["checks"][0], status="fail", passed=False, detail="made to fail")
    doc["validation"][0] = dict(doc["validation"][0], agrees=False)
    so = sign_off(doc)
    assert not so["verdict"]["ok"] and "1 gate check failed" in so["verdict"]["text"]
    hrefs = {a["href"] for a in so["attention"]}
    cid, vid = doc["checks"][0]["id"], doc["validation"][0]["id"]
    bad_claims = [c["id"] for c in doc["claims"] if c["verdict"] == "discrepancy"]
    assert bad_claims and f"#check-{cid}" in hrefs and f"#validation-{vid}" in hrefs
    assert all(f"#claim-{c}" in hrefs for c in bad_claims)
    html = _html(tmp_path, doc)
    assert html.index('id="sign-off"') < html.index('id="summary"') < html.index('id="current"')
    for h in hrefs:
        assert f'href="{h}"' in html and f'id="{h[1:]}"' in html, h
    assert "Not ready to sign" in html


def test_sign_off_lists_what_is_proved_simulated_assumed_and_not_covered(shipped_checked):
    from windrower_verify.report.signoff import sign_off

    so = sign_off(shipped_checked)
    proved = " ".join(i["what"] + i.get("how", "") for i in so["proved"])
    numeric = " ".join(i["what"] + i.get("how", "") for i in so["numeric"])
    # the exact bounds are proved, with their method; grid-located robust bounds are not
    assert "current (+ filter Gf): stable for 0 < Kpi < 44.151" in proved and "certified-interval" in proved
    assert "exact rational arithmetic" in proved
    assert "robustly stable for 0 < Kpi < 31.244" in numeric and "31.244" not in proved
    assert "256 runs" in numeric and "spec.cascade.velocity.overshoot" in numeric
    assert any(i["what"].startswith("current.plant_gain:") for i in so["assumed"])
    nc = " ".join(i["what"] for i in so["not_covered"])
    assert "no falsification search" in nc and "direct realisation" in nc


def test_certificate_section_shows_the_matrix_and_the_exact_checks(tmp_path, shipped_checked):
    html = _html(tmp_path, copy.deepcopy(shipped_checked))
    lmi = shipped_checked["lmi"]
    for row in lmi["certificate"]["P_exact"]:
        for x in row:
            assert x in html
    for item in lmi["exact_check"]["items"]:
        assert render.num(item["min_pivot"], 4) in html
    assert "[2 entries]" not in html and "entries]" not in html
    assert "Further figures of the analysis" not in html
    assert "Destabilising switching sequence" in html and "none found" in html


def test_sensitivity_table_comes_from_the_document(tmp_path, shipped_checked):
    doc = copy.deepcopy(shipped_checked)
    doc["sensitivity"] = {"schema": 1, "config_hash": doc["config_hash"], "stale": False, "relative": 0.2,
                          "bisection_steps": 4, "skip_tables": ["falsify"], "evaluations": 7, "items_decided": 119,
                          "items_flipped": ["check stability.current"],
                          "assumptions": [{"key": "current.plant_gain", "nominal": 0.05, "stated": "±20 %",
                                           "tried": [{"end": "low", "value": 0.04}], "limited": [],
                                           "flips": [{"item": "check stability.current", "nominal": "pass",
                                                      "flipped": "fail", "end": "high", "at": 0.0577123,
                                                      "holds_to": 0.0571, "margin": 0.154}]},
                                          {"key": "sim.switching", "nominal": True, "stated": "the other value",
                                           "tried": [], "limited": [], "flips": []}]}
    html = _html(tmp_path, doc)
    sec = html[html.index('<section id="sensitivity">'):]
    assert "0.0577123" in sec and "119 items" in sec and 'href="#check-stability.current"' in sec and "+15.4 %" in sec
    assert 'id="sens-sim.switching"' in sec and "Stale" not in sec
    assert json.loads((tmp_path / "sensitivity.json").read_text())["evaluations"] == 7
    doc["sensitivity"]["stale"] = True
    assert "Stale:" in _html(tmp_path / "b", doc)


def test_sign_off_names_the_smallest_assumption_change_that_fails_a_check(shipped_checked):
    from windrower_verify.report.signoff import sign_off

    doc = copy.deepcopy(shipped_checked)
    doc["sensitivity"] = {"assumptions": [
        {"key": "a.x", "flips": [{"item": "check c1", "nominal": "pass", "flipped": "fail", "margin": -0.1},
                                 {"item": "claim K", "nominal": "reproduced", "flipped": "discrepancy", "margin": 0.01}]},
        {"key": "b.y", "flips": [{"item": "check c2", "nominal": "pass", "flipped": "fail", "margin": 0.05},
                                 {"item": "check c3", "nominal": "info", "flipped": "fail", "margin": 0.001}]}]}
    near = sign_off(doc)["nearest"]
    assert [n["short"] for n in near] == ["c2: b.y +5 %", "c1: a.x -10 %"]   # claims and info checks left out
    assert near[0]["href"] == "#sens-b.y"


def test_falsification_file_in_the_report(tmp_path, shipped_checked, capsys):
    """`report --falsification FILE`: the section comes from the file, the claims cite it, the
    gate's falsify checks name the report's copy, the sign-off says the other checks pass."""
    from windrower_verify.cli import main
    from windrower_verify.config import default_params
    from windrower_verify.falsify.replay import write_counterexamples
    from windrower_verify.gate import run_gate
    from windrower_verify.report.signoff import sign_off
    from windrower_verify.results import attach_falsification

    # a file that does not replay is refused (issue 26: handed-in files are re-checked, not believed)
    point = {"experiment": "field", "overrides": {}, "scenario": {"experiment": "field", "terrain_scale": 1.0},
             "config_overrides": {}, "robustness": -2.5, "config_hash": shipped_checked["config_hash"]}
    sec = {"VEL-FIELD-BAND": {"falsified": True, "simulations_to_violation": 3, "budget": 20, "seed": 0,
                              "min_robustness": -2.5, "counterexample": point, "closest": point,
                              "robustness_unit": "multiples of 'field_band'",
                              "random": {"falsified": False, "min_robustness": 0.4, "simulations_to_violation": None}}}
    f = write_counterexamples(sec, tmp_path / "cex.json", budget=20, seed=0)
    with pytest.raises(ConfigError, match="VEL-FIELD-BAND.counterexample.robustness.*does not replay"):
        attach_falsification(default_params(), copy.deepcopy(shipped_checked), f)
    # the committed search replays: its section, and the claims cite it
    f = Path(__file__).resolve().parents[1] / "reports" / "falsification.json"
    doc = attach_falsification(default_params(), copy.deepcopy(shipped_checked), f)
    e = doc["falsification"]["VEL-FIELD-BAND"]
    note = next(c["note"] for c in doc["claims"] if c["id"] == "VEL-FIELD")
    assert f"VEL-FIELD-BAND falsified after {e['simulations_to_violation']} of {e['budget']}" in note
    doc = run_gate(default_params(), results=doc, replay_file="falsification.json").results_with_checks()
    fc = next(c for c in doc["checks"] if c["id"] == "falsify.VEL-FIELD-BAND")
    assert fc["status"] == "fail" and "falsification.json" in fc["detail"]
    so = sign_off(doc)
    assert not so["verdict"]["ok"] and "counterexamples of the falsification search" in so["verdict"]["detail"]
    assert not any("stale" in a["what"] for a in so["attention"])
    for k in ("counterexample", "closest"):   # searched on another configuration
        doc["falsification"]["VEL-FIELD-BAND"][k]["config_hash"] = "0" * 64
    assert any("falsification search is stale" in a["what"] for a in sign_off(doc)["attention"])
    # the command line: both sources at once, or a file that is not a counterexample file, is exit 2
    assert main(["report", "--falsification", str(f), "--falsify-budget", "5", "--out", str(tmp_path / "r")]) == 2
    assert "choose one" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "nope"}')
    assert main(["report", "--falsification", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert str(bad) in capsys.readouterr().err and not (tmp_path / "r").exists()


def test_cascade_section_reads_the_document(tmp_path, shipped_checked):
    """Issue 23: the report shows each gain's interval alone and inside the cascade and the
    time-scale separation, every number from ``cascade.linear``; absent, it says so."""
    doc = copy.deepcopy(shipped_checked)
    c = doc["cascade"]["linear"]["combinations"]["branch1.1A"]
    c["intervals"]["cylinder.branch1.kcp"]["cascade"] = [0.0, 123.456]
    c["time_scales"]["cascade_over_outer"] = 7.654321
    write_report(doc, tmp_path / "r", {})
    md = (tmp_path / "r" / "report.md").read_text()
    html = (tmp_path / "r" / "index.html").read_text()
    for text in (md, html):
        sec = text[text.index("The cascade as one system"):]
        assert "123.456" in sec and "7.654" in sec and "branch4.1B" in sec
        assert "808.04" in sec            # the loop alone beside it
    del doc["cascade"]["linear"]
    write_report(doc, tmp_path / "s", {})
    assert "no lifted cascade" in (tmp_path / "s" / "report.md").read_text()
