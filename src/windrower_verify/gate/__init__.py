"""The CI gate: checks over the results document, an exit code, and CI-readable outputs.

The gate never re-derives what an analysis already returned: it reads the results
document (:func:`windrower_verify.results.build_results`) and compares the reported
numbers with the thresholds of the configuration's ``[specs]`` table.

Modules: :mod:`.records` (Check, GateResult), :mod:`.blame` (which key a failure blames),
:mod:`.checks` (the checks), :mod:`.drift` (baseline comparison), :mod:`.outputs` (table,
JUnit, Markdown, GitHub annotations).  The ``gate`` command itself, the only part that
prints, is :func:`windrower_verify.cli.cmd_gate`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Mapping

from ..config import Params
from .blame import Blame
from .checks import (gated_loops, attach_admissible, _limit_cycle_checks, mark_derived, _falsify_checks, _cascade_checks, _lmi_check, _margin_check, _robust_check,
                     _linear_cascade_checks,
                     _robust_margin_check, _spec_checks, _stability_check, _validation_checks)
from .drift import DRIFT_TOLERANCES, drift_checks, load_baseline, reported_numbers
from .records import FAIL, INCONCLUSIVE, INFO, PASS, WAIVED, Check, GateResult, fmt

__all__ = ["Check", "GateResult", "run_gate", "check_results", "load_baseline", "DRIFT_TOLERANCES",
           "format_table", "print_table", "junit_xml", "write_junit", "summary_markdown",
           "write_summary", "github_annotations", "write_results_json",
           "PASS", "FAIL", "INCONCLUSIVE", "INFO", "WAIVED", "reported_numbers"]


def run_gate(params: Params | None, *, results: Mapping, config_path: str | Path | None = None,
             baseline: Mapping | str | Path | None = None, replay_file: str | None = None,
             waivers=None) -> GateResult:
    """Every gate check over the results document of ``params``.

    Parameters
    ----------
    params : Params
        The resolved configuration (its ``[specs]`` table gives the thresholds).
    config_path : path, optional
        The user's TOML file; failing checks point at the blamed key's line in it.
    baseline : mapping or path, optional
        A results document to compare with (drift checks).
    results : mapping
        The results document (:func:`windrower_verify.results.build_results`); the gate
        reads it and computes nothing of its own.
    waivers : sequence of Waiver, optional
        The policy's ``[[waiver]]`` entries (:func:`.waivers.load_waivers`); default the
        shipped policy's.  ``()`` applies none.
    """
    if isinstance(baseline, (str, Path)):
        baseline = load_baseline(baseline)
    elif baseline is not None:
        from ..results_schema import validate_baseline
        baseline = validate_baseline(baseline, file="<baseline>")
    if params is None:
        specs = (results.get("config") or {}).get("specs") or {}
    else:
        specs = params.specs
    blame = Blame(params, str(config_path) if config_path is not None else None)
    checks: list[Check] = []
    loops = gated_loops(results)
    if not loops:
        checks.append(Check("stability.loops", FAIL, "the results document reports no loops "
                            "(expected loops.current, loops.cylinder.branches, loops.velocity)"))
    for lid, L in loops:
        checks.append(_stability_check(lid, L, blame))
    for lid, L in loops:
        checks.append(_robust_check(lid, L, blame))
    for lid, L in loops:
        checks.append(_margin_check(lid, L, blame, specs, "gain"))
        checks.append(_margin_check(lid, L, blame, specs, "phase"))
        checks.extend(_robust_margin_check(lid, L, blame, specs))
    for lid, L in loops:
        checks.extend(_spec_checks(lid, L, blame, specs))
    checks.extend(_cascade_checks(results, blame, specs))
    checks.extend(_linear_cascade_checks(results, blame))
    checks.extend(_limit_cycle_checks(results, blame, specs))
    checks.append(_lmi_check(results, blame))
    checks.extend(_validation_checks(results, blame))
    checks.extend(_falsify_checks(results, replay_file))
    if baseline is not None:
        drift = drift_checks(results, baseline, blame)
        if not drift:
            drift = [Check("drift", FAIL, "the baseline yields no drift check: a comparison that compares nothing "
                           "does not pass")]
        checks.extend(drift)
    checks = mark_derived(checks)
    from .waivers import apply_waivers, load_waivers
    checks = apply_waivers(checks, load_waivers() if waivers is None else waivers)
    checks = attach_admissible(checks, results)
    if not checks:
        checks.append(Check("gate.no_checks", FAIL, "no check ran: a gate that checks nothing does not pass"))
    ids = [c.id for c in checks]
    if len(ids) != len(set(ids)):  # pragma: no cover - a defect of the results document
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise RuntimeError(f"duplicate check ids: {dup}")
    return GateResult(tuple(checks), str(config_path) if config_path is not None else None,
                      results.get("config_hash"), results)




def check_results(results, *, policy: str | Path | None = None):
    """The gate's checks over a results record, with the thresholds of ``policy``
    (:func:`windrower_verify.api.gate`).

    Parameters
    ----------
    results : windrower_verify.document.Results
        From :func:`windrower_verify.analyze` or :func:`windrower_verify.load_results`.
    policy : str or Path, optional
        A policy file (``gate --policy``): its ``[specs]`` give the thresholds.

    Returns
    -------
    windrower_verify.document.GateReport
        ``passed`` and ``exit_code`` as the ``gate`` command would give them on these results.
    """
    import copy

    from ..config import load_policy
    from ..document import CheckRecord, GateReport, Results
    doc = results.to_dict()
    params = Params(doc["config"])
    if policy is not None:
        params = params.with_overrides(load_policy(policy))
    res = run_gate(params, results=copy.deepcopy(doc))
    checks = tuple(CheckRecord.from_dict(c.to_dict()) for c in res.checks)
    return GateReport(checks, res.exit_code, Results.from_dict(res.results_with_checks()))


from .outputs import (format_table, github_annotations, junit_xml, print_table,  # noqa: E402
                      summary_markdown, write_junit, write_results_json, write_summary)


class _GateModule(type(sys.modules[__name__])):
    """``windrower_verify.gate`` is this package and the API's function at once: once the
    package is imported it shadows the function of the same name on ``windrower_verify``, so
    the package itself is callable as :func:`windrower_verify.api.gate` (:func:`check_results`)."""

    def __call__(self, results, *, policy=None):
        return check_results(results, policy=policy)


sys.modules[__name__].__class__ = _GateModule
