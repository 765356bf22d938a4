"""Per-region stability of the cylinder loop (Sec. 2.5) and the claims it decides."""

import json

from windrower_verify.claims import regions as claims_regions

import pytest
import sympy as sp

from windrower_verify.analysis import lmi, regions


@pytest.fixture(scope="module")
def reg(params):
    return regions.analyze_regions(params)


def test_every_region_has_a_verdict_and_an_argument(reg):
    assert sorted(reg) == ["1A", "1B", "2A", "2B", "3A", "3B"]
    for r in reg.values():
        assert r["verdict"] in ("stable", "marginally-stable", "unstable", "inconclusive")
        assert isinstance(r["argument"], str) and len(r["argument"]) > 40


def test_region1_exact_interval(params, reg):
    """Sec. 2.5.1: "The system is stable when 0 < Kcp < 808." (1A; ka1 was inferred from it,
    so this checks the exact algebra: upper = 2.25/(ka1 T) with zero 0.6, pole 0.8)."""
    b1 = reg["1A"]["branches"]["1"]
    lo, hi = (sp.Rational(s) for s in b1["gain_interval_exact"])
    ka1, T = sp.Rational(repr(params.cylinder.plant.ka1)), sp.Rational(repr(params.cylinder.sample_time))
    assert lo == 0 and hi == sp.Rational(9, 4) / (ka1 * T)
    assert int(float(hi)) == 808
    # 1B's bound is smaller: kb1 > ka1
    assert reg["1B"]["branches"]["1"]["gain_interval"][1] < b1["gain_interval"][1]
    assert {"1", "2", "4"} == set(reg["1A"]["branches"]) and {"1", "3", "4"} == set(reg["1B"]["branches"])


def test_region1_poles_match_fig10(reg):
    """Fig. 10: "closed loop poles at z = 0.85 +/- j0.13 when K = 35.1"."""
    poles = reg["1A"]["branches"]["1"]["poles"]
    assert all(abs(abs(p[1]) - 0.13) <= 0.005 and abs(p[0] - 0.85) <= 0.005 for p in poles)
    assert reg["1A"]["branches"]["1"]["cross_check"]["ok"]
    assert reg["1A"]["verdict"] == "stable" and reg["1B"]["verdict"] == "stable"


def test_region1_unstable_gain_detected(params):
    # Kcp = 900 is above Sec. 2.5.1's "stable when 0 < Kcp < 808"
    bad = regions.analyze_regions(params.with_overrides({"cylinder.branch1.kcp": 900.0}))
    assert bad["1A"]["verdict"] == "unstable"
    assert bad["1A"]["branches"]["1"]["stable"] is False
    assert bad["1A"]["branches"]["1"]["spectral_radius"] > 1


def test_region2_marginal(reg):
    """Sec. 2.5.2: "The system in this state is marginally stable since the hydraulic
    cylinder has hardware limits that prevent ycp from becoming unbounded." """
    for s in ("2A", "2B"):
        assert reg[s]["verdict"] == "marginally-stable"
        assert 1.0 in reg[s]["eigenvalues"] and reg[s]["eigenvalue_1_simple"]
        assert reg[s]["lock_band_mm"] > 0


def test_region2_jordan_block_is_unstable(params):
    # a lag-compensator pole (Eq. 5) moved to z = 1 beside region 2's eigenvalue 1 (the held
    # cylinder position): a repeated eigenvalue 1 in a Jordan block grows as k, so Sec. 2.5.2's
    # "marginally stable" must not hold
    bad = params.with_overrides({"cylinder.branch2.pole": 1.0})
    r = regions.analyze_regions(bad)
    assert r["2A"]["verdict"] == "unstable"
    assert claims_regions.stability_claims(bad, r, {"status": "inconclusive"})["CYL-REGION-2"]["verdict"] == "discrepancy"


def test_region3_lyapunov(reg):
    """Sec. 2.5.3: "On branch 2, the controller will be in region 3A only if uc < 0. Under
    these conditions, Eq. (11) is stable." """
    a, b = reg["3A"], reg["3B"]
    assert a["verdict"] == "stable" and a["dV_dt_sign"] == "negative"
    assert a["literal_eq11"]["sign"] == "negative"
    assert b["verdict"] == "stable" and b["dV_dt_sign"] == "negative"
    assert b["literal_eq11"]["sign"] == "positive"       # the printed form needs a reading for 3B
    assert b["literal_B_substitution"]["region_1B_stable_at_configured_kcp"] is False
    assert a["setpoint_loop"]["stable_over_K_range"]


def test_region3_setpoint_loop_can_fail(params):
    # Eq. 11's region-3A gain ka3 (not printed; 0.002 1/(mm s) assumed in paper.toml) raised
    # 50-fold: the setpoint loop of Sec. 2.5.3 loses stability
    bad = regions.analyze_regions(params.with_overrides({"cylinder.plant.ka3": 0.1}))
    assert bad["3A"]["verdict"] == "unstable"
    assert claims_regions.stability_claims(params, bad, {"status": "inconclusive"})["CYL-REGION-3"]["verdict"] == "discrepancy"


def test_claims_shipped(params, reg):
    L = lmi.analyze_lmi(params, simulate=False)
    c = claims_regions.stability_claims(params, reg, L)
    assert json.dumps(c, sort_keys=True) == json.dumps(claims_regions.stability_claims(params, reg, L), sort_keys=True)
    assert set(c) == {"CYL-REGION-2", "CYL-REGION-3", "CYL-OTHER-BRANCHES"}
    assert c["CYL-REGION-2"]["verdict"] == "reproduced"
    assert c["CYL-REGION-3"]["verdict"] == "reproduced-with-interpretation"
    assert c["CYL-OTHER-BRANCHES"]["verdict"] == "reproduced-with-interpretation"
    assert "Lyapunov" in c["CYL-OTHER-BRANCHES"]["note"]
    for v in c.values():
        assert set(v) == {"verdict", "paper", "computed", "note"}


def test_other_branches_claim_fails_for_the_negative_control(params):
    bad = params.with_overrides(lmi.LOOP_NEGATIVE_OVERRIDES)
    c = claims_regions.stability_claims(bad, None, lmi.analyze_lmi(bad, simulate=False, variants=False))
    assert c["CYL-OTHER-BRANCHES"]["verdict"] == "discrepancy"
    # the claim's verdict follows the LMI: an inconclusive LMI gives not-checkable
    c2 = claims_regions.stability_claims(params, None, {"status": "inconclusive", "reason": "test"})
    assert c2["CYL-OTHER-BRANCHES"]["verdict"] == "not-checkable"


def test_deterministic(params, reg):
    from windrower_verify.results import dumps
    assert dumps(regions.analyze_regions(params)) == dumps(reg)
    r = reg["3A"]
    assert r.verdict == r["verdict"] and r.argument == r["argument"]
    with pytest.raises(TypeError):
        r.detail["verdict"] = "unstable"
    with pytest.raises(ValueError):
        regions.RegionResult.of({"verdict": "fine"})
