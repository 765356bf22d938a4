"""The claims ledger: one verdict per claim id of ``spec/claims.toml``, every one computed.

Modules: :mod:`.vocabulary` (verdicts, their one order, printed numbers), :mod:`.loops`
(deciders of the linear loops' claims, grouped by loop), :mod:`.regions` (valve regions and
the switched system), :mod:`.simulation` (claims a run of the reference implementation
decides), :mod:`.deadzone` (Eqs. 6-8).  :func:`decide` runs them all.

Printed numbers are checked to their printed precision: a value printed as ``0.27`` stands
for the interval [0.265, 0.275] (:func:`printed`).  Where the paper does not print a
quantity, it is inferred from ONE printed statement (named in the note) and every other
statement is checked against that inference.
"""

from __future__ import annotations

from typing import Mapping

from ..config import Params
from .loops import DECIDERS, EXTERNAL, LedgerContext, ledger
from .vocabulary import (DISCREPANCY, INTERPRETED, NOT_CHECKABLE, ORDER, RANK, REPRODUCED, VERDICTS, Claim,
                         Printed, Verdict, load_claims, printed)

__all__ = ["decide", "ledger", "external_verdicts", "LedgerContext", "DECIDERS", "EXTERNAL", "ORDER", "RANK",
           "VERDICTS", "REPRODUCED", "INTERPRETED", "DISCREPANCY", "NOT_CHECKABLE", "Claim", "Printed",
           "Verdict", "load_claims", "printed"]


def external_verdicts(params: Params, *, regions: Mapping | None = None, lmi: Mapping | None = None) -> dict:
    """The verdicts decided from the per-region analysis, the certificate and the reference
    implementation (:data:`EXTERNAL`)."""
    import numpy as np

    from .regions import stability_claims
    from .simulation import sim_claims
    out = {}
    for module, ids, fn in (("regions", ("CYL-REGION-2", "CYL-REGION-3", "CYL-OTHER-BRANCHES"),
                             lambda: stability_claims(params, regions, lmi)),
                            ("simulation", tuple(k for k, v in EXTERNAL.items() if v in ("simulation", "deadzone")),
                             lambda: sim_claims(params))):
        try:
            out.update(fn())
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            printed_of = {c.id: c.printed for c in load_claims()}
            for cid in ids:
                out[cid] = Verdict(NOT_CHECKABLE, printed_of[cid], "not computed",
                                   f"the {module} deciders failed numerically on this configuration "
                                   f"({type(exc).__name__}: {exc})")
    return out


#: Claims whose notes cite the falsification search, and the requirements they cite.
FALSIFICATION_CITES = {"VEL-SIM": ("VEL-OVERSHOOT", "VEL-SSE"), "VEL-FIELD": ("VEL-FIELD-BAND",)}


def decide(params: Params, *, regions: Mapping | None = None, lmi: Mapping | None = None,
           falsification: Mapping | None = None) -> list[dict]:
    """The whole ledger, in claims.toml order (``regions``, ``lmi``, ``falsification``: the
    results document's sections, reused when given).  The notes of the claims in
    :data:`FALSIFICATION_CITES` cite what the search found when a search ran."""
    out = ledger(params, external_verdicts(params, regions=regions, lmi=lmi))
    for entry in out:
        reqs = FALSIFICATION_CITES.get(entry["id"])
        if reqs:
            note = str(entry.get("note") or "").rstrip()
            sep = " " if not note or note.endswith((".", "!", "?", ";", ":")) else ". "
            entry["note"] = note + sep + falsification_citation(falsification, reqs)
    return out


def falsification_citation(section: Mapping | None, reqs) -> str:
    """One sentence on what the falsification search found for ``reqs`` (from the section)."""
    if not isinstance(section, Mapping) or not section:
        return ("No falsification search in this document (windrower-verify falsify, or gate/analyze/report "
                "--falsify-budget N, searches the reference cascade for violations).")
    parts = []
    for rid in reqs:
        e = section.get(rid)
        if not isinstance(e, Mapping):
            continue
        rob = e.get("min_robustness")
        rob_txt = "n/a" if rob is None else f"{rob:.3g}"
        if e.get("falsified"):
            parts.append(f"{rid} falsified after {e.get('simulations_to_violation')} of {e.get('budget')} "
                         f"simulations (least robustness {rob_txt} {e.get('robustness_unit', '')})".rstrip())
        else:
            parts.append(f"{rid} not falsified in {e.get('budget')} simulations (least robustness {rob_txt})")
    seed = next((section[r].get("seed") for r in reqs if isinstance(section.get(r), Mapping)), None)
    return (f"Falsification search (seed {seed}): " + "; ".join(parts) + ".") if parts else ""
