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
    """ka1 multiplies Kcp: the robust bound is the nominal bound scaled by 1/(1 + rel).
    Sec. 2.5.1's range 0 < Kcp < 808 is 2.25/(ka1 T) (Eqs. 4, 5, 9; zero 0.6, pole 0.8), so
    ka1 (1 + rel) at the upper vertex gives 2.25/(ka1 (1 + rel) T) exactly."""
    r = robust_of["cylinder.branch1.A"]
    rel = params.cylinder.plant.ka1_rel_uncertainty
    from windrower_verify.analysis import exact_range
    nominal = exact_range.gain_interval(params, "cylinder.branch1.A").upper
    assert r.upper == pytest.approx(nominal / (1 + rel), rel=1e-12)
    assert r.worst_case == {"cylinder.plant.ka1": pytest.approx(params.cylinder.plant.ka1 * (1 + rel))}
    assert "exact" in r.method


def test_no_uncertainty_gives_the_nominal_interval(params):
    p = params.with_overrides({"velocity.plant_gain_rel_uncertainty": 0.0,
                               "velocity.time_constant_rel_uncertainty": 0.0})
    r = robust.robust_interval(p, catalogue.get("velocity"))
    from windrower_verify.analysis import exact_range
    assert r.upper == exact_range.gain_interval(p, "velocity").upper and r.worst_case == {}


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
    doc["cascade"]["velocity_step"]["overshoot"] = 0.0368   # above Sec. 3.3's "less than 3% overshoot"
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["spec.cascade.velocity.overshoot"]
    assert c.status == "fail" and "simulate velocity-step" in c.detail and "3.68 %" in c.detail
    doc["cascade"]["velocity_step"]["diverges"] = True
    c = {x.id: x for x in G.run_gate(params, results=doc).checks}["spec.cascade.velocity.overshoot"]
    assert c.status == "fail" and "diverges" in c.detail and "%" not in c.detail.split(";")[0]
    doc["cascade"]["cylinder_steps"]["max_steady_state_error_mm"] = 1.2   # outside Sec. 3.2's +/-1 mm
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
    p = params.with_overrides({"current.kpi": 60.0})   # above Sec. 2.3's "stable when 0 < Kpi < 56"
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


# --------------------------------------------------------------------------- certified over the continuous box

def _rho_model(params, name, over, k):
    """Spectral radius of the python-control loop model (an independent derivation: the
    state-space modified z-transform) at gain k for the overrides."""
    e = catalogue.get(name)
    p = params.with_overrides({**over, e.gain_key: k})
    return float(np.max(np.abs(e.loop_model(p).poles())))


def _grid_check(params, name, key, r, n):
    """The test's cross-check (never the method): a dense grid over the box plus every whole
    number of delay samples; stable at every point just below the certified bound
    (1e-7 relative), unstable just above it at the reported worst case."""
    lo, hi = r.box[key]
    pts = list(np.linspace(lo, hi, n))
    if key == "velocity.delay":
        T = params.velocity.sample_time
        pts += [j * T for j in range(math.ceil(lo / T), math.floor(hi / T) + 1)]
    for t in pts:
        assert _rho_model(params, name, {key: float(t)}, r.upper * (1 - 1e-7)) < 1, (t, r.upper)
    assert _rho_model(params, name, dict(r.worst_case), r.upper * (1 + 1e-7)) > 1


def test_delay_cusp_is_the_certified_worst_case(params):
    """Issue 22: with velocity.delay = 0.16 the loop (Eq. 14 with the delayed Eq. 12 plant,
    T = 0.05 s, Sec. 2.6) at 0.2 s (4 whole samples, inside the box) is unstable from 0.333429 on; the certified robust bound is at most 0.333430 and is
    reached at the cusp (a grid over the box found 0.333720 at 0.19997 s)."""
    # the case: the delay's box alone (the plant gain's uncertainty, which scales the
    # bound exactly, is the vertex argument's and tested with the paper's model below)
    p = params.with_overrides({"velocity.delay": 0.16, "velocity.plant_gain_rel_uncertainty": 0.0})
    r = robust.robust_interval(p, catalogue.get("velocity.with_delay"))
    assert r.certified and "certified minimum over the continuous range" in r.method and "grid" not in r.method
    assert r.upper <= 0.333430 and r.upper == pytest.approx(0.3334294446688412, rel=1e-12)
    assert r.worst_case == {"velocity.delay": pytest.approx(0.2, abs=1e-15)}
    _grid_check(p, "velocity.with_delay", "velocity.delay", r, 41)


@pytest.mark.parametrize("seed", [3, 11])
def test_random_velocity_boxes_against_a_dense_grid(params, seed):
    """Seeded random velocity configurations and delay boxes: the certified bound holds at every
    point of a dense grid over the box and is tight at its worst case (1e-7 relative)."""
    rng = np.random.default_rng(seed)
    T = 0.05
    over = {"velocity.delay": round(float(T * rng.uniform(1.2, 4.8)), 6),
            "velocity.delay_rel_uncertainty": round(float(rng.uniform(0.1, 0.45)), 3),
            "velocity.tau_d": round(float(rng.uniform(0.0, 0.6)), 3),
            "velocity.time_constant": round(float(rng.uniform(0.4, 1.5)), 3)}
    p = params.with_overrides(over)
    r = robust.robust_interval(p, catalogue.get("velocity.with_delay"))
    assert r.certified and r.upper is not None, r.method
    _grid_check(p, "velocity.with_delay", "velocity.delay", r, 41)
    from windrower_verify import certcheck
    verdict, = certcheck.check_document(r.to_dict())
    assert verdict.kind == "robust_interval" and verdict.ok, verdict.detail


def test_current_pole_is_certified_and_matches_a_dense_grid(params, robust_of):
    """The current loop's solenoid pole over [350, 650] rad/s (with Kc's vertex): certified, and
    no point of a dense pole grid is unstable below the bound."""
    r = robust_of["current"]
    assert r.certified and "certified minimum" in r.method
    lo, hi = r.box["current.solenoid_pole"]
    for pole in np.linspace(lo, hi, 61):
        cfg = _cfg(params, {"current.plant_gain": r.box["current.plant_gain"][1], "current.solenoid_pole": pole,
                            "current.kpi": r.upper * (1 - 1e-9)})
        assert _rho(cfg, "current") < 1, pole


def test_region_1b_vertex_is_the_decimal_product(params, robust_of):
    """Region 1B's bound at kb1 (1 + 0.2) = 0.083532 exactly: 2.25 / (0.083532 * 0.05) =
    3750000/6961 (Eq. 5's 2.25/(K T), not the float product's 4500000000000000000/8353200000000001)."""
    r = robust_of["cylinder.branch1.B"]
    assert r.upper_exact == "3750000/6961" and r.box["cylinder.plant.kb1"][1] == 0.083532


def test_uncurved_parameter_is_labelled_numerical(robust_of):
    """The filtered current loop's pole has no curve analysis: its method says numerical, and
    ``certified`` is False (the gate and sign-off must not call it proved)."""
    r = robust_of["current.with_filter"]
    assert not r.certified and "numerical, not proved" in r.method
    assert r.to_dict()["certified"] is False


# --------------------------------------------------------------------------- issue 22 part 3: the velocity plant's box

@pytest.fixture(scope="module")
def velocity_robust(params):
    return robust.robust_interval(params, catalogue.get("velocity"))


def test_velocity_box_is_declared_with_reasons(params):
    """Sec. 2.6 (kappa = 78.9, the RLS identification) and Sec. 3.3 (acceleration and
    deceleration differ): the velocity plant's gain and time constant carry a declared
    uncertainty with its reason, and both velocity loops' boxes hold the gain."""
    from windrower_verify.config import assumptions
    a = assumptions()
    for k in ("velocity.plant_gain_rel_uncertainty", "velocity.time_constant_rel_uncertainty"):
        assert k in a and "RLS" in a[k]
    assert "78.9" in a["velocity.plant_gain_rel_uncertainty"]
    for name in ("velocity", "velocity.with_delay"):
        assert "velocity.plant_gain" in dict(catalogue.get(name).uncertain)
    assert "velocity.time_constant" in dict(catalogue.get("velocity").uncertain)


def test_velocity_box_is_proved_by_branch_and_bound(params, velocity_robust):
    """The paper's velocity loop over Kv x tau (Eq. 12 +/- the declared fractions): certified by
    the ball-arithmetic branch and bound, no grid; the bound is the exact bound of the plant at
    the fast end of tau times the gain vertex's 1/(1 + rel) (to 1e-8), and the certificate
    holds in the independent checker."""
    r = velocity_robust
    assert r.certified and "branch and bound" in r.method and "not a grid" in r.method
    assert "numerical" not in r.method
    v = params.velocity
    tau_lo = v.time_constant * (1 - v.time_constant_rel_uncertainty)
    from windrower_verify.analysis import exact_range
    end = exact_range.gain_interval(params.with_overrides({"velocity.time_constant": tau_lo}), "velocity").upper
    assert r.upper <= end / (1 + v.plant_gain_rel_uncertainty) * (1 + 1e-12)
    assert r.upper == pytest.approx(end / (1 + v.plant_gain_rel_uncertainty), rel=1e-8)
    assert r.lower == 0.0 and r.contains(v.kp)
    assert r.worst_case["velocity.plant_gain"] == pytest.approx(v.plant_gain * (1 + v.plant_gain_rel_uncertainty))
    from windrower_verify import certcheck
    verdict, = certcheck.check_document(r.to_dict())
    assert verdict.kind == "robust_box" and verdict.ok, verdict.detail


def test_velocity_box_against_a_dense_grid(params, velocity_robust):
    """The test's cross-check (never the method): numpy eigenvalues of python-control's model
    on a grid over tau at the gain's high vertex, stable just below the certified bound
    (1e-7), unstable just above it at the reported worst case."""
    r = velocity_robust
    lo, hi = r.box["velocity.time_constant"]
    kv = r.box["velocity.plant_gain"][1]
    for t in np.linspace(lo, hi, 25):
        assert _rho_model(params, "velocity", {"velocity.time_constant": float(t), "velocity.plant_gain": kv},
                          r.upper * (1 - 1e-7)) < 1, t
    assert _rho_model(params, "velocity", dict(r.worst_case), r.upper * (1 + 1e-7)) > 1


def test_tampered_box_certificate_fails(velocity_robust):
    """A changed window end, a cut tree or a narrowed declared box fails the checker."""
    import json
    from fractions import Fraction
    from windrower_verify import certcheck
    c = json.loads(json.dumps(velocity_robust.certificate))
    for change in ("upper", "tree", "rel"):
        bad = json.loads(json.dumps(c))
        if change == "upper":
            bad["upper"] = str(Fraction(bad["upper"]) * Fraction(11, 10))
        elif change == "tree":
            bad["pieces"][0]["tree"] = bad["pieces"][0]["tree"][:-2]
        else:
            bad["declared"][0]["rel"] = "0.25"
        verdict, = certcheck.check_document({"certificate": bad})
        assert not verdict.ok and verdict.check == "robust_stability.velocity", change


def test_undecided_branch_and_bound_is_labelled_numerical(params, monkeypatch):
    """Where the branch and bound gives up (here: a budget of 5 boxes), the velocity loop's
    robust interval is the corners' exact intervals, labelled numerical and not certified,
    with no certificate (the sign-off must not call it proved)."""
    from windrower_verify.analysis import boxcert, exact_range
    monkeypatch.setattr(boxcert, "MAX_BOXES", 5)
    r = robust.robust_interval(params, catalogue.get("velocity"))
    assert not r.certified and r.certificate is None and "numerical, not proved" in r.method
    v = params.velocity
    corner = params.with_overrides({"velocity.time_constant": v.time_constant * (1 - v.time_constant_rel_uncertainty),
                                    "velocity.plant_gain": v.plant_gain * (1 + v.plant_gain_rel_uncertainty)})
    assert r.upper == pytest.approx(exact_range.gain_interval(corner, "velocity").upper, rel=1e-12)


def test_random_velocity_box_against_a_dense_grid(params):
    """A seeded random configuration of the paper's velocity loop and its box (a wide time
    constant range whose fast end is unstable at the configured Kp = 0.15): certified, the
    certificate holds, and the test's own eigenvalue grid agrees (stable just below the
    bound at every grid point, unstable just above it at the worst case)."""
    rng = np.random.default_rng(1)
    over = {"velocity.tau_d": round(float(rng.uniform(0.0, 0.6)), 3),
            "velocity.tau_i": round(float(rng.uniform(0.5, 3.0)), 3),
            "velocity.time_constant": round(float(rng.uniform(0.4, 1.5)), 3),
            "velocity.time_constant_rel_uncertainty": round(float(rng.uniform(0.05, 0.5)), 3),
            "velocity.plant_gain_rel_uncertainty": round(float(rng.uniform(0.0, 0.3)), 3)}
    p = params.with_overrides(over)
    r = robust.robust_interval(p, catalogue.get("velocity"))
    assert r.certified and not r.contains(p.velocity.kp), r.method
    from windrower_verify import certcheck
    verdict, = certcheck.check_document(r.to_dict())
    assert verdict.kind == "robust_box" and verdict.ok, verdict.detail
    lo, hi = r.box["velocity.time_constant"]
    kv = r.box["velocity.plant_gain"][1]
    for t in np.linspace(lo, hi, 15):
        assert _rho_model(p, "velocity", {"velocity.time_constant": float(t), "velocity.plant_gain": kv},
                          r.upper * (1 - 1e-7)) < 1, t
    assert _rho_model(p, "velocity", dict(r.worst_case), r.upper * (1 + 1e-7)) > 1
