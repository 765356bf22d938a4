"""The claims ledger: one computed verdict per id, and every decider able to fail."""

import tomllib
from pathlib import Path

import pytest

from windrower_verify.claims import loops as cl
from windrower_verify.claims import LedgerContext, VERDICTS, ledger, load_claims

SHARED = Path(__file__).resolve().parents[2] / "shared" / "spec" / "claims.toml"


def test_shipped_claims_match_shared_spec():
    if not SHARED.exists():
        pytest.skip("shared/spec not beside the repository")
    shared = tomllib.loads(SHARED.read_text())["claim"]
    assert [c["id"] for c in shared] == [c.id for c in load_claims()]
    assert [c["printed"] for c in shared] == [c.printed for c in load_claims()]


@pytest.fixture(scope="module")
def entries(shipped_results):
    return {e["id"]: e for e in shipped_results["claims"]}


def test_every_claim_has_exactly_one_verdict(entries):
    ids = [c.id for c in load_claims()]
    assert sorted(entries) == sorted(ids) and len(ids) == len(set(ids))
    for e in entries.values():
        assert e["verdict"] in VERDICTS and e["note"]


@pytest.mark.parametrize("cid,verdict", [
    ("CUR-ZERO", "reproduced"), ("CUR-POLES", "reproduced"), ("CUR-RANGE", "reproduced-with-interpretation"),
    ("CUR-SETTLING", "reproduced"), ("CUR-DAMPING", "discrepancy"), ("CUR-FILTER-ATTEN", "discrepancy"),
    ("CYL-EQ5", "discrepancy"), ("CYL-RANGE", "reproduced-with-interpretation"), ("CYL-POLES", "discrepancy"),
    ("CYL-LAG-FORM", "reproduced"), ("VALVE-IAX", "discrepancy"), ("CYL-THRESHOLDS", "reproduced"),
    ("VEL-POLES", "reproduced-with-interpretation"), ("VEL-GAINS", "reproduced-with-interpretation"),
])
def test_shipped_design_verdicts(entries, cid, verdict):
    """The verdicts the closing note reports, as computed for the shipped design."""
    assert entries[cid]["verdict"] == verdict, entries[cid]["note"]


def _v(params, decider):
    return decider(LedgerContext(params))


def test_cur_poles_fails_with_wrong_plant_gain(params):
    # the deciders infer Kc from the printed bound, so a different Kpi breaks the poles
    p = params.with_overrides({"current.kpi": 12.0})
    assert _v(p, cl.d_cur_poles).verdict == "discrepancy"


def test_cur_range_fails_when_bound_moves(params):
    assert _v(params.with_overrides({"current.plant_gain": 0.06}), cl.d_cur_range).verdict == "discrepancy"


def test_cur_damping_reproduces_at_the_gain_giving_0707(params):
    p = params.with_overrides({"current.kpi": 10.82})
    v = _v(p, cl.d_cur_damping)
    assert v.verdict == "reproduced", v.note


def test_cyl_poles_fails_with_printed_zero_sign(params):
    p = params.with_overrides({"cylinder.branch1.zero": -0.6})
    assert _v(p, cl.d_cyl_poles).verdict == "discrepancy"


def test_lag_form_fails_for_a_lead(params):
    # a lead compensator (zero right of pole) is refused by the loader, so build the tree unchecked
    p = params.with_overrides({"cylinder.branch2.zero": 0.9}, check_domain=False)
    assert _v(p, cl.d_cyl_lag_form).verdict == "discrepancy"


def test_valve_iax_reproduces_when_iap_exceeds_three_iat(params):
    p = params.with_overrides({"cylinder.valve.i_at": 0.1, "cylinder.valve.i_bt": 0.1,
                               "cylinder.valve.i_at_min": 0.02, "cylinder.valve.i_bt_min": 0.02})
    assert _v(p, cl.d_valve_iax).verdict == "reproduced"


def test_vel_poles_discrepancy_at_other_rate(params):
    p = params.with_overrides({"velocity.sample_time": 0.01}, check_domain=False)
    assert _v(p, cl.d_vel_poles).verdict == "discrepancy"


def test_thresholds_fail_when_changed(params):
    assert _v(params.with_overrides({"cylinder.delta1": 4.0}), cl.d_cyl_thresholds).verdict == "discrepancy"


def test_filter_attenuation_reproduces_for_a_steeper_filter(params):
    # Eq. 2 with its DC term lowered to 38000: -15.27 dB at 50 Hz, which prints as -15
    p = params.with_overrides({"current.filter_num": [49.4, 38000.0], "current.filter_den": [1.0, 733.0, 38000.0]})
    v = _v(p, cl.d_cur_filter_atten)
    assert v.verdict == "reproduced" and v.computed == "-15.27 dB"


def test_printed_precision():
    assert cl.printed("0.27").interval() == pytest.approx((0.265, 0.275))
    assert cl.printed("808").interval() == pytest.approx((807.5, 808.5))
    assert cl.printed("0.017").truncates_to(0.0177) and not cl.printed("0.017").rounds_to(0.0177)
    assert cl.printed("-0.44").truncates_to(-0.4446) and cl.printed("-0.44").rounds_to(-0.4446)


def test_notes_speak_of_the_configured_gains(params):
    """Under a user's gains a note that speaks of the configured value prints that value: the
    shipped design's 9.4 and 35.1 appear only where the paper's printed text is quoted."""
    p = params.with_overrides({"current.kpi": 12.0, "cylinder.branch1.kcp": 30.0})
    ctx = cl.LedgerContext(p)
    for cid in ("CUR-POLES", "CYL-SPEC", "CYL-POLES", "CYL-EQ5", "CUR-RANGE", "CUR-DAMPING"):
        v = cl.DECIDERS[cid](ctx)
        assert "9.4" not in v.note, (cid, v.note)
        assert "35.1 puts" not in v.note and "Kcp = 35.1" not in v.note, (cid, v.note)
    assert "Kpi = 12 " in cl.DECIDERS["CUR-POLES"](ctx).note
    assert "Kcp = 30" in cl.DECIDERS["CYL-SPEC"](ctx).note


def test_vel_sim_and_vel_field_cite_the_falsification_search(shipped_results):
    """With a falsification section the VEL-SIM and VEL-FIELD notes say what the search found;
    without one they say that no search ran."""
    from windrower_verify.claims import falsification_citation
    sec = {"VEL-OVERSHOOT": {"falsified": True, "simulations_to_violation": 1, "budget": 300, "min_robustness": -13.7,
                             "seed": 0, "robustness_unit": "multiples of 'overshoot_allowed'"},
           "VEL-SSE": {"falsified": False, "budget": 300, "min_robustness": 0.5, "seed": 0}}
    text = falsification_citation(sec, ("VEL-OVERSHOOT", "VEL-SSE"))
    assert "VEL-OVERSHOOT falsified after 1 of 300" in text and "-13.7" in text and "VEL-SSE not falsified" in text
    notes = {c["id"]: c["note"] for c in shipped_results["claims"]}
    assert "No falsification search in this document" in notes["VEL-SIM"]
    assert "No falsification search in this document" in notes["VEL-FIELD"]


def test_the_citation_is_a_sentence_of_its_own(params):
    """The note and the citation are separate sentences ("... hardware. Falsification search ...")."""
    import re
    from windrower_verify.claims import decide
    sec = {"VEL-FIELD-BAND": {"falsified": True, "simulations_to_violation": 1, "budget": 300, "min_robustness": -3.2,
                              "seed": 0, "robustness_unit": "multiples of 'field_band'"}}
    note = next(c["note"] for c in decide(params, falsification=sec) if c["id"] == "VEL-FIELD")
    assert "Falsification search (seed 0): VEL-FIELD-BAND falsified after 1 of 300" in note
    assert re.search(r"[A-Za-z0-9)%] Falsification search", note) is None, note


def test_other_branches_note_describes_each_realisation_in_its_own_words(shipped_results):
    """CYL-OTHER-BRANCHES: the note's sentence per realisation uses that realisation's own
    description (issue 25: the observer one was described in the direct one's words)."""
    note = next(c["note"] for c in shipped_results["claims"] if c["id"] == "CYL-OTHER-BRANCHES")
    for name, var in sorted(shipped_results["lmi"]["variants"].items()):
        words = var["realisation"].split(": ", 1)[0].rstrip(".")
        assert f"Under the {name} realisation ({words[:1].lower() + words[1:]})" in note, name
    assert note.count("(one compensator memory, coefficients switched)") == 0
