"""Reproducibility: the lock, the environment in the results, the comparison of two results
documents (verdicts exactly, numbers within stated tolerances), and the two numerical
defects that made numbers depend on the environment (the RLS fit, the spurious zeros)."""

import copy
import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from windrower_verify import environment, reproducibility
from windrower_verify.reproducibility import compare_documents, compare_text, split_numbers, tolerance_for
from windrower_verify.sim import identify

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "reports" / "results.json"


def _name(req: str) -> str:
    return re.split(r"[\s\[<>=!~;]", req.strip(), maxsplit=1)[0].lower().replace("_", "-")


def _lock() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep, f"requirements.lock: {line!r} is not an exact pin (name==version)"
            pins[name.strip().lower().replace("_", "-")] = version.strip()
    return pins


def test_every_dependency_is_pinned_in_the_lock():
    """Every runtime, test and docs dependency of pyproject.toml is pinned exactly, at a
    version its lower bound admits."""
    from packaging.requirements import Requirement
    from packaging.version import Version
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    reqs = list(project["dependencies"]) + [r for group in project["optional-dependencies"].values() for r in group]
    pins = _lock()
    missing = [r for r in reqs if _name(r) not in pins]
    assert not missing, f"requirements.lock pins none of {missing}: run tools/refresh-lock"
    for r in reqs:
        req = Requirement(r)
        assert req.specifier.contains(Version(pins[_name(r)]), prereleases=True), \
            f"requirements.lock pins {_name(r)}=={pins[_name(r)]}, outside pyproject's {r!r}"
        for extra in req.extras:  # e.g. dask[distributed]
            assert extra.lower() in pins, f"requirements.lock lacks {extra}, needed by {r!r}"


def test_ci_and_readme_install_with_the_lock():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "-c requirements.lock" in ci
    first = (ROOT / "README.md").read_text(encoding="utf-8").split("```", 2)[1]
    assert "-c requirements.lock" in first


def test_versions_name_every_package_that_can_change_a_number():
    v = environment.versions()
    for pkg in ("python", "windrower_verify", "numpy", "scipy", "control", "sympy", "cvxpy", "clarabel", "scs",
                "numba", "llvmlite", "python-flint", "cma", "rtamt", "matplotlib", "jinja2", "dask", "blas",
                "machine", "git_commit"):
        assert pkg in v, pkg
    assert v["numpy"] == np.__version__
    # run from this checkout: the commit is HEAD's (40 hex digits)
    assert v["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", v["git_commit"])


def test_git_commit_is_null_outside_a_checkout(tmp_path):
    assert environment.git_commit(tmp_path) == (None, None)


def test_fingerprint_leaves_out_the_run():
    v = environment.versions()
    w = dict(v, git_commit="0" * 40, windrower_verify="9.9")
    assert environment.fingerprint(v) == environment.fingerprint(w)
    assert environment.fingerprint(v) != environment.fingerprint(dict(v, numba="0.0.1"))


# ---------------------------------------------------------------- comparison of two documents

@pytest.fixture(scope="module")
def committed():
    return json.loads(COMMITTED.read_text(encoding="utf-8"))


def _find(doc, pred):
    """The first (container, key) whose value satisfies pred, depth first."""
    stack = [doc]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, v in items:
            if pred(k, v):
                return node, k
            if isinstance(v, (dict, list)):
                stack.append(v)
    raise LookupError


def test_a_fit_differing_in_its_ninth_digit_passes(committed):
    new = copy.deepcopy(committed)
    entry = next(e for e in new["validation"] if e["id"] == "VEL-GV-ID")
    words, numbers = split_numbers(entry["simulation"])
    gain = next(n for n in numbers if n.startswith("5.8"))
    entry["simulation"] = entry["simulation"].replace(gain, f"{float(gain) * (1 + 3e-9):.12g}", 1)
    run = next(e for e in new["robustness"]["per_run"]["metrics"].values() if isinstance(e, list))
    run[0] = run[0] * (1 + 3e-9)
    assert compare_documents(committed, new) == []


def test_a_changed_verdict_fails(committed):
    new = copy.deepcopy(committed)
    new["checks"][0]["passed"] = not new["checks"][0]["passed"]
    diffs = compare_documents(committed, new)
    assert diffs and diffs[0].path == "checks[0]/passed" and "verdict" in diffs[0].reason
    new = copy.deepcopy(committed)
    claim = new["claims"][0]
    claim["verdict"] = "discrepancy" if claim["verdict"] != "discrepancy" else "reproduced"
    assert compare_documents(committed, new)[0].path == "claims[0]/verdict"


def test_an_exact_bound_is_compared_to_1e_12(committed):
    new = copy.deepcopy(committed)
    gi = new["loops"]["current"]["gain_interval"]
    gi[1] = gi[1] * (1 + 1e-10)
    diffs = compare_documents(committed, new)
    assert diffs and diffs[0].path == "loops/current/gain_interval[1]"
    assert tolerance_for("loops/current/gain_interval[1]").rtol == 1e-12
    new = copy.deepcopy(committed)
    new["loops"]["current"]["gain_interval_exact"][1] += "0"
    assert compare_documents(committed, new)[0].path.startswith("loops/current/gain_interval_exact")


def test_a_simulated_metric_moved_beyond_its_tolerance_fails(committed):
    new = copy.deepcopy(committed)
    node, key = _find(new["robustness"], lambda k, v: isinstance(v, float) and abs(v) > 1e-3)
    node[key] = node[key] * (1 + 1e-4)
    diffs = compare_documents(committed, new)
    assert diffs and diffs[0].path.startswith("robustness/") and "simulated metric" in diffs[0].reason


def test_versions_are_not_compared_but_their_absence_elsewhere_is(committed):
    new = copy.deepcopy(committed)
    new["versions"]["numpy"] = "0.0.0"
    assert compare_documents(committed, new) == []
    del new["loops"]["current"]["poles"]
    assert compare_documents(committed, new)[0].reason == "a member is missing"


def test_text_comparison():
    tol = tolerance_for("validation[3]/simulation")
    assert compare_text("gain 5.84, tau 0.945 s", "gain 5.85, tau 0.945 s", tol) is None  # one printed unit
    assert compare_text("gain 5.84, tau 0.945 s", "gain 5.86, tau 0.945 s", tol) is not None
    assert compare_text("deviation 4.44e-16 of the step", "deviation 5.55e-16 of the step", tol) is None  # atol
    assert compare_text("stable for 0 < K < 55.98", "unstable for 0 < K < 55.98", tol) is not None
    assert compare_text("cvxpy 1.9.3", "cvxpy 1.9.4", tol) is None  # versions are the environment's
    assert compare_text("branch1.A", "branch2.A", tol) is not None  # digits inside names are words


# ---------------------------------------------------------------- the two defects

def _rls_covariance(phi, y, lam, p0=1e4):
    """The textbook covariance-form recursion (the old implementation), as a reference."""
    theta, P = np.zeros(phi.shape[1]), np.eye(phi.shape[1]) * p0
    for f, yk in zip(phi, y):
        Pf = P @ f
        g = Pf / (lam + f @ Pf)
        theta = theta + g * (yk - f @ theta)
        P = (P - np.outer(g, Pf)) / lam
    return theta


def _weighted_ls(phi, y, lam, p0=1e4):
    """The minimiser RLS with forgetting computes, in closed form (QR by LAPACK)."""
    n = len(y)
    w = lam ** ((n - 1 - np.arange(n)) / 2)
    A = np.vstack([phi * w[:, None], np.eye(phi.shape[1]) * math.sqrt(lam ** n / p0)])
    b = np.concatenate([y * w, np.zeros(phi.shape[1])])
    return np.linalg.lstsq(A, b, rcond=None)[0]


def test_square_root_rls_is_the_rls_estimate():
    """On well-excited noisy data the square-root form equals the closed-form weighted least
    squares to round-off, and the covariance form to its own error; on noise-free data with long holds (the
    Sec. 2.6 identification's kind) the square-root form still agrees with the closed form to
    1e-10, where the covariance form has lost digits."""
    rng = np.random.default_rng(1)
    n = 2000
    u = rng.normal(size=n)
    v = np.zeros(n)
    for k in range(1, n):
        v[k] = 0.9 * v[k - 1] + 0.5 * u[k - 1] + 0.2 + 0.01 * rng.normal()
    phi = np.column_stack([v[:-1], u[:-1], np.ones(n - 1)])
    theta, hist = identify.rls_forgetting(phi, v[1:], 0.995)
    assert hist.shape == (n - 1, 3) and np.array_equal(hist[-1], theta)
    # the closed form to 1e-13 (measured 1.6e-15); the covariance recursion, itself off the
    # closed form by 1.6e-9 here, to 1e-8
    np.testing.assert_allclose(theta, _weighted_ls(phi, v[1:], 0.995), rtol=1e-13)
    np.testing.assert_allclose(theta, _rls_covariance(phi, v[1:], 0.995), rtol=1e-8)
    # noise-free, holds of 30-100 samples between two levels, an offset: nearly collinear regressors
    u = identify.prbs_hold(4000, 0.05, 1.4, 2.4, 1.5, 5.0)
    v = np.zeros(4000)
    for k in range(1, 4000):
        v[k] = 0.943 * v[k - 1] + 0.34 * u[k - 1] + 0.1
    phi = np.column_stack([v[:-1], u[:-1], np.ones(3999)])
    theta, _ = identify.rls_forgetting(phi, v[1:], 0.995)
    np.testing.assert_allclose(theta, _weighted_ls(phi, v[1:], 0.995), rtol=1e-10)


def test_rls_uses_no_blas():
    """The estimate is computed in plain float arithmetic: the same bits whatever the BLAS kernel
    (the covariance form gave gain 5.8436 with OpenBLAS's Haswell kernel and 5.8402 with its
    Prescott kernel on the Sec. 2.6 identification)."""
    import inspect
    src = inspect.getsource(identify.rls_forgetting)
    body = src.split('"""', 2)[2]
    assert "@" not in body and "np.outer" not in body and "np.dot" not in body


def test_no_spurious_zeros_at_a_whole_sample_delay(params):
    """Eq. 12's delay is 3 whole samples at 20 Hz: the loop's zeros are the PID's two (Eq. 14),
    not three more at |z| ~ 1e5 from round-off of the state-space to transfer-function
    conversion (which drew a marker 22000 px outside the root-locus figure)."""
    from windrower_verify import catalogue
    from windrower_verify.analysis import rootlocus
    model = catalogue.get("velocity.with_delay").loop_model(params)
    z = rootlocus.open_loop_zeros(model.open_loop(1.0))
    assert len(z) == 2 and np.all(np.abs(z) < 1.0)
    zp = rootlocus.open_loop_zeros(catalogue.get("velocity").loop_model(params).open_loop(1.0))
    np.testing.assert_allclose(np.sort_complex(z), np.sort_complex(zp), rtol=1e-9)
