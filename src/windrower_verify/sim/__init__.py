"""The reference cascade implementation: the controller as the embedded modules run it, a
plant to run it against, and named scenarios.  It imports nothing from the analyses
(validation against them is :mod:`windrower_verify.validation`).

Public API (imported lazily, so ``import windrower_verify.sim`` stays cheap)::

    SCENARIOS                       name -> one-line description
    run_scenario(params, name)      -> ScenarioResult (frozen; .columns: name -> numpy array)
    csv_text(result)                deterministic CSV text (header row, %.6f)
    run_batch(params_seq, mode, ref, ...)  many parameter sets stepped together (Monte Carlo)

Blocks (fixed-rate step functions with explicit state, C-like): current_pi, deadzone,
switching, velocity_pid (controllers); valve, cylinder, vehicle (plant); cascade (rates);
lanes (the batch kernel with the run axis innermost, bit-identical to cascade's per-run kernel).
"""

from __future__ import annotations

_EXPORTS = {
    "SCENARIOS": "names", "COLUMN_UNITS": "names", "ScenarioResult": "scenarios",
    "run_scenario": "scenarios", "csv_text": "scenarios",
    "run_batch": "cascade", "run_rows": "cascade", "BatchResult": "cascade",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib
        module = importlib.import_module(f".{_EXPORTS[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
