"""Two results documents (or two renders of one) compared as a reviewer compares them:
verdicts exactly, numbers within the tolerance of their kind.

In one environment (equal :func:`windrower_verify.environment.fingerprint`) the suite
gives the same bytes; in another (other package versions, another BLAS kernel, another
processor) floating-point results may move in their last digits, and this module says
whether such a move is within what the computation that produced the number can promise.

* Booleans, integers, ``null``, strings without numbers, keys and list lengths: equal.
* Floats: within the :class:`Tolerance` of the first :data:`TOLERANCES` row whose
  pattern matches the value's path (``/``-separated, list indices as ``[i]``).
* Strings with numbers in them (rendered text): the words equal, each number within its
  path's tolerance or within one unit of its last printed digit (a number printed to two
  decimals may round the other way).  Version strings (``1.9.3``) are not numbers: where
  they name the environment (:data:`ENVIRONMENT_PATHS`) they are not compared.

:func:`compare_documents` returns the differences, first the first; an empty list means the
documents agree.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from dataclasses import dataclass
from typing import Any, Iterator


@dataclass(frozen=True)
class Tolerance:
    """``|a - b| <= atol + rtol * max(|a|, |b|)`` for the values whose path matches ``pattern``."""

    kind: str
    pattern: str
    rtol: float
    atol: float
    why: str

    def holds(self, a: float, b: float) -> bool:
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        if math.isinf(a) or math.isinf(b):
            return a == b
        return abs(a - b) <= self.atol + self.rtol * max(abs(a), abs(b))


#: The tolerance of each kind of number, first match wins.  The figures are the
#: promises of the computations, each a small multiple of what was measured between two
#: OpenBLAS kernels (Haswell, Prescott) on one machine, where that was larger.
TOLERANCES: tuple[Tolerance, ...] = (
    Tolerance("exact or certified bound",
              r"(^|/)(gain_interval|robust/gain_interval|bounds|interval|ball|exact)(/|\[|$)", 1e-12, 0.0,
              "exact rational bounds and ball enclosures rounded to floats: only the last rounding may differ"),
    Tolerance("convex solver output", r"^lmi/", 1e-4, 1e-9,
              "interior-point iterates stop at a relative gap of 1e-8 on values of order 1e-5..1e-3; measured: "
              "3.4e-7 relative between two BLAS kernels"),
    Tolerance("simulated metric", r"^(validation|robustness|cascade|falsification|sensitivity)(/|\[|$)|"
              r"^figure_data/(scenarios|step)/|/step/|/saturation/", 1e-6, 1e-9,
              "reference implementation runs (compiled by numba/LLVM, which may contract a*b+c differently), "
              "identification fits and metrics read off them; measured: 1.3e-12 relative, and residuals of "
              "order 1e-16 that change sign (hence the absolute part)"),
    Tolerance("root-locus and sweep data", r"^figure_data/(rlocus|sweep)/", 1e-8, 1e-10,
              "eigenvalues along a gain grid (LAPACK), spectral radii by Newton"),
    Tolerance("margin read off a frequency response", r"(margin|crossover)", 1e-8, 1e-10,
              "margins from sampled frequency responses refined by root finding"),
    Tolerance("floating-point computation", r".", 1e-9, 1e-12,
              "poles, damping and settling from eigenvalues (LAPACK): the last bits may differ"),
)

#: Paths whose values name the environment (package versions repeated in a section), not a
#: result: they are not compared.
ENVIRONMENT_PATHS = (r"^versions(/|$)", r"^lmi/solver/(cvxpy|clarabel|scs)$")

_NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?(?!\w)(?!\.\w)")
_VERSION = re.compile(r"(?<![\w.])\d+\.\d+\.\d+[\w.+-]*")


@lru_cache(maxsize=None)
def _pattern(pattern: str) -> re.Pattern:
    """``pattern`` compiled once (re.search's own cache costs more per call than the match on
    these short paths: a document has about 10^5 of them)."""
    return re.compile(pattern)


def tolerance_for(path: str) -> Tolerance:
    for tol in TOLERANCES:
        if _pattern(tol.pattern).search(path):
            return tol
    return TOLERANCES[-1]


@dataclass(frozen=True)
class Difference:
    path: str
    old: str
    new: str
    reason: str

    def __str__(self) -> str:
        return f"{self.path or '/'}: {self.reason} (committed {self.old}, new {self.new})"


def _short(x: Any) -> str:
    s = repr(x)
    return s if len(s) <= 160 else s[:157] + "..."


def _printed_unit(token: str) -> float:
    """One unit of the last printed digit of a number token ("5.84" -> 0.01, "4.4e-16" -> 1e-17)."""
    mant, _, exp = token.lower().partition("e")
    decimals = len(mant.split(".", 1)[1]) if "." in mant else 0
    return 10.0 ** (-decimals + (int(exp) if exp else 0))


def split_numbers(text: str) -> tuple[list[str], list[str]]:
    """(words, numbers): the text around its numbers, and the numbers; a version string
    (three or more dotted parts) is a word, written ``<version>``."""
    text = _VERSION.sub("<version>", text)
    words, numbers, last = [], [], 0
    for m in _NUMBER.finditer(text):
        words.append(text[last:m.start()])
        numbers.append(m.group(0))
        last = m.end()
    words.append(text[last:])
    return words, numbers


def compare_text(old: str, new: str, tol: Tolerance, path: str = "") -> Difference | None:
    """None when two texts agree: the same words, each number within ``tol`` or one printed unit."""
    if old == new:
        return None
    ow, on = split_numbers(old)
    nw, nn = split_numbers(new)
    if ow != nw:
        for i, (a, b) in enumerate(zip(ow, nw)):
            if a != b:
                return Difference(path, _short(a), _short(b), "the text differs")
        return Difference(path, _short(old), _short(new), "the text differs")
    for a, b in zip(on, nn):
        x, y = float(a), float(b)
        unit = max(_printed_unit(a), _printed_unit(b))
        if not (tol.holds(x, y) or abs(x - y) <= unit * (1 + 1e-9)):
            return Difference(path, a, b, f"a printed number differs beyond {tol.kind} tolerance "
                                          f"(rtol {tol.rtol:g}, atol {tol.atol:g}) and one printed unit ({unit:g})")
    return None


def _walk(old: Any, new: Any, path: str, env: tuple[re.Pattern, ...]) -> Iterator[Difference]:
    for p in env:
        if p.search(path):
            return
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new)):
            sub = f"{path}/{k}" if path else str(k)
            if k not in new:
                yield Difference(sub, _short(old[k]), "(missing)", "a member is missing")
            elif k not in old:
                yield Difference(sub, "(missing)", _short(new[k]), "a member is new")
            else:
                yield from _walk(old[k], new[k], sub, env)
        return
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            yield Difference(path, f"{len(old)} items", f"{len(new)} items", "a list has another length")
            return
        for i, (a, b) in enumerate(zip(old, new)):
            yield from _walk(a, b, f"{path}[{i}]", env)
        return
    if isinstance(old, bool) or isinstance(new, bool) or old is None or new is None:
        if old is not new and old != new or type(old) is not type(new):
            yield Difference(path, _short(old), _short(new), "a verdict, flag or null differs")
        return
    if isinstance(old, int) and isinstance(new, int):
        if old != new:
            yield Difference(path, _short(old), _short(new), "a count differs")
        return
    if isinstance(old, (int, float)) and isinstance(new, (int, float)):
        tol = tolerance_for(path)
        if not tol.holds(float(old), float(new)):
            yield Difference(path, _short(old), _short(new),
                             f"beyond the {tol.kind} tolerance (rtol {tol.rtol:g}, atol {tol.atol:g})")
        return
    if isinstance(old, str) and isinstance(new, str):
        d = compare_text(old, new, tolerance_for(path), path)
        if d is not None:
            yield d
        return
    if old != new:
        yield Difference(path, _short(old), _short(new), "the values differ")


def compare_documents(old: Any, new: Any, *, limit: int = 20,
                      environment_paths: tuple[str, ...] = ENVIRONMENT_PATHS) -> list[Difference]:
    """The first ``limit`` differences between two JSON documents beyond the tolerances."""
    out = []
    for d in _walk(old, new, "", tuple(_pattern(p) for p in environment_paths)):
        out.append(d)
        if len(out) >= limit:
            break
    return out


_SVG = re.compile(r"<svg\b.*?</svg>", re.S)


def strip_figures(html: str) -> str:
    """A rendered page without its inline figures (compared by their data in the results)."""
    return _SVG.sub("<svg/>", html)
