"""The certificate checker: re-verifies every certificate of a results document from the
document alone (``windrower-verify certify FILE.json``).

It imports nothing from the analyses (the standard library, sympy's integers and
python-flint only; ``tests/test_certcheck.py`` proves the import graph), so a reviewer can
read it in one sitting and trust a "proved" without rerunning the suite.  Every object of
the document with a ``"certificate"`` member whose ``kind`` is known is checked:

``gain_interval`` (the stability interval of a loop's gain K for
``c(z, K) = D(z) + K N(z)``)
    ``den``/``num``: ascending coefficients, each an exact expression in the small grammar
    of :func:`parse` (rationals, + - * / ^, ``exp``, ``sqrt``, ``tanh``), or ``zoh``: the
    loop plant as the ZOH of ``num_s/den_s`` (rationals, descending) at ``T`` times the
    ``pre_den``/``pre_num`` factors, recomputed here by the certified matrix exponential;
    ``lower``/``upper``: rational enclosures ``[lo, hi]`` (or null: unbounded);
    ``sample``: a rational gain between them; ``gain``: the configured gain and ``contains``.
    Checked in ball arithmetic (arb, doubling the precision up to 4096 bits): every gain at
    which a root of c lies on the unit circle (z = 1, z = -1, the leading coefficient, and
    ``K = -D(z)/N(z)`` at each real root x in (-1, 1) of ``Im(D(z) conj N(z)) / sin(theta)``,
    ``z = x + i sqrt(1 - x^2)``) is outside the open interval between the enclosures; each
    finite enclosure holds one of them; c is Schur stable at ``sample`` (Schur-Cohn-Jury);
    ``contains`` agrees with ``gain``.
``lyapunov`` (a common quadratic Lyapunov function of switched modes)
    ``P_exact`` and each mode's ``A`` (``modes``) as exact rational strings; ``stable``/``marginal`` mode
    names: P > 0 and P - A'PA > 0 (stable modes) by exact pivots, P - A'PA >= 0 (marginal
    modes) by every principal minor >= 0 (exact).

``robust_interval`` (the gain interval stable for every plant of an uncertainty box)
    ``families``: per range of one uncertain parameter entering through one exponential atom
    u, ``c = A0 + alpha A1 + beta A2`` (``kind`` "delay": alpha = K, beta = K u; "pole":
    alpha = u, beta = K kc (1 - u)) with u in [``u_lo``, ``u_hi``]; the checker recomputes
    the boundary curve K(x) = Pk/Qk, u(x) = Pu/Qu on the circle (Cramer), every candidate
    (the end plants' boundaries, the real critical points of K(x) with u in range, x = +-1),
    and proves at one rational gain in each gap between the enclosures that no plant of the
    range has a root on the circle (and the end plant is Schur stable); or ``nominal``: a
    ``gain_interval`` certificate, for keys that only scale the gain; ``scaling``: each
    scaled key's decimal value and relative uncertainty, checked against ``scale_upper`` /
    ``scale_lower`` (<= 1/(1 + rel), >= 1/(1 - rel)).

``circle_positive`` (the circle criterion's frequency condition for H = K N/D, sector [eps, 1])
    ``den``, ``num``, ``gain``, ``eps``: R(x) = |D|^2 + K (1 + eps) Re(N conj D) + eps K^2 |N|^2
    (Chebyshev T in x = cos(theta)) has no real root in [-1, 1] and is positive at 0; for
    eps = 0 the integrator's exact root D(1) = 0 is divided out first.

``robust_box`` (a robust interval by certified branch and bound, analysis.boxcert)
    ``pieces``: per range of the box, ``c = (z - 1)^m D1 + K N`` with ``d1``/``num`` products of
    factors whose coefficients are exact expressions in the parameters ``names``, and ``tree``
    (preorder: ``.`` a leaf, digit j a bisection of dimension j, 0 = t with theta = pi t); every
    leaf of (t, box) must exclude a root on the circle for every gain of the open window
    (``lower``, ``upper``): Im V bounded away from 0 or the ball of K outside the window
    (mean-value and direct ball enclosures), or ``(z - 1)^m D1 + K N`` free of 0 for the whole
    window; the pieces cover ``declared`` (value x (1 -/+ rel)); the reference plant is Schur
    stable at ``ref_gain``; strictly proper, N(1) != 0 and K = 0 outside the window when m > 0;
    then the scalings as for ``robust_interval``.
``cascade_schur`` (the lifted cascade of ``cascade.linear``, whose certificates carry no kind)
    ``char_poly``: ball coefficients; the Schur-Cohn-Jury recursion proves every polynomial in
    the balls Schur stable (that the balls enclose the lifted matrix's polynomial rests on the
    analysis).  Check id ``stability.cascade.COMBINATION``.

A failed or undecidable certificate is reported by its ``check`` and JSON path; nothing is
repaired.  Changing a number of a certificate so that it stays a valid proof (widening an
enclosure) is accepted: the checker decides validity, not identity.
"""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass
from fractions import Fraction
from typing import Iterator

import flint
import sympy as sp
from flint import acb, acb_poly, arb, arb_mat, arb_poly, fmpq, fmpq_poly, fmpz_poly

KINDS = ("gain_interval", "lyapunov", "robust_interval", "circle_positive", "robust_box", "cascade_schur")
PRECISIONS = (128, 256, 512, 1024, 2048, 4096)


class CertificateError(Exception):
    """The certificate does not hold (or cannot be decided): the message says why."""


class _Undecided(Exception):
    pass


@dataclass(frozen=True)
class Verdict:
    path: str
    check: str
    kind: str
    ok: bool
    detail: str


# --------------------------------------------------------------------------- the grammar

_TOKEN = re.compile(r"\s*(?:(\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)|(\*\*|[-+*/^(),])|([A-Za-z_]+))")
_FUNCS = {"exp": sp.exp, "sqrt": sp.sqrt, "tanh": sp.tanh}


def parse(text: str, names: tuple = ()) -> sp.Expr:
    """An exact expression, built from sympy objects by a small recursive-descent parser (no
    eval).  Grammar: numbers (decimals read exactly), + - * / ^ **, parentheses,
    exp/sqrt/tanh, the constants I and E, and the symbols ``names`` (a certificate's
    parameters); anything else is refused."""
    toks, pos = [], 0
    text = str(text)
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            if text[pos:].strip() == "":
                break
            raise CertificateError(f"unreadable expression {text!r} at {pos}")
        toks.append(m.group(1) and ("num", m.group(1)) or m.group(2) and ("op", m.group(2)) or ("name", m.group(3)))
        pos = m.end()
    toks.append(("end", ""))
    i = [0]

    def peek():
        return toks[i[0]]

    def take(kind=None, val=None):
        t = toks[i[0]]
        if (kind and t[0] != kind) or (val and t[1] != val):
            raise CertificateError(f"unreadable expression {text!r}")
        i[0] += 1
        return t

    def expr():
        f = term()
        while peek() in (("op", "+"), ("op", "-")):
            op = take()[1]
            g = term()
            f = f + g if op == "+" else f - g
        return f

    def term():
        f = unary()
        while peek() in (("op", "*"), ("op", "/")):
            op = take()[1]
            g = unary()
            if op == "/" and g == 0:
                raise CertificateError(f"division by zero in {text!r}")
            f = f * g if op == "*" else f / g
        return f

    def unary():
        if peek() == ("op", "-"):
            take()
            return -unary()
        if peek() == ("op", "+"):
            take()
            return unary()
        return power()

    def power():
        b = atom()
        if peek() in (("op", "^"), ("op", "**")):
            take()
            e = unary()
            if not (e.is_Rational and abs(e) <= 64):
                raise CertificateError(f"only small rational powers are read: {text!r}")
            return b ** e
        return b

    def atom():
        t = take()
        if t[0] == "num":
            q = Fraction(t[1])
            return sp.Rational(q.numerator, q.denominator)
        if t == ("op", "("):
            f = expr()
            take("op", ")")
            return f
        if t[0] == "name" and t[1] == "I":
            return sp.I
        if t[0] == "name" and t[1] == "E":
            return sp.E
        if t[0] == "name" and t[1] in names and t[1] not in _FUNCS and t[1] not in ("I", "E"):
            return sp.Symbol(t[1], positive=True)
        if t[0] == "name" and t[1] in _FUNCS:
            take("op", "(")
            f = expr()
            take("op", ")")
            return _FUNCS[t[1]](f)
        raise CertificateError(f"unreadable expression {text!r}: {t[1]!r}")

    out = expr()
    take("end")
    return out


def _acb(e: sp.Expr) -> acb:
    """The ball of a parsed constant at the current precision."""
    if e.is_Integer:
        return acb(int(e))
    if e.is_Rational:
        return acb(fmpq(int(e.p), int(e.q)))
    if e is sp.I:
        return acb(0, 1)
    if e is sp.E:
        return acb(1).exp()
    if isinstance(e, sp.Add):
        return sum((_acb(a) for a in e.args), acb(0))
    if isinstance(e, sp.Mul):
        out = acb(1)
        for a in e.args:
            out *= _acb(a)
        return out
    if isinstance(e, sp.Pow):
        b, x = e.args
        if x.is_Integer:
            return _acb(b) ** int(x)
        return _acb(b) ** _acb(x)
    for f, g in ((sp.exp, acb.exp), (sp.tanh, acb.tanh)):
        if isinstance(e, f):
            return g(_acb(e.args[0]))
    raise CertificateError(f"cannot evaluate {e}")


def _q(text) -> Fraction:
    try:
        return Fraction(str(text))
    except (ValueError, ZeroDivisionError):
        raise CertificateError(f"expected a rational, got {text!r}") from None


def _qb(q: Fraction) -> arb:
    return arb(fmpq(q.numerator, q.denominator))


# --------------------------------------------------------------------------- gain intervals

def _sign(x: arb) -> int:
    if x > 0:
        return 1
    if x < 0:
        return -1
    raise _Undecided


def _real(x: acb) -> arb:
    if not x.imag.contains(0):
        raise CertificateError("a coefficient is not real")
    return x.real


def _zoh(spec: dict) -> tuple[list, list]:
    """Ball coefficients (ascending) of the ZOH of num_s/den_s: the controllable canonical
    form, exp([[A, B], [0, 0]] T), and det(zI - Phi + Gamma C) - det(zI - Phi)."""
    ns = [_q(c) for c in spec["num_s"]]
    ds = [_q(c) for c in spec["den_s"]]
    T = _q(spec["T"])
    while ds and ds[0] == 0:
        ds.pop(0)
    m = len(ds) - 1
    if m < 1 or len(ns) > m and any(ns[: len(ns) - m]):
        raise CertificateError("the ZOH needs a strictly proper G(s)")
    d = [c / ds[0] for c in reversed(ds)]          # ascending, monic
    n = [c / ds[0] for c in reversed(ns)] + [Fraction(0)] * m
    M = arb_mat(m + 1, m + 1)
    for i in range(m - 1):
        M[i, i + 1] = _qb(T)
    for j in range(m):
        M[m - 1, j] = _qb(-d[j] * T)
    M[m - 1, m] = _qb(T)
    E = M.exp()
    Phi, Phgc = arb_mat(m, m), arb_mat(m, m)
    for i in range(m):
        for j in range(m):
            Phi[i, j] = E[i, j]
            Phgc[i, j] = E[i, j] - E[i, m] * _qb(n[j])
    den = Phi.charpoly().coeffs()
    num = (Phgc.charpoly() - Phi.charpoly()).coeffs()
    return den, (list(num) + [arb(0)] * m)[:m]


def _mul(a: list, b: list) -> list:
    out = [arb(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _char(cert: dict):
    """(D, N) as ascending ball lists, and as exact expressions when given (None for a ZOH)."""
    if "zoh" in cert:
        fden, fnum = _zoh(cert["zoh"])
        pre_d = [_real(_acb(parse(c))) for c in cert["pre_den"]]
        pre_n = [_real(_acb(parse(c))) for c in cert["pre_num"]]
        pd_, pn_ = [parse(c) for c in cert["pre_den"]], [parse(c) for c in cert["pre_num"]]

        def at(which, z0):   # the exact factor decides a zero; the ZOH part is a ball
            v = _exact_at(pd_ if which == 0 else pn_, z0)
            return Fraction(0) if v == 0 else None
        return _mul(pre_d, fden), _mul(pre_n, fnum), at
    return _from_exprs([parse(c) for c in cert["den"]], [parse(c) for c in cert["num"]])


def _from_exprs(de: list, ne: list):
    """Balls and the exact evaluator of a polynomial pair with exact coefficients (trailing
    coefficients that cancel exactly are dropped)."""
    de = [sp.expand(c) for c in de]
    ne = [sp.expand(c) for c in ne]
    while len(de) > 1 and de[-1] == 0:
        de.pop()
    while len(ne) > 1 and ne[-1] == 0:
        ne.pop()

    def at_exact(which, z0):
        return _exact_at(de if which == 0 else ne, z0)
    at_exact.lead = (de[-1], ne[-1])
    return [_real(_acb(c)) for c in de], [_real(_acb(c)) for c in ne], at_exact


def _exact_at(cs: list, z0: int):
    """The exact value of a polynomial with exact coefficients at z0: a Fraction when
    rational, 0 when it cancels exactly, else None (a transcendental number)."""
    v = sp.expand(sum((c * z0 ** i for i, c in enumerate(cs)), sp.Integer(0)))
    if v == 0:
        return Fraction(0)
    if v.is_Rational:
        return Fraction(int(v.p), int(v.q))
    return None


def _ev(p: list, x):
    out = x * 0
    for c in reversed(p):
        out = out * x + c
    return out


def _boundaries(d: list, n: list, exact) -> list:
    """Every gain at which c(z, K) has a root on the unit circle: a Fraction where the
    certificate's exact coefficients decide it (z = +-1, the leading coefficient), else a
    ball that holds it."""
    out = []
    for z0 in (1, -1):
        de = ne = None
        if exact is not None:
            de, ne = exact(0, z0), exact(1, z0)
        if ne == 0:
            if de == 0:
                raise CertificateError("D and N share a root on the unit circle")
            continue
        if de is not None and ne is not None:
            out.append(-de / ne)
            continue
        nv = _ev(n, arb(z0))
        dv = arb(0) if de == 0 else _ev(d, arb(z0))
        if nv.contains(0):
            raise _Undecided
        out.append(Fraction(0) if de == 0 else -dv / nv)
    deg = max(len(d), len(n)) - 1
    if len(n) - 1 == deg and len(d) - 1 == deg:
        lead = getattr(exact, "lead", None)
        if lead is not None and lead[0].is_Rational and lead[1].is_Rational:
            out.append(-Fraction(str(lead[0])) / Fraction(str(lead[1])))
        else:
            if n[-1].contains(0):
                raise _Undecided
            out.append(-d[-1] / n[-1])
    # G(x) = Im(D(z) N(1/z)) / sin(theta) = sum_{m >= 1} (s_m - s_-m) U_{m-1}(x)
    s: dict = {}
    for j, dj in enumerate(d):
        for k, nk in enumerate(n):
            s[j - k] = s.get(j - k, arb(0)) + dj * nk
    G = [arb(0)] * max(deg, 1)
    for m in range(1, deg + 1):
        c = s.get(m, arb(0)) - s.get(-m, arb(0))
        for i, u in enumerate(fmpz_poly.chebyshev_u(m - 1).coeffs()):
            if int(u):
                G[i] += int(u) * c
    while G and G[-1].is_zero():
        G.pop()
    if len(G) >= 2:
        if G[-1].contains(0):
            raise _Undecided
        try:
            roots = acb_poly(G).roots()
        except ValueError:
            raise _Undecided from None
        gp = arb_poly(G)
        for r in roots:
            if not r.imag.contains(0):
                continue
            x = _tighten(gp, r.real)
            if x < -1 or x > 1:
                continue
            if x.contains(1) or x.contains(-1):
                raise _Undecided
            zc = acb(x, (1 - x * x).sqrt())
            nz = _ev([acb(c) for c in n], zc)
            if nz.contains(0):
                continue   # N vanishes there: no finite gain (D(z) = 0 too is a shared root, refused above)
            k = -_ev([acb(c) for c in d], zc) / nz
            if not k.imag.contains(0):
                raise _Undecided
            out.append(k.real)
    elif G and not G[0].contains(0):
        pass
    elif G:
        raise _Undecided
    return out


def _tighten(gp: arb_poly, x: arb) -> arb:
    """A real root's enclosure shrunk by bisection on a certified sign change of G (kept as
    it is when the signs at its ends are not decided)."""
    lo, hi = x.lower(), x.upper()
    try:
        slo, shi = _sign(gp(lo)), _sign(gp(hi))
    except _Undecided:
        return x
    if slo == shi:
        return x
    for _ in range(flint.ctx.prec):
        if (hi - lo) < arb(2) ** (8 - flint.ctx.prec) * (1 + abs(lo)):
            break
        mid = ((lo + hi) / 2).mid()
        try:
            sm = _sign(gp(mid))
        except _Undecided:
            break
        if sm == slo:
            lo = mid
        else:
            hi = mid
    return arb(lo).union(arb(hi))


def _schur_stable(c_desc: list) -> bool:
    a = list(c_desc)
    while len(a) > 1:
        an, a0 = a[0], a[-1]
        diff = abs(an) - abs(a0)
        if not (diff > 0 or diff < 0):
            raise _Undecided
        if not diff > 0:
            return False
        rev = a[::-1]
        a = [an * x - a0 * y for x, y in zip(a, rev)][:-1]
        a = [x / a[0] for x in a]
    return True


def _check_gain_interval(cert: dict) -> str:
    lo = None if cert.get("lower") is None else [_q(x) for x in cert["lower"]]
    hi = None if cert.get("upper") is None else [_q(x) for x in cert["upper"]]
    for e in (lo, hi):
        if e is not None and not (len(e) == 2 and e[0] <= e[1]):
            raise CertificateError("an enclosure is not [lo, hi]")
    ks = _q(cert["sample"])
    if (lo is not None and not ks > lo[1]) or (hi is not None and not ks < hi[0]):
        raise CertificateError("the sample gain is not between the bounds")
    for i, prec in enumerate(PRECISIONS):
        with flint.ctx.workprec(prec):
            try:
                d, n, exact = _char(cert)
                bs = _boundaries(d, n, exact)
                for b in bs:
                    bb = _qb(b) if isinstance(b, Fraction) else b
                    above = lo is None or (b > lo[1] if isinstance(b, Fraction) else bb > _qb(lo[1]))
                    below = hi is None or (b < hi[0] if isinstance(b, Fraction) else bb < _qb(hi[0]))
                    if above and below:
                        raise CertificateError(f"a boundary gain {bb.str(10)} lies inside the interval")
                    out_lo = lo is not None and (b <= lo[1] if isinstance(b, Fraction) else bb <= _qb(lo[1]))
                    out_hi = hi is not None and (b >= hi[0] if isinstance(b, Fraction) else bb >= _qb(hi[0]))
                    if not (out_lo or out_hi):
                        raise _Undecided
                for e, name in ((lo, "lower"), (hi, "upper")):
                    if e is None:
                        continue
                    box = _qb(e[0]).union(_qb(e[1]))
                    inside = [b for b in bs if (e[0] <= b <= e[1] if isinstance(b, Fraction) else box.contains(b))]
                    if not inside:
                        if any(not isinstance(b, Fraction) and box.overlaps(b) for b in bs):
                            raise _Undecided
                        raise CertificateError(f"no boundary gain in the {name} enclosure [{e[0]}, {e[1]}]")
                kb = _qb(ks)
                deg = max(len(d), len(n))
                c = [(d[j] if j < len(d) else arb(0)) + kb * (n[j] if j < len(n) else arb(0)) for j in range(deg)]
                while len(c) > 1 and c[-1].is_zero():
                    c.pop()
                if c[-1].contains(0):
                    raise _Undecided
                if not _schur_stable(list(reversed(c))):
                    raise CertificateError(f"c(z, K) is not Schur stable at the sample gain {ks}")
                break
            except _Undecided:
                if i == len(PRECISIONS) - 1:
                    raise CertificateError("undecided at 4096 bits") from None
    if "gain" in cert:
        k0 = _q(cert["gain"])
        inside = (lo is None or k0 > lo[1]) and (hi is None or k0 < hi[0])
        outside = (lo is not None and k0 <= lo[0]) or (hi is not None and k0 >= hi[1])
        if bool(cert.get("contains")) and not inside:
            raise CertificateError(f"the configured gain {k0} is not proved inside the interval")
        if not bool(cert.get("contains")) and not outside:
            raise CertificateError(f"the configured gain {k0} is not proved outside the interval")
    return f"{len(bs)} boundary gains, none inside; stable at K = {ks}"


# --------------------------------------------------------------------------- Lyapunov

def _mat(rows) -> list:
    m = [[_q(x) for x in r] for r in rows]
    if not m or any(len(r) != len(m) for r in m):
        raise CertificateError("a matrix is not square")
    return m


def _congr(a: list, p: list) -> list:
    n = len(a)
    pa = [[sum(p[i][k] * a[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    return [[sum(a[k][i] * pa[k][j] for k in range(n)) for j in range(n)] for i in range(n)]


def _det(m: list) -> Fraction:
    m = [list(r) for r in m]
    n, det = len(m), Fraction(1)
    for c in range(n):
        r = next((i for i in range(c, n) if m[i][c] != 0), None)
        if r is None:
            return Fraction(0)
        if r != c:
            m[c], m[r] = m[r], m[c]
            det = -det
        det *= m[c][c]
        for i in range(c + 1, n):
            f = m[i][c] / m[c][c]
            m[i] = [x - f * y for x, y in zip(m[i], m[c])]
    return det


def _pd(m: list) -> bool:
    n = len(m)
    return all(m[i][j] == m[j][i] for i in range(n) for j in range(n)) and all(
        _det([r[:k] for r in m[:k]]) > 0 for k in range(1, n + 1))


def _psd(m: list) -> bool:
    n = len(m)
    if not all(m[i][j] == m[j][i] for i in range(n) for j in range(n)):
        return False
    return all(_det([[m[i][j] for j in s] for i in s]) >= 0
               for k in range(1, n + 1) for s in itertools.combinations(range(n), k))


def _check_lyapunov(cert: dict) -> str:
    p = _mat(cert["P_exact"])
    if not _pd(p):
        raise CertificateError("P is not positive definite")
    modes = cert["modes"]
    for name in cert.get("stable", []):
        a = _mat(modes[name])
        m = [[x - y for x, y in zip(r, s)] for r, s in zip(p, _congr(a, p))]
        if not _pd(m):
            raise CertificateError(f"P - A'PA is not positive definite for mode {name}")
    for name in cert.get("marginal", []):
        a = _mat(modes[name])
        m = [[x - y for x, y in zip(r, s)] for r, s in zip(p, _congr(a, p))]
        if not _psd(m):
            raise CertificateError(f"P - A'PA is not positive semidefinite for mode {name}")
    return f"P > 0; {len(cert.get('stable', []))} modes P - A'PA > 0, {len(cert.get('marginal', []))} >= 0"


# --------------------------------------------------------------------------- robust intervals

def _wpoly(p: list, q: list) -> list:
    """W(x) with P(z) Q(1/z) - P(1/z) Q(z) = 2 i sin(theta) W(cos theta) (ascending balls)."""
    s: dict = {}
    for j, a in enumerate(p):
        for k, b in enumerate(q):
            s[j - k] = s.get(j - k, a * 0) + a * b
    deg = max(len(p), len(q))
    W = [p[0] * 0] * max(deg, 1)
    for m in range(1, deg + 1):
        c = s.get(m, p[0] * 0) - s.get(-m, p[0] * 0)
        for i, u in enumerate(fmpz_poly.chebyshev_u(m - 1).coeffs()):
            if int(u):
                W[i] = W[i] + int(u) * c
    return W


def _family_polys(fam: dict, zero, conv):
    """(Pk, Qk, Pu, Qu) coefficient lists of K(x) = Pk/Qk, u(x) = Pu/Qu along the boundary
    curve of c = A0 + alpha A1 + beta A2 (delay: alpha = K, beta = K u; pole: alpha = u,
    beta = K kc (1 - u)); ``conv`` maps a parsed coefficient to the arithmetic used."""
    a0, a1, a2 = ([conv(parse(c)) for c in fam[k]] for k in ("a0", "a1", "a2"))
    w01, w02, w12 = _wpoly(a0, a1), _wpoly(a0, a2), _wpoly(a1, a2)
    L = max(len(w01), len(w02), len(w12))
    pad = lambda c: list(c) + [zero] * (L - len(c))  # noqa: E731
    w01, w02, w12 = pad(w01), pad(w02), pad(w12)
    if fam["kind"] == "delay":
        return [-c for c in w02], w12, [-c for c in w01], w02
    if fam["kind"] != "pole":
        raise CertificateError(f"unknown family kind {fam['kind']!r}")
    kc = conv(parse(fam["kc"]))
    return w01, [(a + b) * kc for a, b in zip(w12, w02)], [-c for c in w02], w12


def _rational(fam: dict) -> bool:
    return all(parse(c).is_Rational for k in ("a0", "a1", "a2") for c in fam[k]) and (
        fam["kind"] == "delay" or parse(fam["kc"]).is_Rational)


def _fq(c) -> fmpq:
    return fmpq(int(c.p), int(c.q))


def _line(fam: dict, z0: int, u: arb):
    A0, A1, A2 = (_real(_acb(sp.expand(sum(parse(c) * z0 ** i for i, c in enumerate(fam[k]))))) if fam[k] else arb(0)
                  for k in ("a0", "a1", "a2"))
    if fam["kind"] == "delay":
        return -A0, A1 + u * A2
    return -(A0 + u * A1), _real(_acb(parse(fam["kc"]))) * (1 - u) * A2


def _ball_roots(c: list) -> list:
    while len(c) > 1 and c[-1].is_zero():
        c = c[:-1]
    if len(c) <= 1:
        if c and c[0].contains(0):
            raise _Undecided
        return []
    if c[-1].contains(0):
        raise _Undecided
    try:
        roots = acb_poly(c).roots()
    except ValueError:
        raise _Undecided from None
    gp = arb_poly(c)
    out = []
    for r in roots:
        if r.imag.contains(0):
            x = _tighten(gp, r.real)
            if not (x < -1 or x > 1):
                out.append(x)
    return out


def _exact_roots(c: list) -> list | None:
    f = fmpq_poly([_fq(x) for x in c])
    if f.is_zero():
        return None
    for r in (1, -1):
        while f.degree() > 0 and f(r) == 0:
            f = f // fmpq_poly([-r, 1])
    if f.degree() < 1:
        return []
    fz = fmpz_poly([int(x) for x in (f * f.denom()).coeffs()])
    return [x.real for x, _ in fz.complex_roots() if x.imag.is_zero() and not (x.real < -1 or x.real > 1)]


def _robust_candidates(fam: dict) -> list:
    """Every gain where the projection of the family's boundary set onto K may begin or end."""
    ulo, uhi = (_real(_acb(parse(fam[k]))) for k in ("u_lo", "u_hi"))
    out = []
    for end in ("u_lo", "u_hi"):               # the end plants' boundaries
        d, n, ex = _family_plant(fam, end)
        out += _boundaries(d, n, ex)
    Pk, Qk, Pu, Qu = (arb_poly(c) for c in _family_polys(fam, arb(0), lambda e: _real(_acb(e))))
    if _rational(fam):
        e = [fmpq_poly([_fq(c) for c in cs]) for cs in _family_polys(fam, sp.Integer(0), lambda e: e)]
        if (e[0].derivative() * e[1] - e[0] * e[1].derivative()).is_zero():
            for x0 in (arb(0), arb(fmpq(1, 3))):
                if not Qk(x0).contains(0):
                    out.append(Pk(x0) / Qk(x0))
                    return out
            raise _Undecided
    crit = Pk.derivative() * Qk - Pk * Qk.derivative()
    for x in _ball_roots(list(crit.coeffs())) + [arb(1), arb(-1)]:
        qv, uq = Qk(x), Qu(x)
        if qv.contains(0) or uq.contains(0):
            if (qv.contains(0) and not Pk(x).contains(0)) or (uq.contains(0) and not Pu(x).contains(0)):
                continue                       # K or u infinite: no plant of the range
            if x.contains(1) or x.contains(-1):
                continue
            raise _Undecided
        u = Pu(x) / uq
        if not (u < ulo or u > uhi):
            out.append(Pk(x) / qv)
    return out


def _family_plant(fam: dict, end: str):
    """(D, N, exact evaluator) of the family's plant at the range end ``end`` ("u_lo" or
    "u_hi"), built exactly (the cusp plant's cancelling top coefficient is an exact 0)."""
    a0, a1, a2 = ([parse(c) for c in fam[k]] for k in ("a0", "a1", "a2"))
    L = max(len(a0), len(a1), len(a2))
    pad = lambda c: list(c) + [sp.Integer(0)] * (L - len(c))  # noqa: E731
    a0, a1, a2 = pad(a0), pad(a1), pad(a2)
    u = parse(fam[end])
    if fam["kind"] == "delay":
        d, n = a0, [x + u * y for x, y in zip(a1, a2)]
    else:
        kc = parse(fam["kc"])
        d, n = [x + u * y for x, y in zip(a0, a1)], [kc * (1 - u) * y for y in a2]
    return _from_exprs(d, n)


def _robust_hit(fam: dict, k: Fraction) -> bool:
    """Whether some plant of the family's range may have a root on the circle at gain k."""
    ulo, uhi = (_real(_acb(parse(fam[k_]))) for k_ in ("u_lo", "u_hi"))
    Pk, Qk, Pu, Qu = (arb_poly(c) for c in _family_polys(fam, arb(0), lambda e: _real(_acb(e))))
    kb = _qb(k)
    if _rational(fam):
        e = _family_polys(fam, sp.Integer(0), lambda e: e)
        kk = sp.Rational(k.numerator, k.denominator)
        xs = _exact_roots([a - kk * b for a, b in zip(e[0], e[1])])
        if xs is None:
            return True
    else:
        xs = _ball_roots(list((Pk - Qk * kb).coeffs()))
    for x in xs:
        if Qk(x).contains(0) or Qu(x).contains(0):
            return True
        u = Pu(x) / Qu(x)
        if not (u < ulo or u > uhi):
            return True
    for z0 in (1, -1):
        n0, d0 = _line(fam, z0, ulo)
        n1, d1 = _line(fam, z0, uhi)
        nb, db = _line(fam, z0, ulo.union(uhi))
        if db.is_zero():
            continue
        if d0.contains(0) or d1.contains(0):
            return True
        k0, k1 = n0 / d0, n1 / d1
        hull = k0.union(k1)
        if (d0 > 0) == (d1 > 0):
            if not (kb < hull or kb > hull):
                return True
        elif not (kb > hull.lower() and kb < hull.upper()) or kb.overlaps(k0) or kb.overlaps(k1):
            return True
    return False


def _check_robust(cert: dict) -> str:
    """A robust interval: over each family's range (``families``) every gain between the
    enclosures is stable for every plant, or (``nominal``: only gain scalings) the nominal
    interval holds; then the scaling factors cover each scaled key's box."""
    fams = cert.get("families") or []
    nominal = cert.get("nominal")
    if nominal is not None:
        nom = {k: v for k, v in nominal.items() if k not in ("gain", "contains")}
        _check_gain_interval(nom)
        lo = None if nom.get("lower") is None else [_q(x) for x in nom["lower"]]
        hi = None if nom.get("upper") is None else [_q(x) for x in nom["upper"]]
        samples = [None]
    else:
        lo = None if cert.get("lower") is None else [_q(x) for x in cert["lower"]]
        hi = None if cert.get("upper") is None else [_q(x) for x in cert["upper"]]
    if not fams and nominal is None:
        raise CertificateError("neither families nor a nominal interval")
    for e in (lo, hi):
        if e is not None and not (len(e) == 2 and e[0] <= e[1]):
            raise CertificateError("an enclosure is not [lo, hi]")
    for i, prec in enumerate(PRECISIONS if fams else ()):
        with flint.ctx.workprec(prec):
            try:
                cands = [c for f in fams for c in _robust_candidates(f)]
                balls = sorted((_qb(c) if isinstance(c, Fraction) else c for c in cands), key=lambda b: float(b.mid()))
                a_hi = None if lo is None else _qb(lo[1])
                b_lo = None if hi is None else _qb(hi[0])
                inner = [b for b in balls if (a_hi is None or not b <= a_hi) and (b_lo is None or not b >= b_lo)]
                edges = [a_hi] + inner + [b_lo]
                samples = []
                for a, b in zip(edges[:-1], edges[1:]):
                    ea = None if a is None else _frac(a.upper())
                    eb = None if b is None else _frac(b.lower())
                    if ea is not None and eb is not None and not ea < eb:
                        raise _Undecided
                    samples.append(_between(ea, eb))
                for k in samples:
                    if any(_robust_hit(f, k) for f in fams):
                        raise CertificateError(f"a plant of the box has a root on the unit circle at K = {k}")
                    d, n, _ = _family_plant(fams[0], "u_lo")
                    kb = _qb(k)
                    deg = max(len(d), len(n))
                    c = [(d[j] if j < len(d) else arb(0)) + kb * (n[j] if j < len(n) else arb(0)) for j in range(deg)]
                    while len(c) > 1 and c[-1].is_zero():
                        c.pop()
                    if c[-1].contains(0) or not _schur_stable(list(reversed(c))):
                        raise CertificateError(f"the end plant is not Schur stable at K = {k}")
                for e, name in ((lo, "lower"), (hi, "upper")):
                    if e is not None:
                        box = _qb(e[0]).union(_qb(e[1]))
                        if not any(box.contains(b) or (b.rad() == 0 and box.overlaps(b)) for b in balls):
                            if any(box.overlaps(b) for b in balls):
                                raise _Undecided
                            raise CertificateError(f"no boundary of the box in the {name} enclosure")
                break
            except _Undecided:
                if i == len(PRECISIONS) - 1:
                    raise CertificateError("undecided at 4096 bits") from None
    s_lo, s_hi = _q(cert.get("scale_lower", "1")), _q(cert.get("scale_upper", "1"))
    for sc in cert.get("scaling") or []:
        v, r = _q(sc["value"]), _q(sc["rel"])
        if s_hi > v / (v * (1 + r)) or (lo is not None and lo[0] >= 0 and s_lo < v / (v * (1 - r))):
            raise CertificateError(f"the scaling factors do not cover {sc.get('key')}")
    if "gain" in cert:
        k0 = _q(cert["gain"])
        inside = (lo is None or k0 > lo[1] * (s_lo if lo[1] >= 0 else s_hi)) and (hi is None or k0 < hi[0] * s_hi)
        if bool(cert.get("contains")) and not inside:
            raise CertificateError(f"the configured gain {k0} is not proved inside the robust interval")
    if nominal is not None:
        return "the nominal interval holds; the exact scaling factors cover the box"
    return f"{len(fams)} families, {len(samples)} gaps checked, every plant of the box stable there"


def _between(lo: Fraction | None, hi: Fraction | None) -> Fraction:
    if lo is None and hi is None:
        return Fraction(0)
    if lo is None:
        return Fraction(int(hi) - 1 - max(1, int(abs(hi))))
    if hi is None:
        return Fraction(int(lo) + 1 + max(1, int(abs(lo))))
    mid, den = (lo + hi) / 2, 1
    while True:
        q = mid.limit_denominator(den)
        if lo < q < hi:
            return q
        den *= 16


def _frac(x: arb) -> Fraction:
    m, e = x.mid().man_exp()
    m, e = int(m), int(e)
    return Fraction(m * 2 ** e) if e >= 0 else Fraction(m, 2 ** (-e))


# --------------------------------------------------------------------------- circle criterion

def _ppoly(p: list, q: list) -> list:
    """Re(P(z) conj Q(z)) on z = e^{i theta} as a polynomial in x = cos(theta) (Chebyshev T)."""
    s: dict = {}
    for j, a in enumerate(p):
        for k, b in enumerate(q):
            s[j - k] = s.get(j - k, a * 0) + a * b
    deg = max(len(p), len(q))
    out = [p[0] * 0] * (deg + 1)
    out[0] = s.get(0, p[0] * 0)
    for m in range(1, deg + 1):
        c = s.get(m, p[0] * 0) + s.get(-m, p[0] * 0)
        for i, t in enumerate(fmpz_poly.chebyshev_t(m).coeffs()):
            if int(t):
                out[i] = out[i] + int(t) * c
    return out


def _check_circle(cert: dict) -> str:
    """The discrete circle criterion's frequency condition for H = K N/D and the sector
    [eps, 1]: R(x) = |D|^2 + K (1 + eps) Re(N conj D) + eps K^2 |N|^2 > 0 on the circle
    (for eps = 0 with D(1) = 0 exactly: R / (1 - x) > 0 on [-1, 1])."""
    de, ne = [parse(c) for c in cert["den"]], [parse(c) for c in cert["num"]]
    k, e = _q(cert["gain"]), _q(cert["eps"])
    if not (0 <= e < 1):
        raise CertificateError("eps must be in [0, 1)")
    divide = e == 0
    if divide and _exact_at(de, 1) != 0:
        raise CertificateError("eps = 0 needs D(1) = 0 exactly (the integrator)")
    for i, prec in enumerate(PRECISIONS):
        with flint.ctx.workprec(prec):
            try:
                d = [_real(_acb(c)) for c in de]
                n = [_real(_acb(c)) for c in ne]
                P, DD, NN = _ppoly(n, d), _ppoly(d, d), _ppoly(n, n)
                L = max(len(P), len(DD), len(NN))
                pad = lambda c: list(c) + [arb(0)] * (L - len(c))  # noqa: E731
                K, E = _qb(k), _qb(e)
                R = [a + K * (1 + E) * b + E * K * K * c for a, b, c in zip(pad(DD), pad(P), pad(NN))]
                if divide:
                    q, acc = [], arb(0)
                    for c in reversed(R):
                        acc = acc + c
                        q.append(acc)
                    if not q.pop().contains(0):
                        raise CertificateError("R(1) is not 0")
                    R = [-c for c in reversed(q)]
                if _ball_roots(list(R)):
                    raise CertificateError("R has a real root in [-1, 1]: the frequency condition is not proved")
                v0 = arb_poly(R)(arb(0))
                if v0 < 0:
                    raise CertificateError("R < 0 on [-1, 1]: the frequency condition fails")
                if not v0 > 0:
                    raise _Undecided
                return f"R (degree {len(R) - 1}) > 0 on [-1, 1]: no real root there, positive at x = 0"
            except _Undecided:
                if i == len(PRECISIONS) - 1:
                    raise CertificateError("undecided at 4096 bits") from None
    raise CertificateError("unreachable")


# --------------------------------------------------------------------------- robust box (branch and bound)

_T = sp.Symbol("t", real=True)


def _cfun(e: sp.Expr):
    """A closure evaluating an expression at acb values of its symbols (rationals, I, pi,
    + * integer powers, exp, sin)."""
    if e.is_Rational:
        c = fmpq(int(e.p), int(e.q))
        return lambda v: acb(c)
    if e is sp.I:
        return lambda v: acb(0, 1)
    if e is sp.pi:
        return lambda v: acb.pi()
    if e.is_Symbol:
        return lambda v, n=e.name: v[n]
    if isinstance(e, (sp.Add, sp.Mul)):
        fs = [_cfun(a) for a in e.args]
        add = isinstance(e, sp.Add)

        def f(v):
            out = acb(0) if add else acb(1)
            for g in fs:
                out = out + g(v) if add else out * g(v)
            return out
        return f
    if isinstance(e, sp.Pow) and e.args[1].is_Integer:
        g, n = _cfun(e.args[0]), int(e.args[1])
        return lambda v: g(v) ** n
    if isinstance(e, sp.Pow) and e.args[1] == sp.Rational(1, 2):
        g = _cfun(e.args[0])
        return lambda v: g(v).sqrt()
    for fn, meth in ((sp.exp, "exp"), (sp.sin, "sin"), (sp.cos, "cos")):
        if isinstance(e, fn):
            g = _cfun(e.args[0])
            return lambda v, meth=meth: getattr(g(v), meth)()
    raise CertificateError(f"cannot evaluate {e}")


def _iv(lo: Fraction, hi: Fraction) -> arb:
    if lo == hi:
        return _qb(lo)
    import math
    r = float((hi - lo) / 2)
    return _qb((lo + hi) / 2) + arb(0, math.nextafter(r, math.inf))


class _BoxLoop:
    """c(z; K, q) = (z - 1)^m D1 + K N over boxes of (t, q), z = e^{i pi t}: whether a box
    can hold a root on the circle at a gain of the window."""

    def __init__(self, names: tuple, piece: dict):
        self.names = names
        self.m = int(piece["m"])
        if self.m < 0 or self.m > 8:
            raise CertificateError("m out of range")
        syms = {n: sp.Symbol(n, positive=True) for n in names}
        self.d1 = [[parse(c, names) for c in f] for f in piece["d1"]]
        self.num = [[parse(c, names) for c in f] for f in piece["num"]]
        zz = sp.exp(sp.I * sp.pi * _T)

        def poly(fs):
            out = sp.Integer(1)
            for f in fs:
                out *= sum((c * zz ** i for i, c in enumerate(f)), sp.Integer(0))
            return out
        D1, N = poly(self.d1), poly(self.num)
        V = (sp.I * sp.exp(sp.I * sp.pi * _T / 2)) ** self.m * D1 / N
        W = -(2 * sp.sin(sp.pi * _T / 2)) ** self.m * V
        xs = [_T] + [syms[n] for n in names]
        self.mv = {k: (_cfun(e), [_cfun(sp.diff(e, x)) for x in xs]) for k, e in (("N", N), ("V", V), ("W", W))}
        self.fd = [[_cfun(c) for c in f] for f in self.d1]
        self.fn = [[_cfun(c) for c in f] for f in self.num]

    def _coeffs(self, vals):
        return [[c(vals) for c in f] for f in self.fd], [[c(vals) for c in f] for f in self.fn]

    def _mvf(self, k, mid, ball, rads):
        f, ds = self.mv[k]
        out = f(mid)
        for d, r in zip(ds, rads):
            if r is not None:
                out += d(ball) * acb(arb(0, r))
        return out

    def _direct(self, box):
        t = _iv(*box[0])
        vals = {n: acb(_iv(*b)) for n, b in zip(self.names, box[1:])}
        z = acb(t).exp_pi_i()
        zm = acb(_qb((box[0][0] + box[0][1]) / 2)).exp_pi_i()
        fd, fn = self._coeffs(vals)

        def cen(cs):
            if len(cs) == 1:
                return cs[0]
            val = acb(0)
            for c in reversed(cs):
                val = val * zm + c
            der = acb(0)
            for i in range(len(cs) - 1, 0, -1):
                der = der * z + cs[i] * i
            return val + (z - zm) * der
        d1, n = acb(1), acb(1)
        for f in fd:
            d1 *= cen(f)
        for f in fn:
            n *= cen(f)
        return d1, n, z, t

    def gains(self, box):
        """None (no real gain puts a root there), an arb (the gains that may), or "n0"."""
        import math
        names = ("t",) + tuple(self.names)
        mid, ball, rads = {}, {}, []
        for nm, (lo, hi) in zip(names, box):
            mid[nm] = acb(_qb((lo + hi) / 2))
            ball[nm] = acb(_iv(lo, hi))
            r = float((hi - lo) / 2)
            rads.append(math.nextafter(r, math.inf) if r > 0 else None)
        r1 = "n0"
        n = self._mvf("N", mid, ball, rads)
        if not n.contains(0) and n.is_finite():
            v = self._mvf("V", mid, ball, rads)
            if v.is_finite():
                if not v.imag.contains(0):
                    return None
                w = self._mvf("W", mid, ball, rads)
                if w.is_finite():
                    r1 = w.real
        d1, n, z, t = self._direct(box)
        if n.contains(0):
            return r1
        v = d1 / n
        if self.m:
            v = v * (acb(0, 1) * acb(t / 2).exp_pi_i()) ** self.m
        if not v.imag.contains(0):
            return None
        r2 = -(2 * (t / 2).sin_pi()) ** self.m * v.real if self.m else -v.real
        return r2 if isinstance(r1, str) else r1.intersection(r2)

    def window_excludes(self, box, window: arb) -> bool:
        d1, n, z, _ = self._direct(box)
        return not ((z - 1) ** self.m * d1 + acb(window) * n).contains(0)

    def full_at(self, q: list) -> list:
        """The ascending ball coefficients of (z - 1)^m D1 and N at a rational point."""
        fd, fn = self._coeffs({n: acb(_qb(x)) for n, x in zip(self.names, q)})

        def prod(fs):
            out = [arb(1)]
            for f in fs:
                f = [_real(c) for c in f]
                new = [arb(0)] * (len(out) + len(f) - 1)
                for i, x in enumerate(out):
                    for j, y in enumerate(f):
                        new[i + j] += x * y
                out = new
            return out
        d = prod(fd)
        for _ in range(self.m):
            d = [(d[i - 1] if i else arb(0)) - (d[i] if i < len(d) else arb(0)) for i in range(len(d) + 1)]
        return d, prod(fn)


def _check_box_piece(names: tuple, piece: dict, lo: Fraction | None, hi: Fraction | None) -> int:
    """Every leaf of the piece's tree excludes a root on the circle for every gain in the open
    window (lo, hi); the reference plant is Schur stable at its gain in the window."""
    loop = _BoxLoop(names, piece)
    box0 = tuple((_q(a), _q(b)) for a, b in piece["box"])
    if len(box0) != len(names) or any(a > b for a, b in box0):
        raise CertificateError("a piece's box is malformed")
    # strictly proper, fixed degree over the box: deg N < deg (z - 1)^m D1, D1's lead != 0
    deg_d = loop.m + sum(len(f) - 1 for f in loop.d1)
    deg_n = sum(len(f) - 1 for f in loop.num)
    if deg_n >= deg_d:
        raise CertificateError("the loop is not strictly proper")
    bvals = {n: acb(_iv(a, b)) for n, (a, b) in zip(names, box0)}
    for f in loop.fd:
        if f[-1](bvals).contains(0):
            raise CertificateError("a leading coefficient of D1 may vanish over the box")
    if loop.m:
        # z = 1 is a root at K = 0 for every plant: 0 must be outside the window, N(1) != 0
        if (lo is None or lo < 0) and (hi is None or hi > 0):
            raise CertificateError("the window contains K = 0, a boundary of every plant (the integrator)")
        n1 = acb(1)
        for f in loop.fn:
            n1 *= sum((c(bvals) for c in f), acb(0))
        if n1.contains(0):
            raise CertificateError("N(1) may vanish over the box: a root at z = 1 for every gain")
    window = None if lo is None or hi is None else _qb(lo).union(_qb(hi))
    root = ((Fraction(0), Fraction(1)),) + box0
    tree = str(piece["tree"])
    pos, leaves = 0, 0
    stack = [root]
    while stack:
        if pos >= len(tree):
            raise CertificateError("the tree ends early")
        ch = tree[pos]
        pos += 1
        box = stack.pop()
        if ch == ".":
            leaves += 1
            r = loop.gains(box)
            if r is None:
                continue
            if not isinstance(r, str) and ((lo is not None and r <= _qb(lo)) or (hi is not None and r >= _qb(hi))):
                continue
            if window is not None and loop.window_excludes(box, window):
                continue
            raise CertificateError(f"leaf {leaves} (t in [{box[0][0]}, {box[0][1]}]) may hold a root on the "
                                   "unit circle at a gain of the window")
        elif ch.isdigit() and int(ch) < len(box):
            j = int(ch)
            a, b = box[j]
            if a == b:
                raise CertificateError("a split of a zero-width dimension")
            m = (a + b) / 2
            left = box[:j] + ((a, m),) + box[j + 1:]
            right = box[:j] + ((m, b),) + box[j + 1:]
            stack += [right, left]
        else:
            raise CertificateError(f"unreadable tree symbol {ch!r}")
    if pos != len(tree):
        raise CertificateError("the tree has trailing symbols")
    ref = [_q(x) for x in piece["ref"]]
    if len(ref) != len(names) or any(not (a <= x <= b) for x, (a, b) in zip(ref, box0)):
        raise CertificateError("the reference plant is outside its piece")
    k = _q(piece["ref_gain"])
    if not ((lo is None or k > lo) and (hi is None or k < hi)):
        raise CertificateError("the reference gain is outside the window")
    d, n = loop.full_at(ref)
    kb = _qb(k)
    c = [(d[j] if j < len(d) else arb(0)) + kb * (n[j] if j < len(n) else arb(0)) for j in range(len(d))]
    try:
        ok = _schur_stable(list(reversed(c)))
    except _Undecided:
        raise CertificateError("the reference plant's Schur-Cohn test is undecided") from None
    if not ok:
        raise CertificateError("the reference plant is not Schur stable at its gain")
    return leaves


def _check_box(cert: dict) -> str:
    """A robust interval by branch and bound (see the module docstring)."""
    names_map = cert["names"]
    names = tuple(names_map)
    for n in names:
        if not re.fullmatch(r"[a-z]+", n) or n in _FUNCS or n == "t":
            raise CertificateError(f"a parameter name {n!r} is not allowed")
    lo = None if cert.get("lower") is None else _q(cert["lower"])
    hi = None if cert.get("upper") is None else _q(cert["upper"])
    if lo is not None and hi is not None and not lo < hi:
        raise CertificateError("the window is empty")
    pieces = cert["pieces"]
    if not pieces:
        raise CertificateError("no pieces")
    # the pieces cover the declared box: each declared key's range value (1 -/+ rel), the
    # pieces contiguous along the one dimension where they differ
    key_of = {v: k for k, v in names_map.items()}
    boxes = [[(_q(a), _q(b)) for a, b in p["box"]] for p in pieces]
    for dec in cert.get("declared") or []:
        v, r = _q(dec["value"]), _q(dec["rel"])
        if dec["key"] not in key_of:
            raise CertificateError(f"declared key {dec['key']} is not a parameter")
        j = names.index(key_of[dec["key"]])
        want = (v * (1 - r), v * (1 + r))
        ranges = sorted({bx[j] for bx in boxes})
        if ranges[0][0] != want[0] or ranges[-1][1] != want[1] or any(
                x[1] != y[0] for x, y in zip(ranges[:-1], ranges[1:])):
            raise CertificateError(f"the pieces do not cover {dec['key']} in [{want[0]}, {want[1]}]")
    for j in range(len(names)):
        if len({bx[j] for bx in boxes}) > 1 and any(
                len({bx[i] for bx in boxes}) > 1 for i in range(len(names)) if i != j):
            raise CertificateError("the pieces differ in more than one dimension")
    leaves = 0
    for i, prec in enumerate(PRECISIONS[:2]):
        with flint.ctx.workprec(prec):
            try:
                leaves = sum(_check_box_piece(names, p, lo, hi) for p in pieces)
                break
            except CertificateError:
                if i == 1:
                    raise
    _check_scaling(cert, None if lo is None else [lo, lo], None if hi is None else [hi, hi])
    return f"{len(pieces)} pieces, {leaves} leaves: no plant of the box has a root on the circle in the window"


def _check_scaling(cert: dict, lo, hi) -> None:
    """The scaling factors cover each scaled key's box; ``contains`` agrees with ``gain``."""
    s_lo, s_hi = _q(cert.get("scale_lower", "1")), _q(cert.get("scale_upper", "1"))
    for sc in cert.get("scaling") or []:
        v, r = _q(sc["value"]), _q(sc["rel"])
        if s_hi > v / (v * (1 + r)) or (lo is not None and lo[0] >= 0 and s_lo < v / (v * (1 - r))):
            raise CertificateError(f"the scaling factors do not cover {sc.get('key')}")
    if "gain" in cert:
        k0 = _q(cert["gain"])
        inside = (lo is None or k0 > lo[1] * (s_lo if lo[1] >= 0 else s_hi)) and (hi is None or k0 < hi[0] * s_hi)
        if bool(cert.get("contains")) and not inside:
            raise CertificateError(f"the configured gain {k0} is not proved inside the robust interval")


# --------------------------------------------------------------------------- the lifted cascade

def _check_cascade(cert: dict) -> str:
    """A lifted cascade's stability (analysis.cascade, ``cascade.linear``): the Schur-Cohn-Jury
    recursion re-run on the stored ball coefficients of its characteristic polynomial.  What
    it proves: every polynomial with coefficients in those balls has its roots inside the unit
    circle; that the balls enclose the lifted matrix's characteristic polynomial rests on the
    analysis (certified exponentials and arb's charpoly), not re-derived here."""
    texts = cert["char_poly"]
    if not isinstance(texts, list) or len(texts) < 2:
        raise CertificateError("no characteristic polynomial")
    prec = int(cert.get("prec", 128))
    if not 53 <= prec <= 8192:
        raise CertificateError("precision out of range")
    with flint.ctx.workprec(prec):
        try:
            balls = [arb(str(t)) for t in texts]
        except (ValueError, TypeError):
            raise CertificateError("unreadable ball coefficients") from None
        if balls[-1].contains(0):
            raise CertificateError("the leading coefficient may vanish")
        try:
            ok = _schur_stable(list(reversed(balls)))
        except _Undecided:
            raise CertificateError("the Schur-Cohn-Jury recursion is undecided at the balls' width") from None
        if not ok:
            raise CertificateError("a root on or outside the unit circle")
    return f"Schur-Cohn-Jury on {len(balls)} ball coefficients: every root inside the unit circle"


_CHECKERS = {"gain_interval": _check_gain_interval, "lyapunov": _check_lyapunov, "robust_interval": _check_robust,
             "circle_positive": _check_circle, "robust_box": _check_box, "cascade_schur": _check_cascade}


# --------------------------------------------------------------------------- the document

def certificates(doc, path: str = "") -> Iterator[tuple[str, dict]]:
    """(JSON path, certificate) of every certificate in the document, in document order."""
    if isinstance(doc, dict):
        c = doc.get("certificate")
        if isinstance(c, dict) and c.get("kind") in KINDS:
            yield path or "/", c
        elif (isinstance(c, dict) and "kind" not in c and "char_poly" in c
              and path.startswith("/cascade/linear/combinations/")):
            # analysis.cascade's lifted-cascade certificates (no kind member): their check id
            # is the gate's stability.cascade.COMBINATION
            comb = doc.get("combination", path.rsplit("/", 1)[-1])
            yield path, {**c, "kind": "cascade_schur", "check": f"stability.cascade.{comb}"}
        for k, v in doc.items():
            yield from certificates(v, f"{path}/{k}")
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from certificates(v, f"{path}/{i}")


def check_document(doc) -> list[Verdict]:
    """Every certificate of a results document, checked."""
    out = []
    for path, cert in certificates(doc):
        kind = cert["kind"]
        check = str(cert.get("check", path))
        try:
            detail = _CHECKERS[kind](cert)
            out.append(Verdict(path, check, kind, True, detail))
        except CertificateError as exc:
            out.append(Verdict(path, check, kind, False, str(exc)))
        except (KeyError, TypeError, ValueError, IndexError, ZeroDivisionError) as exc:
            out.append(Verdict(path, check, kind, False, f"malformed certificate ({type(exc).__name__}: {exc})"))
    return out


def load(path: str):
    """The JSON document at ``path``; OSError / ValueError when unreadable."""
    with open(path, encoding="utf-8") as f:
        return json.load(f)
