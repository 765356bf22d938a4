"""Spectral radius without an eigenvalue call per point (analysis/spectral_radius.py)
against ``numpy.linalg.eigvals`` of the companion matrices.

Tolerances: 1e-9 relative wherever the dominant root is simple (random grids, the delay
loop's map across its stability boundary); at a double dominant root 2e-7 and at a
triple one 2e-5 (both methods then carry the eps^(1/m) error of the rounded
coefficients; checked against the constructed roots as well).
"""

from __future__ import annotations

import numpy as np
import pytest

from windrower_verify.analysis import spectral_radius as SR
from windrower_verify.analysis import sweep as S
from windrower_verify.config import default_params


def _from_roots(roots: np.ndarray) -> np.ndarray:
    """Monic real coefficients (n + 1, *grid) of prod (z - r) for roots (n, *grid) closed under conj."""
    n = roots.shape[0]
    c = np.zeros((n + 1,) + roots.shape[1:], dtype=complex)
    c[0] = 1.0
    for k in range(n):
        c[1:] = c[1:] - roots[k] * c[:-1]
    return c.real.copy()


def _rel(a, b):
    return np.abs(a - b) / np.maximum(1.0, np.abs(b))


def test_random_smooth_grids_agree_with_eigvals():
    rng = np.random.default_rng(3)
    for deg in (3, 4, 6, 8):
        rows, cols = 16, 120
        # random polynomials whose coefficients vary smoothly along the rows (as on a map)
        base = rng.normal(size=(deg + 1, rows, 1)) * 0.6
        slope = rng.normal(size=(deg + 1, rows, 1)) * 0.6
        s = np.linspace(0.0, 1.0, cols)[None, None, :]
        A = base + slope * s + 0.3 * np.sin(3 * s + rng.normal(size=(deg + 1, rows, 1)))
        A[0] = 1.0
        r, fb = SR.spectral_radius_rows(A, return_fallbacks=True)
        ref = SR.eig_radius(A)
        assert np.all(_rel(r, ref) <= 1e-9), (deg, float(np.max(_rel(r, ref))))
        assert fb.sum() < 0.5 * rows * cols       # the seeded path did most points


def test_unstructured_random_points_agree_with_eigvals():
    """No smoothness along the row: most points fall back, every answer still agrees."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(7, 4, 300))
    A[0] = 1.0
    r = SR.spectral_radius_rows(A)
    assert np.all(_rel(r, SR.eig_radius(A)) <= 1e-9)


def test_delay_loop_map_across_the_stability_boundary():
    params = default_params()
    grids = [("velocity.kp", 0.01, 3.0, 120), ("velocity.tau_d", 0.0, 1.0, 90)]
    res = S.sweep(params, "velocity.with_delay", grids)
    assert res.stable.any() and (~res.stable).any()          # the boundary is inside the grid
    spec = {"loop": "velocity.with_delay", "names": res.names, "fixed": S.fixed_values(params, res.loop)}
    v = dict(spec["fixed"])
    v[res.names[0]], v[res.names[1]] = res.axis0[:, None], res.axis1[None, :]
    with np.errstate(all="ignore"):
        poly = S.char_coefficients(res.loop, v)
    A = np.stack([np.broadcast_to(np.asarray(x, float), res.shape) for x in poly.c])
    ref = SR.eig_radius(A)
    assert np.all(_rel(res.spectral_radius, ref) <= 1e-9)
    near = np.abs(ref - 1.0) < 0.02
    assert near.sum() > 20
    # the verdict (Schur-Cohn) and the radius agree away from rounding of the boundary
    clear = np.abs(ref - 1.0) > 1e-9
    assert np.array_equal(res.stable[clear], (res.spectral_radius < 1.0)[clear])


def test_dense_rows_through_the_boundary_agree_with_eigvals():
    """Points a hair's breadth from |z| = 1 (the gain at which a root crosses the circle)."""
    rows, cols = 6, 400
    theta = np.linspace(0.3, 2.5, rows)[:, None]
    rho = 1.0 + np.linspace(-1e-6, 1e-6, cols)[None, :]
    roots = np.stack([rho * np.exp(1j * theta), rho * np.exp(-1j * theta),
                      np.broadcast_to(0.5 + 0j, (rows, cols)), np.broadcast_to(-0.7 + 0j, (rows, cols)),
                      np.broadcast_to(0.2 + 0.6j, (rows, cols)), np.broadcast_to(0.2 - 0.6j, (rows, cols))])
    A = _from_roots(roots)
    r = SR.spectral_radius_rows(A)
    assert np.all(_rel(r, SR.eig_radius(A)) <= 1e-9)
    assert np.all(np.abs(r - rho) <= 1e-9)


@pytest.mark.parametrize("mult, tol", [(2, 2e-7), (3, 2e-5)])
def test_multiple_dominant_roots(mult, tol):
    """A real root of multiplicity m passing through the dominant position: the stated looser bound."""
    cols = 200
    eps = np.linspace(-1e-3, 1e-3, cols)[None, :]
    dom = [np.broadcast_to(0.9 + 0j, (1, cols))] * (mult - 1)   # m-fold at eps = 0
    roots = np.stack(dom + [0.9 + eps + 0j, np.broadcast_to(-0.4 + 0j, (1, cols)),
                            np.broadcast_to(0.1 + 0.3j, (1, cols)), np.broadcast_to(0.1 - 0.3j, (1, cols))])
    A = _from_roots(roots)
    exact = np.maximum(0.9, np.abs(0.9 + eps))
    r = SR.spectral_radius_rows(A)
    ref = SR.eig_radius(A)
    assert np.all(np.abs(r - ref) <= tol)
    assert np.all(np.abs(r - exact) <= tol)


def test_schur_certificate_can_fail_and_pass():
    b = np.empty(4)
    a = np.array([1.0, -1.0, 0.31, -0.03])                  # roots 0.5, 0.3, 0.2
    r = float(np.max(np.abs(np.roots(a))))
    assert SR.schur_inside(a, r * (1 + 1e-9), b)
    assert not SR.schur_inside(a, r * (1 - 1e-9), b)
    a2 = np.array([1.0, 0.0, 0.0, -8.0])                    # |roots| = 2
    assert not SR.schur_inside(a2, 1.999, b) and SR.schur_inside(a2, 2.001, b)


def test_switching_dominant_root_is_caught():
    """Along the row another root overtakes the tracked one: the certificate must reject the
    tracked root and the point fall back."""
    cols = 100
    t = np.linspace(0.0, 1.0, cols)[None, :]
    roots = np.stack([0.8 + 0 * t + 0j, -(0.6 + 0.4 * t) + 0j, 0.1 + 0 * t + 0j])
    A = _from_roots(roots)
    r, fb = SR.spectral_radius_rows(A, return_fallbacks=True)
    assert np.all(np.abs(r - np.maximum(0.8, 0.6 + 0.4 * t)) <= 1e-12)
    assert fb[0] >= 2


def test_plain_fallback_without_numba():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 2, 30))
    A[0] = 1.0
    r, fb = SR.spectral_radius_rows(A, return_fallbacks=True, jit=False)
    assert np.array_equal(r, SR.eig_radius(A)) and np.all(fb == 30)


def test_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        SR.spectral_radius_rows(np.ones((3, 4)))
