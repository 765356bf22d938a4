"""Falsification: a directed search of the reference cascade for violations of the paper's
requirements, written in Signal Temporal Logic (``spec/requirements.toml``, monitored with
rtamt), against uniform random sampling at the same budget.

Public API (imported lazily)::

    load_requirements()                       the requirements, in file order
    falsification_section(params, reqs, budget, seed, scheduler=None) -> dict
    falsify_checks(section, replay_file=None) -> [(id, status, detail)]
    write_counterexamples(section, path, budget=, seed=)   the replay file
    replay(entry, requirement)                re-run a counterexample
    cmd_falsify(params, ids, ...), cmd_replay(path, out, plot)   the commands

Modules: requirements (STL + monitors), space (search space), experiments (runs),
search (CMA-ES and random), replay, command; the figures are
:mod:`windrower_verify.figures.falsify`.
"""

from __future__ import annotations

_EXPORTS = {
    "Requirement": "requirements", "load_requirements": "requirements", "robustness": "requirements",
    "search_space": "space", "decode": "space",
    "falsify": "search", "falsification_section": "search", "falsify_checks": "search",
    "write_counterexamples": "replay", "read_counterexamples": "replay", "replay": "replay",
    "cmd_falsify": "command", "cmd_replay": "command", "cmd_list": "command",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib
        module = importlib.import_module(f".{_EXPORTS[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
