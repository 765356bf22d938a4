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
        assert set(e) == {"id", "analysis", "simulation", "agrees", "note", "gating"}
        assert e["gating"] is (e["id"] not in ("VEL-STEP-POLES", "VEL-GV-ID", "VEL-GV-CASCADE", "VEL-FIELD-SIM"))
        assert isinstance(e["agrees"], bool)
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
        assert "unstable, the response diverges (spectral radius" in e.analysis and "%" not in e.analysis
        assert "does not settle" in e.simulation and e.agrees is True
