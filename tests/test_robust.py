"""Robust stability over the declared uncertainty (analysis.robust) and the gate's hardware
checks, against independent eigenvalue computations (scipy's ZOH and numpy roots; see
test_gate's characteristic polynomials)."""

import copy
import math
import random

import numpy as np
import pytest

from windrower_verify import catalogue
from windrower_verify.analysis import robust
from windrower_verify import gate as G

from test_gate import _char_current, _char_current_filter, _char_cylinder


def _rho(cfg: dict, name: str) -> float:
    if name == "current":
        c = _char_current(cfg["current"])
    elif name == "current.with_filter":
        c = _char_current_filter(cfg["current"])
    else:
        e = catalogue.get(name)
        c = _char_cylinder(cfg["cylinder"], e.branch, e.side)
    return float(np.abs(np.roots(c)).max())


def _cfg(params, over: dict) -> dict:
    return params.with_overrides(over).to_dict()


LOOPS = ["current", "current.with_filter", "cylinder.branch1.A", "cylinder.branch1.B"]


@pytest.fixture(scope="module")
def robust_of(params):
    return {n: robust.robust_interval(params, catalogue.get(n)) for n in LOOPS}


@pytest.mark.parametrize("name", LOOPS)
def test_robust_bound_is_tight_at_its_worst_case(params, robust_of, name):
    """Within 1e-9 (relative) of the robust upper bound: stable just below, unstable just
    above, at the worst-case parameters the result names (independent eigenvalues)."""
    r = robust_of[name]
    e = catalogue.get(name)
    assert r.upper is not None and r.worst_case and not r.empty
    below = _cfg(params, {**r.worst_case, e.gain_key: r.upper * (1 - 1e-9)})
    above = _cfg(params, {**r.worst_case, e.gain_key: r.upper * (1 + 1e-9)})
    assert _rho(below, name) < 1 < _rho(above, name)


@pytest.mark.parametrize("name", LOOPS)
def test_robust_interval_holds_over_the_box(params, robust_of, name):
    """Seeded: every vertex, edge midpoint and random point of the box is stable just below
    the robust bound; the robust bound is no larger than the nominal one."""
    r = robust_of[name]
    e = catalogue.get(name)
    keys = sorted(r.box)
    rng = random.Random(7)
    pts = [dict(zip(keys, v)) for v in np.array(np.meshgrid(*[r.box[k] for k in keys])).T.reshape(-1, len(keys))]
    pts += [{k: rng.uniform(*r.box[k]) for k in keys} for _ in range(30)]
    for pt in pts:
        cfg = _cfg(params, {**pt, e.gain_key: r.upper * (1 - 1e-6)})
        assert _rho(cfg, name) < 1, (pt, r.upper)
    nominal = e.loop_model(params)
    from windrower_verify.analysis import exact_range
    assert r.upper <= exact_range.gain_interval(params, name).upper + 1e-12
    assert nominal.gain < r.upper


def test_cylinder_vertex_is_exact(params, robust_of):
    """ka1 multiplies Kcp: the robust bound is the nominal bound scaled by 1/(1 + rel)."""
    r = robust_of["cylinder.branch1.A"]
    rel = params.cylinder.plant.ka1_rel_uncertainty
    from windrower_verify.analysis import exact_range
    nominal = exact_range.gain_interval(params, "cylinder.branch1.A").upper
    assert r.upper == pytest.approx(nominal / (1 + rel), rel=1e-12)
    assert r.worst_case == {"cylinder.plant.ka1": pytest.approx(params.cylinder.plant.ka1 * (1 + rel))}
    assert "exact" in r.method


def test_no_uncertainty_gives_the_nominal_interval(params):
    r = robust.robust_interval(params, catalogue.get("velocity"))
    from windrower_verify.analysis import exact_range
    assert r.upper == exact_range.gain_interval(params, "velocity").upper and r.worst_case == {}


def test_robust_check_fails_outside_and_names_the_worst_case(shipped_results, params):
    doc = copy.deepcopy(shipped_results)
    L = doc["loops"]["current"]["variants"]["with_filter"]
    hi = L["robust"]["gain_interval"][1]
    L["gain"] = hi * 1.01
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["robust_stability.current.with_filter"]
    assert c.status == "fail" and "current.solenoid_pole" in c.detail and "current.plant_gain" in c.detail
    L["gain"] = hi * 0.99
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["robust_stability.current.with_filter"]
    assert c.status == "pass"
    del L["robust"]
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["robust_stability.current.with_filter"]
    assert c.status == "fail"


def test_shipped_results_carry_robust_everywhere(shipped_results):
    for e in catalogue.entries(gated=True):
        L = e.find(shipped_results)
        assert L is not None and set(L["robust"]) >= {"gain_interval", "gain_interval_exact", "worst_case", "method"}
    for b in catalogue.BRANCH_REGIONS:
        assert "robust" in shipped_results["loops"]["cylinder"]["branches"][str(b)]


def test_cascade_overshoot_check_names_its_replay(shipped_results, params):
    doc = copy.deepcopy(shipped_results)
    doc["cascade"]["velocity_step"]["overshoot"] = 0.0368
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["spec.cascade.velocity.overshoot"]
    assert c.status == "fail" and "simulate velocity-step" in c.detail and "3.68 %" in c.detail
    doc["cascade"]["velocity_step"]["diverges"] = True
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["spec.cascade.velocity.overshoot"]
    assert c.status == "fail" and "diverges" in c.detail and "%" not in c.detail.split(";")[0]
    doc["cascade"]["cylinder_steps"]["max_steady_state_error_mm"] = 1.2
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["spec.cascade.cylinder.tracking"]
    assert c.status == "fail" and "simulate cylinder-steps" in c.detail


def test_shipped_design_passes_the_hardware_checks(shipped_results, params):
    res = G.run_gate(params, results=shipped_results)
    ids = {c.id: c for c in res.checks}
    for cid in ("stability.current.with_filter", "robust_stability.current.with_filter",
                "spec.cascade.velocity.overshoot", "spec.cascade.cylinder.tracking",
                "spec.cascade.velocity.steady_state_error"):
        assert ids[cid].status == "pass", ids[cid].detail
    assert res.passed


def test_derived_failures_are_marked(shipped_results, params):
    from windrower_verify import results as R
    p = params.with_overrides({"current.kpi": 60.0})
    doc = copy.deepcopy(shipped_results)
    cur = R.loop_object(p, "current")
    cur["variants"]["with_filter"] = R.loop_object(p, "current.with_filter")
    doc["loops"]["current"] = cur
    ids = {c.id: c for c in G.run_gate(p, results=doc).checks}
    assert ids["stability.current"].status == "fail" and ids["stability.current"].derived_from is None
    assert ids["gain_margin.current"].derived_from == "stability.current"
    # specs.model = "hardware" (the default): the damping gated is the filtered loop's
    assert ids["spec.current.with_filter.damping"].derived_from == "stability.current.with_filter"
    assert ids["spec.current.damping"].status == "info"
    assert ids["robust_stability.current.with_filter"].derived_from == "stability.current.with_filter"


@pytest.mark.parametrize("model,gated,info", [("paper", "spec.current.damping", "spec.current.with_filter.damping"),
                                              ("hardware", "spec.current.with_filter.damping", "spec.current.damping")])
def test_specs_model_chooses_the_gated_figures(shipped_results, params, model, gated, info):
    p = params.with_overrides({"specs.model": model})
    ids = {c.id: c for c in G.run_gate(p, results=shipped_results, waivers=()).checks}
    assert ids[gated].status in ("pass", "fail") and ids[info].status == "info"
    if model == "hardware":
        assert ids[gated].status == "fail"   # the filtered loop's damping is 0.37
        # the shipped policy waives it at its measured value (spec/policy.toml)
        ids = {c.id: c for c in G.run_gate(p, results=shipped_results).checks}
        assert ids[gated].status == "waived"
