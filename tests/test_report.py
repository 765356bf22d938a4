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
    html = (out2 / "index.html").read_text()
    assert '<th scope="row">generated</th><td>2023-11-14 22:13 UTC</td>' in html
    assert "| generated | 2023-11-14 22:13 UTC |" in (out2 / "report.md").read_text()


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
    raw = (out / "index.html").read_text()
    html = _plain(raw)
    md = (out / "report.md").read_text()
    # a signable size: under 1.5 MB of HTML for the shipped design (issue 25: it was 3.3 MB)
    assert len(raw.encode()) < 1_500_000, len(raw.encode())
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
    from windrower_verify.figures import style as plotstyle
    for f in figs:
        fams = set(re.findall(r"font-family: ?([^;\"]+)", (out / "figures" / f).read_text()))
        assert fams <= {f"'{plotstyle.RC['font.family']}'"}, (f, fams)
    # the field path with Sec. 3.3's band about the setpoint
    band = doc["figure_data"]["scenarios"]["field-path"]["meta"]["paper_band"]
    assert f"±{band:.0%} of the setpoint (Sec. 3.3)" in (out / "figures" / "sim.field-path.svg").read_text()
    same = raw.count("the same drawing as")   # identical figures are inlined once
    assert html.count("<svg") == len(figs) - same and same <= 3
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
        assert not re.search(r"20\d\d-\d\d-\d\d \d\d:\d\d UTC", text), f.name   # a date only with SOURCE_DATE_EPOCH
    assert "not stamped (SOURCE_DATE_EPOCH unset" in (shipped_report / "index.html").read_text()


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
    assert not so["verdict"]["ok"] and so["verdict"]["text"].startswith("Not ready to sign: 1 of the ")
    hrefs = {a["href"] for a in so["attention"]}
    cid, vid = doc["checks"][0]["id"], doc["validation"][0]["id"]
    bad_claims = [c["id"] for c in doc["claims"] if c["verdict"] == "discrepancy"]
    assert bad_claims and f"#check-{cid}" in hrefs and f"#validation-{vid}" in hrefs
    assert all(f"#claim-{c}" in hrefs for c in bad_claims)
    html = _html(tmp_path, doc)
    assert html.index('id="sign-off"') < html.index('id="decision"') < html.index('id="details"') < html.index('id="current"')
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
    sec = html[html.index('<section id="sensitivity" class="appendix">'):]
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


# --------------------------------------------------------------------------- the verdict, its scope, the title block

def _plain(html: str) -> str:
    """The page without the identifiers' break markup (render.ids), to look for text in it."""
    return re.sub(r'<wbr>|<span class="nb">|</span>|<code class="id">|</code>', "", html)


def _checked(statuses):
    doc = _doc()
    doc["checks"] = [{"id": f"{fam}.x{i}", "status": st, "passed": st == "pass", "detail": f"d{i}"}
                     for i, (fam, st) in enumerate(statuses)]
    return doc


def test_verdict_is_one_of_two_and_its_counts_add_up():
    from windrower_verify.report.signoff import NOT_READY, READY, sign_off

    ok = sign_off(_checked([("stability", "pass"), ("stability", "pass"), ("validation", "info")]))["verdict"]
    assert ok["ok"] and ok["word"] == READY and ok["text"].startswith(READY + ":")
    assert "all 2 gated checks pass" in ok["text"] and "over the 3 checks this document carries" in ok["text"]
    # what the document does not include is part of the verdict's sentence
    assert "not included: falsification search, Monte-Carlo campaign, sensitivity study, whole cascade" in ok["text"]
    statuses = [("stability", "pass"), ("spec", "fail"), ("spec", "inconclusive"), ("spec", "waived"),
                ("validation", "info"), ("falsify", "pass")]
    so = sign_off(_checked(statuses))
    n = so["verdict"]["counts"]
    assert not so["verdict"]["ok"] and so["verdict"]["word"] == NOT_READY
    assert (n["pass"], n["fail"], n["inconclusive"], n["waived"], n["info"]) == (2, 1, 1, 1, 1)
    assert n["pass"] + n["fail"] + n["inconclusive"] + n["waived"] + n["info"] == n["total"] == len(statuses)
    assert n["gated"] == n["total"] - n["info"] == 5
    assert "1 of the 5 gated checks fail and 1 are inconclusive (2 pass, 1 waived)" in so["verdict"]["text"]
    # one row per family, in the gate's order, each adding up, together the whole
    fams = so["families"]
    assert [f["family"] for f in fams] == ["stability", "spec", "validation", "falsify"]
    assert sum(f["total"] for f in fams) == n["total"]
    assert all(f["pass"] + f["fail"] + f["inconclusive"] + f["waived"] + f["info"] == f["total"] for f in fams)
    # the scope's check counts add up to the document's checks too
    assert sum(r["checks"] for r in so["scope"]) == n["total"]


def test_a_status_the_sign_off_does_not_know_blocks_it_and_no_checks_is_not_ready():
    from windrower_verify.report.signoff import NOT_READY, sign_off

    v = sign_off(_checked([("stability", "pass"), ("spec", "skipped")]))["verdict"]
    assert not v["ok"] and v["counts"]["skipped"] == 1 and "1 with status 'skipped'" in v["text"]
    v = sign_off(_doc())["verdict"]
    assert not v["ok"] and v["text"].startswith(NOT_READY) and "no gate checks" in v["text"]
    doc = _checked([("stability", "pass")])
    doc["checks"].append({"id": "stability.old", "passed": False, "detail": "a document without statuses"})
    v = sign_off(doc)["verdict"]
    assert not v["ok"] and v["counts"]["fail"] == 1


def test_scope_names_each_attached_study_with_its_configuration_and_staleness():
    from windrower_verify.report.signoff import scope

    doc = _checked([("stability", "pass"), ("falsify", "fail")])
    point = {"config_hash": "abc123", "robustness": -1.0}
    doc["falsification"] = {"VEL-SSE": {"falsified": True, "budget": 20, "seed": 3, "counterexample": point,
                                        "generated": "2026-01-02"}}
    doc["sensitivity"] = {"config_hash": "ffff0000ffff1111", "stale": True, "evaluations": 9, "assumptions": []}
    rows = {r["name"]: r for r in scope(doc)}
    f = rows["falsification search"]
    assert f["included"] and f["checks"] == 1 and f["hash"] == "abc123" and not f["stale"]
    assert f["date"] == "2026-01-02" and "1 of 1 requirement falsified; 20 simulations each, seed 3" in f["detail"]
    s = rows["sensitivity study"]   # stale: named, with its hash, but not included
    assert not s["included"] and s["stale"] and s["hash"] == "ffff0000ffff" and "stale, not included" in s["detail"]
    assert not rows["Monte-Carlo campaign"]["included"] and not rows["whole cascade"]["included"]
    point["config_hash"] = "0" * 64   # searched on another configuration
    f = {r["name"]: r for r in scope(doc)}["falsification search"]
    assert f["stale"] and not f["included"] and "searched on configuration 000000000000" in f["detail"]


def test_a_stale_attachment_is_not_included_and_a_stale_search_is_not_signable():
    """Issue 25: a falsification search, campaign or sensitivity study whose configuration
    hash or tool version differs from the document's is not silently "included": the
    sign-off says it is stale, the verdict's scope lists it as not included, and a stale
    part that carries gated checks (the falsify.REQ checks: of another design) is not ready
    to sign."""
    from windrower_verify.report.signoff import NOT_READY, READY, sign_off, staleness

    doc = _checked([("stability", "pass"), ("falsify", "pass")])
    doc["versions"]["windrower_verify"] = "0.3.0"
    point = {"config_hash": "abc123", "robustness": 0.5}
    doc["falsification"] = {"VEL-SSE": {"falsified": False, "budget": 20, "seed": 3, "closest": point}}
    doc["robustness"] = {"runs": 8, "seed": 0, "config_hash": "abc123", "fraction_meeting": {}}
    doc["sensitivity"] = {"config_hash": "abc123", "stale": False, "evaluations": 9, "assumptions": [],
                          "windrower_verify": "0.3.0"}
    so = sign_off(doc)
    assert staleness(doc) == {} and so["verdict"]["ok"] and so["verdict"]["word"] == READY
    assert "not included: whole cascade" in so["verdict"]["text"]
    assert not any("stale" in a["what"] for a in so["attention"])

    # the same document with each part computed elsewhere
    point["config_hash"] = "f" * 64                              # the search: another configuration
    doc["robustness"]["config_hash"] = "e" * 64                  # the campaign: another configuration
    doc["sensitivity"]["windrower_verify"] = "0.2.0"             # the study: another tool version
    stale = staleness(doc)
    assert set(stale) == {"falsification search", "Monte-Carlo campaign", "sensitivity study"}
    assert "ffffffffffff" in stale["falsification search"] and "abc123" in stale["falsification search"]
    assert "eeeeeeeeeeee" in stale["Monte-Carlo campaign"]
    assert "windrower-verify 0.2.0 (this document's: 0.3.0)" in stale["sensitivity study"]
    so = sign_off(doc)
    rows = {r["name"]: r for r in so["scope"]}
    for name in stale:
        assert rows[name]["stale"] and not rows[name]["included"], name
        assert any(a["what"] == f"the {name} is stale" for a in so["attention"]), name
    v = so["verdict"]
    assert not v["ok"] and v["word"] == NOT_READY and v["text"].startswith(NOT_READY + ":")
    assert ("not included: falsification search (stale), Monte-Carlo campaign (stale), sensitivity study (stale), "
            "whole cascade") in v["text"]
    assert "the falsification search (1 gated checks) is stale" in v["text"]
    assert not so["sensitivity"] and so["nearest"] == []   # a stale study's flips are not this design's
    # stale parts that carry no gated check (reported, not gated) leave the verdict to the checks
    del doc["falsification"]
    doc["checks"] = [c for c in doc["checks"] if not c["id"].startswith("falsify.")]
    v = sign_off(doc)["verdict"]
    assert v["ok"] and "Monte-Carlo campaign (stale), sensitivity study (stale)" in v["text"]
    # a stale tool version of the search counts too
    doc["falsification"] = {"VEL-SSE": {"falsified": False, "closest": {"config_hash": "abc123"},
                                        "windrower_verify": "0.1.0"}}
    assert "windrower-verify 0.1.0" in staleness(doc)["falsification search"]


def test_title_block_reads_versions_inputs_and_the_difference_from_the_shipped_design(tmp_path, monkeypatch):
    from windrower_verify.config import default_params
    from windrower_verify.report.signoff import title_block

    doc = _checked([("stability", "pass")])
    t = title_block(doc)
    assert t["commit"] == "not recorded in this document" and t["tool"] is None and t["python"] == "3.11.7"
    assert t["environment"] == [("control", "0.10.2")]
    doc["config"] = default_params().with_overrides({"velocity.kp": 0.2}).to_dict()
    doc["versions"] = dict(doc["versions"], windrower_verify="9.9", git_commit=None, numba="0.60")
    doc["inputs"] = {"config_file": "gains.toml", "overrides": ["velocity.kp=0.2"]}
    t = title_block(doc)
    assert t["commit"] == "none (not run from a git checkout)" and t["gain_file"] == "gains.toml"
    assert t["diff"] == [("velocity.kp", "0.15", "0.2")] and ("numba", "0.60") in t["environment"]
    doc["versions"]["git_commit"] = "fa3aa59" + "0" * 33
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    html = _plain(_html(tmp_path, doc))
    for text in ("windrower-verify 9.9; commit fa3aa59", "gains.toml", "velocity.kp=0.2", "0.15 → <b>0.2</b>",
                 "numba 0.60", "2023-11-14 22:13 UTC", 'id="decision"', "reviewer", "signature"):
        assert text in html, text
    doc["config"] = default_params().to_dict()
    del doc["inputs"]
    assert title_block(doc)["gain_file"] == "none: the shipped design" and title_block(doc)["diff"] == []


def test_one_count_of_assumptions(tmp_path):
    """The number of assumptions is the document's assumptions table, in the sign-off, the
    appendix and `analyze`'s summary alike (the sign-off once counted only those a gated loop
    reads)."""
    from windrower_verify.report.signoff import assumption_keys, sign_off
    from windrower_verify.summary import format_summary

    doc = _checked([("stability", "pass")])
    doc["assumptions"] = {"current.kpi": "why", "a.b": "why not", "sim.x": "because"}
    so = sign_off(doc)
    assert so["assumptions_total"] == len(so["assumed"]) == len(assumption_keys(doc)) == 3
    assert so["assumed_read"] == 1   # current.kpi, the gain of a gated loop
    html = _html(tmp_path, doc)
    assert '<a href="#assumptions">3</a> values the paper does not print' in html
    assert "<p>3 assumptions;" in html
    doc["claims"], doc["validation"] = [], []
    assert "3 configuration values are assumptions" in format_summary(dict(doc, loops={}))


def test_summary_names_the_validation_entries_that_disagree():
    from windrower_verify.summary import format_summary

    doc = dict(_doc(), loops={}, claims=[],
               validation=[{"id": "V-1", "agrees": True}, {"id": "V-2", "agrees": False},
                           {"id": "V-3", "agrees": False, "gating": False}])
    assert "1/3 agree; disagree: V-2, V-3 (informational)" in format_summary(doc)


def test_identifiers_break_only_at_their_dots_and_underscores():
    html = str(render.ids("falsify.CUR-SETTLE and --falsify-budget, certificate_verified = 0.3682 < 1"))
    assert 'falsify.<wbr><span class="nb">CUR-SETTLE</span>' in html
    assert '<span class="nb">--falsify-budget</span>' in html and "certificate_<wbr>verified" in html
    assert "0.3682 &lt; 1" in html   # numbers are not identifiers
    assert str(render.ident("a<b")) == '<code class="id">a&lt;b</code>'
    css = (TEMPLATES / "report.css").read_text()
    # the narrow-screen rules are for screens only: an A4 page is narrower than 760 px too
    assert "@media (max-width" not in css and "@media screen and (max-width: 760px)" in css
    assert "anywhere" not in css


def test_compact_svg_keeps_the_drawing():
    import xml.etree.ElementTree as ET

    svg = ('<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" viewBox="0 0 100 50">\n'
           ' <defs>\n  <path id="m1" d="M 0 -3.5 C 1.23456 -3.5 2 2 3.5 0 z"/>\n </defs>\n'
           ' <g id="figure_1">\n  <g>\n   <path id="line2d_1" d="M 10.04 20.01 L 12.5649 19.949 L 9.96 25 Z M 1 1 2 2"/>\n'
           '  </g>\n  <g clip-path="url(#c1)"/>\n  <use xlink:href="#m1" x="30.123456" y="40.987654"/>\n'
           '  <text x="5.55555" y="6" transform="rotate(-0 5.55555 6)">0.707 ± 0.0125</text>\n </g>\n</svg>\n')
    out = render._compact_svg(svg)
    ET.fromstring(out)
    assert 'id="m1"' in out and "line2d_1" not in out and "figure_1" not in out and "rotate" not in out
    assert "<g>" not in out and out.count("<g") == 1   # the attribute-less group is gone, the clipped one kept
    assert 'x="30.12" y="40.99"' in out and ">0.707 ± 0.0125<" in out   # text is never rounded
    d = re.search(r'<path d="([^"]+)"', out).group(1)
    assert d == "M10 20l2.6-.1-2.6 5.1zM1 1l1 1"   # relative steps in tenths of a pt
    assert "C 1.23 -3.5 2 2 3.5 0 z" in out


def test_identical_figures_are_inlined_once(tmp_path):
    a, b = _svg(tmp_path / "a.svg", "SAME"), _svg(tmp_path / "b.svg", "SAME")
    out = tmp_path / "rep"
    write_report(_doc(), out, {"rlocus.cylinder.branch1.A": a, "rlocus.cylinder.branch4.A": b})
    html = (out / "index.html").read_text()
    assert html.count("<svg") == 1 and 'href="#fig-rlocus.cylinder.branch1.A"' in html
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["rlocus.cylinder.branch1.A.svg",
                                                                   "rlocus.cylinder.branch4.A.svg"]


def test_page_size_a4_by_default_letter_on_request(tmp_path):
    write_report(_doc(), tmp_path / "a", {})
    write_report(_doc(), tmp_path / "l", {}, paper="letter")
    assert "@page { size: A4;" in (tmp_path / "a" / "index.html").read_text()
    assert "@page { size: letter;" in (tmp_path / "l" / "index.html").read_text()
    assert 'content: "page " counter(page) " of " counter(pages)' in (tmp_path / "a" / "index.html").read_text()
    with pytest.raises(ValueError, match="a4, letter"):
        write_report(_doc(), tmp_path / "x", {}, paper="a5")


def test_appendices_are_lettered_from_one_list(tmp_path):
    html = _html(tmp_path, _checked([("stability", "pass")]))
    apps = render.appendices()
    assert [a["letter"] for a in apps[:3]] == ["A", "B", "C"]
    pos = [html.index(f'<h2>{a["heading"]}</h2>') for a in apps]
    assert pos == sorted(pos) and html.index('id="sign-off"') < pos[0]
    for a in apps:
        assert f'<section id="{a["id"]}" class="appendix">' in html and f'href="#{a["id"]}"' in html


def test_falsification_rows_in_the_requirements_units_when_recorded(tmp_path):
    doc = _checked([("falsify", "fail")])
    point = {"config_hash": "abc123", "values": {"v_from": 2.0, "grade": 0.05},
             "violation": {"amount": 0.35, "unit": "km/h", "time": 12.25, "band": 0.45}}
    doc["falsification"] = {
        "VEL-SSE": {"falsified": True, "budget": 20, "seed": 0, "min_robustness": -10.38, "counterexample": point,
                    "robustness_unit": "multiples of 'sse_band'",
                    "space": {"v_from": {"unit": "km/h"}, "grade": {"unit": ""}}},
        "VEL-OVERSHOOT": {"falsified": False, "budget": 20, "seed": 0, "min_robustness": 0.5}}
    html = _plain(_html(tmp_path, doc))
    sec = html[html.index('id="falsification"'):]
    assert "0.35 km/h at t = 12.25 s (band 0.45 km/h)" in sec and "v_from = 2 km/h" in sec
    assert "not recorded in this document" in sec   # the row without the data says so


def test_fresh_and_committed_reports_state_the_same_verdict_for_the_same_checks(shipped_checked, committed_render):
    """A fresh report (no falsification search, no sensitivity study) and the committed one
    (both attached) give every check family they share the same counts, and each says what it
    leaves out (issue 25: "The gate passes" beside "Not ready to sign")."""
    from windrower_verify.report.signoff import sign_off

    fresh = sign_off(shipped_checked)
    committed = sign_off(json.loads((committed_render / "results.json").read_text()))
    f_fams = {f["family"]: f for f in fresh["families"]}
    c_fams = {f["family"]: f for f in committed["families"]}
    assert set(c_fams) - set(f_fams) == {"falsify"}
    for fam, counts in f_fams.items():
        assert c_fams[fam] == counts, fam
    assert fresh["verdict"]["ok"] and "not included: falsification search, sensitivity study" in fresh["verdict"]["text"]
    # the committed report attaches the falsification search; a sensitivity study only when one is committed
    has_study = (Path(__file__).resolve().parents[1] / "reports" / "sensitivity.json").exists()
    assert ("nothing left out" if has_study else "not included: sensitivity study.") in committed["verdict"]["text"]
    assert committed["verdict"]["ok"] == (c_fams["falsify"]["fail"] == 0)
    # one count of assumptions, whatever is attached
    assert fresh["assumptions_total"] == committed["assumptions_total"] == len(shipped_checked["assumptions"])


def test_report_command_passes_the_paper_size_and_names_the_gain_file(tmp_path, monkeypatch, capsys, write):
    """`report --paper letter --config FILE --set K=V`: the page size reaches the renderer and
    the gain file and overrides the title block (``inputs``); a paper size it does not know is
    a usage error (exit 2)."""
    import windrower_verify.report as report_pkg
    from windrower_verify.cli import main

    seen = {}
    monkeypatch.setattr(report_pkg, "cmd_report", lambda params, out, **kw: seen.update(kw, out=out) or 0)
    f = write("[velocity]\nkp = 0.2\n")
    assert main(["report", "--config", str(f), "--set", "current.kpi=9", "--paper", "letter",
                 "--out", str(tmp_path / "r")]) == 0
    assert seen["paper"] == "letter" and seen["inputs"] == {"config_file": str(f), "overrides": ["current.kpi=9"]}
    seen.clear()
    assert main(["report", "--out", str(tmp_path / "r")]) == 0
    assert seen["paper"] == "a4" and seen["inputs"] is None   # the shipped design: nothing to name
    assert main(["report", "--paper", "a5", "--out", str(tmp_path / "r")]) == 2
    assert "a5" in capsys.readouterr().err


def test_waived_checks_admissible_intervals_and_the_linear_cascade_are_rendered_when_present(tmp_path):
    """Members other parts of the suite add (a gate status ``waived``, a failing check's
    ``admissible`` interval, ``cascade.linear``) are shown when the document has them."""
    doc = _checked([("stability", "pass"), ("stability", "waived")])
    doc["checks"][1]["admissible"] = {"key": "velocity.kp", "interval": [0.0, 0.3334], "method": "exact-rational"}
    doc["cascade"] = {"velocity_step": {"overshoot": 0.0297}, "linear": {"combinations": {"branch1.1A": {
        "stable": True, "spectral_radius": 0.98, "intervals": {"velocity.kp": {
            "gain": 0.15, "alone": [0.0, 0.3334], "cascade": [0.0, 0.805], "method": "exact"}}}}}}
    html = _plain(_html(tmp_path, doc))
    assert "passes for velocity.kp in (0, 0.3334) (exact-rational)" in html   # the gate's own words (issue 21)
    assert "<th>waived</th>" in html and "Ready to sign" in html and "pass or are waived" in html
    sec = html[html.index('id="cascade"'):]
    assert "0.0297" in sec                      # the reference implementation's responses
    lin = html[html.index('id="cascade-linear"'):]   # the lifted model, in its own section (not repeated as raw rows)
    assert "branch1.1A" in lin and "0.98" in lin and "0.805" in lin
    assert "velocity_step.overshoot" in sec
