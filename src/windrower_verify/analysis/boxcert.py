"""A certified branch and bound over an uncertainty box: the gains at which some plant of
the box has a root on the unit circle, enclosed in ball arithmetic (python-flint), with a
subdivision tree that :mod:`windrower_verify.certcheck` re-evaluates leaf by leaf.

The loop is ``c(z; K, q) = (z - 1)^m D1(z; q) + K N(z; q)`` with the coefficients of D1 and
N exact expressions in the box's parameters q (the factor ``(z - 1)^m``, a controller's
integrator, is the same for every plant and divided out exactly).  On ``z = e^{i theta}``,
``theta = pi t`` with t in [0, 1] (the coefficients are real: the lower half circle is the
mirror image), a root at gain K means

    K = -(2 sin(theta/2))^m Re V,   Im V = 0,   V = (i e^{i theta/2})^m D1(z) / N(z)

for theta > 0 (``(z - 1)^m = (2 i sin(theta/2) e^{i theta/2})^m``), and K = 0 at z = 1
when m >= 1.  A box of (t, q) is decided by one ball evaluation: N(z) excludes 0 and either
Im V excludes 0 (no real gain puts a root there) or the ball of K lies outside the gain
window; where N may vanish, ``(z - 1)^m D1 + K N`` excludes 0 for every K of the window.
The search is best first: the box whose K ball reaches lowest above the reference gain k0 is
bisected (along the dimension that narrows its children's balls most) until the ball is
narrower than ``tol`` relative; that ball's lower end bounds every boundary gain above k0
from below, and likewise below k0.  Every leaf of the final tree then lies outside the
window, so no plant of the box has a root on the circle at any gain of it; a plant of the
box stable at one gain of the window (Schur-Cohn, checked by the caller) makes every plant
stable at every gain of the window (the roots move continuously, the degree is fixed).

Not a grid: every point of the box is covered by a leaf whose ball encloses every value
over it.  The tree is written as a preorder string: ``.`` a leaf, a digit j a bisection of
dimension j (0 = t, 1.. = q) at its midpoint, followed by its two halves.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Callable, Sequence

import flint
import sympy as sp
from flint import acb, arb, fmpq

#: Largest number of boxes one search may evaluate before it gives up.
MAX_BOXES = 12000


class NotDecided(Exception):
    """The search could not decide (named in the message)."""


def _qb(q: Fraction) -> arb:
    return arb(fmpq(q.numerator, q.denominator))


def _ball(lo: Fraction, hi: Fraction) -> arb:
    """The ball [lo, hi]: its exact midpoint's ball plus the half-width rounded up."""
    if lo == hi:
        return _qb(lo)
    r = float((hi - lo) / 2)
    return _qb((lo + hi) / 2) + arb(0, math.nextafter(r, math.inf) if r > 0 else 5e-324)


def _frac(x: arb) -> Fraction:
    m, e = x.mid().man_exp()
    m, e = int(m), int(e)
    return Fraction(m) * Fraction(2) ** e if e >= 0 else Fraction(m, 2 ** (-e))


def compile_expr(e: sp.Expr) -> Callable[[dict], arb]:
    """A closure evaluating an exact expression (rationals, + * integer powers, exp) at arb
    values of its symbols (``{name: arb}``)."""
    if e.is_Rational:
        c = fmpq(int(e.p), int(e.q))
        return lambda v: arb(c)
    if e.is_Symbol:
        n = e.name
        return lambda v: v[n]
    if isinstance(e, sp.Add):
        fs = [compile_expr(a) for a in e.args]

        def add(v):
            out = arb(0)
            for f in fs:
                out += f(v)
            return out
        return add
    if isinstance(e, sp.Mul):
        fs = [compile_expr(a) for a in e.args]

        def mul(v):
            out = arb(1)
            for f in fs:
                out *= f(v)
            return out
        return mul
    if isinstance(e, sp.Pow) and e.args[1].is_Integer:
        f, n = compile_expr(e.args[0]), int(e.args[1])
        return lambda v: f(v) ** n
    if isinstance(e, sp.Pow) and e.args[1] == sp.Rational(1, 2):
        f = compile_expr(e.args[0])
        return lambda v: f(v).sqrt()
    if isinstance(e, sp.exp):
        f = compile_expr(e.args[0])
        return lambda v: f(v).exp()
    raise NotDecided(f"cannot evaluate {e} in ball arithmetic")


T_SYM = sp.Symbol("t", real=True)


def compile_complex(e: sp.Expr) -> Callable[[dict], acb]:
    """A closure evaluating an expression (rationals, I, pi, + * integer powers, exp, sin,
    cos) at acb values of its symbols."""
    if e.is_Rational:
        c = fmpq(int(e.p), int(e.q))
        return lambda v: acb(c)
    if e is sp.I:
        return lambda v: acb(0, 1)
    if e is sp.pi:
        return lambda v: acb.pi()
    if e.is_Symbol:
        n = e.name
        return lambda v: v[n]
    if isinstance(e, sp.Add):
        fs = [compile_complex(a) for a in e.args]

        def add(v):
            out = acb(0)
            for f in fs:
                out += f(v)
            return out
        return add
    if isinstance(e, sp.Mul):
        fs = [compile_complex(a) for a in e.args]

        def mul(v):
            out = acb(1)
            for f in fs:
                out *= f(v)
            return out
        return mul
    if isinstance(e, sp.Pow) and e.args[1].is_Integer:
        f, n = compile_complex(e.args[0]), int(e.args[1])
        return lambda v: f(v) ** n
    if isinstance(e, sp.Pow) and e.args[1] == sp.Rational(1, 2):
        f = compile_complex(e.args[0])
        return lambda v: f(v).sqrt()
    for fn, meth in ((sp.exp, "exp"), (sp.sin, "sin"), (sp.cos, "cos")):
        if isinstance(e, fn):
            f = compile_complex(e.args[0])
            return lambda v, meth=meth: getattr(f(v), meth)()
    raise NotDecided(f"cannot evaluate {e} in ball arithmetic")


def circle_functions(piece: "Piece") -> dict:
    """The exact expressions the search encloses, in t and the box's symbols:
    ``N`` (the numerator on the circle), ``V`` (real exactly where a real gain puts a root
    there, t > 0) and ``W`` (that gain, ``-(2 sin(pi t/2))^m V``), each with its partial
    derivatives (the mean-value form)."""
    zz = sp.exp(sp.I * sp.pi * T_SYM)
    syms = {n: sp.Symbol(n, positive=True) for n in piece.names}

    def poly(factors):
        out = sp.Integer(1)
        for f in factors:
            out *= sum((sp.sympify(c, locals=syms) * zz ** i for i, c in enumerate(f)), sp.Integer(0))
        return out
    d1, n = poly(piece.d1), poly(piece.num)
    v = (sp.I * sp.exp(sp.I * sp.pi * T_SYM / 2)) ** piece.m * d1 / n
    w = -(2 * sp.sin(sp.pi * T_SYM / 2)) ** piece.m * v
    vars_ = [T_SYM] + [syms[nm] for nm in piece.names]
    return {name: (e, [sp.diff(e, x) for x in vars_]) for name, e in (("N", n), ("V", v), ("W", w))}


def _horner(cs: list, x: acb) -> acb:
    out = acb(0)
    for c in reversed(cs):
        out = out * x + c
    return out


def _centered(cs: list, zm: acb, z: acb) -> acb:
    """P(z) over the ball z by the mean-value form P(zm) + (z - zm) P'(z) (cancellation
    among the powers of z costs nothing), intersected-free: both are enclosures."""
    if len(cs) == 1:
        return acb(cs[0])
    dcs = [c * i for i, c in enumerate(cs)][1:]
    return _horner(cs, zm) + (z - zm) * _horner(dcs, z)


@dataclass(frozen=True)
class Piece:
    """One polynomial family over one box of its parameters (see the module docstring).
    ``d1`` and ``num`` are products of factors, each factor its ascending coefficients."""

    names: tuple[str, ...]                         # the parameters' symbols
    box: tuple[tuple[Fraction, Fraction], ...]     # their exact ranges
    d1: tuple                                      # factors of D1: tuples of ascending coefficients (sympy)
    num: tuple                                     # factors of N
    m: int                                         # multiplicity of (z - 1) divided out


def _product(fs: list) -> list:
    out = [arb(1)]
    for f in fs:
        new = [arb(0)] * (len(out) + len(f) - 1)
        for i, x in enumerate(out):
            for j, y in enumerate(f):
                new[i + j] += x * y
        out = new
    return out


class _Eval:
    def __init__(self, piece: Piece):
        self.piece = piece
        self.fd = [[compile_expr(sp.sympify(c)) for c in f] for f in piece.d1]
        self.fn = [[compile_expr(sp.sympify(c)) for c in f] for f in piece.num]
        self.count = 0
        self._mvs = None

    @property
    def mv(self) -> dict:
        """The mean-value form's compiled functions (built on first use: sympy's derivatives)."""
        if self._mvs is None:
            self._mvs = {k: (compile_complex(e), [compile_complex(d) for d in ds])
                         for k, (e, ds) in circle_functions(self.piece).items()}
        return self._mvs

    def _mv(self, name: str, mid: dict, ball: dict, rads: list) -> acb:
        """The mean-value enclosure f(mid) + sum_j df/dx_j(box) [-r_j, r_j]."""
        f, ds = self.mv[name]
        out = f(mid)
        for d, r in zip(ds, rads):
            if r is not None:
                out += d(ball) * acb(arb(0, r))
        return out

    def mean_value(self, box: tuple):
        """As __call__, by the mean-value form (second-order tight)."""
        self.count += 1
        names = ("t",) + self.piece.names
        mid, ball, rads = {}, {}, []
        for nm, (lo, hi) in zip(names, box):
            mid[nm] = acb(_qb((lo + hi) / 2))
            ball[nm] = acb(_ball(lo, hi))
            r = float((hi - lo) / 2)
            rads.append(math.nextafter(r, math.inf) if r > 0 else None)
        n = self._mv("N", mid, ball, rads)
        if n.contains(0) or not n.is_finite():
            return "n0"
        v = self._mv("V", mid, ball, rads)
        if not v.is_finite():
            return "n0"
        if not v.imag.contains(0):
            return None
        w = self._mv("W", mid, ball, rads)
        if not w.is_finite():
            return "n0"
        return w.real

    def coeffs(self, vals: dict) -> tuple[list, list]:
        return ([[c(vals) for c in f] for f in self.fd], [[c(vals) for c in f] for f in self.fn])

    def at(self, box: tuple) -> tuple:
        """(D1(z), N(z), z, t) balls over a box ((t_lo, t_hi), (q_lo, q_hi), ...)."""
        self.count += 1
        t = _ball(*box[0])
        vals = {n: _ball(*b) for n, b in zip(self.piece.names, box[1:])}
        z = acb(t).exp_pi_i()
        zm = acb(_qb((box[0][0] + box[0][1]) / 2)).exp_pi_i()
        fd, fn = self.coeffs(vals)
        d1, n = acb(1), acb(1)
        for f in fd:
            d1 *= _centered(f, zm, z)
        for f in fn:
            n *= _centered(f, zm, z)
        return d1, n, z, t

    def __call__(self, box: tuple):
        """None: no gain puts a root on the circle over the box; an arb: the gains that may;
        the string "n0": N may vanish there.  The mean-value form first, the direct
        evaluation (both are enclosures: the tighter is kept)."""
        r1 = self.mean_value(box)
        if r1 is None:
            return None
        r2 = self.direct(box)
        if r2 is None or isinstance(r1, str):
            return r2
        if isinstance(r2, str):
            return r1
        return r1.intersection(r2)

    def direct(self, box: tuple):
        d1, n, z, t = self.at(box)
        if n.contains(0):
            return "n0"
        m = self.piece.m
        v = d1 / n
        if m:
            v = v * (acb(0, 1) * acb(t / 2).exp_pi_i()) ** m
        if not v.imag.contains(0):
            return None
        return -(2 * (t / 2).sin_pi()) ** m * v.real if m else -v.real

    def window_excludes(self, box: tuple, window: arb) -> bool:
        """Whether (z - 1)^m D1 + K N excludes 0 for every K of ``window`` over the box."""
        d1, n, z, _ = self.at(box)
        c = (z - 1) ** self.piece.m * d1 + acb(window) * n
        return not c.contains(0)


class _Node:
    __slots__ = ("box", "res", "kids")

    def __init__(self, box, res):
        self.box, self.res, self.kids = box, res, None


def _halves(box: tuple, j: int) -> tuple:
    lo, hi = box[j]
    mid = (lo + hi) / 2
    return box[:j] + ((lo, mid),) + box[j + 1:], box[:j] + ((mid, hi),) + box[j + 1:]


def _score(res) -> float:
    if res is None:
        return 0.0
    if isinstance(res, str):
        return float("inf")
    r = float(res.rad())
    return r if r == r else float("inf")


@dataclass(frozen=True)
class Search:
    """A finished search: the window (lower, upper) (exact rationals, None = unbounded), the
    tree, the leaf counts, and where the binding boxes lie (their midpoints)."""

    lower: Fraction | None
    upper: Fraction | None
    tree: str
    leaves: int
    evaluations: int
    upper_at: tuple | None      # midpoint (t, q...) of the box that set the upper end
    lower_at: tuple | None


#: Working precision of the search and of its checker (bits).
PREC = 128


def search(piece: Piece, k0: Fraction, hull: tuple[Fraction, Fraction] | None = None, *, tol: float = 1e-9,
           max_boxes: int | None = None, exact_lower: Fraction | None = None,
           exact_upper: Fraction | None = None) -> Search:
    """``hull``: a closed gain interval known to hold the window (one plant's stable interval
    about k0, from its exact analysis): a box on which no gain of it puts a root on the
    circle is a leaf at once (where N is small, the ball of K is wide but |D| > |K N|)."""
    with flint.ctx.workprec(PREC):
        return _search(piece, k0, hull, tol, MAX_BOXES if max_boxes is None else max_boxes, exact_lower, exact_upper)


def _search(piece, k0, hull, tol, max_boxes, exact_lower, exact_upper) -> Search:
    """The largest window about ``k0`` in which no plant of ``piece.box`` has a root on the
    unit circle, its ends within ``tol`` (relative) of the extreme boundary gains (see the
    module docstring).  ``exact_lower``/``exact_upper``: a boundary gain known exactly for
    every plant (K = 0 at z = 1 when m >= 1), taken as a candidate."""
    ev = _Eval(piece)
    kq = _qb(k0)
    root = _Node(((Fraction(0), Fraction(1)),) + tuple(piece.box), None)
    root.res = ev(root.box)
    up: list = []
    lo: list = []
    n0: list = []
    seq = [0]

    spans = [float(h - l) or 1.0 for l, h in root.box]

    def rel_width(box, j) -> float:
        return float(box[j][1] - box[j][0]) / spans[j]

    def split(node: _Node) -> None:
        best = None
        for j in range(len(node.box)):
            if node.box[j][0] == node.box[j][1]:
                continue
            a, b = _halves(node.box, j)
            ra, rb = ev(a), ev(b)
            sc = [_score(ra), _score(rb)]
            s = (sum(x == float("inf") for x in sc), max((x for x in sc if x != float("inf")), default=0.0),
                 -rel_width(node.box, j))
            # a split that narrows the balls by less than 2 % is a tie: the relatively wider
            # dimension is cut (else a dimension that barely matters is cut for ever)
            if best is None or s[0] < best[0][0] or (s[0] == best[0][0] and (
                    s[1] < 0.98 * best[0][1] or (s[1] <= best[0][1] / 0.98 and s[2] < best[0][2]))):
                best = (s, j, a, ra, b, rb)
        if best is None:
            raise NotDecided("a box of zero width could not be decided")
        _, j, a, ra, b, rb = best
        node.kids = (j, _Node(a, ra), _Node(b, rb))
        if ev.count > max_boxes:
            raise NotDecided(f"more than {max_boxes} boxes")

    hull_ball = None if hull is None else _qb(hull[0]).union(_qb(hull[1]))

    def place(node: _Node) -> None:
        stack = [node]
        while stack:
            nd = stack.pop()
            r = nd.res
            if r is None:
                continue
            if hull_ball is not None and (isinstance(r, str) or r.overlaps(kq)) and ev.window_excludes(nd.box, hull_ball):
                nd.res = None
                continue
            if isinstance(r, str):
                if max(rel_width(nd.box, j) for j in range(len(nd.box))) > 1e-7:
                    split(nd)
                    stack += [nd.kids[1], nd.kids[2]]
                else:
                    n0.append(nd)
                continue
            seq[0] += 1
            if r < kq:
                heapq.heappush(lo, (-float(r.upper()), seq[0], nd))
            elif r > kq:
                heapq.heappush(up, (float(r.lower()), seq[0], nd))
            else:
                split(nd)
                stack += [nd.kids[1], nd.kids[2]]

    place(root)

    def converged(r: arb) -> bool:
        w = float(r.upper() - r.lower())
        return w <= tol * max(abs(float(r.mid())), 1e-300)

    upper = upper_at = None
    while up:
        key, _, nd = up[0]
        if exact_upper is not None and key >= float(exact_upper):
            break
        if converged(nd.res):
            upper_at = tuple((l + h) / 2 for l, h in nd.box)
            break
        heapq.heappop(up)
        split(nd)
        place(nd.kids[1])
        place(nd.kids[2])
    if up:
        upper = min(_frac(nd.res.lower()) for _, _, nd in up)
    if exact_upper is not None and (upper is None or exact_upper < upper):
        upper, upper_at = exact_upper, None
    lower = lower_at = None
    while lo:
        key, _, nd = lo[0]
        if exact_lower is not None and -key <= float(exact_lower):
            break
        if converged(nd.res):
            lower_at = tuple((l + h) / 2 for l, h in nd.box)
            break
        heapq.heappop(lo)
        split(nd)
        place(nd.kids[1])
        place(nd.kids[2])
    if lo:
        lower = max(_frac(nd.res.upper()) for _, _, nd in lo)
    if exact_lower is not None and (lower is None or exact_lower > lower):
        lower, lower_at = exact_lower, None
    # the boxes where N may vanish: decided against the window
    if n0:
        if lower is None or upper is None:
            raise NotDecided("N may vanish on the circle and the window is unbounded")
        win = _qb(lower).union(_qb(upper))
        for nd in n0:
            if not ev.window_excludes(nd.box, win):
                raise NotDecided("a box where N may vanish could not be excluded")
    return Search(lower, upper, _tree(root), _leaves(root), ev.count, upper_at, lower_at)


def _tree(root: _Node) -> str:
    out = []
    stack = [root]
    while stack:
        nd = stack.pop()
        if nd.kids is None:
            out.append(".")
        else:
            out.append(str(nd.kids[0]))
            stack += [nd.kids[2], nd.kids[1]]
    return "".join(out)


def _leaves(root: _Node) -> int:
    n, stack = 0, [root]
    while stack:
        nd = stack.pop()
        if nd.kids is None:
            n += 1
        else:
            stack += [nd.kids[1], nd.kids[2]]
    return n


def shrink(q: Fraction | None, rel: Fraction, down: bool) -> Fraction | None:
    """A short rational just inside a window end (towards the reference): the certificate's
    end, robust to a checker's ball being one ulp wider."""
    if q is None:
        return None
    step = abs(q) * rel if q != 0 else Fraction(0)
    x = q - step if down else q + step
    if x == q:
        return q
    # the simplest rational between x and q
    a, b = sorted((x, q))
    return _simplest(a, b)


def _simplest(a: Fraction, b: Fraction) -> Fraction:
    """A rational with a small denominator in [a, b] (a <= b)."""
    for den_bits in range(1, 200):
        den = 2 ** den_bits
        n = -((-a.numerator * den) // a.denominator)       # ceil(a * den)
        if Fraction(n, den) <= b:
            return Fraction(n, den)
    return a


def checked_stable(piece: Piece, q: Sequence[Fraction], k: Fraction, schur) -> bool:
    """Schur stability of the plant at the rational point ``q`` at gain ``k`` (balls)."""
    with flint.ctx.workprec(PREC):
        return _checked_stable(piece, q, k, schur)


def _checked_stable(piece, q, k, schur) -> bool:
    ev = _Eval(piece)
    fd, fn = ev.coeffs({n: _qb(x) for n, x in zip(piece.names, q)})
    d1, n = _product(fd), _product(fn)
    c = [arb(1)]
    for _ in range(piece.m):                 # (z - 1)^m, ascending
        c = [(c[i - 1] if i else arb(0)) - (c[i] if i < len(c) else arb(0)) for i in range(len(c) + 1)]
    full = [arb(0)] * max(len(c) + len(d1) - 1, len(n))
    for i, x in enumerate(c):
        for j, y in enumerate(d1):
            full[i + j] += x * y
    kb = _qb(k)
    for j, y in enumerate(n):
        full[j] += kb * y
    return bool(schur(list(reversed(full))))
