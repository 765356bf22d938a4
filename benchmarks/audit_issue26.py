"""Re-run the cases of issue 26's "Why" as a user would: one ``windrower-verify`` process
each, counted per surface (tried, exit codes, tracebacks, hangs).

    python benchmarks/audit_issue26.py [--log FILE.jsonl]

Every case must end with exit 2 and one ``error:`` line (130 / 143 for SIGINT / SIGTERM),
never a traceback or a timeout (TIMEOUT_S, wall: a loaded machine needs the margin; the
report cases do their input checks in about 5 CPU-s).  The extreme valid values are timed
by ``bench_extremes.py``, the parser-driven harness by ``tests/test_fuzz_cli.py -m slow``.
Exit 1 when a case misbehaves.  Not part of ``run.py`` (no ``bench()``): several minutes.
"""
import copy, json, os, signal, stat, subprocess, sys, tempfile, time
from collections import Counter, defaultdict
from pathlib import Path
WT = Path(__file__).resolve().parents[1]; T = Path(tempfile.mkdtemp(prefix="audit26-"))
PY = sys.executable
TIMEOUT_S = 300
ENV = dict(os.environ, PYTHONPATH=str(WT / "src"), MPLBACKEND="Agg", CI="true")
ENV.pop("GITHUB_STEP_SUMMARY", None)
FIFO = T / "fifo.json"
if not FIFO.exists(): os.mkfifo(FIFO)
(T / "dir").mkdir(exist_ok=True)
RO = T / "ro.json"; RO.write_text("{}"); RO.chmod(stat.S_IRUSR)
BASE = json.loads((WT / "reports/falsification.json").read_text())
results = defaultdict(Counter); bad = []
LOG = open(sys.argv[sys.argv.index("--log") + 1] if "--log" in sys.argv else os.devnull, "w")

def run(surface, argv, timeout=TIMEOUT_S, env=None, expect=(2,), sig=None, sig_after=None):
    t0 = time.time()
    p = subprocess.Popen([PY, "-m", "windrower_verify.cli", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         env=env or ENV, text=True, cwd=str(T))
    try:
        if sig:
            time.sleep(sig_after); p.send_signal(sig)
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill(); p.communicate(); results[surface]["hang"] += 1; bad.append((surface, argv, "hang")); return
    rc = p.returncode
    tb = "Traceback" in err
    errs = [l for l in err.splitlines() if l.startswith("error:") or l.startswith("interrupted") or "signal" in l.lower()]
    results[surface]["tried"] += 1
    LOG.write(json.dumps([surface, argv[:6] if len(str(argv)) < 400 else argv[:1], p.returncode, "Traceback" in err, err.strip().splitlines()[-1][:200] if err.strip() else ""]) + "\n"); LOG.flush()
    if tb: results[surface]["traceback"] += 1; bad.append((surface, argv, err[-400:])); return
    results[surface][f"exit{rc}"] += 1
    if rc not in expect: bad.append((surface, argv, rc, err[-300:]))
    return rc, err

def cex(path, value, name):
    doc = copy.deepcopy(BASE); node = doc
    for k in path[:-1]: node = node[k]
    if value == "__delete__": del node[path[-1]]
    else: node[path[-1]] = value
    f = T / f"cex_{name}.json"; f.write_text(json.dumps(doc)); return str(f)

C = ("requirements", "VEL-SSE", "counterexample")
CC = ("requirements", "CUR-SETTLE", "counterexample") if "CUR-SETTLE" in BASE["requirements"] else None
muts = [(C + ("scenario", "step_time"), v) for v in ("1", None, float("nan"), 1e308, "__delete__", 1e7)]
muts += [(C + ("scenario", k), v) for k in ("from", "to") for v in ("__delete__", "x")]
muts += [(C + ("scenario", "noise_seed"), v) for v in (-1, "x")]
muts += [(C + ("overrides",), v) for v in ("x", [1])] + [(C + ("robustness",), "x")]
if CC: muts.append((CC + ("scenario", "step_time"), 1e9))
for i, (pth, v) in enumerate(muts):
    run("simulate --replay (counterexample file)", ["simulate", "--replay", cex(pth, v, i)])
# output paths
good = cex(("schema_version",), BASE.get("schema_version"), "good")
for cmd in (["falsify", "VEL-SSE", "--budget", "2", "--out"], ["montecarlo", "--runs", "2", "--out"],
            ["simulate", "--replay", good, "--out"]):
    suf = "x.csv" if cmd[0] == "simulate" else "x.json"
    for target in (str(T / "missing" / suf), str(T / "dir"), str(FIFO), "/proc/x.json", ""):
        run(f"{cmd[0]} output path", cmd + [target])
    run(f"{cmd[0]} output path", cmd + [str(T / suf), "--plot", str(T / "missing" / "p.png")])
# gate outputs
for argv in (["gate", "--json", ""], ["gate", "--json", str(T / "s.json"), "--junit", str(T / "s.json")],
             ["gate", "--json", str(T / "a.json"), "--junit", str(T / "a.json"), "--summary", str(T / "a.json")]):
    run("gate outputs", argv)
run("gate outputs", ["gate"], env=dict(ENV, GITHUB_STEP_SUMMARY=str(FIFO)))
# arguments
for argv in (["falsify", "VEL-SSE", "--seed", "4294967296", "--out", str(T / "c.json")],
             ["falsify", "VEL-SSE", "--budget", "1e12", "--out", str(T / "c.json")],
             ["falsify", "--all", "--budget", "100000", "--out", str(T / "c.json")],
             ["montecarlo", "--runs", "1" * 30, "--out", str(T / "m.json")],
             ["montecarlo", "--runs", "100000", "--out", str(T / "m.json")],
             ["montecarlo", "--runs", "100001", "--out", str(T / "m.json")],
             ["gate", "--falsify-budget", "1e12"], ["gate", "--falsify-budget", "100000"]):
    run("arguments", argv)
many = T / "many.toml"; many.write_text("".join(f"bogus_{i} = 1\n" for i in range(5000)))
t0 = time.time(); r = run("arguments", ["gate", str(many)]); dt = time.time() - t0
print("5000 unknown keys:", round(dt, 1), "s", (r[1].strip()[:120] if r else None), flush=True)
kf = T / "longkey.toml"; kf.write_text("k" * 200_000 + " = 1\n")
r = run("arguments", ["gate", str(kf)]); print("200k key message chars:", len(r[1]) if r else None, flush=True)
# gain files that would relax a threshold
for text in ("[falsify]\nfield_excursion = 99\n[sim.terrain]\nerror_tolerance = 1\n",
             "[sim.cylinder]\nposition_resolution = 10\n", "[sim.vehicle]\nspeed_per_mm = 100\n",
             "[sim.cylinder]\nposition_resolution = 10\n[sim.vehicle]\nspeed_per_mm = 100\n", "[specs]\nvelocity_overshoot = 1\n"):
    f = T / f"gain{abs(hash(text))}.toml"; f.write_text(text); run("gain file thresholds", ["gate", str(f)])
# report inputs (before any work)
for i, (pth, v) in enumerate(((("requirements", "VEL-SSE", "random"), None), (C + ("robustness",), "x"),
                               (("requirements", "VEL-SSE", "falsified"), False))):
    run("report --falsification", ["report", "--falsification", cex(pth, v, f"r{i}"), "--out", str(T / f"rep{i}")])
# signals
for cmd in (["gate"], ["report", "--out", str(T / "repsig")], ["falsify", "VEL-SSE", "--budget", "50", "--out", str(T / "sig.json")]):
    for sg, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        run("signals", cmd, expect=(code,), sig=sg, sig_after=12)
for s, c in results.items(): print(f"{s}: " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
print("BAD:", len(bad)); [print(b) for b in bad]
import shutil
shutil.rmtree(T, ignore_errors=True)
sys.exit(1 if bad else 0)
