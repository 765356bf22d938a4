"""The CI gate (gate.py): checks over the results document, exit codes, CI outputs.

* destabilising changes of every loop and branch fail the gate, with a message naming
  the gain, the check, the amount and the limit; harmless changes pass;
* a change that keeps every branch stable on its own but breaks the switched-system
  certificate fails it (windrower_verify.analysis.lmi's negative control);
* the JUnit output parses and its counts are right; every bad input exits 2;
* seeded mutations over every gain key: the gate's stability verdict agrees with the
  spectral radius of a characteristic polynomial derived here from the paper's
  equations (Eqs. 1, 3, 4, 9, 12, 14), not from the results document;
* a baseline drifts only beyond the documented per-metric tolerances.

The results documents come from the suite's analyses (``results.build_results`` for the
shipped design, ``results.loop_object`` for the loop a mutation changes); the small
hand-made documents at the end only unit-test the gate's wording and edge cases.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import random
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from windrower_verify import gate as G
from windrower_verify.analysis import lmi
from windrower_verify.config import ConfigError, load_config

import textbook

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture(autouse=True)
def _no_ci_env(monkeypatch):
    """Tests must not write into a real job summary or emit annotations by accident."""
    monkeypatch.delenv("GITHUB_ACTIONS", raising=False)
    monkeypatch.delenv("GITHUB_STEP_SUMMARY", raising=False)


@pytest.fixture(scope="module")
def shipped_doc(shipped_results):
    """The results document of the shipped design (built once per test session)."""
    return copy.deepcopy(shipped_results)


# --------------------------------------------------------------------------- helpers

BRANCH_SIDES = {1: ("A", "B"), 2: ("A",), 3: ("B",), 4: ("A", "B")}


def _doc_with(params, base: dict, loops_changed: set, robust: bool = False) -> dict:
    """``base`` with the loops a change touches recomputed by the suite's loop analysis
    (without their robust intervals, which these tests do not read: a recomputed loop's
    robust checks fail as not computed and are left out of the comparisons)."""
    from windrower_verify import results as R

    # every section copied but the drawing data, which the gate never reads (shared, read-only;
    # copying it cost most of this helper's time)
    doc = {k: v if k == "figure_data" else copy.deepcopy(v) for k, v in base.items()}
    doc["config"] = params.to_dict()
    L = doc["loops"]
    if "current" in loops_changed:
        cur = R.loop_object(params, "current", robust=robust)
        cur["variants"]["with_filter"] = R.loop_object(params, "current.with_filter", robust=robust)
        L["current"] = cur
    for n in range(1, 5):
        if f"branch{n}" in loops_changed:
            regions = {f"1{s}": R.loop_object(params, f"cylinder.branch{n}.{s}", robust=robust) for s in BRANCH_SIDES[n]}
            br = dict(L["cylinder"]["branches"][str(n)])
            br["regions"] = regions
            L["cylinder"]["branches"][str(n)] = br
    if "velocity" in loops_changed:
        vel = R.loop_object(params, "velocity", robust=robust)
        vel["with_delay"] = R.loop_object(params, "velocity.with_delay", robust=robust)
        L["velocity"] = vel
    return doc


def _loops_of(key: str) -> set:
    if key.startswith("current."):
        return {"current"}
    if key.startswith("cylinder.branch"):
        return {key.split(".")[1]}
    if key.startswith("velocity."):
        return {"velocity"}
    raise ValueError(key)


def _gate(params, base, changed_keys, robust: bool = False, **kw):
    loops = set().union(*(_loops_of(k) for k in changed_keys)) if changed_keys else set()
    return G.run_gate(params, results=_doc_with(params, base, loops, robust), **kw)


def _by_id(res) -> dict:
    return {c.id: c for c in res.checks}


def _gate_cli(argv: list[str]) -> int:
    """``windrower-verify gate ARGV`` through cli.main."""
    from windrower_verify import cli
    return cli.main(["gate", *argv])


# --------------------------------------------------------------------------- the shipped design

def test_shipped_design_passes_every_loop_check(shipped_doc, params):
    res = G.run_gate(params, results=shipped_doc)
    ids = _by_id(res)
    for loop in ("current", "cylinder.branch1.1A", "cylinder.branch1.1B", "cylinder.branch2.1A",
                 "cylinder.branch3.1B", "cylinder.branch4.1A", "cylinder.branch4.1B", "velocity",
                 "velocity.with_delay"):
        for kind in ("stability", "gain_margin", "phase_margin"):
            assert ids[f"{kind}.{loop}"].passed, ids[f"{kind}.{loop}"].detail
    for cid in ("spec.velocity.overshoot",
                "spec.velocity.with_delay.overshoot", "spec.cylinder.branch1.1A.settling_time",
                "spec.cylinder.branch4.1B.damping"):
        assert ids[cid].passed, ids[cid].detail
    # specs.model = "hardware" (the default): the current loop's damping and settling are gated on
    # the model with the filter, where the shipped design's deviations are waived by the shipped
    # policy at their measured values; the paper's model is reported beside
    for cid in ("spec.current.with_filter.damping", "spec.current.with_filter.settling_time"):
        assert ids[cid].status == "waived", ids[cid].detail
        assert "waived:" in ids[cid].detail and ids[cid].waiver["reason"]
    for cid in ("spec.current.damping", "spec.current.settling_time"):
        assert ids[cid].status == "info" and "reported beside, not gated" in ids[cid].detail
    # the shipped design's certificate is verified, so that check passes
    assert shipped_doc["lmi"]["status"] == "feasible" and shipped_doc["lmi"]["certificate_verified"] is True
    assert ids["switched.certificate"].passed
    # every validation entry is a check: gating entries pass exactly when they agree; the
    # comparisons with the paper's own model/experiment are reported as 'info', not gated
    entries = shipped_doc["validation"]
    assert len(entries) >= 6
    for e in entries:
        c = ids[f"validation.{e['id']}"]
        if e["gating"]:
            # one-sided: an entry fails only where the analysis is optimistic about the machine
            want = {"agrees": "pass", "conservative": "info", "optimistic": "fail"}[e["finding"]]
            assert c.status == want, e["id"]
        else:
            assert c.status == ("pass" if e["agrees"] else "info"), e["id"]
    assert all(e["agrees"] for e in entries if e["gating"])
    rest = [c for c in res.checks if c.status not in ("info", "waived")]
    assert all(c.passed for c in rest), [c.detail for c in rest if not c.passed]
    assert res.exit_code == 0


def test_check_ids_are_stable_and_unique(shipped_doc, params):
    res = G.run_gate(params, results=shipped_doc)
    ids = [c.id for c in res.checks]
    assert len(ids) == len(set(ids))
    assert ids == [c.id for c in G.run_gate(params, results=shipped_doc).checks]
    assert "switched.certificate" in ids
    assert not any(i.startswith("spec.cylinder.branch2") and i.endswith("settling_time") for i in ids)


# --------------------------------------------------------------------------- destabilising changes

def _bound(doc, loop_path):
    node = doc["loops"]
    for p in loop_path:
        node = node[p]
    return node["gain_interval"][1]


DESTABILISING = [
    ("current.kpi", ("current",), ["stability.current"]),
    ("cylinder.branch1.kcp", ("cylinder", "branches", "1", "regions", "1A"),
     ["stability.cylinder.branch1.1A", "stability.cylinder.branch1.1B"]),
    ("cylinder.branch2.kcp", ("cylinder", "branches", "2", "regions", "1A"), ["stability.cylinder.branch2.1A"]),
    ("cylinder.branch3.kcp", ("cylinder", "branches", "3", "regions", "1B"), ["stability.cylinder.branch3.1B"]),
    ("cylinder.branch4.kcp", ("cylinder", "branches", "4", "regions", "1A"),
     ["stability.cylinder.branch4.1A", "stability.cylinder.branch4.1B"]),
    ("velocity.kp", ("velocity",), ["stability.velocity", "stability.velocity.with_delay"]),
]


@pytest.mark.parametrize("key,path,failing", DESTABILISING, ids=[d[0] for d in DESTABILISING])
def test_gain_above_its_bound_fails_the_gate(shipped_doc, params, key, path, failing):
    hi = _bound(shipped_doc, path)
    value = round(hi * 1.08, 3)  # the largest bound over the loop's regions is region 1A's
    p = params.with_overrides({key: value})
    res = _gate(p, shipped_doc, [key])
    assert res.exit_code == 1
    ids = _by_id(res)
    for cid in failing:
        c = ids[cid]
        assert c.status == "fail", c.detail
        assert c.key == key
        assert f"{key} = " in c.detail and "outside the stable interval" in c.detail and "exceeds the bound by" in c.detail
    # untouched loops keep passing
    touched = {"current": "stability.current", "velocity": "stability.velocity"}.get(
        key.split(".")[0], "stability.cylinder." + key.split(".")[1] + ".")
    others = [c for c in res.checks if c.id.startswith("stability.") and not c.id.startswith(touched)]
    assert others and all(c.passed for c in others), [c.detail for c in others if not c.passed]


def test_failure_message_says_gain_check_amount_and_limit(shipped_doc, params):
    p = params.with_overrides({"current.kpi": 60.0})
    res = _gate(p, shipped_doc, ["current.kpi"])
    c = _by_id(res)["stability.current"]
    assert c.detail.startswith("current.kpi = 60 is outside the stable interval 0 < Kpi < 56.00 "
                               "(exceeds the bound by 4.00, 7.1 %)"), c.detail
    assert c.value == 60 and c.limit[1] == pytest.approx(56.0, abs=0.01)
    table = G.format_table(res)
    assert "FAIL" in table and "stability.current" in table and "gate FAILED" in table


def test_a_non_gain_change_is_blamed(shipped_doc, params):
    # a short integral time destabilises the velocity loop with its delay at the design Kp:
    # the gate blames velocity.tau_i and says the interval is the one at that value
    p = params.with_overrides({"velocity.tau_i": 0.02})
    c = _by_id(_gate(p, shipped_doc, ["velocity.tau_i"]))["stability.velocity.with_delay"]
    assert c.status == "fail" and c.key == "velocity.tau_i"
    assert "velocity.kp = 0.15 is outside the stable interval" in c.detail
    assert "velocity.tau_i = 0.02" in c.detail
    # the PI zero moved next to z = 1 keeps the current loop stable but slow
    p = params.with_overrides({"current.zero": 0.95})
    ids = _by_id(_gate(p, shipped_doc, ["current.zero"]))
    assert ids["stability.current"].passed
    c = ids["spec.current.with_filter.settling_time"]
    assert c.status == "fail" and c.key == "current.zero"
    assert "worse than the waiver's limit" in c.detail


@pytest.mark.parametrize("key,value,check", [
    ("current.kpi", 30.0, "spec.current.with_filter.damping"),  # inside 0 < Kpi < 44.15, but underdamped
    ("cylinder.branch1.kcp", 120.0, "spec.cylinder.branch1.1A.damping"),
    ("velocity.kp", 0.3, "gain_margin.velocity"),            # inside 0 < Kp < 0.333: 0.9 dB margin
])
def test_stable_but_out_of_spec_fails(shipped_doc, params, key, value, check):
    p = params.with_overrides({key: value})
    res = _gate(p, shipped_doc, [key])
    ids = _by_id(res)
    assert ids[check].status == "fail", ids[check].detail
    assert all(c.passed for c in res.checks if c.id.startswith("stability."))
    assert ids[check].key == key and "below" in ids[check].detail


def test_harmless_changes_pass(shipped_doc, params):
    ov = {"current.kpi": 9.0, "velocity.kp": 0.14, "cylinder.branch2.kcp": 11.0, "cylinder.branch3.kcp": 8.5}
    p = params.with_overrides(ov)
    res = _gate(p, shipped_doc, list(ov), robust=True)
    assert not _changed_failures(res), [c.detail for c in _changed_failures(res)]


def _changed_failures(res) -> list:
    """Failing checks other than those of sections the helper keeps from the shipped
    design (certificate, validation): the checks a gain change is responsible for."""
    return [c for c in res.checks if not c.passed and c.status not in ("info", "waived") and c.id != "switched.certificate"
            and not c.id.startswith("validation")]


def test_examples_as_shipped(shipped_doc):
    """The shipped example files load and the gate reads them as their comments say."""
    bad = load_config(EXAMPLES / "gains-destabilising.toml")
    res = _gate(bad, shipped_doc, ["current.kpi"], config_path=EXAMPLES / "gains-destabilising.toml")
    c = _by_id(res)["stability.current"]
    assert c.status == "fail" and c.key == "current.kpi" and c.line is not None
    text = (EXAMPLES / "gains-destabilising.toml").read_text().splitlines()
    assert text[c.line - 1].strip().startswith("kpi")
    ok = load_config(EXAMPLES / "gains-retuned-ok.toml")
    res = _gate(ok, shipped_doc, ["current.kpi", "velocity.kp"], robust=True)
    assert not _changed_failures(res), [c.detail for c in _changed_failures(res)]


# --------------------------------------------------------------------------- switched system

def test_certificate_fails_while_every_branch_is_stable(shipped_doc, params):
    """Branches 1 and 4 at Kcp = 600 pass the root-locus test in 1A and 1B, but switching
    among the modes has no common Lyapunov function (the LMI module's negative control)."""
    p = params.with_overrides(lmi.LOOP_NEGATIVE_OVERRIDES)
    doc = _doc_with(p, shipped_doc, {"branch1", "branch2", "branch3", "branch4"})
    doc["lmi"] = lmi.analyze_lmi(p, simulate=False)
    res = G.run_gate(p, results=doc)
    ids = _by_id(res)
    for c in res.checks:
        if c.id.startswith("stability.cylinder"):
            assert c.passed, c.detail
    cert = ids["switched.certificate"]
    assert cert.status == "fail" and "no common quadratic Lyapunov function" in cert.detail
    assert cert.key in lmi.LOOP_NEGATIVE_OVERRIDES
    assert res.exit_code == 1
    # and the shipped design's certificate passes
    doc2 = copy.deepcopy(shipped_doc)
    doc2["lmi"] = lmi.analyze_lmi(params, simulate=False)
    assert _by_id(G.run_gate(params, results=doc2))["switched.certificate"].passed


@pytest.mark.parametrize("lmi,status,words", [
    (None, "fail", "no 'lmi' section"),
    ({}, "fail", "no 'lmi' section"),
    ({"status": "inconclusive", "certificate_verified": False}, "inconclusive", "inconclusive"),
    ({"status": "feasible", "certificate_verified": False}, "fail", "independent re-check"),
    ({"status": "infeasible", "certificate_verified": False}, "fail", "no common quadratic"),
    ({"status": "feasible", "certificate_verified": True, "margin": 1e-3}, "pass", "re-checked"),
])
def test_certificate_states(shipped_doc, params, lmi, status, words):
    doc = copy.deepcopy(shipped_doc)
    if lmi is None:
        doc.pop("lmi", None)
    else:
        doc["lmi"] = lmi
    c = _by_id(G.run_gate(params, results=doc))["switched.certificate"]
    assert c.status == status and words in c.detail


def test_validation_entries(shipped_doc, params):
    doc = copy.deepcopy(shipped_doc)
    doc["validation"] = [{"id": "V1", "analysis": 0.03, "simulation": 0.031, "agrees": True, "note": "ok"},
                         {"id": "V2", "analysis": "stable", "simulation": "diverges", "agrees": False, "note": "x"}]
    ids = _by_id(G.run_gate(params, results=doc))
    assert ids["validation.V1"].passed and ids["validation.V2"].status == "fail"
    doc["validation"] = []
    assert _by_id(G.run_gate(params, results=doc))["validation"].status == "fail"


# --------------------------------------------------------------------------- outputs

def test_junit_parses_with_correct_counts(shipped_doc, params, tmp_path):
    p = params.with_overrides({"current.kpi": 60.0, "velocity.kp": 0.5})
    res = _gate(p, shipped_doc, ["current.kpi", "velocity.kp"])
    path = tmp_path / "junit.xml"
    G.write_junit(res, path, elapsed=1.5)
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    suites = root.findall("testsuite")
    assert len(suites) == 1
    s = suites[0]
    cases = s.findall("testcase")
    n = res.counts()
    assert int(s.get("tests")) == len(cases) == len(res.checks) == int(root.get("tests"))
    assert int(s.get("failures")) == len(s.findall("testcase/failure")) == n["failures"] > 0
    assert int(s.get("errors")) == len(s.findall("testcase/error")) == n["inconclusive"]
    assert int(s.get("skipped")) == len(s.findall("testcase/skipped")) == n["info"]
    assert float(s.get("time")) == pytest.approx(1.5)
    # schema shape (Jenkins/Surefire junit-10.xsd): name on suite and cases, message on failures
    assert s.get("name")
    for tc in cases:
        assert tc.get("name") and tc.get("classname") and float(tc.get("time")) >= 0
        for f in tc.findall("failure") + tc.findall("error"):
            assert f.get("message") and f.get("type") and f.text
        assert len(tc.findall("failure")) + len(tc.findall("error")) <= 1
    failed = {tc.get("name") for tc in cases if tc.find("failure") is not None}
    assert {"stability.current", "stability.velocity"} <= failed
    msg = next(tc for tc in cases if tc.get("name") == "stability.current").find("failure").get("message")
    assert "current.kpi = 60" in msg


def test_summary_and_annotations(shipped_doc, params, tmp_path):
    f = tmp_path / "gains.toml"
    f.write_text("# my retune\n[current]\nzero = -0.276\nkpi = 60.0\n")
    p = load_config(f)
    res = _gate(p, shipped_doc, ["current.kpi"], config_path=f)
    md = G.summary_markdown(res)
    assert md.startswith("## windrower-verify gate: FAILED") and "`stability.current`" in md
    assert "| ❌ |" in md
    ann = G.github_annotations(res)
    first = next(a for a in ann if "stability.current" in a)
    assert first.startswith(f"::error file={f},line=4,title=windrower-verify stability.current::current.kpi = 60")
    assert len(ann) == len(res.failing())


def test_cmd_gate_end_to_end(tmp_path, monkeypatch, capsys):
    """The whole command on the destabilising example: exit 1, table, JUnit, Markdown
    (also appended to $GITHUB_STEP_SUMMARY), annotations, results JSON with checks."""
    step = tmp_path / "step-summary.md"
    step.write_text("earlier step\n")
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    monkeypatch.setenv("GITHUB_STEP_SUMMARY", str(step))
    f = EXAMPLES / "gains-destabilising.toml"
    junit, summary, out = tmp_path / "j.xml", tmp_path / "s.md", tmp_path / "r.json"
    code = _gate_cli([str(f), "--junit", str(junit), "--summary", str(summary), "--json", str(out)])
    assert code == 1
    stdout = capsys.readouterr().out
    assert "stability.current" in stdout and "FAIL" in stdout and "gate FAILED" in stdout
    line = next(i for i, t in enumerate(f.read_text().splitlines(), 1) if t.strip().startswith("kpi"))
    assert f"::error file={f},line={line},title=windrower-verify stability.current::" in stdout
    ET.parse(junit)
    assert summary.read_text().startswith("## windrower-verify gate: FAILED")
    assert step.read_text().startswith("earlier step\n## windrower-verify gate: FAILED")
    doc = json.loads(out.read_text())
    assert doc["schema_version"] == 1 and doc["checks"]
    assert {c["id"] for c in doc["checks"]} >= {"stability.current", "switched.certificate"}
    c = next(c for c in doc["checks"] if c["id"] == "stability.current")
    assert c["passed"] is False and c["status"] == "fail" and c["key"] == "current.kpi"


# --------------------------------------------------------------------------- bad input: exit 2

BAD_FILES = [
    ("[current]\nkpi = 'high'\n", "current.kpi", "expected a number"),
    ("[current]\nkpii = 9\n", "current.kpii", "unknown key"),
    ("[current\nkpi = 9\n", None, "malformed TOML"),
    ("[cylinder.branch1]\nzero = 0.9\n", "cylinder.branch1.zero", "Eq. 4"),
    ("[current]\nkpi = nan\n", "current.kpi", "finite"),
    ("[velocity]\ntau_i = -1.0\n", "velocity.tau_i", "> 0"),
]


@pytest.mark.parametrize("text,key,words", BAD_FILES, ids=[b[2] for b in BAD_FILES])
def test_bad_gain_file_exits_2(write, capsys, text, key, words):
    f = write(text)
    assert _gate_cli([str(f)]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and words in err and "Traceback" not in err
    if key:
        assert key in err


@pytest.mark.parametrize("argv,words", [
    (["/nonexistent/gains.toml"], "file not found"),
    (["--set", "current.kpi"], "KEY=VALUE"),
    (["--set", "current.nokey=1"], "unknown key"),
    (["--set", "current.kpi=[1, 'a']"], "current.kpi"),
    (["--baseline", "/nonexistent/results.json"], "baseline file not found"),
], ids=["missing file", "set without value", "set unknown key", "set wrong type", "missing baseline"])
def test_bad_arguments_exit_2(capsys, argv, words):
    assert _gate_cli(argv) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


@pytest.mark.parametrize("content,words", [
    ("{not json", "not JSON"),
    ('{"loops": {}}', "not a results document"),
    ('[1, 2]', "not a results document"),
    ('{"schema_version": 2, "loops": {}}', "schema_version 2"),
], ids=["not json", "no schema", "a list", "wrong version"])
def test_bad_baseline_exits_2(tmp_path, capsys, content, words):
    b = tmp_path / "base.json"
    b.write_text(content)
    assert _gate_cli(["--baseline", str(b)]) == 2
    err = capsys.readouterr().err
    assert str(b) in err and words in err and "--baseline" in err


def test_output_into_missing_directory_exits_2(capsys, tmp_path):
    assert _gate_cli(["--junit", str(tmp_path / "no" / "such" / "j.xml")]) == 2
    assert "--junit" in capsys.readouterr().err


# --------------------------------------------------------------------------- baseline drift

def test_drift_same_document_passes(shipped_doc, params):
    res = G.run_gate(params, results=shipped_doc, baseline=copy.deepcopy(shipped_doc))
    drift = [c for c in res.checks if c.id.startswith("drift.")]
    assert len(drift) > 50
    assert all(c.passed for c in drift), [c.detail for c in drift if not c.passed][:5]


def test_drift_beyond_tolerance_fails(shipped_doc, params):
    new = copy.deepcopy(shipped_doc)
    cur = new["loops"]["current"]
    rel, ab = G.DRIFT_TOLERANCES["damping_ratio"]
    cur["damping_ratio"] += 0.5 * ab           # inside the tolerance
    cur["spectral_radius"] += 1e-3             # far beyond 1e-6
    cur["poles"][0][0] += 1e-3
    ids = _by_id(G.run_gate(params, results=new, baseline=shipped_doc))
    assert ids["drift.loops.current.damping_ratio"].passed
    c = ids["drift.loops.current.spectral_radius"]
    assert c.status == "fail" and "drifted from the baseline" in c.detail and "spectral_radius" in c.detail
    assert ids["drift.loops.current.poles"].status == "fail"


def test_drift_missing_number_and_claim_verdict(shipped_doc, params):
    new = copy.deepcopy(shipped_doc)
    del new["loops"]["velocity"]["with_delay"]["natural_frequency"]
    if new["claims"]:
        new["claims"][0]["verdict"] = "reproduced" if new["claims"][0]["verdict"] != "reproduced" else "discrepancy"
    ids = _by_id(G.run_gate(params, results=new, baseline=shipped_doc))
    assert ids["drift.loops.velocity.with_delay.natural_frequency"].status == "fail"
    if new["claims"]:
        assert ids[f"drift.claims.{new['claims'][0]['id']}"].status == "fail"


def test_drift_of_a_gain_change(shipped_doc, params):
    p = params.with_overrides({"current.kpi": 12.0})
    res = _gate(p, shipped_doc, ["current.kpi"], baseline=shipped_doc)
    ids = _by_id(res)
    assert ids["drift.loops.current.damping_ratio"].status == "fail"
    assert "drift.loops.current.gain" not in ids  # inputs are not drift
    assert ids["drift.loops.velocity.damping_ratio"].passed


# --------------------------------------------------------------------------- mutation test

def _char_current(c) -> np.ndarray:
    """Eq. 3 on ZOH of Eq. 1 (times the loop's DC gain Kc): Gd = Kc (1 - p)/(z - p),
    p = e^{-a T}; (z - 1)(z - p) + Kpi Kc (1 - p)(z - zero) = 0."""
    (num,), den = textbook.zoh_first_order(c["plant_gain"], c["solenoid_pole"], c["sample_time"])
    return np.polyadd(np.polymul([1, -1], den), c["kpi"] * num * np.array([1, -c["zero"]]))


def _char_current_filter(c) -> np.ndarray:
    """Eq. 3 on the ZOH of Gs Gf (Eqs. 1, 2) from scipy's state-space ZOH (independent of
    python-control): (z - 1) den(z) + Kpi (z - zero) num(z) = 0."""
    from scipy import signal
    num = np.polymul([c["plant_gain"] * c["solenoid_pole"]], c["filter_num"])
    den = np.polymul([1.0, c["solenoid_pole"]], c["filter_den"])
    A, B, C, D = signal.tf2ss(num, den)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), c["sample_time"], method="zoh")
    nz, dz = signal.ss2tf(Ad, Bd, Cd, Dd)
    return np.polyadd(np.polymul([1, -1], dz), c["kpi"] * np.polymul([1, -c["zero"]], nz[0]))


def _char_cylinder(cyl, n: int, side: str) -> np.ndarray:
    """Eq. 4 on ZOH of Eq. 9 (K/s -> K T/(z - 1)): (z - 1)(z - pole) + Kcp K T (z - zero)."""
    b = cyl[f"branch{n}"]
    (num,), den = textbook.zoh_integrator(cyl["plant"]["ka1" if side == "A" else "kb1"], cyl["sample_time"])
    return np.polyadd(np.polymul(den, [1, -b["pole"]]), b["kcp"] * num * np.array([1, -b["zero"]]))


def _char_velocity(v, delay: bool) -> np.ndarray:
    """Eq. 14 on ZOH of Eq. 12: G = b z^-d/(z - q), b = Kv (1 - q), q = e^{-T/tau};
    u = Kp [1 + T/(2 tau_i)(z + 1)/(z - 1)] e - Kp tau_d/T (1 - 1/z) y, e = r - y:
    (z - q) z (z - 1) z^d + Kp b [((1 + ki) z - (1 - ki)) z + (tau_d/T)(z - 1)^2] = 0."""
    T = v["sample_time"]
    q = math.exp(-T / v["time_constant"])
    b = v["plant_gain"] * (1 - q)
    ki = T / (2 * v["tau_i"])
    d = int(round(v["delay"] / T)) if delay else 0
    assert not delay or abs(v["delay"] / T - d) < 1e-9
    den = np.polymul(np.polymul([1, -q], [1, 0]), [1, -1])
    den = np.polymul(den, [1] + [0] * d)
    num = np.polyadd(np.polymul([1 + ki, -(1 - ki)], [1, 0]), (v["tau_d"] / T) * np.polymul([1, -1], [1, -1]))
    return np.polyadd(den, v["kp"] * b * num)


def _independent_rho(cfg: dict, loop_id: str) -> float:
    if loop_id == "current":
        c = _char_current(cfg["current"])
    elif loop_id == "current.with_filter":
        c = _char_current_filter(cfg["current"])
    elif loop_id.startswith("cylinder."):
        _, br, region = loop_id.split(".")
        c = _char_cylinder(cfg["cylinder"], int(br.removeprefix("branch")), region[-1])
    else:
        c = _char_velocity(cfg["velocity"], loop_id == "velocity.with_delay")
    return float(np.abs(np.roots(c)).max())


def _random_change(rng: random.Random, params) -> dict:
    key = rng.choice(["current.kpi", "current.zero"]
                     + [f"cylinder.branch{n}.{k}" for n in range(1, 5) for k in ("kcp", "zero", "pole")]
                     + ["velocity.kp", "velocity.tau_i", "velocity.tau_d"])
    v = params.get_path(key)
    leaf = key.rsplit(".", 1)[-1]
    if leaf in ("kpi", "kcp", "kp"):
        new = v * math.exp(rng.uniform(math.log(0.05), math.log(30.0)))
        if rng.random() < 0.08:
            new = -new
    elif key == "current.zero":
        new = rng.uniform(-1.0, 0.99)
    elif leaf == "zero":
        pole = params.get_path(key.replace("zero", "pole"))
        new = rng.uniform(-1.0, pole - 1e-3)
    elif leaf == "pole":
        zero = params.get_path(key.replace("pole", "zero"))
        new = rng.uniform(zero + 1e-3, 1.0)
    elif leaf == "tau_i":
        new = math.exp(rng.uniform(math.log(0.02), math.log(20.0)))
    else:  # tau_d
        new = rng.uniform(0.0, 3.0)
    return {key: round(new, 6)}


def _mutation_run(shipped_doc, params, seed: int, n: int):
    rng = random.Random(seed)
    seen_stable = seen_unstable = 0
    for _ in range(n):
        change = _random_change(rng, params)
        p = params.with_overrides(change)
        res = _gate(p, shipped_doc, list(change))
        cfg = p.to_dict()
        for c in res.checks:
            # the single loops' checks; the lifted cascade's (stability.cascade.*) are not rebuilt by
            # _doc_with and have their own eigenvalue cross-check (tests/test_cascade_linear.py)
            if not c.id.startswith("stability.") or c.id.startswith("stability.cascade."):
                continue
            loop_id = c.id.removeprefix("stability.")
            rho = _independent_rho(cfg, loop_id)
            if abs(rho - 1) < 1e-7:  # on the boundary within rounding: either verdict is right
                continue
            expect = rho < 1
            assert c.passed == expect, (change, c.id, rho, c.status, c.detail)
            seen_stable += expect
            seen_unstable += not expect
    assert seen_stable > 0 and seen_unstable > 0


def test_mutations_agree_with_independent_eigenvalues(shipped_doc, params):
    _mutation_run(shipped_doc, params, seed=20050101, n=14)


@pytest.mark.slow
def test_mutations_agree_with_independent_eigenvalues_many(shipped_doc, params):
    _mutation_run(shipped_doc, params, seed=41, n=60)


def test_independent_polynomials_reproduce_the_paper():
    """The test's own polynomials give the paper's printed poles and bounds (Figs. 5, 10,
    Sec. 2.6), so the mutation test compares with something that is itself right."""
    cfg = load_config(None).to_dict()
    r = np.roots(_char_current(cfg["current"]))
    assert np.allclose(sorted(r.imag), [-0.25, 0.25], atol=0.005) and np.allclose(r.real, 0.27, atol=0.005)
    r = np.roots(_char_cylinder(cfg["cylinder"], 1, "A"))
    assert np.allclose(r.real, 0.85, atol=0.005) and np.allclose(sorted(r.imag), [-0.13, 0.13], atol=0.005)
    r = np.sort_complex(np.roots(_char_velocity(cfg["velocity"], False)))
    assert np.allclose(r, [-0.44, 0.96 - 0.017j, 0.96 + 0.017j], atol=0.006)
    c = copy.deepcopy(cfg)
    c["current"]["kpi"] = 55.5          # either side of Sec. 2.3's "stable when 0 < Kpi < 56"
    assert np.abs(np.roots(_char_current(c["current"]))).max() < 1
    c["current"]["kpi"] = 56.5
    assert np.abs(np.roots(_char_current(c["current"]))).max() > 1


# --------------------------------------------------------------------------- unit tests (hand-made documents)

def _loop(**kw) -> dict:
    L = {"name": "current", "title": "t", "gain_key": "current.kpi", "gain": 9.4, "dt": 0.01,
         "gain_interval": [0.0, 56.0], "gain_interval_exact": ["0", "56"], "poles": [[0.27, 0.25], [0.27, -0.25]],
         "spectral_radius": 0.368, "damping_ratio": 0.8, "natural_frequency": 124.0, "settling_time_5pct": 0.03,
         "step": {"settling_time_5pct": 0.03, "overshoot": 0.015, "steady_state_error": 0.0},
         "margins": {"gain_margin": 5.96, "gain_margin_db": 15.5, "phase_margin_deg": 65.0, "wgc": 59.0, "wpc": 314.0},
         "stable": True, "variants": {}}
    L.update(kw)
    return L


def test_interval_and_flag_disagreeing_is_inconclusive(params):
    doc = {"loops": {"current": _loop(stable=False)}}
    c = _by_id(G.run_gate(params, results=doc))["stability.current"]
    assert c.status == "inconclusive" and "disagree" in c.detail
    doc = {"loops": {"current": _loop(gain=60.0, stable=True)}}
    c = _by_id(G.run_gate(params, results=doc))["stability.current"]
    assert c.status == "inconclusive"


def test_unbounded_and_lower_bounds_wording(params):
    doc = {"loops": {"current": _loop(gain=-1.0, gain_interval=[0.0, None], stable=False)}}
    c = _by_id(G.run_gate(params, results=doc))["stability.current"]
    assert c.status == "fail" and "0 < Kpi" in c.detail and "is below the bound by 1.00" in c.detail


def test_missing_margins_are_inconclusive_and_no_crossover_passes(params):
    doc = {"loops": {"current": _loop(margins={"gain_margin": None, "gain_margin_db": None,
                                               "phase_margin_deg": None, "wgc": None, "wpc": None})}}
    ids = _by_id(G.run_gate(params, results=doc))
    assert ids["gain_margin.current"].passed and "unbounded" in ids["gain_margin.current"].detail
    doc = {"loops": {"current": _loop(margins=None)}}
    assert _by_id(G.run_gate(params, results=doc))["gain_margin.current"].status == "inconclusive"


def test_settling_and_overshoot_wording(params):
    params = params.with_overrides({"specs.model": "paper"})   # the paper's current loop gated
    doc = {"loops": {"current": _loop(settling_time_5pct=0.05),
                     "velocity": _loop(name="velocity", gain_key="velocity.kp", gain=0.15,
                                       step={"settling_time_5pct": 3.0, "overshoot": 0.041, "steady_state_error": 0})}}
    ids = _by_id(G.run_gate(params, results=doc))
    s = ids["spec.current.settling_time"]
    assert s.status == "fail" and "0.05 s, above the specification 0.03 s" in s.detail and "= 0.033 s" in s.detail
    o = ids["spec.velocity.overshoot"]
    assert o.status == "fail" and "4.10 %" in o.detail and "3 %" in o.detail


def test_a_gate_without_checks_fails():
    res = G.GateResult(checks=())
    assert not res.passed and res.exit_code == 1
    res = G.run_gate(None, results={})
    assert res.exit_code == 1 and _by_id(res)["stability.loops"].status == "fail"


def test_check_is_readable_as_a_mapping():
    c = G.Check("x", "fail", "d", 1.0, 2.0, "current.kpi", 3)
    assert c["id"] == "x" and c["passed"] is False and c["status"] == "fail" and c["key"] == "current.kpi"
    assert set(c.to_dict()) == {"id", "passed", "status", "detail", "value", "limit", "key", "line", "derived_from"}


def test_precommit_entry_point(tmp_path, capsys, monkeypatch):
    from windrower_verify import cli
    f = tmp_path / "bad.toml"
    f.write_text("[current]\nkpi = 'x'\n")
    assert cli.gate_files([str(f)]) == 2
    assert cli.gate_files([]) == 2


def test_falsification_checks_fail_on_a_counterexample(shipped_results, params):
    """``gate --falsify-budget N`` puts a falsification section in the document; each
    requirement gives one falsify.REQ check, failing on a counterexample and naming the replay."""
    doc = copy.deepcopy(shipped_results)
    base = {"budget": 10, "random": {"min_robustness": 0.5}, "simulations_to_violation": None}
    doc["falsification"] = {"VEL-SSE": {**base, "falsified": True, "min_robustness": -0.2,
                                        "simulations_to_violation": 3},
                            "CYL-CHATTER": {**base, "falsified": False, "min_robustness": 1.9}}
    ids = _by_id(G.run_gate(params, results=doc, replay_file="cex.json"))
    assert ids["falsify.VEL-SSE"].status == "fail" and "simulate --replay cex.json" in ids["falsify.VEL-SSE"].detail
    assert ids["falsify.CYL-CHATTER"].status == "pass"
    doc["falsification"] = {}
    assert _by_id(G.run_gate(params, results=doc))["falsify"].status == "fail"
    del doc["falsification"]
    assert not any(c.id.startswith("falsify") for c in G.run_gate(params, results=doc).checks)


# --------------------------------------------------------------------------- issue 21: waivers

def test_shipped_policy_waives_the_measured_hardware_deviations(shipped_doc, params):
    """The shipped policy's limits are the shipped design's figures (the current loop with its
    filter, Eq. 2 kept) at 4 significant digits, rounded on the accepting side: damping
    0.3747 (specification 0.707, Sec. 2.3) and 5 % settling 0.1320 s (specification 0.03 s)."""
    from windrower_verify.gate.waivers import load_waivers
    w = {x.check: x for x in load_waivers()}
    L = shipped_doc["loops"]["current"]["variants"]["with_filter"]
    assert w["spec.current.with_filter.damping"].limit == math.floor(L["damping_ratio"] * 1e4) / 1e4
    assert w["spec.current.with_filter.settling_time"].limit == math.ceil(L["settling_time_5pct"] * 1e4) / 1e4
    # the velocity plant's box (issue 22): the paper loop's worst-case gain margin in dB
    gm = shipped_doc["loops"]["velocity"]["robust"]["worst_case_margins"]["gain_margin_db"]
    assert w["robust_gain_margin.velocity"].limit == math.floor(gm * 1e3) / 1e3
    ids = _by_id(G.run_gate(params, results=copy.deepcopy(shipped_doc)))
    assert ids["robust_gain_margin.velocity"].status == "waived"
    assert ids["robust_stability.velocity"].passed
    assert all(x.reason for x in w.values())


@pytest.mark.parametrize("kpi,status", [(9.0, "waived"), (9.4, "waived"), (9.6, "fail")])
def test_a_retune_that_worsens_a_waived_figure_fails(shipped_doc, params, kpi, status):
    """Kpi = 9.0 (examples/gains-retuned-ok.toml) damps the filtered current loop more than the
    shipped 9.4 (0.389 against 0.3747): waived; 9.6 lowers it to 0.368: fails the waiver."""
    p = params.with_overrides({"current.kpi": kpi})
    c = _by_id(_gate(p, shipped_doc, ["current.kpi"]))["spec.current.with_filter.damping"]
    assert c.status == status, c.detail
    if status == "fail":
        assert "worse than the waiver's limit 0.3747" in c.detail and c.key == "current.kpi"


def test_policy_waivers_parse_and_fail_on_bad_input(write, shipped_doc, params):
    from windrower_verify.gate.waivers import load_waivers
    pol = write('[specs]\nmin_gain_margin_db = 7.0\n\n[[waiver]]\ncheck = "gain_margin.velocity"\nlimit = 6.5\n'
                'reason = "test"\n', name="policy.toml")
    (w,) = load_waivers(pol)
    assert (w.check, w.limit, w.reason, w.line) == ("gain_margin.velocity", 6.5, "test", 4)
    # the policy's [specs] still load (the waivers are the gate's, not configuration keys)
    p = load_config(None, allow_specs=False, policy=pol)
    assert p.specs.min_gain_margin_db == 7.0
    # Kp = 0.15: 6.94 dB (20 log10(0.3334/0.15)) is below 7.0 but within the waiver's 6.5: waived
    c = _by_id(G.run_gate(p, results=shipped_doc, waivers=(w,)))["gain_margin.velocity"]
    assert c.status == "waived" and "waived: 6.94 is at least the waiver's limit 6.50" in c.detail
    # Kp = 0.16: 6.38 dB, worse than the waiver's limit: fails
    p16 = p.with_overrides({"velocity.kp": 0.16})
    c = _by_id(G.run_gate(p16, results=_doc_with(p16, shipped_doc, {"velocity"}), waivers=(w,)))["gain_margin.velocity"]
    assert c.status == "fail" and "worse than the waiver's limit 6.50" in c.detail
    # a waiver that names no check of the run fails as a stale policy
    stale = write('[[waiver]]\ncheck = "spec.nothing"\nlimit = 1\nreason = "x"\n', name="stale.toml")
    ids = _by_id(G.run_gate(params, results=shipped_doc, waivers=load_waivers(stale)))
    assert ids["waiver.spec.nothing"].status == "fail"
    for text, key in [('[[waiver]]\ncheck = "x"\nlimit = 1\n', "waiver[1].reason"),
                      ('[[waiver]]\ncheck = "x"\nlimit = "low"\nreason = "r"\n', "waiver[1].limit"),
                      ('[[waiver]]\ncheck = "x"\nlimit = 1\nreason = "r"\nuntil = 2\n', "waiver[1].until"),
                      ('[[waiver]]\ncheck = "a"\nlimit = 1\nreason = "r"\n[[waiver]]\ncheck = "a"\nlimit = 2\n'
                       'reason = "r"\n', "waiver[2].check")]:
        with pytest.raises(ConfigError) as exc:
            load_waivers(write(text, name="bad.toml"))
        assert exc.value.key == key and exc.value.line is not None, str(exc.value)


def test_a_waiver_cannot_come_from_a_gain_file_or_set(write, capsys):
    """Waivers are read from the policy file only: a gain file or --set naming one is refused
    (exit 2, naming the file, the line and the key)."""
    f = write('[current]\nkpi = 9.4\n\n[[waiver]]\ncheck = "stability.current"\nlimit = 60\nreason = "mine"\n')
    with pytest.raises(ConfigError) as exc:
        load_config(f, allow_specs=False)
    assert exc.value.key == "waiver" and "policy" in str(exc.value) and exc.value.line in (4, 5)
    with pytest.raises(ConfigError) as exc:
        load_config(None, ["waiver.limit=60"], allow_specs=False)
    assert exc.value.file == "--set" and "policy" in str(exc.value)
    assert _gate_cli([str(f)]) == 2
    assert "waiver" in capsys.readouterr().err


# --------------------------------------------------------------------------- issue 21: unstable loops

@pytest.mark.parametrize("key,value,loops", [
    ("current.kpi", 60.0, ("current", "current.with_filter")),          # above 0 < Kpi < 56 (Sec. 2.3)
    ("velocity.kp", 0.3336, ("velocity", "velocity.with_delay")),       # just above 0 < Kp < 0.3334
])
def test_no_margin_check_passes_on_an_unstable_loop(shipped_doc, params, key, value, loops):
    """No margin check, nominal or robust, passes for a loop unstable at its configured gain
    or anywhere in its box (the README's `gate --set current.kpi=60`)."""
    p = params.with_overrides({key: value})
    ids = _by_id(_gate(p, shipped_doc, [key], robust=True))
    for lid in loops:
        assert ids[f"stability.{lid}"].status == "fail" or ids[f"robust_stability.{lid}"].status == "fail"
        for kind in ("gain_margin", "phase_margin", "robust_gain_margin", "robust_phase_margin"):
            c = ids[f"{kind}.{lid}"]
            assert c.status == "fail", c.detail
            assert "unbounded" not in c.detail


def test_robust_margin_fails_where_a_plant_of_the_box_is_unstable(params):
    """Nominally stable (Kpi = 40 < 44.15) but outside the robust interval (31.24): the robust
    margins fail, whatever the worst-case figures say."""
    L = _loop(gain=40.0, gain_interval=[0.0, 56.0], stable=True,
              robust={"gain_interval": [0.0, 31.24], "empty": False, "worst_case": {"current.plant_gain": 0.06},
                      "worst_case_margins": {"gain_margin": None, "gain_margin_db": None, "phase_margin_deg": None,
                                             "phase_margin_at": {}}, "box": {}})
    ids = _by_id(G.run_gate(params, results={"loops": {"current": L}}))
    for kind in ("robust_gain_margin", "robust_phase_margin"):
        assert ids[f"{kind}.current"].status == "fail" and "outside" in ids[f"{kind}.current"].detail


# --------------------------------------------------------------------------- issue 21: limit cycles

def _osc(amp_i, f_i=20.0, diverges=False):
    m = {"scenario": "velocity-step", "window": [21.0, 31.0]}
    for name, unit, spec, a in (("current", "A", "limit_cycle_current_a", amp_i),
                                ("cylinder", "mm", "limit_cycle_cylinder_mm", 0.02),
                                ("velocity", "km/h", "limit_cycle_velocity_kmh", 0.01)):
        m[name] = {"unit": unit, "spec": f"specs.{spec}", "diverges": diverges,
                   "amplitude": None if diverges else a, "frequency_hz": None if diverges else f_i}
    return m


def test_limit_cycle_checks_pass_fail_and_diverge(shipped_doc, params):
    doc = copy.deepcopy(shipped_doc)
    ids = _by_id(G.run_gate(params, results=doc))
    for s in ("current", "cylinder", "velocity"):
        assert ids[f"spec.cascade.limit_cycle.{s}"].status == "pass"   # the shipped design
    doc["cascade"]["oscillation"] = _osc(0.19)
    c = _by_id(G.run_gate(params, results=doc))["spec.cascade.limit_cycle.current"]
    assert c.status == "fail" and "limit cycle of amplitude 0.19 A at 20.00 Hz" in c.detail
    assert "specs.limit_cycle_current_a" in c.detail and c.key == "current.kpi"
    doc["cascade"]["oscillation"] = _osc(None, diverges=True)
    c = _by_id(G.run_gate(params, results=doc))["spec.cascade.limit_cycle.current"]
    assert c.status == "fail" and "diverges" in c.detail and "%" not in c.detail
    del doc["cascade"]["oscillation"]
    assert _by_id(G.run_gate(params, results=doc))["spec.cascade.limit_cycle.current"].status == "fail"


def test_kpi_46_limit_cycle_is_measured_and_fails(params):
    """Kpi = 46: the filtered current loop is just unstable (44.15, Sec. 2.3 with Eq. 2) and
    the PWM's saturation bounds it: a sustained oscillation of about 0.19 A at about 19 Hz in
    the reference cascade (tolerance: amplitude within 0.1-0.3 A, frequency 15-25 Hz)."""
    from windrower_verify import validation as V
    from windrower_verify.sim import scenarios
    t1 = scenarios.VELOCITY_SCHEDULE[1][0]
    osc = V.oscillation_metrics(V.Runs(params.with_overrides({"current.kpi": 46.0})), t1)
    assert 0.1 < osc["current"]["amplitude"] < 0.3 and 15 < osc["current"]["frequency_hz"] < 25
    c = _by_id(G.run_gate(params, results={"cascade": {"oscillation": osc}}))["spec.cascade.limit_cycle.current"]
    assert c.status == "fail"
    quiet = V.oscillation_metrics(V.Runs(params), t1)
    assert quiet["current"]["amplitude"] < params.specs.limit_cycle_current_a


# --------------------------------------------------------------------------- issue 21: one-sided validation

def test_validation_entry_fails_only_when_optimistic(params):
    base = {"analysis": "a", "simulation": "s", "note": "n", "gating": True, "keys": ["current.kpi"]}
    doc = {"validation": [dict(base, id="A", agrees=True, finding="agrees"),
                          dict(base, id="C", agrees=True, finding="conservative"),
                          dict(base, id="O", agrees=False, finding="optimistic")]}
    p = params.with_overrides({"current.kpi": 12.0})
    ids = _by_id(G.run_gate(p, results=doc))
    assert ids["validation.A"].status == "pass"
    assert ids["validation.C"].status == "info" and "conservative" in ids["validation.C"].detail
    assert ids["validation.O"].status == "fail" and "optimistic" in ids["validation.O"].detail
    assert ids["validation.O"].key == "current.kpi"          # blame from the entry's keys


# --------------------------------------------------------------------------- issue 21: admissible

def test_admissible_is_attached_and_printed(shipped_doc, params):
    doc = copy.deepcopy(shipped_doc)
    p = params.with_overrides({"velocity.kp": 0.3})
    doc = _doc_with(p, doc, {"velocity"})
    doc["admissible"] = {"velocity.kp": {"key": "velocity.kp", "interval": [0.01, 0.16], "method": "m"}}
    res = G.run_gate(p, results=doc)
    c = _by_id(res)["gain_margin.velocity"]
    assert c.status == "fail" and c.admissible == {"key": "velocity.kp", "interval": [0.01, 0.16], "method": "m"}
    assert c.to_dict()["admissible"]["interval"] == [0.01, 0.16]
    assert "passes for velocity.kp in (0.01, 0.16) (m)" in G.format_table(res)
    assert "passes for velocity.kp in" in G.summary_markdown(res)
    # checks that do not depend on that gain alone get none
    assert all(x.admissible is None for x in res.checks if x.key != "velocity.kp")
