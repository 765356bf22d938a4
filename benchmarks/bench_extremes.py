"""Extreme valid configurations: each gets a verdict within a bounded time and memory (issue 26).

Each case is one whole ``windrower-verify`` process (no step cache) on a configuration at
an edge the domains allow (config.domains: the work model above FINE_STEP_MIN); the figures
are the child's user+system CPU seconds and peak resident memory (``os.wait4``), and its
exit code (0 or 1 is a verdict; anything else, or the timeout, fails the case).

extreme_<case>_cpu_s, extreme_<case>_rss_mb, extreme_<case>_exit
    per case (below); ``extreme_worst_cpu_s`` / ``extreme_worst_rss_mb`` the largest.

The cases are the issue's ("Extreme valid values") and the worst the work model allows:
a cylinder or velocity sample time at its domain's upper end, a current sample time at
either end the simulation takes, the finest fine step with a field run of exactly
MAX_SIM_STEPS, and the full analysis (Monte-Carlo campaign included) with a field run of
MAX_SIM_STEPS at the shipped fine step.  About 5 CPU-minutes in all; ``WV_BENCH_EXTREMES``
names a comma-separated subset of the cases.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

TIMEOUT_S = 1800

#: case -> command line after ``windrower-verify`` (the cache off is added).
CASES = {
    "cylinder_sample_10": ["gate", "--set", "cylinder.sample_time=10"],
    "cylinder_sample_9": ["gate", "--set", "cylinder.sample_time=9"],
    "velocity_sample_10": ["gate", "--set", "velocity.sample_time=10", "--set", "sim.vehicle.can_delay=0"],
    "current_sample_1": ["gate", "--set", "current.sample_time=1.0", "--set", "cylinder.sample_time=1.0",
                         "--set", "velocity.sample_time=1.0", "--set", "sim.vehicle.can_delay=0",
                         "--set", "sim.fine_step=0.01", "--set", "sim.current.dither_frequency=0.5"],
    # CURRENT_SAMPLE_MIN with 20 fine steps a sample and a field run of MAX_SIM_STEPS (near the
    # finest step a gain file can reach: the shipped falsification runs, up to 16 s + the
    # policy's falsify.speed_step.hold of 15 s, must stay within MAX_SIM_STEPS too)
    "current_sample_min_fine_step": ["gate", "--set", "current.sample_time=0.001", "--set", "sim.fine_step=5e-5",
                                     "--set", "sim.terrain.duration=50"],
    # every analysis, the 256-run campaign included, on a field run of MAX_SIM_STEPS
    "analyze_field_max_steps": ["analyze", "--set", "sim.terrain.duration=500", "--json", "{tmp}/results.json"],
}


def _one(argv: list[str]) -> tuple[float, float, int]:
    """(CPU s, peak RSS MB, exit code) of one child process."""
    env = dict(os.environ, CI="true", MPLBACKEND="Agg")
    env.pop("GITHUB_STEP_SUMMARY", None)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "windrower_verify.cli", *[a.format(tmp=tmp) for a in argv], "--no-cache"]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        t0 = time.monotonic()
        while True:
            pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() - t0 > TIMEOUT_S:
                proc.kill()
                pid, status, ru = os.wait4(proc.pid, 0)
                return float("inf"), ru.ru_maxrss / 1024, -9
            time.sleep(0.2)
        proc.returncode = os.waitstatus_to_exitcode(status)
    return ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024, proc.returncode


def bench() -> dict:
    only = [c for c in os.environ.get("WV_BENCH_EXTREMES", "").split(",") if c]
    out: dict = {}
    for name, argv in CASES.items():
        if only and name not in only:
            continue
        cpu, rss, code = _one(argv)
        out[f"extreme_{name}_cpu_s"] = round(cpu, 1)
        out[f"extreme_{name}_rss_mb"] = round(rss, 0)
        out[f"extreme_{name}_exit"] = code
        if code not in (0, 1):
            raise RuntimeError(f"{name}: exit {code} (a verdict is 0 or 1): {' '.join(argv)}")
    cpus = [v for k, v in out.items() if k.endswith("_cpu_s")]
    rsss = [v for k, v in out.items() if k.endswith("_rss_mb")]
    out["extreme_worst_cpu_s"] = max(cpus)
    out["extreme_worst_rss_mb"] = max(rsss)
    return out


if __name__ == "__main__":  # pragma: no cover
    import json
    print(json.dumps(bench(), indent=1, sort_keys=True))
