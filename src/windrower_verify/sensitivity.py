"""Assumption sensitivity: which claim verdicts and gate checks flip when an assumption moves.

Each key of the ``[assumptions]`` tables (a value the paper does not print) is moved, one
at a time, to the two ends of its stated range (``spec/sensitivity.toml``).  At each end
the claims ledger and the gate checks are decided on the full analyses
(:func:`windrower_verify.results.build_results` with ``scope="verdicts"``) and compared
with the nominal configuration's.  Where an item flips, the value at which it flips is
bracketed by bisection between the nominal value and that end; the flip margin is the
distance from the nominal value to the first value found to flip, relative to the
nominal value.

Bisection assumes that an item flips once between the nominal value and the end; an
item that flips back inside the bracket is not seen (the ends and the bisection points
are the only configurations decided, and the output lists how many there were).

The evaluations are independent and run on Dask with ``scheduler`` (``"local"`` or an
address), in rounds: the ends first, then one bisection step of every open bracket per
round.  The result is the same in either case.
"""

from __future__ import annotations

import contextlib
import functools
import time
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .config import ConfigError, Params, load_config

SPEC_FILE = Path(__file__).resolve().parent / "spec" / "sensitivity.toml"
SCHEMA = 1

__all__ = ["Perturbation", "Flip", "KeyResult", "SensitivityResult", "load_spec", "perturbations",
           "items_of", "decide_items", "run_sensitivity", "cmd_sensitivity", "load_sensitivity", "attach"]


# --------------------------------------------------------------------------- the stated ranges

@dataclass(frozen=True)
class SensitivitySpec:
    relative: float
    bisection_steps: int
    skip_tables: tuple[str, ...]
    values: Mapping[str, tuple]
    relative_of: Mapping[str, float]


def load_spec(path: str | Path = SPEC_FILE) -> SensitivitySpec:
    """The perturbation ranges (``spec/sensitivity.toml``), validated."""
    where = str(path)
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the sensitivity ranges ({exc})", file=where) from None
    known = {"relative", "bisection_steps", "skip_tables", "values", "relative_of"}
    for k in doc:
        if k not in known:
            raise ConfigError(f"unknown entry; expected one of {sorted(known)}", file=where, key=k)
    rel = doc.get("relative", 0.2)
    if not isinstance(rel, float) or not 0 < rel < 1:
        raise ConfigError(f"expected a real in (0, 1), found {rel!r}", file=where, key="relative")
    steps = doc.get("bisection_steps", 5)
    if not isinstance(steps, int) or isinstance(steps, bool) or not 0 <= steps <= 12:
        raise ConfigError(f"expected an integer in [0, 12], found {steps!r}", file=where, key="bisection_steps")
    skip = doc.get("skip_tables", [])
    if not isinstance(skip, list) or not all(isinstance(s, str) for s in skip):
        raise ConfigError("expected a list of table names", file=where, key="skip_tables")
    values = doc.get("values", {})
    for k, v in values.items():
        if not isinstance(v, list) or not v:
            raise ConfigError("expected a non-empty list of values", file=where, key=f"values.{k}")
    rel_of = doc.get("relative_of", {})
    for k, v in rel_of.items():
        if not isinstance(v, float) or not 0 < v < 1:
            raise ConfigError(f"expected a real in (0, 1), found {v!r}", file=where, key=f"relative_of.{k}")
    return SensitivitySpec(rel, steps, tuple(skip), {k: tuple(v) for k, v in values.items()}, dict(rel_of))


@dataclass(frozen=True)
class Perturbation:
    """How one assumption is moved: ``kind`` "relative" (bisected ends ``low``/``high``) or
    "values" (each of ``values``, a boolean's other value, a choice's other options)."""

    key: str
    nominal: Any
    kind: str
    stated: str
    low: Any = None
    high: Any = None
    values: tuple = ()

    def ends(self) -> list[tuple[str, Any]]:
        if self.kind == "relative":
            return [("low", self.low), ("high", self.high)]
        return [(f"value {i + 1}", v) for i, v in enumerate(self.values)]


def _scaled(v: Any, f: float) -> Any:
    if isinstance(v, bool):
        return v
    if isinstance(v, int):
        return int(round(v * f))
    if isinstance(v, float):
        return v * f
    if isinstance(v, list):
        return [_scaled(x, f) for x in v]
    return v


def perturbations(params: Params, assumption_keys: Sequence[str], spec: SensitivitySpec) -> list[Perturbation]:
    """One :class:`Perturbation` per assumption key not in a skipped table, in key order."""
    from .config.domains import BOOLEAN, CHOICE, DOMAINS
    out = []
    for key in sorted(assumption_keys):
        if key.split(".", 1)[0] in spec.skip_tables:
            continue
        v = params.get_path(key)
        if isinstance(v, tuple):
            v = list(v)
        dom = DOMAINS.get(key)
        if key in spec.values:
            vals = tuple(x for x in spec.values[key] if x != v)
            out.append(Perturbation(key, v, "values", "the values " + ", ".join(map(_text, vals)), values=vals))
        elif isinstance(v, bool) or (dom is not None and dom.kind == BOOLEAN):
            out.append(Perturbation(key, v, "values", "the other value", values=(not v,)))
        elif dom is not None and dom.kind == CHOICE:
            others = tuple(o for o in dom.choices if o != v)
            out.append(Perturbation(key, v, "values", "each other option", values=others))
        elif isinstance(v, (int, float, list)):
            r = spec.relative_of.get(key, spec.relative)
            lo, hi = _scaled(v, 1 - r), _scaled(v, 1 + r)
            if not isinstance(v, list) and _first(v) is not None and _first(v) < 0:
                lo, hi = hi, lo
            out.append(Perturbation(key, v, "relative", f"±{100 * r:g} %", low=lo, high=hi))
    return out


def _first(v: Any) -> float | None:
    if isinstance(v, list):
        return next((float(x) for x in v if isinstance(x, (int, float)) and x != 0), None)
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v)
    return None


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_text(x) for x in v) + "]"
    return str(v)


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _between(nominal: Any, end: Any, t: float) -> Any:
    """The value a fraction ``t`` of the way from ``nominal`` to ``end``."""
    if isinstance(nominal, list):
        return [_between(a, b, t) for a, b in zip(nominal, end)]
    if isinstance(nominal, int) and not isinstance(nominal, bool):
        return int(round(nominal + t * (end - nominal)))
    return nominal + t * (end - nominal)


# --------------------------------------------------------------------------- deciding

def items_of(results: Mapping) -> dict[str, str]:
    """``{"claim ID": verdict, "check ID": status}`` of a results document with its checks."""
    items = {f"claim {c['id']}": str(c.get("verdict")) for c in results.get("claims") or [] if isinstance(c, Mapping)}
    items.update({f"check {c['id']}": str(c.get("status")) for c in results.get("checks") or []
                  if isinstance(c, Mapping)})
    return items


def decide_items(params: Params, cache_dir: str | None = None) -> dict[str, str]:
    """The claim verdicts and gate check statuses of one configuration (every analysis
    the claims and the gate read; no Monte-Carlo campaign, no figure data); with
    ``cache_dir``, the analysis steps whose keys the perturbation did not reach are read
    from the step cache (:mod:`windrower_verify.cache`)."""
    from .cache import StepCache
    from .gate import run_gate
    from .results import build_results
    doc = build_results(params, scope="verdicts", cache=StepCache(cache_dir) if cache_dir else None)
    return items_of(run_gate(params, results=doc).results_with_checks())


def _evaluate(config_path: str | None, base: tuple, override: str | None, cache_dir: str | None = None) -> dict:
    """One configuration's items, or ``{"__error__": message}`` when it is not valid."""
    try:
        params = load_config(config_path, tuple(base) + ((override,) if override else ()))
    except ConfigError as exc:
        return {"__error__": str(exc)}
    return decide_items(params, cache_dir)


def _valid(config_path: str | None, base: tuple, override: str) -> str | None:
    try:
        load_config(config_path, tuple(base) + (override,))
    except ConfigError as exc:
        return str(exc)
    return None


# --------------------------------------------------------------------------- results

@dataclass(frozen=True)
class Flip:
    item: str
    nominal: str
    flipped: str
    end: str
    at: Any                     # the first value found to flip (nearest the nominal value)
    holds_to: Any               # the last value found not to flip (the nominal value at worst)
    margin: float | None        # (at - nominal) / |nominal| (relative ranges only)

    def to_dict(self) -> dict:
        return {"item": self.item, "nominal": self.nominal, "flipped": self.flipped, "end": self.end,
                "at": self.at, "holds_to": self.holds_to, "margin": self.margin}


@dataclass(frozen=True)
class KeyResult:
    key: str
    nominal: Any
    stated: str
    tried: tuple                # ((end, value), ...) actually decided at the ends
    limited: tuple = ()         # ((end, rule message), ...) where a stated end broke a rule
    flips: tuple = ()

    def to_dict(self) -> dict:
        return {"key": self.key, "nominal": self.nominal, "stated": self.stated,
                "tried": [{"end": e, "value": v} for e, v in self.tried],
                "limited": [{"end": e, "reason": r} for e, r in self.limited],
                "flips": [f.to_dict() for f in self.flips]}


@dataclass(frozen=True)
class SensitivityResult:
    config_hash: str            # study_hash: the configuration without the skipped tables
    version: str
    relative: float
    bisection_steps: int
    skip_tables: tuple
    evaluations: int
    items: int
    keys: tuple = field(default_factory=tuple)

    def to_dict(self) -> dict:
        flipped = sorted({f.item for k in self.keys for f in k.flips})
        return {"schema": SCHEMA, "config_hash": self.config_hash, "windrower_verify": self.version,
                "relative": self.relative, "bisection_steps": self.bisection_steps,
                "skip_tables": list(self.skip_tables), "evaluations": self.evaluations,
                "items_decided": self.items, "items_flipped": flipped,
                "assumptions": [k.to_dict() for k in self.keys]}


# --------------------------------------------------------------------------- the search

class _Runner:
    """Evaluates batches of overrides, locally or on one Dask client kept for every round
    (:func:`windrower_verify.scaleout.dask_client`); counts the evaluations."""

    def __init__(self, config_path: str | None, base: tuple, client=None, evaluate: Callable | None = None,
                 cache_dir: str | None = None, progress: Callable[[str], None] | None = None):
        self.config_path, self.base, self.n = config_path, tuple(base), 0
        self.evaluate = evaluate or functools.partial(_evaluate, cache_dir=cache_dir)
        self.client = client
        self.say = progress or (lambda _m: None)

    def run(self, overrides: list[str | None]) -> list[dict]:
        self.n += len(overrides)
        if self.client is None:
            out, t0 = [], time.process_time()
            for i, o in enumerate(overrides):
                out.append(self.evaluate(self.config_path, self.base, o))
                spent = time.process_time() - t0
                left = spent / (i + 1) * (len(overrides) - i - 1)
                self.say(f"configuration {i + 1}/{len(overrides)} of this round ({o or 'nominal'}): "
                         f"{spent:.0f} CPU-s so far, about {left:.0f} CPU-s left in the round")
            return out
        from .scaleout import run_chunks
        return run_chunks(self.client, self.evaluate, [(self.config_path, self.base, o) for o in overrides])


def _valid_end(config_path, base, p: Perturbation, end: Any) -> tuple[Any, str | None]:
    """``end``, or the value nearest it (bisected towards nominal) that breaks no rule,
    with the first rule message when the stated end was refused."""
    msg = _valid(config_path, base, f"{p.key}={_toml(end)}")
    if msg is None:
        return end, None
    ok, bad = 0.0, 1.0
    for _ in range(10):
        t = (ok + bad) / 2
        if _valid(config_path, base, f"{p.key}={_toml(_between(p.nominal, end, t))}") is None:
            ok = t
        else:
            bad = t
    return (_between(p.nominal, end, ok) if ok > 0 else None), msg


def run_sensitivity(params_path: str | None = None, overrides: Sequence[str] = (), *, keys: Sequence[str] | None = None,
                    spec: SensitivitySpec | None = None, scheduler=None,
                    progress: Callable[[str], None] | None = None, nominal: Mapping[str, str] | None = None,
                    evaluate: Callable | None = None, cache_dir: str | None = None) -> SensitivityResult:
    """Perturb each assumption (or only ``keys``) of the configuration ``params_path`` +
    ``overrides`` and bracket where each claim verdict or gate check flips.

    ``nominal`` gives the configuration's own items when they are known already
    (:func:`items_of` of its results document); ``evaluate(config_path, overrides,
    override)`` replaces the evaluation of one configuration (tests); ``cache_dir`` keeps the
    analysis steps a perturbation does not reach (:mod:`windrower_verify.cache`), so each
    configuration recomputes only what its key changes."""
    from .version import __version__
    from .config import assumptions, config_hash
    say = progress or (lambda _m: None)
    spec = spec or load_spec()
    base = tuple(overrides)
    params = load_config(params_path, base)
    chosen = sorted(assumptions()) if keys is None else list(keys)
    unknown = [k for k in chosen if k not in assumptions()]
    if unknown:
        raise ConfigError(f"not an assumption (a key of the [assumptions] tables): {unknown[0]!r}", file="--key")
    perts = perturbations(params, chosen, spec)
    with contextlib.ExitStack() as stack:
        client = None
        if scheduler is not None:
            from .scaleout import dask_client
            client = stack.enter_context(dask_client(scheduler))
        runner = _Runner(params_path, base, client, evaluate, cache_dir, say)
        say(f"nominal configuration and {sum(len(p.ends()) for p in perts)} perturbed ends of {len(perts)} assumptions")
        plan: list[tuple[Perturbation, str, Any, str | None]] = []
        for p in perts:
            for end, value in p.ends():
                if p.kind == "relative":
                    v, why = _valid_end(params_path, base, p, value)
                else:  # a stated value is tried as it is, or not at all
                    why = _valid(params_path, base, f"{p.key}={_toml(value)}")
                    v = value if why is None else None
                plan.append((p, end, v, why))
        batch = ([] if nominal is not None else [None]) + [f"{p.key}={_toml(v)}" for p, _, v, _ in plan if v is not None]
        outs = runner.run(batch)
        if nominal is None:
            nominal, outs = outs[0], outs[1:]
        nominal, outs = dict(nominal), iter(outs)
        if "__error__" in nominal:
            raise ConfigError(nominal["__error__"])
        at_end = [(p, end, v, why, next(outs) if v is not None else None) for p, end, v, why in plan]
        # brackets: (perturbation, end, item, t_ok, t_bad, flipped-to) bisected together per side
        sides = []
        for p, end, v, why, items in at_end:
            if items is None or "__error__" in items:
                continue
            changed = sorted(k for k in set(nominal) | set(items) if nominal.get(k) != items.get(k))
            if changed:
                sides.append({"p": p, "end": end, "value": v, "points": {0.0: nominal, 1.0: items},
                              "changed": changed})
        for step in range(spec.bisection_steps if spec.bisection_steps else 0):
            todo = []
            for s in sides:
                if s["p"].kind != "relative":
                    continue
                for t in _open_midpoints(s):
                    todo.append((s, t))
            if not todo:
                break
            say(f"bisection step {step + 1} of {spec.bisection_steps}: {len(todo)} configurations")
            res = runner.run([f"{s['p'].key}={_toml(_between(s['p'].nominal, s['value'], t))}" for s, t in todo])
            for (s, t), items in zip(todo, res):
                s["points"][t] = items
        results = []
        for p in perts:
            mine = [(end, v, why) for q, end, v, why, _ in at_end if q is p]
            flips = []
            for s in (s for s in sides if s["p"] is p):
                for item in s["changed"]:
                    t_ok, t_bad, to = _bracket(s, item, nominal[item] if item in nominal else "absent")
                    at = _between(p.nominal, s["value"], t_bad) if p.kind == "relative" else s["value"]
                    ok = _between(p.nominal, s["value"], t_ok) if p.kind == "relative" else p.nominal
                    flips.append(Flip(item, nominal.get(item, "absent"), to, s["end"], _round(at), _round(ok),
                                      _margin(p.nominal, at) if p.kind == "relative" else None))
            flips.sort(key=lambda f: (abs(f.margin) if f.margin is not None else math.inf, f.item))
            results.append(KeyResult(p.key, p.nominal, p.stated,
                                     tuple((e, _round(v)) for e, v, _ in mine if v is not None),
                                     tuple((e, why) for e, _, why in mine if why), tuple(flips)))
        return SensitivityResult(study_hash(params.to_dict(), spec.skip_tables), __version__, spec.relative,
                                 spec.bisection_steps,
                                 spec.skip_tables, runner.n, len(nominal), tuple(results))


def study_hash(config: Mapping, skip_tables: Sequence[str]) -> str:
    """SHA-256 of the configuration the study depends on: the resolved configuration's
    canonical JSON without the skipped tables (a change there cannot flip a verdict, which
    a test checks, so it does not make the study stale)."""
    import hashlib
    from .config.loader import canonical_json
    kept = {k: v for k, v in dict(config).items() if k not in set(skip_tables)}
    return hashlib.sha256(canonical_json(kept).encode()).hexdigest()


def _open_midpoints(s: dict) -> list[float]:
    """Midpoints of every changed item's current bracket (shared between items)."""
    mids = set()
    for item in s["changed"]:
        t_ok, t_bad, _ = _bracket(s, item, s["points"][0.0].get(item, "absent"))
        if t_bad - t_ok > 1.5 * 2.0 ** -32:
            mids.add((t_ok + t_bad) / 2)
    return sorted(mids)


def _bracket(s: dict, item: str, nominal: str) -> tuple[float, float, str]:
    """(last t from 0 with the nominal outcome, first t after it with another, that outcome)."""
    ts = sorted(s["points"])
    t_ok = 0.0
    for t in ts:
        out = s["points"][t]
        val = out.get(item, "absent") if "__error__" not in out else "invalid"
        if val == nominal:
            t_ok = t
        else:
            return t_ok, t, val
    return t_ok, 1.0, s["points"][1.0].get(item, "absent")


def _round(v: Any) -> Any:
    if isinstance(v, float):
        return float(f"{v:.6g}")
    if isinstance(v, list):
        return [_round(x) for x in v]
    return v


def _margin(nominal: Any, at: Any) -> float | None:
    a, b = _first(nominal), _first(at)
    if a is None or b is None or a == 0:
        return None
    return float(f"{(b - a) / abs(a):.4g}")


# --------------------------------------------------------------------------- reading it back

def load_sensitivity(path: str | Path) -> dict:
    """A ``sensitivity --out`` file, read and checked by the one input layer
    (:func:`windrower_verify.results_schema.read_document`, kind ``"sensitivity"``): exit 2
    naming the file and the JSON path of what is wrong."""
    from .results_schema import read_document
    return read_document(path, "sensitivity", what="--sensitivity")


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def attach(results: dict, path: str | Path) -> dict:
    """``results`` with the sensitivity file as its ``sensitivity`` section; ``stale`` says
    whether it was computed for another configuration than the document's (compared
    without the tables the study leaves out, see :func:`study_hash`)."""
    doc = load_sensitivity(path)
    skip = doc.get("skip_tables") if isinstance(doc.get("skip_tables"), list) else []
    doc = dict(doc, stale=doc["config_hash"] != study_hash(results.get("config") or {}, skip))
    return dict(results, sensitivity=doc)


# --------------------------------------------------------------------------- command

def format_table(doc: Mapping) -> str:
    """The terminal table: per assumption, its range and what flips where."""
    import textwrap
    lines = [f"{doc['evaluations']} configurations decided; {len(doc['items_flipped'])} of "
             f"{doc['items_decided']} claim verdicts and gate checks flip under some assumption."]
    for a in doc["assumptions"]:
        head = f"{a['key']} = {_text(a.get('nominal'))} ({a.get('stated', '')})"
        if not a["flips"]:
            lines.append(f"  {head}: nothing flips")
            continue
        lines.append(f"  {head}:")
        for f in a["flips"]:
            m = f" (margin {100 * f['margin']:+.3g} %)" if f.get("margin") is not None else ""
            lines += textwrap.wrap(f"{f['item']}: {f['nominal']} -> {f['flipped']} at {_text(f.get('at'))}{m}, "
                                   f"holds to {_text(f.get('holds_to'))}", 96, initial_indent="    - ",
                                   subsequent_indent="      ")
        for lim in a.get("limited") or []:
            lines += textwrap.wrap(f"{lim.get('end', '')} end limited: {lim.get('reason', '')}", 96,
                                   initial_indent="    ! ", subsequent_indent="      ")
    return "\n".join(lines) + "\n"


def cmd_sensitivity(config: str | None, overrides: Sequence[str], out: str | None, scheduler, *,
                    keys: Sequence[str] | None = None, progress=None, stdout=None, cache=None) -> int:
    import sys
    from .outputs import atomic_write_text, check_output_path
    if out:
        check_output_path(out, suffixes=(".json",), what="--out")
    res = run_sensitivity(config, overrides, keys=keys, scheduler=scheduler, progress=progress,
                          cache_dir=str(cache.directory) if cache is not None else None).to_dict()
    if out:
        from .results import dumps   # after the checks: a usage error imports no analysis
        atomic_write_text(Path(out), dumps(res), what="--out")
    (stdout or sys.stdout).write(format_table(res))
    return 0
