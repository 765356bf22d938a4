"""Switched-system Lyapunov certificates (lmi.py, certify.py).

Paper, Sec. 2.5.1: "The other branches have minor gain and pole-zero changes in the lag
compensator but retain the same basic root locus profile. Hence, the system is stable in
regions 1A and 1B."  Per-branch stability does not imply stability under switching; the
tests check that the suite proves what can be proved and exhibits what cannot.
"""

import json
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from windrower_verify.analysis import certify as ex
from windrower_verify.analysis import lmi
from windrower_verify.analysis.regions import analyze_regions


@pytest.fixture(scope="module")
def shipped(params):
    return lmi.analyze_lmi(params)


def _exact_modes(res):
    return [([[Fraction(v) for v in row] for row in m["A_exact"]], m["kind"]) for m in res["modes"]]


def test_shipped_certificate_verified_exactly(shipped):
    assert shipped["status"] == "feasible"
    assert shipped["certificate_verified"] is True
    assert shipped["solver"]["status"] == "optimal"
    assert all(item["ok"] for item in shipped["exact_check"]["items"])
    assert shipped["margin"] > 0
    assert 0 < shipped["contraction"] < 1 and shipped["decay_rate"] > 0
    kinds = {m["kind"] for m in shipped["modes"]}
    assert kinds == {"stable", "marginal"}           # region 2 is in the mode set
    assert shipped["dwell_time"]["needed"] is False


def test_certificate_checked_independently_with_sympy(shipped):
    """Re-prove the certificate with sympy's exact definiteness tests (not certify.py)."""
    P = sp.Matrix([[sp.Rational(v) for v in row] for row in shipped["certificate"]["P_exact"]])
    assert P.is_positive_definite
    for A, kind in _exact_modes(shipped):
        A = sp.Matrix(A)
        M = P - A.T * P * A
        if kind == "stable":
            assert M.is_positive_definite
        else:
            assert M.is_positive_semidefinite and not M.is_positive_definite  # eigenvalue 1: V constant on it


def test_exact_check_rejects_a_perturbed_certificate(shipped):
    P = [[Fraction(v) for v in row] for row in shipped["certificate"]["P_exact"]]
    modes = _exact_modes(shipped)
    stable = [(f"m{i}", A) for i, (A, k) in enumerate(modes) if k == "stable"]
    marginal = [(f"m{i}", A) for i, (A, k) in enumerate(modes) if k == "marginal"]
    assert ex.check_lyapunov(P, stable, marginal)["verified"]
    # (a) a tiny change of one entry breaks the exact kernel condition of the marginal mode
    bad = [row[:] for row in P]
    bad[0][1] = bad[1][0] = P[0][1] + Fraction(1, 10 ** 9)
    assert not ex.check_lyapunov(bad, stable, marginal)["verified"]
    # (b) a grossly wrong P (identity) fails a strict inequality
    assert not ex.check_lyapunov(ex.eye(len(P)), stable, [])["verified"]
    # (c) an indefinite P fails P > 0
    neg = [[-v for v in row] for row in P]
    assert not ex.check_lyapunov(neg, stable, marginal)["verified"]


def test_modes_cover_every_branch_and_region(shipped):
    # Fig. 9's branches 1-4 in the regions of Sec. 2.5 (1A/1B Sec. 2.5.1, 2A Sec. 2.5.2, 3A/3B
    # Sec. 2.5.3); the +/-20 % vertices are the configured ka1 uncertainty (an assumption, paper.toml)
    names = " ".join(m["name"] for m in shipped["modes"])
    for token in ("branch1.1A", "branch1.1B", "branch2.1A", "branch2.2A/3A", "branch2.3A",
                  "branch3.1B", "branch3.3B", "branch4.1A", "branch4.1B", "zero current"):
        assert token in names
    assert "(1-0.2)" in names and "(1+0.2)" in names      # uncertainty vertices
    assert "bank" in shipped["realisation"].lower()


@pytest.mark.parametrize("name", sorted(lmi.classic_unstable_pairs()))
def test_classic_negative_controls(name):
    # two Schur-stable matrices whose switching diverges: per-mode stability does not imply
    # stability under arbitrary switching (Liberzon, Switching in Systems and Control, 2003, Sec. 2.1)
    a1, a2 = lmi.classic_unstable_pairs()[name]
    for a in (a1, a2):
        assert max(abs(np.linalg.eigvals(np.array(a, dtype=float)))) < 1   # each one stable
    res = lmi.negative_control([a1, a2])
    assert res["status"] == "infeasible"
    assert res["certificate_verified"] is False
    seq = res["destabilising_sequence"]
    assert seq["spectral_radius_product"] > 1 and seq["proved_exact"]
    assert res["simulation"]["sequence_diverges"]
    assert res["dwell_time"]["verified"] and res["dwell_time"]["samples"] >= 1


def test_loop_negative_control(params):
    """Branch gains that each pass the root-locus test in 1A and 1B but break the switched loop:
    Kcp = 600 < 808 (Sec. 2.5.1's range 0 < Kcp < 2.25/(K T), both sides) on branches 1 and 4."""
    bad = params.with_overrides(lmi.LOOP_NEGATIVE_OVERRIDES)
    reg = analyze_regions(bad)
    assert reg["1A"]["verdict"] == "stable" and reg["1B"]["verdict"] == "stable"
    res = lmi.analyze_lmi(bad)
    assert all(m["kind"] in ("stable", "marginal") for m in res["modes"])
    assert res["status"] == "infeasible"
    seq = res["destabilising_sequence"]
    assert seq["proved_exact"] and seq["spectral_radius_product"] > 1
    assert res["simulation"]["sequence_diverges"]
    assert res["dwell_time"]["verified"]


def test_per_group_and_realisation_variants(shipped):
    """Fig. 9 only switches branches within one setpoint group; the per-group certificates
    are verified exactly for the bank realisation and for single-memory realisations."""
    assert shipped["all_groups_verified"]
    assert set(shipped["per_group"]) == {"r>0", "r<0", "r=0"}
    for name in ("observer", "direct"):
        var = shipped["variants"][name]
        assert var["all_groups_verified"], name
        assert var["joint_status"] in ("feasible", "infeasible", "inconclusive")


def test_certified_design_never_diverges_under_switching(shipped):
    sim = shipped["simulation"]
    assert sim["never_diverges"]
    assert sim["max_relative_V_increase"] <= 1e-9
    assert sim["worst_case_max_norm_ratio"] <= sim["lyapunov_bound"]


def test_unstable_mode_is_infeasible():
    # diag(1.1, 0.5): spectral radius 1.1 > 1, no P > 0 with P - A'PA > 0 (Lyapunov, discrete time)
    res = lmi.negative_control([[[Fraction(11, 10), 0], [0, Fraction(1, 2)]]])
    assert res["status"] == "infeasible" and res["unstable_modes"] == ["A1"]


def test_solver_failure_is_inconclusive(params):
    none = lmi.SolverChoice("NO_SUCH_SOLVER", "NO_SUCH_SOLVER_EITHER")
    res = lmi.analyze_lmi(params, simulate=False, variants=False, solvers=none)
    assert res["status"] == "inconclusive" and res["certificate_verified"] is False
    assert [a["status"] for a in res["solver"]["attempts"]] == ["error: SolverError"] * 4


def _starved(iters=3, fallback=lmi.FALLBACK_SOLVER):
    """Clarabel limited to a few iterations: an inaccurate first answer (user_limit)."""
    opts = dict(lmi.SOLVER_OPTIONS)
    opts["CLARABEL"] = {"max_iter": iters}
    return lmi.SolverChoice(lmi.SOLVER, fallback, opts)


def test_solver_choice_defaults_are_the_shipped_ones():
    """The default choice is the module's documented one; the order is without repeats."""
    assert lmi.DEFAULT_SOLVERS.order == (lmi.SOLVER, lmi.FALLBACK_SOLVER) == ("CLARABEL", "SCS")
    assert lmi.SolverChoice("SCS", "SCS").order == ("SCS",)
    assert lmi.DEFAULT_SOLVERS.options_for("SCS")["eps_abs"] == 1e-9 and lmi.DEFAULT_SOLVERS.options_for("X") == {}


def test_inaccurate_first_solve_is_retried_with_the_second_solver(params):
    modes = lmi.merge_identical(lmi.cylinder_modes(params)[0])
    res = lmi.common_lyapunov(modes, decay=False, solvers=_starved())
    att = res["solver"]["attempts"]
    assert att[0] == {"solver": "CLARABEL", "problem": "as built", "status": "user_limit"}
    assert att[1]["problem"] == "rescaled" and att[1]["status"] != "optimal"
    assert att[-1]["solver"] == "SCS" and att[-1]["status"] == "optimal"
    assert res["status"] == "feasible" and res["certificate_verified"] is True   # proved exactly, from SCS's P
    assert res["solver"]["name"] == "SCS"


def test_rescaled_problem_gives_the_same_verdict(params):
    """The balanced problem (D^-1 A D, trace n) decides like the original one."""
    modes = lmi.merge_identical(lmi.cylinder_modes(params, "direct")[0])
    info = [lmi.classify(m)["kind"] for m in modes]
    stable = [m for m, k in zip(modes, info) if k == "stable"]
    marginal = [m for m, k in zip(modes, info) if k == "marginal"]
    mdata = [lmi.marginal_data(m) for m in marginal]
    (_, _, plain), (_, _, scaled), *_ = lmi.solve_attempts(stable, marginal, mdata, modes[0].n, parametric=False)
    assert not np.allclose(scaled.scale, 1.0)   # the 3-state modes are not balanced as built
    s1, t1, _ = plain.solve(1.0)
    s2, t2, _ = scaled.solve(1.0)
    assert s1 == s2 == "optimal" and t1 < 0 and t2 < 0


def _direct_negative_group(params):
    """3x3 modes: the single-memory ("direct") realisation of the loop negative control,
    setpoint group r > 0 (every mode Schur stable or marginal)."""
    bad = params.with_overrides(lmi.LOOP_NEGATIVE_OVERRIDES)
    modes = lmi.merge_identical(lmi.cylinder_modes(bad, "direct")[0])
    return [m for m in modes if "r>0" in m.group]


def test_inaccurate_3x3_decided_by_the_second_solver(params):
    modes = _direct_negative_group(params)
    assert modes[0].n == 3
    res = lmi.common_lyapunov(modes, decay=False, solvers=_starved())
    att = res["solver"]["attempts"]
    assert att[0]["status"] == "user_limit" and att[-1]["solver"] == "SCS" and att[-1]["status"] == "optimal"
    assert res["status"] == "infeasible" and res["decided_by"] == "solver margin" and res["solver"]["t_opt"] < 0


def test_inaccurate_3x3_decided_by_the_exact_negative_control(params):
    """No solver reaches an accurate answer: the exactly proved destabilising product
    (spectral radius > 1) makes the result infeasible, not inconclusive."""
    starved = _starved(fallback="NO_SUCH_SOLVER")
    modes = _direct_negative_group(params)
    res = lmi.common_lyapunov(modes, decay=False, solvers=starved)
    assert all(a["status"] != "optimal" for a in res["solver"]["attempts"])
    assert res["status"] == "infeasible" and res["decided_by"] == "exact negative control"
    seq = res["negative_control"]
    assert seq["proved_exact"] and seq["spectral_radius_product"] > 1
    # the proof itself, independently: the rational product's spectral radius exceeds 1
    prod = ex.product_growth([m.exact() for m in modes], seq["sequence_index"])
    assert ex.spectral_radius_at_least(prod, Fraction(seq["proved_bound"])) and Fraction(seq["proved_bound"]) > 1
    # without the negative control the same solves are inconclusive
    res2 = lmi.common_lyapunov(modes, decay=False, negative_control=False, solvers=starved)
    assert res2["status"] == "inconclusive"


def test_negative_control_does_not_flip_a_stable_set(params):
    """The shipped modes have no destabilising product: with every solver failing they
    stay inconclusive."""
    modes = lmi.merge_identical(lmi.cylinder_modes(params)[0])
    res = lmi.common_lyapunov(modes, decay=False, solvers=_starved(fallback="NO_SUCH_SOLVER"))
    assert res["status"] == "inconclusive" and "decided_by" not in res


def test_deterministic_json(params):
    one = lmi.analyze_lmi(params, variants=False)
    two = lmi.analyze_lmi(params, variants=False)
    assert json.dumps(one.to_dict(), sort_keys=True, allow_nan=False) == json.dumps(two.to_dict(), sort_keys=True,
                                                                                     allow_nan=False)
    # a frozen record: the fields consumers read are attributes, the section a read-only mapping
    assert one.status == one["status"] and one.certificate_verified is one["certificate_verified"]
    with pytest.raises((AttributeError, TypeError)):
        one.status = "infeasible"
    with pytest.raises(TypeError):
        one.detail["status"] = "infeasible"


def test_exact_helpers():
    F = Fraction
    # [[2, 1], [1, 1]]: leading minors 2, 1 > 0 (Sylvester); [[1, 2], [2, 1]]: det -3 < 0;
    # [[0, 2], [2, 0]]: eigenvalues +/-2; [[1, 2], [3, 4]]: z^2 - (trace 5) z + (det -2)
    assert ex.is_pd([[F(2), F(1)], [F(1), F(1)]])[0]
    assert not ex.is_pd([[F(1), F(2)], [F(2), F(1)]])[0]
    assert ex.spectral_radius_at_least([[F(0), F(2)], [F(2), F(0)]], F(19, 10))
    assert not ex.spectral_radius_at_least([[F(0), F(2)], [F(2), F(0)]], F(21, 10))
    assert ex.charpoly([[F(1), F(2)], [F(3), F(4)]]) == [1, -5, -2]


def test_modes_read_the_configured_decimals(params, shipped):
    """Issue 22: the mode matrices hold the decimals (pole 0.8 of Eq. 5 is 4/5, T = 0.05 s of
    Sec. 2.4 is 1/20), the
    exact intervals' reading, and the shipped certificate is exact for them."""
    modes, _ = lmi.cylinder_modes(params)
    entries = {x for m in modes for row in m.A for x in row}
    assert Fraction(4, 5) in entries and Fraction(0.8) not in entries
    assert shipped["exact_check"]["verified"] is True
