"""The schemas of the JSON documents the tool reads, and the one way to read them.

One schema per document kind (:data:`DOCUMENTS`): a baseline results document (the gate's
drift checks), a counterexample / falsification file (``falsify --out``, read by ``simulate
--replay`` and ``report --falsification``) and a sensitivity study (``sensitivity --out``).
The TOML inputs (configurations, policies) are declared by
:mod:`windrower_verify.config.domains` and read by :mod:`windrower_verify.config.loader`.

:func:`read_document` reads a file safely (a regular file of bounded size, never a FIFO; no
NaN / Infinity, no integer beyond Python's digit limit, no nesting beyond the parser's
recursion) and validates it against its kind's schema; the first wrong member is named
by its JSON path (e.g. ``loops.cylinder.branches.2.poles[1][0]``) in a
:class:`~windrower_verify.config.ConfigError` (exit code 2) with the file.  Numbers that
size a computation (a step time, a noise seed, a terrain scale) are bounded by the domains
of the configuration keys they come from, so a document cannot ask for an array larger
than a configuration could.

The schemas are written with the small node classes below rather than a validation
library: they need the project's domains (bounds, units, configuration keys), report the
JSON path the way the configuration errors name a key, and add no dependency.

The results schema follows :func:`windrower_verify.results.loop_result` and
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

__all__ = ["SCHEMA_VERSION", "DOCUMENTS", "validate_baseline", "load_baseline", "parse_baseline", "read_document",
           "parse_document", "validate_document"]

from .document import SCHEMA_VERSION  # noqa: E402  (the one definition, beside the records)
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


@dataclass(frozen=True)
class _Int:
    """An integer (not a boolean, not a real) in [lo, hi]; ``nullable`` admits null."""
    lo: int | None = None
    hi: int | None = None
    nullable: bool = False

    def check(self, v: Any, path: str, depth: int) -> None:
        if v is None and self.nullable:
            return
        what = "an integer" + (f" in [{self.lo}, {self.hi}]" if self.lo is not None and self.hi is not None
                               else f" >= {self.lo}" if self.lo is not None else "") + (" or null" if self.nullable else "")
        if isinstance(v, (bool, np_bool)) or not isinstance(v, numbers.Integral):
            raise _Wrong(path, what, v)
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise _Wrong(path, what, v)


@dataclass(frozen=True)
class _Real:
    """A finite number inside the domain of a configuration key (or of explicit bounds)."""
    key: str = ""
    lo: float | None = None
    hi: float | None = None

    def check(self, v: Any, path: str, depth: int) -> None:
        from .config import domains as D
        d = D.DOMAINS[self.key] if self.key else D.real("-", self.lo, self.hi)
        try:
            D.check_value(self.key or path, v, d)
        except ValueError:
            src = f" (the domain of {self.key})" if self.key else ""
            raise _Wrong(path, f"a number in {d.interval()}{src}", v) from None


@dataclass(frozen=True)
class _Nullable:
    inner: Any

    def check(self, v: Any, path: str, depth: int) -> None:
        if v is not None:
            self.inner.check(v, path, depth)


@dataclass(frozen=True)
class _Keyed:
    """An object whose member names are among ``names()`` (e.g. requirement ids) and whose
    every member has one schema; ``nonempty`` requires at least one member."""
    value: Any
    names: Any = None                 # callable -> collection of allowed names
    noun: str = "member"
    nonempty: bool = False

    def check(self, v: Any, path: str, depth: int) -> None:
        if not isinstance(v, Mapping):
            raise _Wrong(path or "<document>", "an object", v)
        if self.nonempty and not v:
            raise _Wrong(path, f"an object of at least one {self.noun}", v)
        allowed = set(self.names()) if self.names else None
        for k in v:
            if allowed is not None and k not in allowed:
                from .config import did_you_mean
                raise _Wrong(_join(path, str(k)), f"a known {self.noun}{did_you_mean(str(k), allowed)}", _NAME)
            self.value.check(v[k], _join(path, str(k)), depth)


class _ConfigValues:
    """``{dotted configuration key: value}``, each key known and each value in its domain."""

    def check(self, v: Any, path: str, depth: int) -> None:
        from .config import domains as D
        from .config.loader import _check_known
        from .config.shipped import shipped_flat
        if not isinstance(v, Mapping):
            raise _Wrong(path, "an object of configuration keys", v)
        flat = shipped_flat()
        for k, x in v.items():
            if k not in flat:
                raise _Wrong(_join(path, str(k)), "a configuration key", _NAME)
            try:
                _check_known(k, x, flat, source=path, line=None)
            except ConfigError as exc:
                d = D.DOMAINS.get(k)
                raise _Wrong(_join(path, k), f"a value of {k} ({d.describe() if d else 'its type'})"
                             if d else exc.reason, x) from None


class _Name:
    pass


_NAME = _Name()            # the member's name itself is wrong (not its value)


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
        raise ConfigError(_message("baseline", w, "the drift checks compare it"), file=src, key=what) from None
    return doc


def _message(noun: str, w: _Wrong, why: str = "") -> str:
    if w.value is _MISSING:
        return f"{noun} member '{w.path}' is missing (a required member" + (f": {why})" if why else ")")
    if w.value is _NAME:
        return f"{noun} member '{w.path}': its name is not {w.expected}"
    return f"{noun} member '{w.path}': expected {w.expected}, found {_found(w.value)}"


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


# --------------------------------------------------------------------------- falsification files

FALSIFY_SCHEMA = "windrower-verify/falsify/1"
#: The experiments of a counterexample and, for a step, the letter of its search-space bounds.
_STEP_LETTER = {"speed-step": "v", "cylinder-step": "y", "current-step": "i"}
_EXPERIMENTS = ("speed-step", "cylinder-step", "current-step", "field")


def _requirement_ids():
    from .falsify import requirements as R
    return [r.id for r in R.load_requirements()]


class _Scenario:
    """A point's scenario: its numbers bounded by the domains of the search space they were
    drawn from (``falsify.space.*``), so that a replay allocates what a search could."""

    def check(self, v: Any, path: str, depth: int) -> None:
        from .config import domains as D
        _Obj({"experiment": _Str(_EXPERIMENTS)}).check(v, path, depth)
        exp = v["experiment"]
        req: dict[str, Any] = {}
        if exp in _STEP_LETTER:
            p = _STEP_LETTER[exp]
            frm = D.DOMAINS[f"falsify.space.{p}_from.low"]
            size = D.DOMAINS[f"falsify.space.{p}_size.low"]
            req = {"from": _Real(f"falsify.space.{p}_from.low"),
                   "to": _Real(lo=frm.lo - size.hi, hi=frm.hi + size.hi),
                   "step_time": _Real(f"falsify.space.{p}_step_time.low")}
        else:
            req = {"terrain_scale": _Real("montecarlo.run.terrain_scale")}
        opt = {"speed_noise": _Real("falsify.space.speed_noise.low"),
               "position_noise": _Real("falsify.space.position_noise.low"),
               "noise_seed": _Int(0, int(D.DOMAINS["falsify.noise_seed"].hi))}
        _Obj(req, opt).check(v, path, depth)
        if any(v.get(n) for n in ("speed_noise", "position_noise")) and "noise_seed" not in v:
            raise _Wrong(_join(path, "noise_seed"), "present (a required member with sensor noise)", _MISSING)


_POINT = _Obj({"experiment": _Str(_EXPERIMENTS), "overrides": _ConfigValues(), "scenario": _Scenario(),
               "config_overrides": _ConfigValues(), "robustness": _NUM, "config_hash": _Str()},
              {"values": _Map(_NUM), "unit_point": _List(_NUM)})
_FIGURES = {"falsified": _Bool(), "min_robustness": _NUM, "simulations_to_violation": _Int(1, nullable=True)}
_REQUIREMENT = _Obj(
    {**_FIGURES, "counterexample": _Nullable(_POINT), "closest": _POINT,
     "random": _Obj(_FIGURES, {"simulations": _Int(0)}), "budget": _Int(1, 100_000), "seed": _Int(0)},
    {"simulations": _Int(0), "experiment": _Str(_EXPERIMENTS),
     "history": _Obj({"cma-es": _List(_NUM), "random": _List(_NUM)}),
     **{k: _Str() for k in ("method", "section", "sentence", "formula", "reading", "robustness_unit")},
     "space": _Map(_Obj({}))})
_FALSIFICATION = _Obj({"schema": _Str((FALSIFY_SCHEMA,)), "budget": _Int(1, 100_000), "seed": _Int(0),
                       "requirements": _Keyed(_REQUIREMENT, _requirement_ids, "requirement id", nonempty=True)})


def _falsification_consistent(doc: Mapping) -> None:
    """A falsification file that contradicts itself is refused (raises _Wrong)."""
    by_exp = None
    for rid, e in doc["requirements"].items():
        at = f"requirements.{rid}"
        for fig, where in ((e, at), (e["random"], f"{at}.random")):
            rob, f = fig["min_robustness"], fig["falsified"]
            negative = rob is None or rob < 0       # null: a diverged run, robustness -inf
            if f != negative:
                raise _Wrong(f"{where}.falsified", f"{str(negative).lower()} (min_robustness is {_found(rob)})", f)
            if f != (fig["simulations_to_violation"] is not None):
                raise _Wrong(f"{where}.simulations_to_violation", "a number exactly when falsified",
                             fig["simulations_to_violation"])
        if e["falsified"] != (e["counterexample"] is not None):
            raise _Wrong(f"{at}.counterexample", "an object exactly when falsified", e["counterexample"])
        if e["counterexample"] is not None and e["counterexample"]["robustness"] != e["min_robustness"]:
            raise _Wrong(f"{at}.counterexample.robustness", f"the min_robustness {_found(e['min_robustness'])}",
                         e["counterexample"]["robustness"])
        if e["closest"]["robustness"] != e["min_robustness"]:
            raise _Wrong(f"{at}.closest.robustness", f"the min_robustness {_found(e['min_robustness'])}",
                         e["closest"]["robustness"])
        if (e["simulations_to_violation"] or 0) > e["budget"]:
            raise _Wrong(f"{at}.simulations_to_violation", f"at most the budget {e['budget']}",
                         e["simulations_to_violation"])
        if by_exp is None:
            from .falsify import requirements as R
            by_exp = {r.id: r.experiment for r in R.load_requirements()}
        for k in ("counterexample", "closest"):
            pt = e[k]
            if pt is None:
                continue
            for where, exp in ((f"{at}.{k}.experiment", pt["experiment"]),
                               (f"{at}.{k}.scenario.experiment", pt["scenario"]["experiment"]),
                               (f"{at}.experiment", e.get("experiment", by_exp[rid]))):
                if exp != by_exp[rid]:
                    raise _Wrong(where, f"{by_exp[rid]!r} (the experiment of {rid})", exp)


# --------------------------------------------------------------------------- sensitivity studies

_FLIP = _Obj({"item": _Str(), "nominal": _Str(), "flipped": _Str()},
             {"end": _Str(), "margin": _NUM})
_SENSITIVITY = _Obj(
    {"schema": _Int(1, 1), "config_hash": _Str(), "evaluations": _Int(0), "items_decided": _Int(0),
     "items_flipped": _List(_Str()),
     "assumptions": _List(_Obj({"key": _Str(), "flips": _List(_FLIP)},
                               {"stated": _Str(), "tried": _List(_Obj({"end": _Str()})),
                                "limited": _List(_Obj({"end": _Str(), "reason": _Str()}))}))},
    {"skip_tables": _List(_Str()), "relative": _Real(lo=0.0, hi=1.0), "bisection_steps": _Int(0, 12),
     "windrower_verify": _Str()})


def _sensitivity_consistent(doc: Mapping) -> None:
    flipped = sorted({f["item"] for a in doc["assumptions"] for f in a["flips"]})
    if sorted(set(doc["items_flipped"])) != flipped:
        raise _Wrong("items_flipped", f"the items the assumptions' flips name ({len(flipped)})",
                     doc["items_flipped"])


# --------------------------------------------------------------------------- the registry

@dataclass(frozen=True)
class DocumentKind:
    """One kind of JSON document the tool reads: its schema, the checks between its members,
    and the options that name such a file (for messages and the fuzz harness)."""
    name: str
    noun: str
    schema: Any
    consistent: Any = None
    options: tuple[str, ...] = ()
    max_bytes: int = MAX_BASELINE_BYTES


DOCUMENTS: Mapping[str, DocumentKind] = {
    "results": DocumentKind("results", "baseline", _DOCUMENT, None, ("--baseline",)),
    "falsification": DocumentKind("falsification", "falsification file", _FALSIFICATION, _falsification_consistent,
                                  ("--replay", "--falsification")),
    "sensitivity": DocumentKind("sensitivity", "sensitivity study", _SENSITIVITY, _sensitivity_consistent,
                                ("--sensitivity",)),
}


def validate_document(doc: Any, kind: str, *, file: str | Path, what: str | None = None) -> dict:
    """``doc`` if it is a valid document of ``kind`` (:data:`DOCUMENTS`), else ConfigError
    naming ``file`` and the JSON path of the first wrong member (or the contradiction)."""
    k = DOCUMENTS[kind]
    if kind == "results":
        return validate_baseline(doc, file=file, what=what or "--baseline")
    try:
        k.schema.check(doc, "", 0)
        if k.consistent is not None:
            k.consistent(doc)
    except _Wrong as w:
        raise ConfigError(_message(k.noun, w), file=str(file), key=what) from None
    except RecursionError:
        raise ConfigError(f"not a {k.noun}: nested too deeply", file=str(file), key=what) from None
    return doc


def parse_document(text: str, kind: str, *, file: str | Path, what: str | None = None) -> dict:
    """Parse JSON text (no NaN / Infinity, no over-long integer, bounded nesting) and validate it."""
    k = DOCUMENTS[kind]
    src = str(file)
    if kind == "results":
        return parse_baseline(text, file=src, what=what or "--baseline")
    try:
        doc = json.loads(text, parse_constant=_no_constants)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{k.noun} is not JSON: {exc.msg} (column {exc.colno})", file=src, line=exc.lineno,
                          key=what) from None
    except RecursionError:
        raise ConfigError(f"{k.noun} is not JSON this tool reads: nested too deeply", file=src, key=what) from None
    except ValueError as exc:
        raise ConfigError(f"{k.noun} is not JSON this tool reads: {str(exc).split(';')[0]}", file=src,
                          key=what) from None
    return validate_document(doc, kind, file=src, what=what)


def read_document(path: str | Path, kind: str, *, what: str | None = None) -> dict:
    """Read, parse and validate a JSON document of ``kind``: the one reader of every JSON input."""
    k = DOCUMENTS[kind]
    text = read_input_text(path, what=k.noun.removesuffix(" file"), max_bytes=k.max_bytes, key=what)
    return parse_document(text, kind, file=str(path), what=what)
