"""Whole-process gate time against a process that only imports the gate's dependencies.

gate_over_import   median wall time of ``windrower-verify gate`` on the shipped design
                   (a fresh interpreter each time: ``python -m windrower_verify.cli gate``),
                   divided by the median wall time of a fresh interpreter that imports
                   exactly the modules the gate process had loaded when it finished (read
                   from that process's ``sys.modules``) and does nothing else.  The two
                   kinds of process alternate, several repetitions each, side by side on
                   the same machine.  The issue's target is at most 1.5.
gate_s             median wall time of the gate process, s
gate_import_s      median wall time of the import-only process, s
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

_GATE = r"""
import sys
from windrower_verify import cli
code = cli.main(["gate"])
if len(sys.argv) > 1:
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


def _env() -> dict:
    env = dict(os.environ)
    env["CI"] = "true"  # no progress output
    env.pop("GITHUB_ACTIONS", None)
    env.pop("GITHUB_STEP_SUMMARY", None)
    return env


def _run(code: str, *args: str) -> tuple[float, int]:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       env=_env(), text=True)
    dt = time.perf_counter() - t0
    if p.returncode not in (0, 1):
        raise RuntimeError(f"process failed with exit code {p.returncode}: {p.stderr[-2000:]}")
    return dt, p.returncode


def bench() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        mods = str(Path(tmp) / "modules.txt")
        _run(_GATE, mods)  # warm the file caches; record the gate's modules
        gate, imp = [], []
        for _ in range(REPS):
            gate.append(_run(_GATE)[0])
            imp.append(_run(_IMPORT, mods)[0])
    g, i = statistics.median(gate), statistics.median(imp)
    return {"gate_over_import": g / i, "gate_s": g, "gate_import_s": i}


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(bench(), indent=2, sort_keys=True))
