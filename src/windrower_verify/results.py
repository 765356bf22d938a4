"""The results document (schema_version 1): every analysis, as deterministic JSON.

``build_results(params)`` runs the analyses and returns a plain dict; ``dumps`` /
``write_json`` serialise it with sorted keys, floats rounded to 12 significant digits
and non-finite numbers as ``null``, so the same inputs give the same bytes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from .version import __version__
from .config import Params, assumptions, config_hash
from .cache import StepCache, run_step
from .environment import versions
from . import catalogue
from .analysis.loop_analysis import LoopResult, analyze_loop, worst_region

from .document import SCHEMA_VERSION  # noqa: E402  (the one definition, beside the records)

#: Numerical failures of a valid but extreme configuration, reported in the document
#: (``error``) rather than raised.
NUMERIC_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError, FloatingPointError)
SIG_DIGITS = 12


def _num(x: float) -> float | None:
    x = float(x)
    if not math.isfinite(x):
        return None
    if x == 0:
        return 0.0
    return float(f"{x:.{SIG_DIGITS}g}")


def _pair(z: complex) -> list:
    z = complex(z)
    return [_num(z.real), _num(z.imag if abs(z.imag) > 1e-14 else 0.0)]


def _analyze_entry(params: Params, name: str) -> LoopResult:
    return analyze_loop(params, catalogue.get(name))


def analyze_loops(params: Params, progress: Callable[[str], None] | None = None, *,
                  variants: bool = True, cache: StepCache | None = None) -> dict[str, LoopResult]:
    """Every catalogue loop that exists for this configuration, analysed once:
    ``{name: LoopResult}``; branch objects (the worst region) under ``cylinder.branchN``.
    ``variants=False`` keeps the gated entries only (the gate's scope); ``cache`` keeps each
    entry's analysis (:mod:`windrower_verify.cache`)."""
    say = progress or (lambda _msg: None)
    out: dict[str, LoopResult] = {}
    for e in catalogue.active(params):
        if not variants and not e.gated:
            continue
        say(e.label)
        try:
            out[e.name] = run_step(cache, f"loop:{e.name}", params, _analyze_entry, e.name)
        except NUMERIC_ERRORS as exc:
            out[e.name] = LoopFailure(e.name, e.gain_key, float(params.get_path(e.gain_key)),
                                      f"{type(exc).__name__}: {exc}")
    for b in catalogue.BRANCH_REGIONS:
        regions = {e.region: out[e.name] for e in catalogue.branch_entries(b)}
        failed = [r for r in regions.values() if isinstance(r, LoopFailure)]
        out[f"cylinder.branch{b}"] = (worst_region(b, regions) if not failed else
                                      LoopFailure(f"cylinder.branch{b}", failed[0].gain_key, failed[0].gain,
                                                  failed[0].error, regions))
    return out


@dataclass(frozen=True)
class LoopFailure:
    """A loop whose analysis failed numerically on this configuration (the gate reports it
    inconclusive, with the error)."""

    name: str
    gain_key: str
    gain: float
    error: str
    regions: Mapping = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = {"name": self.name, "gain_key": self.gain_key, "gain": self.gain, "error": self.error, "variants": {}}
        if self.regions:
            d["regions"] = {k: v.to_dict() for k, v in self.regions.items()}
        return d


def loops_section(params: Params, analysed: Mapping[str, LoopResult]) -> dict:
    """The results document's ``loops``: every analysed entry at its catalogue path."""
    tree: dict = {}
    for b in catalogue.BRANCH_REGIONS:
        _put(tree, ("loops", "cylinder", "branches", str(b)), analysed[f"cylinder.branch{b}"].to_dict())
    for e in catalogue.entries():
        if e.name in analysed and not (e.family == "cylinder" and e.variant is None):
            _put(tree, e.path, analysed[e.name].to_dict())
    return _clean(tree["loops"])


def _put(tree: dict, path: tuple, obj: dict) -> None:
    node = tree
    for k in path[:-1]:
        node = node.setdefault(k, {})
    node[path[-1]] = obj


def loop_object(params: Params, name: str, *, robust: bool | None = None) -> dict:
    """One catalogue loop's object of the results document (JSON-ready); ``robust=False``
    leaves out the robust interval (as for a loop the gate does not check)."""
    return _clean(analyze_loop(params, catalogue.get(name), robust=robust).to_dict())


def loops_result(params: Params, progress: Callable[[str], None] | None = None, *, variants: bool = True,
                 cache: StepCache | None = None) -> dict:
    """The contract's loops; ``variants=False`` leaves out the other readings."""
    return loops_section(params, analyze_loops(params, progress, variants=variants, cache=cache))


def stability_sections(params: Params, *, scope: str = "full") -> tuple[dict, dict, dict]:
    """(regions, lmi, velocity saturation) sections: the valve regions, the switched-system
    certificate and the saturated velocity loop; scope "gate" computes the certificate only
    (no per-region arguments, simulations or variants)."""
    from .analysis import lmi, regions, saturation
    if scope == "gate":
        return {}, lmi.analyze_lmi(params, simulate=False, variants=False).to_dict(), {}
    return (regions.analyze_regions(params), lmi.analyze_lmi(params).to_dict(),
            saturation.analyze_velocity_saturation(params))


def robustness(params: Params) -> dict:
    """The seeded Monte-Carlo campaign (montecarlo.runs runs, seed 0) as a summary."""
    from .analysis import montecarlo
    return montecarlo.campaign(params, seed=ROBUSTNESS_SEED).to_dict(per_run=True)


ROBUSTNESS_SEED = 0


def cascade_linear(params: Params) -> dict:
    """``cascade.linear``: the lifted cascade per branch and region (both scopes: the gate
    checks it on every gain change)."""
    from .analysis.cascade import analyze_cascade
    try:
        return analyze_cascade(params).to_dict()
    except NUMERIC_ERRORS as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}


def validation(params: Params) -> list:
    """Analysis predictions checked by running the reference implementation."""
    from .validation import validate
    return [e.to_dict() for e in validate(params)]


#: "full": everything; "gate": what the gate checks; "verdicts": every analysis the claims
#: ledger and the gate read (no Monte-Carlo campaign, no figure data), as ``sensitivity`` needs.
SCOPES = ("full", "gate", "verdicts")


def build_results(params: Params, *, progress: Callable[[str], None] | None = None, scope: str = "full",
                  falsify_budget: int | None = None, falsify_seed: int = 0, cache: StepCache | None = None,
                  waivers=None) -> dict:
    """Every analysis of the suite on one parameter tree.

    ``scope="gate"`` leaves out what the gate does not check (the claims ledger, the
    per-region arguments, the velocity saturation study, the LMI's side studies);
    ``scope="verdicts"`` keeps every analysis and the claims ledger but leaves out the
    Monte-Carlo campaign and the figure data; the document says which in ``scope``.
    ``cache`` (:class:`~windrower_verify.cache.StepCache`) keeps each step's result by the
    keys it read: a step whose keys kept their values is not computed again (the document
    is the same, byte for byte).
    Scopes "full" and "gate" add ``admissible``: for each gain key whose configured value
    fails a gated check, the interval in which every gated check of its loops passes
    (:mod:`windrower_verify.admissible`), with the policy's ``waivers`` (default the
    shipped policy's).
    """
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {SCOPES}, not {scope!r}")
    from . import claims as claims_mod

    say = progress or (lambda _msg: None)
    doc: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "config": params.to_dict(),
        "config_hash": config_hash(params),
        "assumptions": assumptions(),
        "versions": versions(),
        "scope": scope,
    }
    doc["loops"] = loops_result(params, say, variants=scope != "gate", cache=cache)
    say("valve regions and switched-system LMI")
    doc["regions"], doc["lmi"], sat = run_step(cache, "stability_sections", params, stability_sections,
                                               scope="gate" if scope == "gate" else "full")
    if sat:
        doc["loops"]["velocity"]["saturation"] = sat
    from .sim._jit import cold_cache
    say("reference implementation: validation runs" + (
        " (numba compiles the implementation on this first run, about a minute of CPU; it is cached afterwards)"
        if cold_cache() else ""))
    doc["validation"] = run_step(cache, "validation", params, validation)
    from .validation import cascade_responses
    try:
        doc["cascade"] = run_step(cache, "cascade_responses", params, cascade_responses)
    except NUMERIC_ERRORS as exc:
        doc["cascade"] = {"error": f"{type(exc).__name__}: {exc}"}
    say("the lifted cascade: stability of the three loops together")
    doc["cascade"]["linear"] = run_step(cache, "cascade_linear", params, cascade_linear)
    if scope in ("full", "gate"):
        from .admissible import admissible_intervals
        say("admissible intervals of failing gains")
        doc["admissible"] = admissible_intervals(params, _clean(doc), waivers=waivers)
    if falsify_budget is not None:
        from .falsify import falsification_section
        say(f"falsification search, {falsify_budget} simulations per requirement")
        doc["falsification"] = falsification_section(params, [], int(falsify_budget), int(falsify_seed))
    if scope == "full":
        say("Monte-Carlo robustness of the reference implementation")
        doc["robustness"] = run_step(cache, "robustness", params, robustness)
        from .figure_data import figure_data
        say("figure data")
        doc["figure_data"] = run_step(cache, "figure_data", params,
                                      lambda p, loops: figure_data(p, loops, progress=say), doc["loops"])
    if scope != "gate":
        say("claims ledger")
        doc["claims"] = run_step(cache, "claims", params,
                                 lambda p, regions, lmi, falsification: claims_mod.decide(
                                     p, regions=regions, lmi=lmi, falsification=falsification),
                                 doc["regions"], doc["lmi"], doc.get("falsification"))
    else:
        doc["claims"] = []
    doc["checks"] = []
    # plain JSON-ready data from here on (the analyses' records serialised, numbers as written)
    doc = _clean(doc)
    if scope == "full":   # what the report's sign-off reads (the gate and sensitivity do not)
        doc["certification"] = certification(doc)
    return doc


def certification(doc: Mapping) -> dict:
    """What the independent checker (:mod:`windrower_verify.certcheck`, ``windrower-verify
    certify``) accepts of the document's certificates: ``holds`` (check ids), ``fails``
    (check, JSON path, reason).  The sign-off's "proved" list is read from ``holds``."""
    from . import certcheck
    verdicts = certcheck.check_document(doc)
    return {"checker": "windrower_verify.certcheck",
            "holds": sorted({v.check for v in verdicts if v.ok}),
            "fails": [{"check": v.check, "path": v.path, "kind": v.kind, "detail": v.detail}
                      for v in verdicts if not v.ok]}


def attach_falsification(params: Params, results: Mapping, path: str | Path, *, verified: Mapping | None = None) -> dict:
    """``results`` with a ``falsify --out`` file as its ``falsification`` section, and the
    claims ledger decided again with it (VEL-SIM and VEL-FIELD cite what the search found).
    The file is checked first (:func:`~windrower_verify.falsify.replay.read_counterexamples`),
    then re-checked, not believed: each point's ``config_hash`` must be this configuration's
    and each point must replay to its recorded robustness
    (:func:`~windrower_verify.falsify.replay.verify_counterexamples`), else exit 2.
    ``verified``: the file's requirements when the caller has just read and verified them."""
    from . import claims as claims_mod
    from .falsify.replay import read_counterexamples, verify_counterexamples
    if verified is None:
        verified = verify_counterexamples(read_counterexamples(path, what="--falsification"), params,
                                          source=str(path))
    section = _clean(verified)
    doc = dict(results)
    doc["falsification"] = section
    if results.get("claims"):
        doc["claims"] = _clean(claims_mod.decide(params, regions=doc.get("regions"), lmi=doc.get("lmi"),
                                                 falsification=section))
    return doc


def _clean(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    if isinstance(obj, complex):
        return _pair(obj)
    return obj


def dumps(doc: dict) -> str:
    return json.dumps(_clean(doc), sort_keys=True, indent=2, allow_nan=False, ensure_ascii=False) + "\n"


def write_json(doc: dict, path: str | Path) -> Path:
    """Write atomically (a temporary file in the same directory, then a rename)."""
    from .outputs import atomic_write_text
    path = Path(path)
    return atomic_write_text(path, dumps(doc), what="--json")
