"""The paper's requirements as Signal Temporal Logic, and their monitors (rtamt).

``spec/requirements.toml`` holds one table per requirement id: the paper's section and
sentence, the experiment it is monitored on, an rtamt STL formula over named signals of
the reference cascade and the constant its robustness is divided by (``scale``).  The
monitor is rtamt's discrete-time offline monitor (``StlDiscreteTimeSpecification``) with
quantitative (robustness) semantics; the robustness of the whole trace is the value at
time 0.

Normalisation: every atomic predicate of a formula compares quantities in one unit (km/h,
mm, A) against a tolerance in that unit; dividing by ``scale`` makes the robustness a
multiple of the requirement's own tolerance, so that -0.5 means "violated by half the
tolerance" for every requirement alike.

Numerical caveats: rtamt evaluates bounded future operators over the samples inside the
bounds; the experiments run past the last bound so that no window is cut by the end of
the trace.  A trace with a non-finite sample (a diverged run) gets robustness ``-inf``
without calling the monitor.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Mapping, Sequence

import numpy as np

from ..config import ConfigError, did_you_mean

__all__ = ["Requirement", "load_requirements", "select", "robustness", "REQUIREMENTS_FILE",
           "EXPERIMENTS", "formula_text", "violation", "unit_of", "SCALE_UNITS"]

REQUIREMENTS_FILE = "spec/requirements.toml"
EXPERIMENTS = ("speed-step", "cylinder-step", "current-step", "field")
_FIELDS = ("section", "sentence", "experiment", "formula", "scale", "reading")
_PLACEHOLDER = re.compile(r"\{(\w+)\}")


@dataclass(frozen=True)
class Requirement:
    """One requirement: where the paper states it and its STL formula."""

    id: str
    section: str
    sentence: str
    experiment: str
    formula: str          # with {window} placeholders (formula_text substitutes them)
    scale: str | float    # a constant signal's name or a number
    reading: str


def _key_line(text: str, table: str, key: str | None = None) -> int | None:
    lines = text.splitlines()
    start = None
    for n, line in enumerate(lines, start=1):
        if line.strip() == f"[{table}]":
            start = n
            if key is None:
                return n
        elif start is not None and key is not None and re.match(rf"\s*{re.escape(key)}\s*=", line):
            return n
        elif start is not None and line.strip().startswith("["):
            break
    return start


def parse_requirements(text: str, source: str = REQUIREMENTS_FILE) -> tuple[Requirement, ...]:
    """Requirements from TOML text; ConfigError (file, line, key) on a malformed entry."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise ConfigError(f"malformed TOML: {exc}", file=source, line=int(m.group(1)) if m else None) from None
    out = []
    for rid, entry in doc.items():
        if not isinstance(entry, Mapping):
            raise ConfigError("expected a table per requirement id", file=source, line=_key_line(text, rid), key=rid)
        for f in _FIELDS:
            if f not in entry:
                raise ConfigError(f"missing '{f}'", file=source, line=_key_line(text, rid), key=f"{rid}.{f}")
        extra = set(entry) - set(_FIELDS)
        if extra:
            k = sorted(extra)[0]
            raise ConfigError("unknown field" + did_you_mean(k, _FIELDS), file=source,
                              line=_key_line(text, rid, k), key=f"{rid}.{k}")
        if entry["experiment"] not in EXPERIMENTS:
            raise ConfigError(f"unknown experiment {entry['experiment']!r}" + did_you_mean(entry["experiment"], EXPERIMENTS)
                              + f"; expected one of {', '.join(EXPERIMENTS)}", file=source,
                              line=_key_line(text, rid, "experiment"), key=f"{rid}.experiment")
        scale = entry["scale"]
        if isinstance(scale, bool) or not isinstance(scale, (str, int, float)) or \
                (not isinstance(scale, str) and not (math.isfinite(scale) and scale > 0)):
            raise ConfigError(f"expected a signal name or a number > 0, found {scale!r}", file=source,
                              line=_key_line(text, rid, "scale"), key=f"{rid}.scale")
        for f in ("section", "sentence", "formula", "reading"):
            if not isinstance(entry[f], str) or not entry[f].strip():
                raise ConfigError("expected a non-empty string", file=source, line=_key_line(text, rid, f),
                                  key=f"{rid}.{f}")
        out.append(Requirement(rid, entry["section"], entry["sentence"], entry["experiment"], entry["formula"],
                               scale if isinstance(scale, str) else float(scale), entry["reading"]))
    if not out:
        raise ConfigError("no requirements", file=source)
    return tuple(out)


@lru_cache(maxsize=1)
def load_requirements() -> tuple[Requirement, ...]:
    """The shipped requirements, in file order."""
    text = resources.files("windrower_verify").joinpath(REQUIREMENTS_FILE).read_text(encoding="utf-8")
    return parse_requirements(text)


def select(ids: Sequence[str] = (), all_: bool = False,
           reqs: Sequence[Requirement] | None = None) -> tuple[Requirement, ...]:
    """The requirements named by ``ids`` (or all); ConfigError with a did-you-mean otherwise."""
    reqs = tuple(load_requirements() if reqs is None else reqs)
    by_id = {r.id: r for r in reqs}
    if all_ and ids:
        raise ConfigError("give requirement ids or --all, not both", file="falsify")
    if all_:
        return reqs
    if not ids:
        raise ConfigError("name requirements or give --all (windrower-verify falsify --list names them)",
                          file="falsify")
    out = []
    for i in ids:
        if i not in by_id:
            raise ConfigError(f"unknown requirement {i!r}" + did_you_mean(i, by_id)
                              + f"; known: {', '.join(by_id)}", file="falsify", key=i)
        if by_id[i] not in out:
            out.append(by_id[i])
    return tuple(out)


def formula_text(req: Requirement, windows: Mapping[str, float]) -> str:
    """The formula with its {window} placeholders replaced by numbers (s)."""
    def sub(m):
        name = m.group(1)
        if name not in windows:
            raise ConfigError(f"unknown window {{{name}}} in the formula" + did_you_mean(name, windows)
                              + f"; the {req.experiment} experiment defines {', '.join(sorted(windows))}",
                              file=REQUIREMENTS_FILE, key=f"{req.id}.formula")
        return repr(float(windows[name]))
    return _PLACEHOLDER.sub(sub, req.formula)


_IDENT = re.compile(r"[A-Za-z_]\w*")
_KEYWORDS = {"always", "eventually", "and", "or", "not", "implies", "abs", "prev", "next", "until",
             "since", "once", "historically", "iff", "xor", "true", "false"}


@lru_cache(maxsize=64)
def _monitor(text: str, period: float, names: tuple[str, ...]):
    import rtamt
    spec = rtamt.StlDiscreteTimeSpecification()
    used = sorted(set(_IDENT.findall(re.sub(r"\[[^\]]*\]", "", text))) - _KEYWORDS)
    for n in used:
        if n not in names:
            raise ConfigError(f"the formula uses {n!r}, not a signal of this experiment" + did_you_mean(n, names)
                              + f"; signals: {', '.join(names)}", file=REQUIREMENTS_FILE)
        spec.declare_var(n, "float")
    spec.spec = text
    spec.set_sampling_period(period, "s", 0.1)
    try:
        spec.parse()
    except Exception as exc:  # rtamt raises its own parse errors
        raise ConfigError(f"the formula does not parse ({type(exc).__name__}: {exc}): {text}",
                          file=REQUIREMENTS_FILE) from None
    return spec, tuple(used)


def robustness(req: Requirement, trace: Mapping[str, np.ndarray], period: float,
               windows: Mapping[str, float]) -> float:
    """Normalised robustness of ``req`` on one trace (time 0 = its first sample).

    ``trace`` maps signal names (and the constant signals) to equal-length arrays sampled
    every ``period`` s.  Returns rtamt's robustness at time 0 divided by the scale: > 0
    met, < 0 violated; ``-inf`` for a non-finite trace.
    """
    text = formula_text(req, windows)
    names = tuple(sorted(trace))
    spec, used = _monitor(text, float(period), names)
    cols = {n: np.asarray(trace[n], dtype=float) for n in used}
    if not all(np.all(np.isfinite(c)) for c in cols.values()):
        return -math.inf
    if isinstance(req.scale, str) and req.scale not in trace:
        raise ConfigError(f"the scale {req.scale!r} is not a signal of this experiment" + did_you_mean(req.scale, names),
                          file=REQUIREMENTS_FILE, key=f"{req.id}.scale")
    scale = float(trace[req.scale][0]) if isinstance(req.scale, str) else float(req.scale)
    if not scale > 0:
        raise ConfigError(f"the robustness scale {req.scale!r} is {scale!r}, expected > 0",
                          file=REQUIREMENTS_FILE, key=f"{req.id}.scale")
    m = len(next(iter(cols.values())))
    data = {"time": [round(k * period, 9) for k in range(m)]}
    data.update({n: c.tolist() for n, c in cols.items()})
    try:
        out = spec.evaluate(data)
    except Exception as exc:  # rtamt's own exceptions (e.g. a bound off the sample grid)
        raise ConfigError(f"the monitor failed ({type(exc).__name__}: {exc}) on {text}",
                          file=REQUIREMENTS_FILE, key=f"{req.id}.formula") from None
    return float(out[0][1]) / scale


#: The unit of each robustness scale (the requirement's tolerance), so that a violation
#: reads in the requirement's own unit.
SCALE_UNITS = {"overshoot_allowed": "km/h", "ss_allowed": "km/h", "field_band": "km/h", "track_band": "mm",
               "res": "mm", "i_on": "A", "cur_band": "A"}
_ALWAYS = re.compile(r"^\s*always\s*\[\s*([0-9.eE+-]+)\s*:\s*([0-9.eE+-]+)\s*\]\s*\((.*)\)\s*$", re.S)


def unit_of(req: Requirement) -> str:
    """The unit of a requirement's tolerance (its robustness scale)."""
    return SCALE_UNITS.get(req.scale, "") if isinstance(req.scale, str) else ""


def violation(req: Requirement, trace: Mapping[str, np.ndarray], period: float,
              windows: Mapping[str, float]) -> dict:
    """How much and when a trace violates ``req``: ``{"robustness", "amount", "unit", "time_s"}``.

    ``amount`` is the violation in the requirement's unit (minus the robustness times its
    scale: 0.2 km/h means "by 0.2 km/h"; negative when met, None for a diverged trace).
    ``time_s`` (from the start of the monitored trace) is where the body of a formula
    ``always[a:b] (body)`` has its least robustness inside [a, b]; None for other formulas
    (the time is not located) or a diverged trace.
    """
    rob = robustness(req, trace, period, windows)
    scale = float(trace[req.scale][0]) if isinstance(req.scale, str) else float(req.scale)
    out = {"robustness": rob if math.isfinite(rob) else None, "unit": unit_of(req),
           "amount": (-rob * scale) if math.isfinite(rob) else None, "time_s": None}
    m = _ALWAYS.match(formula_text(req, windows))
    if m is None or not math.isfinite(rob):
        return out
    a, b, body = float(m.group(1)), float(m.group(2)), m.group(3)
    names = tuple(sorted(trace))
    try:
        spec, used = _monitor(body, float(period), names)
    except ConfigError:  # not a formula of its own (e.g. "always[..] (x) and always[..] (y)")
        return out
    cols = {n: np.asarray(trace[n], dtype=float) for n in used}
    k = len(next(iter(cols.values())))
    data = {"time": [round(i * period, 9) for i in range(k)]}
    data.update({n: c.tolist() for n, c in cols.items()})
    try:
        sig = spec.evaluate(data)
    except Exception:  # rtamt's own exceptions: leave the time unlocated
        return out
    inside = [(float(v), float(t)) for t, v in sig if a - 1e-9 <= float(t) <= b + 1e-9]
    if inside:
        out["time_s"] = min(inside)[1]
    return out
