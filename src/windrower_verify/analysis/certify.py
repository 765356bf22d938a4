"""Exact (rational) checks of Lyapunov certificates, independent of any solver.

Everything here works on matrices of :class:`fractions.Fraction` (lists of lists), so a
``True`` is a proof about the rational matrices given, with no rounding anywhere:

* :func:`pd_pivots` - symmetric Gaussian elimination (LDL^T without pivoting); a real
  symmetric matrix is positive definite iff every pivot is > 0 (Sylvester: the leading
  principal minors are the running products of the pivots).
* :func:`nullspace` - an exact basis of the kernel (reduced row echelon form).
* :func:`rationalize` - a float matrix to a symmetric rational one on a dyadic grid.
* :func:`project_onto_constraints` - the exact least-norm correction that makes a
  rational symmetric matrix satisfy linear equalities ``Q' P V = 0`` exactly.
* :func:`check_lyapunov` - P > 0, rho^2 P - A' P A > 0 for asymptotically stable modes,
  P - A' P A >= 0 (kernel exactly the eigenvalue-1 eigenvectors) for marginal modes.

The mode matrices are built from the configured decimals read exactly (lmi.py: 0.8 is
4/5); a float handed to :func:`frac` is converted with ``Fraction(float)``, exactly the
binary number it is.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Iterable, Sequence

Mat = list  # list[list[Fraction]]


# --------------------------------------------------------------------------- basics

def frac(x) -> Fraction:
    """Exact rational of an int, Fraction or binary float (no rounding)."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, bool):
        raise TypeError("bool is not a number here")
    return Fraction(x)


def fmat(a) -> Mat:
    """Exact rational copy of a 2-D array-like of floats/ints/Fractions."""
    return [[frac(v) for v in row] for row in a]


def to_float(m: Mat) -> list:
    return [[float(v) for v in row] for row in m]


def to_str(m: Mat) -> list:
    return [[str(v) for v in row] for row in m]


def eye(n: int) -> Mat:
    return [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]


def zeros(n: int, m: int) -> Mat:
    return [[Fraction(0)] * m for _ in range(n)]


def transpose(a: Mat) -> Mat:
    return [list(r) for r in zip(*a)]


def matmul(a: Mat, b: Mat) -> Mat:
    bt = transpose(b)
    return [[sum((x * y for x, y in zip(row, col)), Fraction(0)) for col in bt] for row in a]


def add(a: Mat, b: Mat, sb: Fraction = Fraction(1)) -> Mat:
    return [[x + sb * y for x, y in zip(ra, rb)] for ra, rb in zip(a, b)]


def scale(a: Mat, s: Fraction) -> Mat:
    return [[s * x for x in r] for r in a]


def matpow(a: Mat, k: int) -> Mat:
    out = eye(len(a))
    base = a
    while k:
        if k & 1:
            out = matmul(out, base)
        base = matmul(base, base)
        k >>= 1
    return out


def congruence(a: Mat, p: Mat) -> Mat:
    """A' P A."""
    return matmul(transpose(a), matmul(p, a))


def is_symmetric(m: Mat) -> bool:
    n = len(m)
    return all(m[i][j] == m[j][i] for i in range(n) for j in range(n))


# --------------------------------------------------------------------------- definiteness

def pd_pivots(m: Mat) -> list:
    """Pivots of symmetric Gaussian elimination (LDL^T without row exchanges).

    Returns the list of pivots computed until the first one that is <= 0 (included).
    ``m`` is positive definite iff it is symmetric, the list has ``len(m)`` entries and
    all of them are > 0.
    """
    n = len(m)
    a = [list(r) for r in m]
    piv = []
    for k in range(n):
        d = a[k][k]
        piv.append(d)
        if d <= 0:
            return piv
        for i in range(k + 1, n):
            f = a[i][k] / d
            if f:
                for j in range(k + 1, n):
                    a[i][j] -= f * a[k][j]
    return piv


def is_pd(m: Mat) -> tuple[bool, Fraction | None]:
    """(positive definite?, smallest pivot)."""
    if not is_symmetric(m):
        return False, None
    piv = pd_pivots(m)
    ok = len(piv) == len(m) and all(p > 0 for p in piv)
    return ok, (min(piv) if piv else None)


# --------------------------------------------------------------------------- kernels

def nullspace(m: Mat) -> Mat:
    """Exact basis of {x : m x = 0} as a list of column vectors (each a list)."""
    rows = [list(r) for r in m]
    if not rows:
        return []
    ncol = len(rows[0])
    pivcols = []
    r = 0
    for c in range(ncol):
        pr = next((i for i in range(r, len(rows)) if rows[i][c] != 0), None)
        if pr is None:
            continue
        rows[r], rows[pr] = rows[pr], rows[r]
        pv = rows[r][c]
        rows[r] = [x / pv for x in rows[r]]
        for i in range(len(rows)):
            if i != r and rows[i][c] != 0:
                f = rows[i][c]
                rows[i] = [x - f * y for x, y in zip(rows[i], rows[r])]
        pivcols.append(c)
        r += 1
        if r == len(rows):
            break
    free = [c for c in range(ncol) if c not in pivcols]
    basis = []
    for fc in free:
        v = [Fraction(0)] * ncol
        v[fc] = Fraction(1)
        for i, pc in enumerate(pivcols):
            v[pc] = -rows[i][fc]
        basis.append(v)
    return basis


def columns(vs: Sequence[Sequence[Fraction]]) -> Mat:
    """List of vectors -> matrix whose columns they are."""
    return [list(r) for r in zip(*vs)] if vs else []


def solve(a: Mat, b: Sequence[Fraction]) -> list:
    """Exact solution of a square nonsingular system a x = b."""
    n = len(a)
    m = [list(a[i]) + [b[i]] for i in range(n)]
    for c in range(n):
        pr = next(i for i in range(c, n) if m[i][c] != 0)
        m[c], m[pr] = m[pr], m[c]
        pv = m[c][c]
        m[c] = [x / pv for x in m[c]]
        for i in range(n):
            if i != c and m[i][c] != 0:
                f = m[i][c]
                m[i] = [x - f * y for x, y in zip(m[i], m[c])]
    return [m[i][n] for i in range(n)]


# --------------------------------------------------------------------------- rationalising

def rationalize(p_float, bits: int = 40, normalise: bool = True) -> Mat:
    """A float matrix -> symmetric rational matrix, each entry rounded to a multiple of
    2^-bits; with ``normalise`` the matrix is first scaled by a power of two so that its
    largest entry is ~1 (a Lyapunov certificate may be scaled freely; several certificates
    that are compared with each other must use ``normalise=False``)."""
    n = len(p_float)
    big = max(abs(float(p_float[i][j])) for i in range(n) for j in range(n))
    if big == 0:
        raise ValueError("zero matrix cannot be a certificate")
    s = Fraction(2) ** (-int(round(math.log2(big)))) if normalise else Fraction(1)
    q = 2 ** bits
    out = zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            v = 0.5 * (float(p_float[i][j]) + float(p_float[j][i]))
            r = Fraction(round(frac(v) * s * q), q)
            out[i][j] = out[j][i] = r
    return out


def _svec_index(n: int) -> list:
    return [(i, j) for i in range(n) for j in range(i, n)]


def marginal_constraints(a: Mat) -> tuple[Mat, Mat, Mat]:
    """For a mode with eigenvalue 1: (V, Q, W) with V the right eigenvectors of 1,
    Q a basis of the complement of the left eigenvectors (Q' U = 0) and W a basis of
    V's orthogonal complement.  P - A'PA >= 0 forces (P - A'PA) V = 0, which holds iff
    Q' P V = 0; then P - A'PA >= 0 iff W'(P - A'PA) W > 0 (all exact)."""
    n = len(a)
    am = add(a, eye(n), Fraction(-1))
    v = nullspace(am)                              # right eigenvectors of 1
    u = nullspace(transpose(am))                   # left eigenvectors of 1
    q = nullspace([list(x) for x in u]) if u else [list(r) for r in eye(n)]
    w = nullspace([list(x) for x in v]) if v else [list(r) for r in eye(n)]
    return columns(v), columns(q), columns(w)


def constraint_rows(n: int, v: Mat, q: Mat) -> list:
    """Rows of the linear map svec(P) -> vec(Q' P V)."""
    idx = _svec_index(n)
    rows = []
    if not v or not q:
        return rows
    nv, nq = len(v[0]), len(q[0])
    for a_ in range(nq):
        for b_ in range(nv):
            row = []
            for (i, j) in idx:
                # d/dP_ij of sum_kl q[k][a] P[k][l] v[l][b], with P_ij = P_ji
                c = q[i][a_] * v[j][b_]
                if i != j:
                    c += q[j][a_] * v[i][b_]
                row.append(c)
            rows.append(row)
    return rows


def project_onto_constraints(p: Mat, rows: list) -> Mat:
    """Least-norm exact correction of svec(P) so that every row . svec(P) == 0."""
    if not rows:
        return p
    n = len(p)
    idx = _svec_index(n)
    x = [p[i][j] for (i, j) in idx]
    # drop dependent rows (exactly)
    ind = []
    for r in rows:
        trial = ind + [r]
        if len(nullspace(transpose(trial))) == 0:  # rows independent iff L' has trivial kernel... of size len(trial)
            ind = trial
    if not ind:
        return p
    lt = transpose(ind)
    llt = matmul(ind, lt)
    res = [sum((c * xi for c, xi in zip(r, x)), Fraction(0)) for r in ind]
    lam = solve(llt, res)
    corr = [sum((lt[k][m] * lam[m] for m in range(len(lam))), Fraction(0)) for k in range(len(x))]
    x = [xi - ci for xi, ci in zip(x, corr)]
    out = zeros(n, n)
    for (i, j), val in zip(idx, x):
        out[i][j] = out[j][i] = val
    return out


# --------------------------------------------------------------------------- the check

def _fl(x: Fraction | None) -> float | None:
    return None if x is None else float(x)


def check_lyapunov(p: Mat, stable: Iterable[tuple[str, Mat]], marginal: Iterable[tuple[str, Mat]],
                   rho2: Fraction | None = None) -> dict:
    """Exact check of a common quadratic Lyapunov function ``V(x) = x' P x``.

    stable   (name, A): proves P - A'PA > 0 and, if ``rho2`` is given, rho2 P - A'PA > 0
    marginal (name, A): proves (P - A'PA) V = 0 on A's eigenvalue-1 eigenvectors V and
             W'(P - A'PA) W > 0 on their complement, i.e. P - A'PA >= 0
    Returns a JSON-ready dict; ``verified`` is the conjunction of every item.  Each item
    gives its smallest pivot as the nearest float (``min_pivot``; the exact pivots are
    long rationals, reproducible from the exact P and A with this function).
    """
    items = []
    ok_p, piv_p = is_pd(p)
    items.append({"what": "P > 0", "ok": ok_p, "min_pivot": _fl(piv_p)})
    for name, a in stable:
        m = add(p, congruence(a, p), Fraction(-1))
        ok, piv = is_pd(m)
        items.append({"what": f"P - A'PA > 0 [{name}]", "ok": ok, "min_pivot": _fl(piv)})
        if rho2 is not None:
            m2 = add(scale(p, rho2), congruence(a, p), Fraction(-1))
            ok2, piv2 = is_pd(m2)
            items.append({"what": f"rho^2 P - A'PA > 0 [{name}]", "ok": ok2,
                          "min_pivot": _fl(piv2)})
    for name, a in marginal:
        m = add(p, congruence(a, p), Fraction(-1))
        v, _q, w = marginal_constraints(a)
        mv = matmul(m, v) if v else []
        kernel_ok = bool(v) and all(x == 0 for row in mv for x in row)
        if w:
            ok_w, piv_w = is_pd(matmul(transpose(w), matmul(m, w)))
        else:
            ok_w, piv_w = True, None
        items.append({"what": f"P - A'PA >= 0 [{name}]", "ok": kernel_ok and ok_w and is_symmetric(m),
                      "kernel_exact": kernel_ok, "min_pivot": _fl(piv_w)})
    return {"verified": all(it["ok"] for it in items), "items": items}


def product_growth(mats: Sequence[Mat], seq: Sequence[int]) -> Mat:
    """Exact product A_{seq[-1]} ... A_{seq[0]}."""
    n = len(mats[0])
    out = eye(n)
    for i in seq:
        out = matmul(mats[i], out)
    return out


def charpoly(m: Mat) -> list:
    """Exact monic characteristic polynomial [1, c1, ..., cn] (Faddeev-LeVerrier)."""
    n = len(m)
    coeffs = [Fraction(1)]
    mk = zeros(n, n)
    for k in range(1, n + 1):
        mk = add(matmul(m, mk), scale(eye(n), coeffs[-1]))
        amk = matmul(m, mk)
        coeffs.append(-sum((amk[i][i] for i in range(n)), Fraction(0)) / k)
    return coeffs


def schur_stable_poly(c: Sequence[Fraction]) -> bool:
    """Exact Schur-Cohn-Jury test: True iff every root of the polynomial
    c[0] z^n + ... + c[n] lies strictly inside the unit circle."""
    a = [frac(x) for x in c]
    while len(a) > 1:
        an, a0 = a[0], a[-1]
        if abs(a0) >= abs(an):
            return False
        rev = a[::-1]
        a = [an * x - a0 * y for x, y in zip(a, rev)][:-1]
    return True


def spectral_radius_at_least(m: Mat, r: Fraction) -> bool:
    """Exact proof that the rational matrix m has an eigenvalue of modulus >= r:
    the roots of p(r z) are the eigenvalues over r, so p(r z) not Schur stable
    means some |lambda| >= r."""
    c = charpoly(m)
    n = len(c) - 1
    scaled = [ck * r ** (n - k) for k, ck in enumerate(c)]
    return not schur_stable_poly(scaled)
