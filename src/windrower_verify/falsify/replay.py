"""Counterexample files: writing, reading and replaying them.

A file (``windrower-verify/falsify/1``) holds, per requirement, the search's figures and
the point of least robustness (``counterexample`` when it violates, ``closest`` always):
its configuration overrides against the shipped design (``config_overrides``, then the
point's own ``overrides``) and its scenario inputs.  Replaying rebuilds the
configuration from the shipped design and those overrides, runs the one experiment and
monitors the requirement again; the run is deterministic, so the robustness agrees to
rounding (the check uses 1e-9).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from ..config import ConfigError, config_hash, default_params, did_you_mean
from . import experiments as E
from . import requirements as R

__all__ = ["SCHEMA", "REPLAY_TOL", "Replay", "write_counterexamples", "read_counterexamples", "replay"]

SCHEMA = "windrower-verify/falsify/1"
REPLAY_TOL = 1e-9


@dataclass(frozen=True)
class Replay:
    requirement: str
    which: str                 # "counterexample" or "closest"
    recorded: float | None
    robustness: float
    columns: MappingProxyType  # the 100 Hz run (t and the experiment's CSV columns)
    trace: MappingProxyType    # the monitored trace
    period: float
    windows: MappingProxyType
    config_hash_matches: bool

    @property
    def agrees(self) -> bool:
        if self.recorded is None:
            return not math.isfinite(self.robustness)
        return math.isfinite(self.robustness) and abs(self.robustness - self.recorded) <= REPLAY_TOL


def counterexamples_text(section: dict, *, budget: int, seed: int) -> str:
    """The falsification section as a replay file's text (sorted keys, deterministic)."""
    doc = {"schema": SCHEMA, "budget": int(budget), "seed": int(seed), "requirements": section}
    return json.dumps(doc, sort_keys=True, indent=1, allow_nan=False) + "\n"


def write_counterexamples(section: dict, path, *, budget: int, seed: int, what: str = "--out") -> Path:
    """The falsification section as a replay file, written atomically."""
    from ..outputs import atomic_write_text
    return atomic_write_text(path, counterexamples_text(section, budget=budget, seed=seed), what=what)


def read_counterexamples(path) -> dict:
    """The file's ``requirements`` table; ConfigError (file, key) when it is not a replay file."""
    from ..config import read_input_text
    from ..config.domains import MAX_BASELINE_BYTES
    src = str(path)
    # a regular file of bounded size (a FIFO is refused without waiting for a writer)
    text = read_input_text(path, what="counterexample", max_bytes=MAX_BASELINE_BYTES)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"malformed JSON: {exc.msg}", file=src, line=exc.lineno) from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer beyond Python's digit limit
        raise ConfigError(f"malformed JSON ({str(exc)[:120]})", file=src) from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ConfigError(f"expected a counterexample file (schema {SCHEMA!r}, written by windrower-verify falsify)",
                          file=src, key="schema")
    reqs = doc.get("requirements")
    if not isinstance(reqs, dict) or not reqs:
        raise ConfigError("expected a non-empty table of requirements", file=src, key="requirements")
    known = {r.id for r in R.load_requirements()}
    for rid, e in reqs.items():
        if rid not in known:
            raise ConfigError(f"unknown requirement {rid!r}" + did_you_mean(rid, known), file=src,
                              key=f"requirements.{rid}")
        pt = e.get("counterexample") or e.get("closest") if isinstance(e, dict) else None
        if not isinstance(pt, dict):
            raise ConfigError("expected a counterexample or closest point", file=src, key=f"requirements.{rid}")
        for k in ("experiment", "overrides", "scenario", "config_overrides", "robustness"):
            if k not in pt:
                raise ConfigError(f"missing '{k}'", file=src, key=f"requirements.{rid}.{k}")
    return reqs


def replay(entry: dict, requirement: str, *, source: str = "<replay>") -> Replay:
    """Re-run one requirement's counterexample (or closest point) and monitor it again."""
    which = "counterexample" if entry.get("counterexample") else "closest"
    pt = entry[which]
    by_id = {r.id: r for r in R.load_requirements()}
    req = by_id[requirement]
    if pt["experiment"] != req.experiment:
        raise ConfigError(f"the point belongs to the {pt['experiment']!r} experiment, the requirement to "
                          f"{req.experiment!r}", file=source, key=f"requirements.{requirement}.{which}.experiment")
    try:
        base = default_params().with_overrides(pt["config_overrides"])
    except ConfigError as exc:
        raise ConfigError(f"its configuration does not load here: {exc.reason}", file=source,
                          key=f"requirements.{requirement}.{which}.config_overrides.{exc.key}") from None
    hash_ok = pt.get("config_hash") == config_hash(base)
    run = E.run_points(base, req.experiment, [{"overrides": pt["overrides"], "scenario": pt["scenario"]}],
                       full=True)[0]
    win = E.windows(base, req.experiment)
    rob = R.robustness(req, run.trace, run.period, win)
    return Replay(requirement, which, pt["robustness"], rob, MappingProxyType(run.columns),
                  MappingProxyType(dict(run.trace)), run.period, MappingProxyType(win), hash_ok)
