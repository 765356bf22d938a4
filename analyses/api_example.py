"""The Python API in a script (or a notebook cell): read the committed results of the
shipped design, print each gated loop's stable interval, and run the gate over them.

    python analyses/api_example.py [RESULTS.json]

``windrower_verify.analyze(overrides=["current.kpi=12"])`` computes a fresh document the
same way (about a minute of CPU); here the committed one is read, so the example runs in
seconds.
"""

from __future__ import annotations

import sys
from pathlib import Path

import windrower_verify as wv

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0]) if argv else HERE.parent / "reports" / "results.json"
    results = wv.load_results(path)
    for name in ("current", "cylinder.branch1", "velocity", "velocity.with_delay"):
        loop = results.loops[name]
        lo, hi = loop.gain_interval
        print(f"{name:22s} {loop.gain_key} = {loop.gain:g}: stable for {lo:g} < K < {hi:.6g}; "
              f"closed-loop damping {loop.damping_ratio:.3f}")
    report = wv.gate(results)
    print(f"gate: {'passes' if report.passed else 'fails'} "
          f"({len(report.failing)} of {len(report.checks)} checks failing)")
    for check in report.failing:
        print(f"  {check.id}: {check.detail}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
