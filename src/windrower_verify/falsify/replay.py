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

from ..config import ConfigError, config_hash, default_params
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


def read_counterexamples(path, *, what: str | None = None) -> dict:
    """The file's ``requirements`` table, read and checked by the one input layer
    (:func:`windrower_verify.results_schema.read_document`, kind ``"falsification"``): every
    member's type, the scenario's numbers inside the search space's domains (a step time of
    1e7 s is refused before any array is made), the configuration keys and values in their
    domains, and the figures consistent with each other (``falsified`` exactly when the
    least robustness is negative and a counterexample is given); ConfigError (exit 2)
    naming the file and the JSON path otherwise."""
    from ..results_schema import read_document
    return read_document(path, "falsification", what=what)["requirements"]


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


def verify_counterexamples(reqs: dict, params, *, source: str) -> dict:
    """``reqs`` (a file's ``requirements``) once each point replays and belongs to ``params``.

    Before a falsification file may stand for a search of ``params`` (``report
    --falsification``): every requirement's configuration hash must be that of ``params``
    (else the search was of another design), and its counterexample (or closest point) is
    replayed and must give the recorded robustness to :data:`REPLAY_TOL` (else the file was
    edited or the implementation changed).  ConfigError (exit 2) naming the file and the
    requirement otherwise.
    """
    want = config_hash(params)
    for rid, entry in reqs.items():
        which = "counterexample" if entry.get("counterexample") else "closest"
        got = entry[which].get("config_hash")
        if got != want:
            raise ConfigError(f"was searched on another configuration (hash {str(got)[:12]}..., this one "
                              f"{want[:12]}...): rerun `windrower-verify falsify` on this configuration",
                              file=source, key=f"requirements.{rid}.{which}.config_hash")
        rep = replay(entry, rid, source=source)
        if not rep.agrees:
            raise ConfigError(f"does not replay: recorded robustness {rep.recorded!r}, replayed {rep.robustness!r} "
                              f"(more than {REPLAY_TOL:g} apart); the file is not believed",
                              file=source, key=f"requirements.{rid}.{which}.robustness")
    return reqs
