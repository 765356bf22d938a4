"""The Python API: the suite from a notebook or a script.

>>> import windrower_verify as wv
>>> r = wv.analyze(overrides=["current.kpi=12"])       # doctest: +SKIP
>>> r.loops["current"].gain_interval                    # doctest: +SKIP
(0.0, 55.98...)
>>> wv.gate(r).passed                                    # doctest: +SKIP

:func:`analyze` runs every analysis (as ``windrower-verify analyze``) and returns a
:class:`Results`; :func:`load_results` reads a results document written by ``--json`` or
``report``; :func:`gate` runs the gate's checks over a :class:`Results` and returns a
:class:`GateReport`.  The records are frozen, print as readable text, render as HTML in a
notebook (``_repr_html_``) and give back the document they were read from
(``to_dict``), member for member.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, Mapping

from .document import CheckRecord, GateReport, LoopRecord, Results

__all__ = ["LoopRecord", "Results", "CheckRecord", "GateReport", "analyze", "load_results", "gate"]


# --------------------------------------------------------------------------- functions

def _overrides(overrides) -> tuple[str, ...]:
    if isinstance(overrides, Mapping):
        items = overrides.items()
    else:
        items = list(overrides)
    out = []
    for item in items:
        if isinstance(item, str):
            out.append(item)
        else:
            k, v = item
            out.append(f"{k}={json.dumps(v) if not isinstance(v, str) else v}")
    return tuple(out)


def analyze(config: str | Path | None = None, *, overrides: Iterable | Mapping = (), scope: str = "full") -> Results:
    """Every analysis of the suite, as ``windrower-verify analyze`` runs them.

    Parameters
    ----------
    config : str or Path, optional
        A TOML file (partial files allowed) merged over the paper's design.
    overrides : iterable of ``"KEY=VALUE"`` strings or ``(key, value)`` pairs, or a mapping
        Applied after the file, like ``--set``.
    scope : {"full", "gate", "verdicts"}
        ``"gate"`` computes only what the gate checks (as ``windrower-verify gate`` does);
        ``"verdicts"`` leaves out the Monte-Carlo campaign and the figure data.

    Returns
    -------
    Results
        The results document as a record.

    Raises
    ------
    windrower_verify.config.ConfigError
        A key, value or file the configuration refuses (the message names the file, the
        line and the key).
    """
    from .config import load_config
    from .results import build_results
    params = load_config(config, _overrides(overrides))
    return Results.from_dict(build_results(params, scope=scope))


def load_results(path: str | Path) -> Results:
    """A results document written by ``analyze --json`` or ``report``.

    Parameters
    ----------
    path : str or Path
        The JSON file.

    Returns
    -------
    Results

    Raises
    ------
    windrower_verify.config.ConfigError
        The file is not a regular readable file of at most 64 MiB, not valid JSON, or not a
        results document (the message names the file).
    """
    from .config import ConfigError, read_input_text
    from .config.domains import MAX_BASELINE_BYTES
    text = read_input_text(path, what="results document", max_bytes=MAX_BASELINE_BYTES)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}, line {exc.lineno}: not JSON ({exc.msg})") from None
    try:
        return Results.from_dict(doc)
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def gate(results: Results, *, policy: str | Path | None = None) -> GateReport:
    """The gate's checks over a :class:`Results`, with the thresholds of ``policy``.

    Parameters
    ----------
    results : Results
        From :func:`analyze` or :func:`load_results`.
    policy : str or Path, optional
        A policy file (``gate --policy``): its ``[specs]`` give the thresholds.

    Returns
    -------
    GateReport
        ``passed`` and ``exit_code`` as the ``gate`` command would give them on these results.
    """
    from .gate import check_results
    return check_results(results, policy=policy)
