"""The validation list and the simulation claims are computed, and their deciders can fail."""

import math

import numpy as np
import pytest

from windrower_verify.config import default_params
from windrower_verify.models import loops
from windrower_verify import validation
from windrower_verify.sim import identify

VERDICTS = {"reproduced", "reproduced-with-interpretation", "discrepancy", "not-checkable"}
CLAIMS = {"CUR-SIM-VS-EXP", "CYL-SWITCHING", "CYL-TRACKING", "VEL-SIM", "VEL-FIELD", "VEL-MODEL",
          "DZ-EQ6", "DZ-EQ7", "DZ-EQ8"}


def test_validate_entries_computed(shipped_results):
    """The validation entries of the session's results document (validation.validate, once);
    the record type is frozen and serialises to the contract's keys."""
    with pytest.raises(AttributeError):
        validation.ValidationEntry("x", "a", "s", True, "n", True).agrees = False
    entries = shipped_results["validation"]
    assert len(entries) >= 6
    ids = [e["id"] for e in entries]
    assert len(set(ids)) == len(ids)
    for e in entries:
        # issue 21: every entry with a run also carries the run's sustained oscillation (tests/test_oscillation.py)
        assert set(e) == {"id", "analysis", "simulation", "agrees", "note", "gating", "finding", "keys", "value",
                          "sense"} | ({"oscillation"} if e["id"] != "VEL-GV-CASCADE" else set())
        assert e["gating"] is (e["id"] not in ("VEL-STEP-POLES", "VEL-GV-ID", "VEL-GV-CASCADE", "VEL-FIELD-SIM"))
        assert isinstance(e["agrees"], bool)
        assert e["finding"] in validation.FINDINGS and e["agrees"] is (e["finding"] in ("agrees", "conservative"))
        assert e["keys"], e["id"]   # every entry names the config keys it depends on (blame)
    by = {e["id"]: e for e in entries}
    # the exact discretisations must coincide with the linear models
    assert by["CUR-STEP-POLES"]["agrees"] and by["CUR-BOUND"]["agrees"] and by["CYL-BOUND"]["agrees"]


def test_sim_claims_verdicts(shipped_results):
    claims = {c["id"]: c for c in shipped_results["claims"] if c["id"] in CLAIMS}
    assert set(claims) == CLAIMS
    for c in claims.values():
        assert c["verdict"] in VERDICTS
        assert c["computed"] and c["paper"] and c["note"]


def test_cylinder_switching_decider_can_fail():
    # without the spring return of region 3 (and an ideal spool), branch 1 alone only chatters
    # between the solenoids with an invisible amplitude: the Remark's oscillation is not there
    p = default_params().with_overrides({
        "cylinder.plant.ka3": 1e-7, "sim.valve.spool_time_constant": 0.0,
        "sim.current.measurement_filter": False, "sim.current.dither_amplitude": 0.0,
        "sim.cylinder.position_resolution": 0.0})
    m = validation.switching_metrics(validation.Runs(p))
    assert not m["branch1"]["oscillates"]
    nominal = validation.switching_metrics(validation.Runs(default_params()))
    assert nominal["branch1"]["oscillates"] and not nominal["switched"]["oscillates"]


def test_linear_bound_textbook():
    # 1/(s+1)^3 under unity feedback with gain K: stable for K < 8 (continuous); check the
    # discrete machinery on the paper's current loop instead: the printed bound 56
    b = validation.linear_bound(loops.current_loop(default_params(), with_filter=False))
    assert b == pytest.approx(56.0, abs=0.05)


def test_helpers_can_fail():
    t = np.arange(100) * 0.01
    assert validation.converges(np.exp(-t * 10), 1e-3)
    assert not validation.converges(np.exp(t), 1e-3)
    y = 1 - np.exp(-t * 20)
    assert validation.step_overshoot(y, 0, 1) == 0.0
    assert validation.step_overshoot(np.r_[y, 1.2], 0, 1) == pytest.approx(0.2)
    assert validation.band_settling_time(t, y, 0, 1) == pytest.approx(0.15, abs=0.011)
    assert math.isinf(validation.band_settling_time(t, np.zeros(100), 0, 1))


def test_identification_helpers():
    t = np.arange(2000) * 0.01
    u = np.repeat(identify.prbs_hold(400, 0.05, 1.0, 2.0, 0.5, 1.5), 5)   # held at the 20 Hz samples
    y = identify.simulate_fopdt(t, u, 6.0, 0.85, 0.15, y0=6.0, u0=1.0)
    idx = np.arange(0, 2000, 5)
    fit = identify.fit_first_order(u[idx], y[idx], 0.05, 3, lam=0.999)
    assert fit["gain"] == pytest.approx(6.0, rel=0.02)
    assert fit["time_constant"] == pytest.approx(0.85, rel=0.05)
    assert identify.kappa(y, y) == 100.0
    assert identify.kappa(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    step = np.where(t >= 5.0, 2.0, 1.0)
    ys = identify.simulate_fopdt(t, step, 6.0, 0.85, 0.15, y0=6.0, u0=1.0)
    assert identify.tangent_delay(t, ys, 5.0) == pytest.approx(0.15, abs=0.02)


def test_an_unstable_current_loop_is_described_not_measured():
    """Kpi = 60 (above both bounds): the entries say the model diverges and what the
    implementation does, with no overshoot or settling figure, and agree on instability."""
    p = default_params().with_overrides({"current.kpi": 60.0})
    by = {e.id: e for e in validation.current_entries(validation.runs_for(p))}
    for tag in ("CUR-STEP-POLES", "CUR-STEP-FILTER"):
        e = by[tag]
        assert "lies outside the unit circle, the response diverges" in e.analysis and "%" not in e.analysis
        assert "does not settle" in e.simulation and "overshoot" not in e.simulation and e.agrees is True
        assert e.finding == "agrees"
        # the pole outside the unit circle leads: Eq. 3 at Kpi = 60 has a real pole at -1.366
        first = e.analysis.split("poles ", 1)[1].split(",")[0].split(":")[0]
        re_, _, im = first.partition("+/-")
        assert math.hypot(float(re_), float(im.rstrip("j") or 0.0)) > 1.0, e.analysis


# --------------------------------------------------------------------------- issue 21

def test_findings_are_one_sided_seeded():
    """Seeded: an implementation at least as stable, fast and damped as the analysis predicts
    is never 'optimistic' (never fails the gate); one worse beyond the tolerance always is."""
    rng = np.random.default_rng(21)
    for _ in range(500):
        b_model = float(rng.uniform(1.0, 1000.0))
        tol = float(rng.uniform(0.0, 0.2))
        better = b_model * float(rng.uniform(1.0, 3.0))
        assert validation.bound_finding(better, b_model, tol) != validation.OPTIMISTIC
        worse = b_model * (1.0 - tol) * float(rng.uniform(0.01, 0.999))
        assert validation.bound_finding(worse, b_model, tol) == validation.OPTIMISTIC
        gain = float(rng.uniform(0.0, 1.0))
        assert validation.one_sided(-gain, gain, tol) != validation.OPTIMISTIC
        assert validation.one_sided(tol + 1e-6 + gain, -gain, tol) == validation.OPTIMISTIC
    assert validation.bracket_finding(True, True) == validation.CONSERVATIVE
    assert validation.bracket_finding(True, False) == validation.AGREES
    assert validation.bracket_finding(False, False) == validation.OPTIMISTIC
    assert validation.bound_finding(float("nan"), 10.0, 0.02) == validation.OPTIMISTIC   # not shown safe


@pytest.mark.parametrize("kpi", [12.0, 20.0])
def test_a_harmless_retune_fails_no_validation_entry(kpi):
    """Issue 21: Kpi = 12 (every loop stable with margin) made the hardware tolerate more
    cylinder gain than the linear bound and failed CYL-BOUND-HARDWARE; that is conservative,
    reported, not a failure, and its text says so."""
    p = default_params().with_overrides({"current.kpi": kpi})
    runs = validation.Runs(p)
    entries = validation.current_entries(runs) + validation.cylinder_entries(runs)
    for e in entries:
        assert e.agrees, (e.id, e.simulation, e.note)
        if e.sense == "min" and e.value is not None and e.value >= 1.0:   # the implementation's bound >= the analysis'
            assert e.finding != validation.OPTIMISTIC
    hw = {e.id: e for e in entries}["CYL-BOUND-HARDWARE"]
    assert hw.finding == validation.CONSERVATIVE and "conservative here, no risk" in hw.note
    assert "lower than the analysis'" not in hw.note
    assert "cylinder.branch1.kcp" in hw.keys and "current.kpi" in hw.keys


def test_an_unstable_cylinder_branch_has_no_step_figures():
    """Kcp = 900 > 808 (Sec. 2.4, region 1A): the poles lead with the one outside the unit
    circle and no entry prints an overshoot (the last release printed 1.5e18 %)."""
    import re
    p = default_params().with_overrides({"cylinder.branch1.kcp": 900.0})
    e = {x.id: x for x in validation.cylinder_entries(validation.Runs(p))}["CYL-STEP-POLES"]
    assert "poles -1.263" in e.analysis and "outside the unit circle" in e.analysis
    for x in (e.analysis, e.simulation, e.note):
        assert "overshoot" not in x.replace("overshoots", "")
        assert all(float(v) <= 1000 for v in re.findall(r"([\d.]+) ?%", x)), x


def test_oscillation_textbook():
    """A sinusoid of amplitude A and frequency f over whole periods: amplitude sqrt(2) rms = A,
    2 mean crossings per period (tolerance 1e-6 on A, one crossing on f); a constant: 0, 0."""
    t = np.arange(0, 10, 1e-3)
    a, f = identify.oscillation(t, 0.4 * np.sin(2 * np.pi * 20.0 * t + 0.1) + 3.0)
    assert a[0] == pytest.approx(0.4, abs=1e-6) and f[0] == pytest.approx(20.0, abs=0.1)
    a, f = identify.oscillation(t, np.full_like(t, 2.0))
    assert a[0] == 0.0 and f[0] == 0.0
    a, f = identify.oscillation(t, np.r_[np.zeros(len(t) - 1), np.nan])
    assert np.isnan(a[0]) and np.isnan(f[0])
