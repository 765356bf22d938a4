"""The schema of a baseline results document, as the gate's drift checks read it.

:func:`validate_baseline` checks a parsed document and raises
:class:`~windrower_verify.config.ConfigError` (exit code 2) naming the first wrong member
by its JSON path (e.g. ``loops.cylinder.branches.2.poles[1][0]``); :func:`load_baseline`
reads a file safely (a regular file of bounded size, no NaN / Infinity, no integer
beyond Python's digit limit, no nesting beyond the parser's recursion) and validates it.

The schema follows :func:`windrower_verify.results.loop_result` and
:func:`windrower_verify.results.build_results`.  It is strict about the members the drift
checks compare (each loop's gain interval, poles, spectral radius, damping, natural
frequency, settling times, step and margin figures, stability; the LMI status; the claim
ids and verdicts) and requires the loops of the contract, so that a baseline of the
wrong shape cannot silently switch drift checking off.  Extra members are accepted
(later versions may add them).
"""

from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .config.domains import MAX_BASELINE_BYTES, np_bool
from .config.errors import ConfigError, read_input_text

__all__ = ["SCHEMA_VERSION", "validate_baseline", "load_baseline", "parse_baseline"]

SCHEMA_VERSION = 1
#: Deepest nesting of loop objects (a loop's regions / variants / with_delay).
MAX_LOOP_DEPTH = 6

_NOT_RESULTS = ("not a results document (expected a JSON object with 'schema_version' and 'loops', "
                "as written by 'windrower-verify analyze --json' or 'report')")


class _Wrong(Exception):
    def __init__(self, path: str, expected: str, value: Any):
        super().__init__(path)
        self.path, self.expected, self.value = path, expected, value


def _found(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        text = repr(v) if not isinstance(v, int) or abs(v) < 10 ** 30 else "an integer of more than 30 digits"
        return text
    if isinstance(v, str):
        return f"the string {v[:30]!r}" + ("..." if len(v) > 30 else "")
    if isinstance(v, list):
        return f"a list of {len(v)} elements"
    if isinstance(v, dict):
        return "an object"
    return type(v).__name__


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


# --------------------------------------------------------------------------- schema nodes

@dataclass(frozen=True)
class _Num:
    nullable: bool = True
    positive: bool = False

    def check(self, v: Any, path: str, depth: int) -> None:
        if v is None and self.nullable:
            return
        what = ("a number > 0" if self.positive else "a number") + (" or null" if self.nullable else "")
        if isinstance(v, (bool, np_bool)) or not isinstance(v, numbers.Real):
            raise _Wrong(path, what, v)
        try:
            x = float(v)
        except OverflowError:
            raise _Wrong(path, what + " (within the range of a double)", v) from None
        if not math.isfinite(x) or (self.positive and not x > 0):
            raise _Wrong(path, what, v)


@dataclass(frozen=True)
class _Bool:
    def check(self, v: Any, path: str, depth: int) -> None:
        if not isinstance(v, (bool, np_bool)):
            raise _Wrong(path, "true or false", v)


@dataclass(frozen=True)
class _Str:
    choices: tuple[str, ...] = ()

    def check(self, v: Any, path: str, depth: int) -> None:
        if not isinstance(v, str):
            raise _Wrong(path, "a string", v)
        if self.choices and v not in self.choices:
            raise _Wrong(path, "one of " + ", ".join(repr(c) for c in self.choices), v)


@dataclass(frozen=True)
class _List:
    item: Any
    length: int | None = None

    def check(self, v: Any, path: str, depth: int) -> None:
        if not isinstance(v, (list, tuple)):
            raise _Wrong(path, "a list" + (f" of {self.length} elements" if self.length else ""), v)
        if self.length is not None and len(v) != self.length:
            raise _Wrong(path, f"a list of {self.length} elements", v)
        for i, x in enumerate(v):
            self.item.check(x, f"{path}[{i}]", depth)


@dataclass(frozen=True)
class _Obj:
    required: Mapping[str, Any]
    optional: Mapping[str, Any] = None  # type: ignore[assignment]

    def check(self, v: Any, path: str, depth: int) -> None:
        if not isinstance(v, Mapping):
            raise _Wrong(path or "<document>", "an object", v)
        for k, schema in self.required.items():
            if k not in v:
                raise _Wrong(_join(path, k), "present (a required member)", _MISSING)
            schema.check(v[k], _join(path, k), depth)
        for k, schema in (self.optional or {}).items():
            if k in v:
                schema.check(v[k], _join(path, k), depth)


@dataclass(frozen=True)
class _Map:
    """An object whose every member has one schema (e.g. a loop's regions)."""
    value: Any

    def check(self, v: Any, path: str, depth: int) -> None:
        if not isinstance(v, Mapping):
            raise _Wrong(path, "an object", v)
        for k in v:
            self.value.check(v[k], _join(path, k), depth)


class _Missing:
    pass


_MISSING = _Missing()


class _Loop:
    """A loop object (recursive through regions, variants and with_delay)."""

    def __init__(self, extra_required: Mapping[str, Any] | None = None):
        self.extra_required = dict(extra_required or {})

    def check(self, v: Any, path: str, depth: int) -> None:
        if depth > MAX_LOOP_DEPTH:
            raise _Wrong(path, f"loop objects nested at most {MAX_LOOP_DEPTH} deep", v)
        required = {**_LOOP_MEMBERS, **self.extra_required}
        _Obj(required, {"regions": _Map(_LOOP), "variants": _Map(_LOOP), "with_delay": _LOOP}).check(
            v, path, depth + 1)


_NUM = _Num()
_LOOP_MEMBERS: dict[str, Any] = {
    "gain": _Num(nullable=False),
    "dt": _Num(nullable=False, positive=True),
    "gain_interval": _List(_NUM, length=2),
    "poles": _List(_List(_NUM, length=2)),
    "spectral_radius": _NUM,
    "damping_ratio": _NUM,
    "natural_frequency": _NUM,
    "settling_time_5pct": _NUM,
    "step": _Obj({"settling_time_5pct": _NUM, "overshoot": _NUM, "steady_state_error": _NUM}),
    "margins": _Obj({k: _NUM for k in ("gain_margin", "gain_margin_db", "phase_margin_deg", "wgc", "wpc")}),
    "stable": _Bool(),
}
_LOOP = _Loop()

_DOCUMENT = _Obj(
    {
        "loops": _Obj({
            "current": _LOOP,
            "cylinder": _Obj({"branches": _Obj({str(n): _Loop({"regions": _Map(_LOOP)}) for n in range(1, 5)})}),
            "velocity": _Loop({"with_delay": _LOOP}),
        }),
        "lmi": _Obj({"status": _Str(("feasible", "infeasible", "inconclusive"))}),
        "claims": _List(_Obj({"id": _Str(), "verdict": _Str()})),
    },
    {"config_hash": _Str(), "scope": _Str()},
)


# --------------------------------------------------------------------------- public

def validate_baseline(doc: Any, *, file: str | Path, what: str = "--baseline") -> dict:
    """``doc`` if it is a results document the drift checks can read, else ConfigError.

    Works on a parsed file and on an in-memory document (tuples, numpy numbers and
    other mappings are accepted where JSON has lists, numbers and objects).

    Parameters
    ----------
    doc : object
        The parsed JSON document.
    file : str or Path
        The file it came from (named in the error).
    what : str
        The option that named the file (the error's key).

    Raises
    ------
    ConfigError
        Not an object with ``schema_version`` and ``loops``; a ``schema_version`` other
        than 1; or the first member (by JSON path, in schema order) that is missing or
        of the wrong type.
    """
    src = str(file)
    if not isinstance(doc, Mapping) or "schema_version" not in doc or not isinstance(doc.get("loops"), Mapping):
        raise ConfigError(_NOT_RESULTS, file=src, key=what)
    sv = doc["schema_version"]
    if isinstance(sv, (bool, np_bool)) or not isinstance(sv, numbers.Integral) or sv != SCHEMA_VERSION:
        raise ConfigError(f"baseline has schema_version {_found(sv)}, this gate reads {SCHEMA_VERSION}",
                          file=src, key=what)
    try:
        _DOCUMENT.check(doc, "", 0)
    except _Wrong as w:
        if w.value is _MISSING:
            msg = f"baseline member '{w.path}' is missing (a required member: the drift checks compare it)"
        else:
            msg = f"baseline member '{w.path}': expected {w.expected}, found {_found(w.value)}"
        raise ConfigError(msg, file=src, key=what) from None
    return doc


def _no_constants(name: str) -> Any:
    raise ValueError(f"the constant {name} is not JSON (results documents write null for a non-finite number)")


def parse_baseline(text: str, *, file: str | Path, what: str = "--baseline") -> dict:
    """Parse and validate a baseline's JSON text (see :func:`validate_baseline`)."""
    src = str(file)
    try:
        doc = json.loads(text, parse_constant=_no_constants)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"baseline is not JSON: {exc.msg} (column {exc.colno})", file=src, line=exc.lineno,
                          key=what) from None
    except RecursionError:
        raise ConfigError("baseline is not a results document: arrays or objects nested too deeply",
                          file=src, key=what) from None
    except ValueError as exc:  # a NaN / Infinity constant, or an integer beyond the digit limit
        reason = str(exc).split(";")[0]
        raise ConfigError(f"baseline is not a results document: {reason}", file=src, key=what) from None
    try:
        return validate_baseline(doc, file=src, what=what)
    except RecursionError:
        raise ConfigError("baseline is not a results document: nested too deeply", file=src, key=what) from None


def load_baseline(path: str | Path, *, what: str = "--baseline") -> dict:
    """Read, parse and validate a baseline file; ConfigError (exit 2) naming the file otherwise.

    The file must be a regular file (a FIFO or device is refused without blocking) of at
    most :data:`~windrower_verify.config.domains.MAX_BASELINE_BYTES` bytes.
    """
    text = read_input_text(path, what="baseline", max_bytes=MAX_BASELINE_BYTES, key=what)
    return parse_baseline(text, file=str(path), what=what)
