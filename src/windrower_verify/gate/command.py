"""``windrower-verify gate``: load the gain file, run the gate, write the outputs."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Sequence

from ..config import ConfigError, load_config
from . import run_gate
from .drift import load_baseline
from .outputs import github_annotations, print_table, write_junit, write_results_json, write_summary


def cmd_gate(args) -> int:
    """``windrower-verify gate [FILE] [--set K=V]... [--baseline PATH] [--junit PATH]
    [--summary PATH] [--json PATH]``: 0 every check passed, 1 otherwise; bad input raises
    ConfigError (exit 2 at the CLI)."""
    import time

    t0 = time.perf_counter()
    file = getattr(args, "file", None)
    sets = list(getattr(args, "set", None) or [])
    params = load_config(file, sets)
    baseline = None
    if getattr(args, "baseline", None):
        baseline = load_baseline(args.baseline)
    for opt in ("junit", "summary", "json"):
        target = getattr(args, opt, None)
        if target:
            parent = Path(target).resolve().parent
            if not parent.is_dir():
                raise ConfigError(f"the directory {str(parent)!r} for --{opt} does not exist", file=str(target),
                                  key=f"--{opt}")
    from ..results import build_results
    # without a baseline the gate needs only what it checks (no claims ledger, no per-region
    # arguments, no LMI side studies); with one, every number for drift
    results = build_results(params, scope="full" if baseline is not None else "gate")
    res = run_gate(params, results=results, config_path=file, baseline=baseline)
    elapsed = time.perf_counter() - t0
    print_table(res)
    if getattr(args, "junit", None):
        write_junit(res, args.junit, elapsed=elapsed)
    if getattr(args, "summary", None):
        write_summary(res, args.summary)
    step = os.environ.get("GITHUB_STEP_SUMMARY")
    if step:
        try:
            write_summary(res, step, append=True)
        except OSError as exc:
            print(f"windrower-verify gate: cannot append to GITHUB_STEP_SUMMARY ({exc})", file=sys.stderr)
    if os.environ.get("GITHUB_ACTIONS"):
        for line in github_annotations(res):
            print(line)
    if getattr(args, "json", None):
        write_results_json(res, args.json)
    sys.stdout.flush()
    return res.exit_code


def main_files(argv: Sequence[str] | None = None) -> int:
    """``python -m windrower_verify.gate FILE...`` (the pre-commit hook): the gate on each
    file; the exit code is the worst of the files' codes (2 for a bad file)."""
    import argparse

    files = list(sys.argv[1:] if argv is None else argv)
    if not files:
        sys.stderr.write("usage: python -m windrower_verify.gate FILE.toml [FILE.toml ...]\n")
        return 2
    worst = 0
    for f in files:
        print(f"== windrower-verify gate {f}")
        try:
            code = cmd_gate(argparse.Namespace(file=f, set=[], baseline=None, junit=None, summary=None, json=None))
        except ConfigError as exc:
            sys.stderr.write(f"error: {exc}\n")
            code = 2
        worst = max(worst, code)
    return worst



