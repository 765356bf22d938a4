"""The command line's own costs and the step cache.

help_cpu_s                      CPU seconds (user + system) of a whole ``windrower-verify --help``
                                process, the median of several; goal at most 0.3
gate_warm_one_key_over_import   wall time of ``gate --set current.kpi=12`` with a warm step cache
                                (the shipped design's steps cached, then one key changed), divided by
                                an import-only process of the same modules (as gate_over_import);
                                goal at most 1.2
gate_warm_one_key_s             its wall time, s
"""

from __future__ import annotations

import json
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_gate  # noqa: E402  (the import-only baseline and the alternating runs)


def _cpu_of(argv: list[str]) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-m", "windrower_verify.cli", *argv], stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env=bench_gate._env(), check=False)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def bench() -> dict:
    out = {"help_cpu_s": statistics.median(_cpu_of(["--help"]) for _ in range(5))}
    import shutil
    argv = ["gate", "--set", "current.kpi=12"]
    with tempfile.TemporaryDirectory() as tmp:
        cache, warm = str(Path(tmp) / "cache"), str(Path(tmp) / "warm")
        bench_gate._run(bench_gate._COMMAND, "-", "gate", cache_dir=cache)  # the shipped design's steps
        shutil.copytree(cache, warm)
        mods = str(Path(tmp) / "modules.txt")
        bench_gate._run(bench_gate._COMMAND, mods, *argv, cache_dir=cache)
        cmd, imp = [], []
        for _ in range(bench_gate.REPS):
            # each timed run starts from the shipped design's cache (the one-key entries removed)
            shutil.rmtree(cache)
            shutil.copytree(warm, cache)
            cmd.append(bench_gate._run(bench_gate._COMMAND, "-", *argv, cache_dir=cache)[0])
            imp.append(bench_gate._run(bench_gate._IMPORT, mods)[0])
    c, i = statistics.median(cmd), statistics.median(imp)
    out.update({"gate_warm_one_key_over_import": c / i, "gate_warm_one_key_s": c})
    return out


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(bench(), indent=2, sort_keys=True))
