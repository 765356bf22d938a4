"""Issue 26: every surface fails closed (exit 2 with one line, 130/143/129 on a signal).

Outputs are checked before any work and written atomically, all or none; arguments
have declared domains; a signal ends a run with one line and no debris.  Every test
here fails before the analyses run (or runs none), so the file is cheap.
"""

import argparse
import errno
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from windrower_verify import cli, outputs
from windrower_verify.config import ConfigError
from windrower_verify.config import domains as D


def _run(argv, capsys):
    code = cli.main(argv)
    err = capsys.readouterr().err
    return code, err


def _one_clear_line(err: str) -> None:
    """One line besides the progress's timestamped stage lines, and no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip() and not re.match(r"^\[\d\d:\d\d:\d\d\] ", ln)]
    assert len(lines) == 1, err
    assert "Traceback" not in err


# --------------------------------------------------------------------------- outputs

@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "pipe.json"
    os.mkfifo(p)
    return p


@pytest.mark.parametrize("argv", [
    ["falsify", "VEL-SSE", "--budget", "2", "--out", "{missing}/cex.json"],
    ["falsify", "VEL-SSE", "--budget", "2", "--out", "{dir}"],
    ["falsify", "VEL-SSE", "--budget", "2", "--out", "{fifo}"],
    ["falsify", "VEL-SSE", "--budget", "2", "--out", "{tmp}/cex.json", "--plot", "{missing}/f.png"],
    ["montecarlo", "--runs", "2", "--out", "{missing}/mc.json"],
    ["montecarlo", "--runs", "2", "--out", "{fifo}"],
    ["montecarlo", "--runs", "2", "--out", "{tmp}/mc.json", "--plot", "{missing}/mc.png"],
    ["simulate", "--replay", "{cex}", "--out", "{missing}/r.csv"],
    ["simulate", "--replay", "{cex}", "--out", "{dir}"],
    ["simulate", "--replay", "{cex}", "--plot", "{missing}/r.png"],
    ["gate", "--json", "{missing}/g.json"],
    ["gate", "--json", "{fifo}"],
    ["gate", "--junit", "{dir}"],
    ["gate", "--json", ""],
    ["analyze", "--json", ""],
    ["gate", "--json", "{tmp}/same.json", "--junit", "{tmp}/same.json"],
    ["gate", "--summary", "{tmp}/same.md", "--junit", "{tmp}/./same.md"],
    ["simulate", "velocity-step", "--out", "{tmp}/s.csv", "--plot", "{tmp}/s.csv"],
    ["sweep", "current", "--grid", "current.kpi=0:1:3", "--out", "{tmp}/m.json", "--plot", "{missing}/m.png"],
])
def test_unusable_outputs_are_refused_before_any_work(argv, tmp_path, fifo, capsys):
    """A missing directory, a directory, a FIFO, an empty name or two options naming one
    file: exit 2 with one line, nothing written, no directory created (issue 26, part 2)."""
    (tmp_path / "adir").mkdir()
    cex = Path(__file__).resolve().parents[1] / "reports" / "falsification.json"
    subs = {"missing": str(tmp_path / "missing"), "dir": str(tmp_path / "adir"), "fifo": str(fifo),
            "tmp": str(tmp_path), "cex": str(cex)}
    before = sorted(os.listdir(tmp_path))
    t0 = time.process_time()
    code, err = _run([a.format(**subs) for a in argv], capsys)
    assert code == 2, err
    _one_clear_line(err)
    assert sorted(os.listdir(tmp_path)) == before
    assert time.process_time() - t0 < 5.0          # refused before the work, not after it


def test_gate_step_summary_fifo_is_refused_before_the_checks(fifo, capsys, monkeypatch):
    monkeypatch.setenv("GITHUB_STEP_SUMMARY", str(fifo))
    code, err = _run(["gate"], capsys)
    assert code == 2 and "GITHUB_STEP_SUMMARY" in err and "FIFO" in err, err
    _one_clear_line(err)


def test_check_distinct_resolves_links_and_dots(tmp_path):
    (tmp_path / "d").mkdir()
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "a.json")
    outputs.check_distinct({"--json": tmp_path / "a.json", "--junit": tmp_path / "b.xml", "--summary": None})
    with pytest.raises(ConfigError, match="same file as --json"):
        outputs.check_distinct({"--json": tmp_path / "a.json", "--junit": tmp_path / "d" / ".." / "a.json"})
    with pytest.raises(ConfigError, match="same file as --json"):
        outputs.check_distinct({"--json": tmp_path / "a.json", "--summary": link})


def test_append_path_refuses_fifo_and_directory_and_appends_to_a_file(tmp_path, fifo):
    with pytest.raises(ConfigError, match="FIFO"):
        outputs.check_append_path(fifo, what="$GITHUB_STEP_SUMMARY")
    with pytest.raises(ConfigError, match="directory"):
        outputs.check_append_path(tmp_path, what="$GITHUB_STEP_SUMMARY")
    with pytest.raises(ConfigError, match="does not exist"):
        outputs.check_append_path(tmp_path / "no" / "s.md", what="$GITHUB_STEP_SUMMARY")
    with pytest.raises(ConfigError, match="FIFO"):       # and the write itself never blocks
        outputs.append_text(fifo, "x", what="$GITHUB_STEP_SUMMARY")
    f = tmp_path / "s.md"
    outputs.append_text(f, "a\n", what="s")
    outputs.append_text(f, "b\n", what="s")
    assert f.read_text() == "a\nb\n"


def test_atomic_write_many_is_all_or_none_on_a_full_disk(tmp_path, monkeypatch):
    """The gate's outputs on a full disk: every previous file kept, no temporary left."""
    old = {n: f"old {n}".encode() for n in ("g.xml", "g.md", "g.json")}
    for n, b in old.items():
        (tmp_path / n).write_bytes(b)
    real_fsync, calls = os.fsync, []

    def full(fd):
        calls.append(fd)
        if len(calls) == 3:                        # the third file does not fit
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)
    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(ConfigError, match="No space left on device.*no output was replaced"):
        outputs.atomic_write_many([(tmp_path / n, b"new", f"--{n}") for n in old])
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert {n: (tmp_path / n).read_bytes() for n in old} == old
    assert sorted(os.listdir(tmp_path)) == sorted(old)
    outputs.atomic_write_many([(tmp_path / n, b"new", f"--{n}") for n in old])
    assert all((tmp_path / n).read_bytes() == b"new" for n in old)


def test_gate_falsify_budget_writes_nothing_unasked(tmp_path, monkeypatch):
    """``gate --falsify-budget N`` writes its counterexamples beside --json only (named
    from it), never into the working directory."""
    monkeypatch.chdir(tmp_path)
    ns = argparse.Namespace(junit=None, summary=None, json=None, falsify_budget=3)
    assert cli._gate_outputs(ns) == {}
    ns.json = str(tmp_path / "checked.json")
    assert cli._gate_outputs(ns)["counterexamples"] == str(tmp_path / "checked.counterexamples.json")
    ns.junit = str(tmp_path / "checked.counterexamples.json")
    with pytest.raises(ConfigError, match="same file"):
        cli._gate_outputs(ns)


def test_figures_never_create_a_directory(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from windrower_verify.figures import style as plotstyle
    fig = plt.figure()
    with pytest.raises(ConfigError, match="cannot be written"):
        plotstyle.save(fig, tmp_path / "missing" / "f.png")
    assert not (tmp_path / "missing").exists()
    plotstyle.save(fig, tmp_path / "f.svg")
    plt.close(fig)
    assert sorted(os.listdir(tmp_path)) == ["f.svg"]


# --------------------------------------------------------------------------- arguments

def _numeric_options():
    """(command, option, domain) of every option whose parser type is a declared domain."""
    out = []
    for name, sub in cli.build_parser()._subparsers._group_actions[0].choices.items():
        for act in sub._actions:
            opt = getattr(act.type, "domain_option", None)
            if opt is not None:
                out.append((name, act.option_strings[-1], D.ARGUMENTS[opt]))
    return out


def _required(command: str) -> list[str]:
    """The least arguments the command's parser requires (placeholders, not checked yet)."""
    sub = cli.build_parser()._subparsers._group_actions[0].choices[command]
    out = []
    for act in sub._actions:
        if act.required and act.option_strings:
            out += [act.option_strings[-1], "current.kpi=0:1:2" if act.dest == "grid" else "x.json"]
        elif act.required and not act.option_strings and act.nargs is None:
            out.append(next(iter(act.choices)) if act.choices else "current")
    return out


def test_every_numeric_option_has_a_declared_domain():
    found = _numeric_options()
    assert {o for _, o, _ in found} == set(D.ARGUMENTS)
    for name, sub in cli.build_parser()._subparsers._group_actions[0].choices.items():
        for act in sub._actions:
            if not act.choices:            # a choice bounds itself (--branch 1 to 4)
                assert act.type not in (int, float), f"{name} {act.option_strings}: a bare {act.type.__name__}"


@pytest.mark.parametrize("command,option,domain", _numeric_options())
def test_numeric_options_refuse_values_outside_their_domain(command, option, domain, capsys):
    """Each end of the domain plus one, 1e300, NaN, a 400-digit integer, text: exit 2
    at the parser (issue 26: ``falsify --seed 4294967296`` traced back in numpy)."""
    for bad in (str(domain.lo - 1), str(domain.hi + 1), "1e300", "nan", "1" * 400, "many", "2.5"):
        parser = cli.build_parser()
        with pytest.raises(cli.UsageError, match=f"argument {option}: expected an integer in"):
            parser.parse_args([command, option, bad])
    for good in (domain.lo, domain.hi):
        ns = cli.build_parser().parse_args([command, *_required(command), option, str(good)])
        assert getattr(ns, option.lstrip("-").replace("-", "_")) == good


def test_scheduler_without_distributed_gives_the_install_hint(monkeypatch, capsys):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    code, err = _run(["montecarlo", "--scheduler", "local", "--out", "x.json"], capsys)
    assert code == 2 and "pip install" in err and "distributed" in err, err
    _one_clear_line(err)
    code, err = _run(["falsify", "--all", "--scheduler", "nowhere", "--out", "x.json"], capsys)
    assert code == 2 and "expected 'local' or an address" in err, err


def test_a_huge_unknown_key_is_not_echoed_whole_and_many_are_cheap(tmp_path, capsys):
    f = tmp_path / "many.toml"
    f.write_text("[current]\n" + "".join(f"bogus_{i} = 1\n" for i in range(5000)), encoding="utf-8")
    t0 = time.process_time()
    code, err = _run(["claims", "--config", str(f)], capsys)
    assert code == 2 and "bogus_0" in err and time.process_time() - t0 < 5.0, err
    f.write_text("k" * 200_000 + " = 1\n", encoding="utf-8")
    code, err = _run(["claims", "--config", str(f)], capsys)
    assert code == 2 and len(err) <= cli.MAX_MESSAGE_CHARS + 10, len(err)


# --------------------------------------------------------------------------- signals

_SCRIPT = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from windrower_verify import cli, outputs

    def slow(args):
        with outputs.atomic_path(Path(sys.argv[1]) / "out.json") as tmp:
            tmp.write_text("partial")
            print("ready", flush=True)
            time.sleep(60)
        return 0
    cli.COMMANDS["claims"] = slow
    sys.exit(cli.main(["claims"]))
""")


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_signals_end_with_one_line_and_no_debris(tmp_path, sig, code):
    """Ctrl-C (SIGINT) 130, SIGTERM 143, SIGHUP 129: one line on stderr, no traceback, the
    temporary removed and the output not written (issue 26, part 5)."""
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT, str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    _one_clear_line(err)
    assert f"interrupted by {signal.Signals(sig).name}" in err and f"exit {code}" in err
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- inputs

REPORTS = Path(__file__).resolve().parents[1] / "reports"
_EXAMPLES = {"results": REPORTS / "results.json", "falsification": REPORTS / "falsification.json",
             "sensitivity": Path(__file__).resolve().parent / "data" / "sensitivity-example.json"}


def test_every_document_kind_has_a_schema_and_its_example_validates():
    from windrower_verify.results_schema import DOCUMENTS, read_document
    assert set(DOCUMENTS) == set(_EXAMPLES)
    for kind in DOCUMENTS:
        assert isinstance(read_document(_EXAMPLES[kind], kind), dict)


def _mutated(path, value):
    import copy
    import json
    doc = copy.deepcopy(json.loads(_EXAMPLES["falsification"].read_text()))
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value == "__delete__":
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_CEX = ("requirements", "VEL-SSE", "counterexample")


@pytest.mark.parametrize("path,value,named", [
    (_CEX + ("scenario", "step_time"), 1e7, "scenario.step_time': expected a number in [0, 600]"),
    (_CEX + ("scenario", "step_time"), "1", "scenario.step_time'"),
    (_CEX + ("scenario", "step_time"), None, "scenario.step_time'"),
    (_CEX + ("scenario", "step_time"), 1e308, "scenario.step_time'"),
    (_CEX + ("scenario", "step_time"), "__delete__", "scenario.step_time' is missing"),
    (_CEX + ("scenario", "from"), "__delete__", "scenario.from' is missing"),
    (_CEX + ("scenario", "to"), "x", "scenario.to'"),
    (_CEX + ("scenario", "noise_seed"), -1, "scenario.noise_seed'"),
    (_CEX + ("overrides",), "x", "counterexample.overrides'"),
    (_CEX + ("overrides",), [1], "counterexample.overrides'"),
    (_CEX + ("overrides",), {"current.kpi": 1e300}, "overrides.current.kpi'"),
    (_CEX + ("config_overrides",), {"bogus.key": 1}, "config_overrides.bogus.key': its name is not a configuration key"),
    (_CEX + ("robustness",), "x", "counterexample.robustness'"),
    (("requirements", "VEL-SSE", "falsified"), False, "VEL-SSE.falsified': expected true"),
    (("requirements", "VEL-SSE", "random"), None, "VEL-SSE.random'"),
    (("requirements", "NOPE"), {}, "requirements.NOPE': its name is not a known requirement id"),
    (("requirements",), {}, "'requirements': expected an object of at least one"),
])
def test_counterexample_files_are_checked_before_any_replay(tmp_path, capsys, path, value, named):
    """The audit's mutations of a counterexample file (issue 26: 23 of 67 traced back and a
    step time of 1e7 s tried to allocate 7.45 GiB): exit 2 naming the JSON path, no run."""
    import json
    f = tmp_path / "cex.json"
    f.write_text(json.dumps(_mutated(path, value)))
    t0 = time.process_time()
    code, err = _run(["simulate", "--replay", str(f)], capsys)
    assert code == 2 and named in err and str(f) in err, err
    _one_clear_line(err)
    assert time.process_time() - t0 < 2.0


def test_a_falsification_file_marked_not_falsified_is_not_believed(tmp_path, shipped_checked):
    """Every requirement edited to "not falsified" (figures made consistent, counterexamples
    removed): the closest points no longer replay to their recorded robustness, exit 2; the
    configuration hash of another design is refused too (issue 26, part 6)."""
    import json
    from windrower_verify.config import default_params
    from windrower_verify.results import attach_falsification
    doc = json.loads(_EXAMPLES["falsification"].read_text())
    for e in doc["requirements"].values():
        if e["falsified"]:
            e.update(falsified=False, counterexample=None, simulations_to_violation=None, min_robustness=0.5)
            e["closest"]["robustness"] = 0.5
    f = tmp_path / "edited.json"
    f.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="does not replay"):
        attach_falsification(default_params(), dict(shipped_checked), f)
    with pytest.raises(ConfigError, match="searched on another configuration"):
        attach_falsification(default_params().with_overrides({"current.kpi": 12.0}), dict(shipped_checked),
                             _EXAMPLES["falsification"])


def test_a_sensitivity_study_that_contradicts_itself_is_refused(tmp_path, capsys):
    import json
    doc = json.loads(_EXAMPLES["sensitivity"].read_text())
    doc["items_flipped"] = doc["items_flipped"][1:] + ["check that never flipped"]
    f = tmp_path / "s.json"
    f.write_text(json.dumps(doc))
    from windrower_verify.sensitivity import load_sensitivity
    with pytest.raises(ConfigError, match="'items_flipped': expected the items the assumptions' flips name"):
        load_sensitivity(f)
    doc = json.loads(_EXAMPLES["sensitivity"].read_text())
    doc["relative"] = None
    f.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="'relative': expected a number in"):
        load_sensitivity(f)


# --------------------------------------------------------------------------- drift coverage

def _drift(results, baseline):
    from windrower_verify.gate import drift
    return {c.id: c for c in drift.drift_checks(results, baseline, None)}


def _shipped_doc():
    import json
    return json.loads(_EXAMPLES["results"].read_text())


@pytest.mark.parametrize("mutate,failing", [
    (lambda d: d["loops"]["current"]["robust"]["worst_case"].update({"current.plant_gain": float("nan")}),
     "drift.loops.current.robust.worst_case.current.plant_gain"),
    (lambda d: d["loops"]["cylinder"]["branches"]["1"]["regions"]["1A"].update(gain_scaling="replaced"),
     "drift.loops.cylinder.branches.1.regions.1A.gain_scaling"),
    (lambda d: d["loops"]["current"]["robust"].update(gain_interval=[0.0, 40.0]),
     "drift.loops.current.robust.gain_interval"),
    (lambda d: d["lmi"].update(certificate_verified=False), "drift.lmi.certificate_verified"),
    (lambda d: d["regions"]["1A"].update(robust=False), "drift.regions.1A.robust"),
    (lambda d: d["regions"]["1A"].update(verdict="unstable"), "drift.regions.1A.verdict"),
])
def test_drift_compares_every_member_the_baseline_holds(mutate, failing):
    """Members the audit changed unnoticed (38 of 40): each now a failing drift check."""
    base = _shipped_doc()
    new = _shipped_doc()
    mutate(new)
    ids = _drift(new, base)
    assert failing in ids and ids[failing].status == "fail", sorted(i for i, c in ids.items() if c.status == "fail")
    assert all(c.status == "pass" for c in _drift(base, _shipped_doc()).values())


def test_a_baseline_leaving_out_a_section_does_not_cover_it():
    """A baseline listing no claims, or with the LMI reduced to its status: the change of a
    claim verdict or an LMI number is not silently passed (issue 26, part 7)."""
    new = _shipped_doc()
    new["claims"][0]["verdict"] = "changed"
    new["lmi"]["margin"] = new["lmi"]["margin"] * 2 if new["lmi"].get("margin") else 1.0
    base = _shipped_doc()
    base["claims"] = []
    ids = _drift(new, base)
    assert ids["drift.coverage.claims"].status == "fail" and "holds no claims" in ids["drift.coverage.claims"].detail
    base = _shipped_doc()
    base["lmi"] = {"status": base["lmi"]["status"]}
    ids = _drift(new, base)
    assert ids["drift.coverage.lmi"].status == "fail" and "leaves out" in ids["drift.coverage.lmi"].detail


# --------------------------------------------------------------------------- thresholds

@pytest.mark.parametrize("gain_file,key", [
    ("[falsify]\nfield_excursion = 99\n[sim.terrain]\nerror_tolerance = 1\n", "falsify.field_excursion"),
    ("[sim.cylinder]\nposition_resolution = 10.0\n", "sim.cylinder.position_resolution"),
    ("[sim.vehicle]\nspeed_per_mm = 100.0\n", "sim.vehicle.speed_per_mm"),
])
def test_a_gain_file_cannot_move_a_threshold(tmp_path, capsys, gain_file, key):
    """The audit's gain files that relaxed the gate without touching specs.* (issue 26,
    part 3): exit 2 naming the key; the same values from --policy are accepted."""
    f = tmp_path / "gains.toml"
    f.write_text(gain_file)
    code, err = _run(["gate", str(f)], capsys)
    assert code == 2 and f"key '{key}': is a threshold input of the gate" in err and "--policy" in err, err
    _one_clear_line(err)
    code, err = _run(["gate", "--set", f"{key}=1.0"], capsys)
    assert code == 2 and "threshold input" in err, err
    from windrower_verify.config import load_config, load_policy
    pol = tmp_path / "policy.toml"
    pol.write_text(gain_file)
    assert set(load_policy(pol)) >= {key}
    assert load_config(None, (), allow_specs=False, policy=pol).get_path(key) == load_policy(pol)[key]


def _ends(key, nominal):
    """The values of ``key`` at its domain's ends (just inside an open bound)."""
    import math
    d = D.DOMAINS[key]
    if d.kind == D.BOOLEAN:
        return [not nominal]
    if d.kind == D.CHOICE:
        return [c for c in d.choices if c != nominal]
    if d.kind not in (D.REAL, D.INTEGER, D.REAL_LIST):
        return []
    lo = -1e300 if d.lo is None else math.nextafter(d.lo, math.inf) if d.lo_open else d.lo
    hi = 1e300 if d.hi is None else math.nextafter(d.hi, -math.inf) if d.hi_open else d.hi
    if d.kind == D.INTEGER:
        lo, hi = int(math.ceil(lo)), int(math.floor(hi))
    if d.kind == D.REAL_LIST:
        return [[float(lo)] * len(nominal), [float(hi)] * len(nominal)]
    return [lo, hi]


def test_no_check_limit_moves_with_a_key_outside_the_policy(shipped_checked):
    """Every key outside specs.* and the threshold inputs at each end of its domain: the gate
    over the same results gives every check the limit of the shipped design (the limits
    are read from specs.* and the policy only).  Limits the analyses write into the results
    (the steady-state limit) read the threshold inputs, which the gate refuses above."""
    from windrower_verify import gate as G
    from windrower_verify.config import default_params
    from windrower_verify.config.shipped import shipped_flat
    base = default_params()
    flat = shipped_flat()
    nominal = {c.id: c.limit for c in G.run_gate(base, results=shipped_checked).checks}
    tried = 0
    for key in sorted(D.DOMAINS):
        if key.startswith("specs.") or key in D.THRESHOLD_INPUTS or key not in flat:
            continue
        for end in _ends(key, flat[key]):
            p = base.with_overrides({key: end}, check_domain=False)
            moved = {c.id: (nominal.get(c.id), c.limit) for c in G.run_gate(p, results=shipped_checked).checks
                     if c.limit != nominal.get(c.id)}
            assert not moved, (key, end, moved)
            tried += 1
    assert tried > 200


def test_the_limit_check_fails_on_a_limit_read_from_a_gain_key(shipped_checked, monkeypatch):
    """The test above can fail: a check whose limit reads a plant key is caught."""
    from windrower_verify import gate as G
    from windrower_verify.config import default_params
    import windrower_verify.gate.checks as C
    real = C._margin_check

    def leaky(lid, L, blame, specs, which, _real=real):
        c = _real(lid, L, blame, specs, which)
        if c.limit is not None:
            import dataclasses
            c = dataclasses.replace(c, limit=c.limit * blame.params.current.plant_gain / 0.05)
        return c
    monkeypatch.setattr(C, "_margin_check", leaky)
    monkeypatch.setattr(G, "_margin_check", leaky)
    a = {c.id: c.limit for c in G.run_gate(default_params(), results=shipped_checked).checks}
    b = {c.id: c.limit for c in G.run_gate(default_params().with_overrides({"current.plant_gain": 0.06}),
                                           results=shipped_checked).checks}
    assert a != b


# --------------------------------------------------------------------------- an instant command line

_LIGHT = textwrap.dedent("""
    import contextlib, io, sys
    from windrower_verify import cli
    heavy = ("numba", "scipy", "control", "sympy", "cvxpy", "matplotlib")
    for argv in (["--help"], ["--version"], ["gate", "--help"], ["rlocus", "current", "--branch", "2", "--out", "x.svg"],
                 ["sweep", "current", "--branch", "2", "--grid", "current.kpi=0:1:3", "--out", "x.json"],
                 ["gate", "--set", "bogus=1"], ["analyze", "--json", "/nonexistent/x.json"], ["claims", "--set", "x=1"],
                 ["falsify", "--seed", "-1", "--out", "x.json"], ["montecarlo", "--out", "/nonexistent/x.json"],
                 ["simulate", "--replay", "/nonexistent.json"], ["sensitivity", "--key", "bogus"]):
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            code = cli.main(argv)
        assert code in (0, 2), (argv, code)
        loaded = [m for m in heavy if m in sys.modules]
        assert not loaded, (argv, loaded)
    print("light")
""")


def test_help_version_and_usage_errors_import_nothing_heavy():
    """Issue 24, part 1: parsing, --help, --version and usage errors before any heavy import."""
    r = subprocess.run([sys.executable, "-c", _LIGHT], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "light", r.stderr[-2000:]
