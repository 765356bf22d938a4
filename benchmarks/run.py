"""Run every ``benchmarks/bench_*.py`` side by side in one process.

    python benchmarks/run.py [--json FILE] [--only NAME ...]

Each module provides ``bench() -> dict`` of figures; the dicts are merged (a key given
twice is an error), written as JSON with sorted keys, and printed as a table.  A module
that fails to import or whose ``bench()`` raises is skipped and reported (on stderr and
under ``"skipped"`` in the JSON); the exit code is then 1.

The contract keys (shared/spec/interface.md): sweep_points_per_s,
sweep_ratio_vs_python_control, sim_realtime_factor, batch_sim_seconds_per_s,
lmi_exact_s, gate_over_import, montecarlo_sim_seconds_per_s, sweep_points_per_s_delay,
exact_interval_worst_s, analyze_over_import, report_over_import, falsify_speedup_vs_random,
help_cpu_s, gate_warm_one_key_over_import, sensitivity_study_cpu_s.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONTRACT_KEYS = ("sweep_points_per_s", "sweep_ratio_vs_python_control", "sim_realtime_factor",
                 "batch_sim_seconds_per_s", "lmi_exact_s", "gate_over_import",
                 "montecarlo_sim_seconds_per_s", "sweep_points_per_s_delay", "exact_interval_worst_s",
                 "analyze_over_import", "report_over_import", "falsify_speedup_vs_random",
                 "help_cpu_s", "gate_warm_one_key_over_import", "sensitivity_study_cpu_s")


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"_bench_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(only: list[str] | None = None) -> tuple[dict, dict, dict]:
    """(figures, per-module seconds, skipped {module: reason})."""
    figures: dict = {}
    seconds: dict = {}
    skipped: dict = {}
    for path in sorted(HERE.glob("bench_*.py")):
        name = path.stem
        if only and name not in only and name.removeprefix("bench_") not in only:
            continue
        try:
            module = _load(path)
            fn = getattr(module, "bench")
        except Exception as exc:  # noqa: BLE001 - report and go on
            skipped[name] = f"import failed: {type(exc).__name__}: {exc}"
            print(f"[run.py] skipped {name}: {skipped[name]}", file=sys.stderr)
            continue
        t0 = time.perf_counter()
        try:
            out = fn()
        except Exception as exc:  # noqa: BLE001
            skipped[name] = f"bench() failed: {type(exc).__name__}: {exc}"
            print(f"[run.py] skipped {name}: {skipped[name]}", file=sys.stderr)
            traceback.print_exc(file=sys.stderr)
            continue
        seconds[name] = time.perf_counter() - t0
        if not isinstance(out, dict):
            skipped[name] = f"bench() returned {type(out).__name__}, expected dict"
            continue
        for k, v in out.items():
            if k in figures:
                raise SystemExit(f"[run.py] key {k!r} given by two benchmark modules")
            figures[k] = v
    return figures, seconds, skipped


def _fmt(v) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-2):
        return f"{v:.3e}"
    return f"{v:.4g}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="FILE", help="write the merged figures as JSON (sorted keys)")
    ap.add_argument("--only", nargs="*", metavar="NAME", help="run only these modules (e.g. sweep)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    figures, seconds, skipped = run(args.only)
    missing = [k for k in CONTRACT_KEYS if k not in figures]
    width = max([len(k) for k in figures] + [len("figure")])
    print(f"{'figure':<{width}}  value")
    print(f"{'-' * width}  {'-' * 12}")
    for k in sorted(figures):
        mark = "" if k in CONTRACT_KEYS else "   (extra)"
        print(f"{k:<{width}}  {_fmt(figures[k])}{mark}")
    for name, s in sorted(seconds.items()):
        print(f"# {name}: {s:.1f} s", file=sys.stderr)
    if missing:
        print(f"# contract keys not measured: {', '.join(missing)}", file=sys.stderr)
    if args.json:
        doc = dict(figures)
        if skipped:
            doc["skipped"] = skipped
        Path(args.json).write_text(json.dumps(doc, sort_keys=True, indent=2) + "\n", encoding="utf-8")
    return 1 if skipped else 0


if __name__ == "__main__":
    raise SystemExit(main())
