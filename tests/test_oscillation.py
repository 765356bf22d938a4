"""Issue 21, part 3: every simulated check measures the sustained oscillation after settling
(amplitude and frequency of the current, cylinder position and speed tracking errors), per
validation run; a limit cycle the analysis misses fails; a diverging response gets no
overshoot or settling figure anywhere.  Cheap: the shipped results of the session, synthetic
signals, or one short run."""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest

from windrower_verify import gate as G
from windrower_verify import validation as V

#: Validation entries without a run of the reference implementation (the lifted linear
#: cascade reduced to Eq. 12's form is an analysis, not a simulation).
NOT_SIMULATED = {"VEL-GV-CASCADE"}


def test_run_oscillation_textbook(params):
    """A sinusoid of amplitude A about the setpoint: amplitude A (sqrt(2) rms), frequency f
    (two mean crossings per period; tolerance one crossing over the window); a constant: 0;
    a run beyond DIVERGENCE_FACTOR times its reference: 'diverges', no figure."""
    t = np.arange(0.0, 4.0, 0.01)                        # 100 Hz, the current loop's rate (Sec. 2.1)
    i = 0.55 + 0.2 * np.sin(2 * np.pi * 19.0 * t + 0.3)
    y = np.full_like(t, 5.0)
    v = np.exp(t)                                        # 54 km/h at 4 s against a 1 km/h reference: diverges
    rec = V.run_oscillation("synthetic", t, {"current": (i, 0.55), "cylinder": (y, 5.0), "velocity": (v, 1.0)},
                            (2.0, 4.0), gated=True)
    cur, cyl, vel = (rec["signals"][k] for k in ("current", "cylinder", "velocity"))
    assert cur["amplitude"] == pytest.approx(0.2, rel=0.02) and cur["frequency_hz"] == pytest.approx(19.0, abs=0.5)
    assert cur["unit"] == "A" and cur["spec"] == "specs.limit_cycle_current_a" and not cur["diverges"]
    assert cyl["amplitude"] == 0.0 and cyl["frequency_hz"] == 0.0
    assert vel["diverges"] and vel["amplitude"] is None and vel["frequency_hz"] is None
    text = V.oscillation_text(rec)
    assert re.search(r"current 0.2 A at 1[89](\.\d)? Hz", text) and "velocity diverges (no amplitude)" in text and "t = 2 .. 4 s" in text
    # against the specs (paper.toml [specs]: 0.05 A, 0.5 mm, 0.1 km/h)
    over = V.oscillation_over_spec(rec, params.specs)
    assert any(o.startswith("current 0.2 A above 0.05 A") for o in over) and "velocity diverges" in over
    assert not any(o.startswith("cylinder") for o in over)
    # rounding about the setpoint is no oscillation
    quiet = V.run_oscillation("q", t, {"current": (0.55 + 1e-16 * np.sin(40 * t), 0.55)}, (2.0, 4.0), gated=False)
    assert quiet["signals"]["current"] == {"unit": "A", "spec": "specs.limit_cycle_current_a", "diverges": False,
                                           "amplitude": 0.0, "frequency_hz": 0.0}


def test_every_simulated_validation_entry_measures_oscillation(shipped_results, params):
    """Each validation entry with a run carries the sustained oscillation of that run after
    settling, in its record and its note; the shipped design's hardware runs stay within the
    limit-cycle specs."""
    entries = shipped_results["validation"]
    assert len(entries) >= 12
    seen = set()
    for e in entries:
        if e["id"] in NOT_SIMULATED:
            assert "oscillation" not in e
            continue
        rec = e.get("oscillation")
        assert isinstance(rec, dict), e["id"]
        assert rec["run"] and len(rec["window"]) == 2 and rec["window"][0] < rec["window"][1], e["id"]
        assert "Sustained oscillation after settling" in e["note"], e["id"]
        for name, m in rec["signals"].items():
            seen.add(name)
            assert name in V.RUN_OSC_SIGNALS and m["spec"].startswith("specs.limit_cycle_")
            assert (m["amplitude"] is None) is m["diverges"], (e["id"], name)
            if not m["diverges"]:
                assert math.isfinite(m["amplitude"]) and m["amplitude"] >= 0 and math.isfinite(m["frequency_hz"])
        if rec["gated"]:
            assert V.oscillation_over_spec(rec, params.specs) == [], e["id"]
    assert seen == {"current", "cylinder", "velocity"}


_REAL_STEP_RUNS = V.current_step_runs


def _with_chatter(amplitude: float):
    """current_step_runs with a 20 Hz chatter of ``amplitude`` A added after 1 s to the runs
    with the filter on (the hardware loop): a limit cycle the linear model does not have."""
    real = _REAL_STEP_RUNS

    def runs(params, kpis, filt, n, **kw):
        i, t = real(params, kpis, filt, n, **kw)
        if filt:
            i = i + amplitude * np.sin(2 * np.pi * 20.0 * t + 0.1) * (t >= 1.0)
        return i, t
    return runs


def test_a_limit_cycle_the_analysis_misses_fails_and_one_within_the_spec_does_not(params, monkeypatch):
    """One-sided: the hardware current loop (CUR-STEP-FILTER) settling as Eq. 3 predicts but
    then chattering at 0.2 A, four times specs.limit_cycle_current_a = 0.05 A, is a risk the
    analysis misses (optimistic, the gate fails it); a 0.01 A chatter is within the spec."""
    monkeypatch.setattr(V, "current_step_runs", _with_chatter(0.2))
    e = {x.id: x for x in V.current_step_entries(V.Runs(params))}
    f = e["CUR-STEP-FILTER"]
    assert f.finding == V.OPTIMISTIC and not f.agrees
    assert "sustained oscillation after settling: current 0.2 A above 0.05 A (specs.limit_cycle_current_a)" in f.note
    assert e["CUR-STEP-POLES"].finding == V.AGREES          # filter off: no chatter added, as predicted
    c = {x.id: x for x in G.run_gate(params, results={"validation": [f.to_dict()]}).checks}["validation.CUR-STEP-FILTER"]
    assert c.status == "fail" and "0.2 A above 0.05 A" in c.detail and c.key == "current.kpi"
    monkeypatch.setattr(V, "current_step_runs", _with_chatter(0.01))
    f = {x.id: x for x in V.current_step_entries(V.Runs(params))}["CUR-STEP-FILTER"]
    assert f.finding == V.AGREES and f.oscillation["signals"]["current"]["amplitude"] == pytest.approx(0.01, rel=0.05)


def test_seeded_no_entry_fails_where_the_implementation_is_more_stable(params):
    """Seeded (issue 21's test): a run that oscillates less than the spec, or a bound above the
    analysis', never makes an entry fail; the same with the chatter above the spec does."""
    rng = np.random.default_rng(2005)
    t = np.arange(0.0, 3.0, 0.01)
    for _ in range(200):
        lim = float(params.specs.limit_cycle_current_a)
        amp = float(rng.uniform(0.0, 0.99)) * lim
        f = float(rng.uniform(1.0, 40.0))
        x = 0.5 + amp * np.sin(2 * np.pi * f * t + float(rng.uniform(0, 6.28)))
        rec = V.run_oscillation("seeded", t, {"current": (x, 0.5)}, (1.5, 3.0), gated=True)
        assert V.oscillation_over_spec(rec, params.specs) == [], (amp, f)
        rec = V.run_oscillation("seeded", t, {"current": (0.5 + (x - 0.5) * 1.5 * lim / max(amp, 1e-9), 0.5)},
                                (1.5, 3.0), gated=True)
        # amplitude scaled to 1.5 x the spec (up to the window's whole periods: within 10 %)
        assert V.oscillation_over_spec(rec, params.specs) or amp < 1e-9, (amp, f)
        b_model = float(rng.uniform(1.0, 1000.0))
        assert V.bound_finding(b_model * float(rng.uniform(1.0, 2.0)), b_model, V.BOUND_MARGIN) != V.OPTIMISTIC


def test_the_report_prints_the_admissible_interval_in_the_gate_words(tmp_path, shipped_checked):
    """Part 4: the HTML report's and the Markdown report's gate tables print a failing gain's
    admissible interval as the table and the summary do: 'passes for KEY in (lo, hi)'."""
    from windrower_verify.gate.records import admissible_text
    from windrower_verify.report.render import _env
    doc = copy.deepcopy(shipped_checked)
    adm = {"key": "current.kpi", "interval": [2.105, 9.398], "method": "exact stable intervals"}
    text = admissible_text(adm)
    assert text == "passes for current.kpi in (2.10, 9.40) (exact stable intervals)"
    none = admissible_text({"key": "velocity.kp", "interval": [], "method": "exact"})
    assert none.startswith("no value of velocity.kp passes")
    env = _env()
    checks = [dict(doc["checks"][0], status="fail", admissible=adm),
              dict(doc["checks"][1], status="fail", admissible={"key": "velocity.kp", "interval": [], "method": "exact"})]
    view = {"checks": checks}
    html = env.from_string('{% for c in v.checks %}{% if c.admissible is defined and c.admissible %}'
                           '{{ c.admissible | admissible }}|{% endif %}{% endfor %}').render(v=view)
    assert text in html and "no value of velocity.kp passes" in html
    md = (env.loader.get_source(env, "report.md.j2")[0])
    assert "c.admissible | admissible" in md
    html_t = env.loader.get_source(env, "index.html.j2")[0]
    assert "c.admissible | admissible" in html_t


def test_an_unstable_cylinder_branch_gives_no_percentage_above_1000_in_the_gate(shipped_results, params):
    """Kcp = 900 above region 1A's 808 (Sec. 2.4): the branch's loops and the reference
    cascade's responses at that gain; no gate text holds a percentage above 1000 % (the last
    release printed an overshoot of 1.5e18 %); the validation entry itself is covered by
    tests/test_sim_validation.py::test_an_unstable_cylinder_branch_has_no_step_figures."""
    from windrower_verify import results as R
    p = params.with_overrides({"cylinder.branch1.kcp": 900.0})
    doc = copy.deepcopy(shipped_results)
    doc["config"] = p.to_dict()
    regs = doc["loops"]["cylinder"]["branches"]["1"]["regions"]
    for side in regs:
        regs[side] = R.loop_object(p, f"cylinder.branch1.{side[-1]}")
    doc["cascade"].update(V.cascade_responses(p))
    res = G.run_gate(p, results=doc)
    by = {c.id: c for c in res.checks}
    from windrower_verify import catalogue
    assert by[f"stability.{catalogue.get('cylinder.branch1.A').check_id}"].status == "fail"
    for c in res.checks:
        pcts = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?(?:e\+?\d+)?) ?%", c.detail)]
        assert all(x <= 1000.0 for x in pcts), (c.id, c.detail)


def test_the_cascade_cylinder_steps_measure_their_oscillation(shipped_results, params):
    """The gate's simulated cylinder check (spec.cascade.cylinder.tracking, Sec. 3.2) reports
    the sustained oscillation of the scenario's last hold; a malformed record is left out."""
    from windrower_verify.gate.checks import _run_oscillation_text
    cas = copy.deepcopy(shipped_results["cascade"])
    rec = cas["cylinder_steps"]["oscillation"]
    assert set(rec["signals"]) == {"current", "cylinder"} and rec["window"][1] > rec["window"][0]
    assert rec["signals"]["cylinder"]["amplitude"] < params.specs.limit_cycle_cylinder_mm
    c = {x.id: x for x in G.run_gate(params, results={"cascade": cas}).checks}["spec.cascade.cylinder.tracking"]
    assert c.status == "pass" and "sustained oscillation after settling (t = " in c.detail
    assert _run_oscillation_text("not a record") == "" and _run_oscillation_text({"signals": {"x": 3}}) == ""
    div = {"window": [1, 2], "signals": {"cylinder": {"diverges": True, "amplitude": None, "unit": "mm"}}}
    assert _run_oscillation_text(div) == "; sustained oscillation after settling (t = 1.00 .. 2.00 s): cylinder diverges"
