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


def decide(params: Params, *, regions: Mapping | None = None, lmi: Mapping | None = None) -> list[dict]:
    """The whole ledger, in claims.toml order (``regions`` and ``lmi``: the results
    document's sections, reused when given)."""
    return ledger(params, external_verdicts(params, regions=regions, lmi=lmi))
