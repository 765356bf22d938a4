"""Whole-process command times against processes that only import the commands' dependencies.

gate_over_import   median wall time of ``windrower-verify gate`` on the shipped design, cold
                   (no step cache)
                   (a fresh interpreter each time: ``python -m windrower_verify.cli gate``),
                   divided by the median wall time of a fresh interpreter that imports
                   exactly the modules the gate process had loaded when it finished (read
                   from that process's ``sys.modules``) and does nothing else.  The two
                   kinds of process alternate, several repetitions each, side by side on
                   the same machine.  The issue's target is at most 1.5.
gate_s             median wall time of the gate process, s
gate_import_s      median wall time of the import-only process, s
analyze_over_import, report_over_import
                   the same for ``windrower-verify analyze`` and ``windrower-verify report``
                   (WV_BENCH_ANALYZE_REPS repetitions, default 2); goals at most 3 and 4
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPS = int(os.environ.get("WV_BENCH_GATE_REPS", "5"))

#: A whole command in a fresh interpreter; argv[1] (optional): where to list its modules,
#: argv[2:]: the command line.
_COMMAND = r"""
import sys
from windrower_verify import cli
code = cli.main(sys.argv[2:])
if sys.argv[1] != "-":
    with open(sys.argv[1], "w") as f:
        f.write("\n".join(sorted(m for m in sys.modules if m != "__main__")))
sys.exit(code)
"""

_IMPORT = r"""
import importlib, sys
names = open(sys.argv[1]).read().split()
for n in names:
    try:
        importlib.import_module(n)
    except Exception:
        pass
"""


def _env(cache_dir: str | None = None) -> dict:
    """The processes' environment: no progress output, and no step cache (the cold figures)
    unless ``cache_dir`` names one."""
    env = dict(os.environ)
    env["CI"] = "true"  # no progress output
    env.pop("GITHUB_ACTIONS", None)
    env.pop("GITHUB_STEP_SUMMARY", None)
    if cache_dir is None:
        env["WINDROWER_VERIFY_CACHE"] = "off"
        env.pop("WINDROWER_VERIFY_CACHE_DIR", None)
    else:
        env.pop("WINDROWER_VERIFY_CACHE", None)
        env["WINDROWER_VERIFY_CACHE_DIR"] = cache_dir
    return env


def _run(code: str, *args: str, cache_dir: str | None = None) -> tuple[float, int]:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       env=_env(cache_dir), text=True)
    dt = time.perf_counter() - t0
    if p.returncode not in (0, 1):
        raise RuntimeError(f"process failed with exit code {p.returncode}: {p.stderr[-2000:]}")
    return dt, p.returncode


def ratio(argv: list[str], reps: int = REPS) -> tuple[float, float, float]:
    """(command / import-only, command s, import s): medians, the two kinds of process
    alternating side by side."""
    with tempfile.TemporaryDirectory() as tmp:
        mods = str(Path(tmp) / "modules.txt")
        _run(_COMMAND, mods, *argv)  # warm the file caches; record the command's modules
        cmd, imp = [], []
        for _ in range(reps):
            cmd.append(_run(_COMMAND, "-", *argv)[0])
            imp.append(_run(_IMPORT, mods)[0])
    c, i = statistics.median(cmd), statistics.median(imp)
    return c / i, c, i


def bench() -> dict:
    g, gs, gi = ratio(["gate"])
    out = {"gate_over_import": g, "gate_s": gs, "gate_import_s": gi}
    reps = int(os.environ.get("WV_BENCH_ANALYZE_REPS", "2"))
    a, as_, ai = ratio(["analyze"], reps)
    out.update({"analyze_over_import": a, "analyze_s": as_, "analyze_import_s": ai})
    with tempfile.TemporaryDirectory() as tmp:
        r, rs, ri = ratio(["report", "--out", str(Path(tmp) / "report")], reps)
    out.update({"report_over_import": r, "report_s": rs, "report_import_s": ri})
    return out


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(bench(), indent=2, sort_keys=True))
