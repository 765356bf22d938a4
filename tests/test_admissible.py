"""The admissible interval of a failing gain (issue 21, part 4): computed by the gate's own
checks at the gains tried, attached to every failing single-gain check, printed."""

from __future__ import annotations

import copy

import pytest

from windrower_verify import admissible as A
from windrower_verify import gate as G
from windrower_verify import results as R


@pytest.fixture(scope="module")
def kpi46(shipped_results, params):
    """The shipped document with the current loops and the cascade's oscillation at Kpi = 46
    (the issue's limit cycle), and its admissible intervals."""
    from windrower_verify import validation as V
    from windrower_verify.sim import scenarios
    p = params.with_overrides({"current.kpi": 46.0})
    doc = copy.deepcopy(shipped_results)
    doc["config"] = p.to_dict()
    cur = R.loop_object(p, "current")
    cur["variants"]["with_filter"] = R.loop_object(p, "current.with_filter")
    doc["loops"]["current"] = cur
    doc["cascade"]["oscillation"] = V.oscillation_metrics(V.Runs(p), scenarios.VELOCITY_SCHEDULE[1][0])
    # the lifted cascade at Kpi = 46 (eigenvalues: every combination's spectral radius is about
    # 1.04, as `gate --set current.kpi=46` proves); the gate blames current.kpi for each
    from windrower_verify.analysis import cascade as C
    for cid, b, s in C.combinations():
        c = doc["cascade"]["linear"]["combinations"][cid]
        rho = C.lifted_model(p, b, s).spectral_radius()
        c.update(stable=bool(rho < 1.0), spectral_radius=rho)
        c["robust"] = dict(c["robust"], stable=bool(rho < 1.0) and c["robust"]["stable"])
    doc["admissible"] = A.admissible_intervals(p, doc)
    return p, doc


def test_admissible_interval_of_kpi(kpi46):
    """Kpi = 46 fails; every gated check of the current loops passes for Kpi in about
    (2.1, 9.40): the upper end is where the filtered loop's damping falls to the shipped
    policy's waiver limit 0.3747 (the shipped 9.4, Sec. 2.3 with Eq. 2), the lower end where
    its settling time rises above the waiver's 0.1320 s (bisection: tolerance 0.05)."""
    p, doc = kpi46
    adm = doc["admissible"]
    assert set(adm) == {"current.kpi"}          # the other gains pass: nothing to advise
    a = adm["current.kpi"]
    lo, hi = a["interval"]
    assert 1.5 < lo < 3.0 and hi == pytest.approx(9.4, abs=0.05)
    assert a["method"] == ("exact stable intervals, bisection on the loop analysis, the lifted cascade and the "
                           "simulated cascade")
    assert "bisected on the reference cascade" in a["detail"]
    # the checks pass inside and fail outside (the same predicate the search used)
    from windrower_verify.gate.waivers import load_waivers
    passes = A.gain_passes(p, doc, "current.kpi", waivers=load_waivers())
    assert passes(0.5 * (lo + hi)) and not passes(hi + 0.2) and not passes(46.0)


def test_every_failing_single_gain_check_has_admissible(kpi46):
    p, doc = kpi46
    res = G.run_gate(p, results=doc)
    # issue 21's "Done when": every failing check blaming the gain -- the loops', the lifted
    # cascade's and the limit-cycle checks -- carries the admissible interval
    blamed = [c for c in res.checks if c.status == "fail" and c.key == "current.kpi"]
    assert any(c.id.startswith("stability.cascade.") for c in blamed)
    assert all(c.admissible for c in blamed), [c.id for c in blamed if not c.admissible]
    failing = [c for c in res.checks if c.status == "fail" and c.key == "current.kpi"
               and (c.id.startswith(("stability.", "robust_", "gain_margin.", "phase_margin.", "spec.current"))
                    or c.id.startswith("spec.cascade.limit_cycle."))]
    assert any(c.id == "spec.cascade.limit_cycle.current" for c in failing)
    assert failing and all(c.admissible and c.admissible["key"] == "current.kpi" for c in failing), \
        [c.id for c in failing if not c.admissible]
    table = G.format_table(res)
    assert "passes for current.kpi in (" in table
    ann = G.github_annotations(res)
    assert any("passes for current.kpi in (" in line for line in ann)
