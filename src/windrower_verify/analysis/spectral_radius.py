"""Spectral radius of many real polynomials without an eigenvalue call per polynomial.

:func:`spectral_radius_rows` takes monic coefficient arrays ``a[k, i, j]`` (highest power
first, ``a[0] == 1``) of a grid whose points ``j`` along a row ``i`` are neighbours (a
stability map), and returns ``max |root|`` at every point:

1. **Newton on the dominant root, seeded from the neighbour.**  The dominant root ``z`` of
   point ``j - 1`` (extrapolated linearly from points ``j - 2`` and ``j - 1`` when both
   were found this way) is refined by Newton's iteration (complex Horner for ``c`` and ``c'``)
   on the polynomial of point ``j``; it stops when the step is below :data:`NEWTON_TOL`
   ``|z|`` (converged) or after :data:`MAX_NEWTON` steps (not converged).
2. **Certificate.**  ``z`` is a root, so the radius is at least ``|z|``; the Schur-Cohn
   test of the scaled polynomial ``c(rho z)`` with ``rho = |z| (1 + CERT_REL)`` proves
   every root inside ``|z| (1 + CERT_REL)``.  A converged and certified ``|z|`` is
   returned; otherwise (the first point of a row, a dominant root that changed identity
   or went from real to complex, a multiple root on which Newton crawls, a polynomial
   whose radius is below :data:`TINY`) the eigenvalues of the companion matrix are
   computed for that point (``np.linalg.eigvals``, as the plain path) and its dominant
   eigenvalue seeds the next point.

Accuracy: a certified value ``r`` satisfies ``r_true (1 - 4 eps) <= r <= ... `` -- more
precisely ``|z| <= r_true < |z| (1 + CERT_REL)`` up to the Newton residual (below
``2 eps |z|`` at a simple root) and the rounding of the Schur-Cohn test (``O(n^2 eps)``
relative unless the test is decided within that margin, when it fails and the point
falls back).  So against ``numpy.linalg.eigvals`` the values agree to ``CERT_REL``
(1e-11) plus the eigenvalue error of LAPACK itself: ``O(eps cond)`` for simple roots,
but ``O(sqrt(eps))`` ~ 1e-8 at a double root and ``O(eps^(1/m))`` at an m-fold root,
where neither method can do better on the rounded coefficients
(``tests/test_sweep.py`` checks 1e-9 on random grids and near the stability boundary,
and the stated looser bound at double and triple roots).

Results depend only on the coefficients of a row and the order of its points, so a
grid processed in the same rows gives the same bits in any chunking of whole rows.
Without numba (:mod:`windrower_verify.sim._jit`) :func:`spectral_radius_rows` uses the
batched eigenvalues directly.
"""

from __future__ import annotations

import numpy as np

from ..sim._jit import HAVE_NUMBA, njit, njit_parallel, prange

#: Relative margin of the Schur-Cohn certificate.
CERT_REL = 1e-11
#: Newton steps before a point falls back to the eigenvalues.
MAX_NEWTON = 12
#: Newton has converged when its step is below this, relative: the error after that step is
#: of the order of the step squared, or of the rounding noise of evaluating c near the root
#: (where a step cannot fall below ~eps times the root's condition number).
NEWTON_TOL = 1e-12
#: Radii below this (all roots near 0) are taken from the eigenvalues.
TINY = 1e-6


@njit
def schur_inside(a, rho, b):
    """True when every root of the monic ``a`` lies strictly inside ``|z| < rho``
    (Schur-Cohn reduction of ``a(rho z) / rho^n``; ``b`` is scratch of len(a))."""
    n = a.shape[0] - 1
    inv = 1.0 / rho
    s = 1.0
    for k in range(n + 1):
        b[k] = a[k] * s
        s *= inv
    for k in range(n, 0, -1):
        g = b[k]
        if not abs(g) < 1.0:
            return False
        q0 = 1.0 - g * g
        r = 1.0 / q0
        # q_j = b_j - g b_{k-j}, in place for the pairs (j, k - j)
        for j in range(1, (k + 1) // 2):
            x, y = b[j], b[k - j]
            b[j] = (x - g * y) * r
            b[k - j] = (y - g * x) * r
        if k % 2 == 0:
            j = k // 2
            b[j] = b[j] * (1.0 - g) * r
        b[0] = 1.0
    return True


@njit
def _newton(a, z):
    """Newton on the monic ``a`` from ``z``; (root, converged).  Real arithmetic throughout."""
    n = a.shape[0] - 1
    x, y = z.real, z.imag
    tol2 = NEWTON_TOL * NEWTON_TOL
    for _ in range(MAX_NEWTON):
        pr, pi = a[0], 0.0
        dr, di = 0.0, 0.0
        for k in range(1, n + 1):
            # dp = dp z + p ; p = p z + a_k
            dr, di = dr * x - di * y + pr, dr * y + di * x + pi
            pr, pi = pr * x - pi * y + a[k], pr * y + pi * x
        den = dr * dr + di * di
        if not den > 0.0:
            return complex(x, y), False
        sr = (pr * dr + pi * di) / den
        si = (pi * dr - pr * di) / den
        x -= sr
        y -= si
        if sr * sr + si * si <= tol2 * (x * x + y * y):
            return complex(x, y), True
    return complex(x, y), False


@njit
def _dominant_eig(a, comp):
    n = a.shape[0] - 1
    for r in range(n):
        for c in range(n):
            comp[r, c] = 0.0
    for c in range(n):
        comp[0, c] = -a[c + 1]
    for r in range(1, n):
        comp[r, r - 1] = 1.0 + 0.0j
    ev = np.linalg.eigvals(comp)
    best = 0
    for k in range(1, n):
        if abs(ev[k]) > abs(ev[best]):
            best = k
    return ev[best], np.abs(ev).max()


@njit
def _row(A, i, out, counts):
    n = A.shape[0] - 1
    C = A.shape[2]
    a = np.empty(n + 1)
    b = np.empty(n + 1)
    comp = np.empty((n, n), dtype=np.complex128)   # complex: numba's real eigvals refuses complex roots
    have = 0              # how many of the previous points gave a dominant root (0, 1, 2)
    z = 0j
    z_prev = 0j
    fallbacks = 0
    for j in range(C):
        for k in range(n + 1):
            a[k] = A[k, i, j]
        if have:
            # seed: the neighbour's root, extrapolated linearly along the row when possible
            seed = 2.0 * z - z_prev if have >= 2 else z
            z1, conv = _newton(a, seed)
            r = abs(z1)
            if conv and r > TINY and schur_inside(a, r * (1.0 + CERT_REL), b):
                out[i, j] = r
                z_prev, z = z, z1
                have = 2
                continue
        z, r = _dominant_eig(a, comp)
        out[i, j] = r
        have = 1 if r == r else 0
        fallbacks += 1
    counts[i] = fallbacks


@njit_parallel
def _rows_parallel(A, out, counts):
    for i in prange(A.shape[1]):
        _row(A, i, out, counts)


@njit
def _rows_serial(A, out, counts):
    for i in range(A.shape[1]):
        _row(A, i, out, counts)


def eig_radius(A: np.ndarray) -> np.ndarray:
    """The plain path: ``max |eigvals(companion)|`` for ``A[k, ...]`` monic."""
    n = A.shape[0] - 1
    shape = A.shape[1:]
    pts = int(np.prod(shape)) if shape else 1
    comp = np.zeros((pts, n, n))
    comp[:, 0, :] = -A[1:].reshape(n, pts).T
    idx = np.arange(n - 1)
    comp[:, idx + 1, idx] = 1.0
    return np.abs(np.linalg.eigvals(comp)).max(axis=-1).reshape(shape)


def spectral_radius_rows(A: np.ndarray, *, return_fallbacks: bool = False, jit: bool | None = None):
    """``max |root|`` of the monic polynomials ``A[:, i, j]`` (rows ``i``, neighbours along ``j``).

    Parameters
    ----------
    A : ndarray, shape (n + 1, rows, cols), ``A[0] == 1``, n >= 1
    return_fallbacks : also return how many points of each row took the eigenvalue path
    jit : use the compiled (numba) path; default: when numba is installed.  ``False`` takes
        the plain eigenvalue path everywhere (what a machine without numba runs; ``True``
        without numba also takes it)

    Returns
    -------
    radius : ndarray (rows, cols) [, fallbacks : int ndarray (rows,)]
    """
    A = np.ascontiguousarray(A, dtype=float)
    if A.ndim != 3 or A.shape[0] < 2:
        raise ValueError("expected coefficients of shape (n + 1, rows, cols) with n >= 1")
    rows = A.shape[1]
    if not (HAVE_NUMBA if jit is None else jit and HAVE_NUMBA):
        r = eig_radius(A)
        return (r, np.full(rows, A.shape[2])) if return_fallbacks else r
    out = np.empty(A.shape[1:])
    counts = np.zeros(rows, dtype=np.int64)
    (_rows_parallel if rows >= 2 else _rows_serial)(A, out, counts)
    return (out, counts) if return_fallbacks else out
