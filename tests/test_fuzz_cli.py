"""The fuzz harness driven by the argument parser and the document schemas (issue 26, part 8).

Every command and option is enumerated from :func:`windrower_verify.cli.build_parser` and
every JSON document kind from :data:`windrower_verify.results_schema.DOCUMENTS`, so a new
option or input file is fuzzed without anyone remembering to add it.  Each option gets
the hostile values of its kind (a path: empty, a FIFO, a directory, a missing directory, a
read-only file, a 300-character name; a number: 0, -1, 1e300, NaN, a 400-digit integer,
text; a scheduler, a choice, a repeated item: text and junk) and is run through
``cli.main`` in this process with the commands' work replaced by a sentinel: a run either
ends with exit 2 (one line, no traceback) before any work, or reaches the work (the input
was valid), within a per-run alarm (a hang is a failure).  Nothing is computed.

The default run draws a seeded sample (hypothesis, derandomised, about 15 CPU-s); the
exhaustive run over every (command, option, hostile value) is marked ``slow`` and runs
when ``WINDROWER_FUZZ_ALL=1`` is set (``WINDROWER_FUZZ_ALL=1 python -m pytest -m slow
tests/test_fuzz_cli.py -s`` prints the counts per surface).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import stat
from collections import Counter
from datetime import timedelta
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from windrower_verify import cli
from windrower_verify.results_schema import DOCUMENTS, parse_document
from windrower_verify.config import ConfigError

REPORTS = Path(__file__).resolve().parents[1] / "reports"
EXAMPLE = {"results": REPORTS / "results.json", "falsification": REPORTS / "falsification.json",
           # a valid study document (the 0.2 release's, for an earlier configuration): the reader's example
           "sensitivity": Path(__file__).resolve().parent / "data" / "sensitivity-example.json"}
HANG_SECONDS = 20


class WorkStarted(Exception):
    """Raised where a command's work begins: the input passed every check."""


#: Where each command's work starts (module, attribute); replaced by the sentinel.
WORK = (("windrower_verify.results", "build_results"), ("windrower_verify.claims", "decide"),
        ("windrower_verify.analysis.rootlocus", "locus"),
        ("windrower_verify.analysis.rootlocus", "cascade_pair"),
        ("windrower_verify.sim.scenarios", "run_scenario"), ("windrower_verify.sim", "run_scenario"),
        ("windrower_verify.analysis.montecarlo", "replay_run"), ("windrower_verify.analysis.montecarlo", "campaign"),
        ("windrower_verify.analysis.sweep", "sweep"), ("windrower_verify.falsify.search", "falsify"),
        ("windrower_verify.falsify.replay", "replay"), ("windrower_verify.sensitivity", "perturbations"))


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    ap = cli.build_parser()
    return dict(next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction)).choices)


def _kind(act: argparse.Action) -> str | None:
    """The hostile-value family of an option, from its parser declaration."""
    if isinstance(act, (argparse._HelpAction, argparse._VersionAction, argparse._StoreTrueAction)):
        return None
    if getattr(act.type, "path_option", False):
        return "dir" if act.metavar == "DIR" else "path"
    if getattr(act.type, "domain_option", None):
        return "number"
    if getattr(act.type, "scheduler_option", False):
        return "scheduler"
    if act.choices:
        return "choice"
    return "text"


def _options() -> list[tuple[str, str, str]]:
    """(command, option or positional dest, kind) of every argument of every command."""
    out = []
    for name, sub in _subparsers().items():
        for act in sub._actions:
            kind = _kind(act)
            if kind is not None:
                out.append((name, act.option_strings[-1] if act.option_strings else act.dest, kind))
    return out


OPTIONS = _options()

HOSTILE = {
    "path": ("", " ", "{fifo}", "{dir}", "{missing}/x.json", "{readonly}", "{tmp}/" + "n" * 300 + ".json",
             "{tmp}/x.bogus"),
    "dir": ("", " ", "{fifo}", "{dir}", "{missing}/x", "{readonly}", "{tmp}/" + "n" * 300),
    "number": ("0", "-1", "1e300", "nan", "1" * 400, "text", "2.5", ""),
    "scheduler": ("", "text", "tcp://", "local" * 100),
    "choice": ("", "bogus", "1" * 400, "-1"),
    "text": ("", "=", "nan", "1" * 400, "current.kpi=nan", "x" * 5000, "current.kpi=1e300", "specs.model=1"),
}


def _required(command: str, skip: str) -> list[str]:
    """Valid-looking values for the arguments the command requires, other than ``skip``."""
    sub = _subparsers()[command]
    out = []
    for act in sub._actions:
        name = act.option_strings[-1] if act.option_strings else act.dest
        if not act.required or name == skip:
            continue
        if act.option_strings:
            value = "current.kpi=0:1:3" if act.dest == "grid" else "{tmp}/out" + (
                ".svg" if command == "rlocus" else ".json")
            out += [name, value]
        elif act.nargs is None:
            out.append(next(iter(act.choices)) if act.choices else "current")
    if command == "simulate" and skip != "scenario":
        out.insert(0, "velocity-step")
    # options the command (not the parser) requires, so that valid values reach the work
    for opt, value in {"falsify": (("--out", "{tmp}/cex.json"), ("--all", None)),
                       "simulate": (("--out", "{tmp}/run.csv"),)}.get(command, ()):
        if opt != skip and not (opt == "--all" and skip in ("requirements", "--list")):
            out += [opt] if value is None else [opt, value]
    return out


@pytest.fixture(scope="module")
def places(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzcli")
    os.mkfifo(d / "fifo.json")
    (d / "dir").mkdir()
    ro = d / "readonly.json"
    ro.write_text("{}")
    ro.chmod(stat.S_IRUSR)
    return {"tmp": str(d), "fifo": str(d / "fifo.json"), "dir": str(d / "dir"), "missing": str(d / "missing"),
            "readonly": str(ro)}


@contextlib.contextmanager
def _sentinels(monkeypatch):
    import importlib

    def stop(*_a, **_k):
        raise WorkStarted
    for mod, attr in WORK:
        monkeypatch.setattr(importlib.import_module(mod), attr, stop, raising=False)
    yield


class _Hang(BaseException):
    pass


def _alarm(_signum, _frame):
    raise _Hang


def run_one(argv: list[str]) -> tuple[str, str]:
    """('exit2' | 'work' | 'exit0' | 'exit1' | 'traceback' | 'hang', detail) of one run."""
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_SECONDS)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = cli.main(argv)
    except WorkStarted:
        return "work", ""
    except _Hang:
        return "hang", " ".join(argv)[:200]
    except Exception as exc:  # noqa: BLE001 - the point: any other exception is a traceback
        return "traceback", f"{type(exc).__name__}: {exc}"[:300]
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    text = err.getvalue()
    if code == 2:
        lines = [ln for ln in text.splitlines() if ln.startswith("error:")]
        if len(lines) != 1 or "Traceback" in text or len(lines[0]) > cli.MAX_MESSAGE_CHARS + 10:
            return "traceback", f"exit 2 without one clear line: {text[:300]!r}"
        return "exit2", lines[0]
    return f"exit{code}", text[:200]


def _argv(command: str, option: str, value: str, places: dict) -> list[str]:
    sub = _subparsers()[command]
    act = next(a for a in sub._actions if (a.option_strings[-1] if a.option_strings else a.dest) == option)
    req = [x.format(**places) for x in _required(command, option)]
    v = value.format(**places) if "{" in value else value
    if act.option_strings:
        return [command, *req, option, v]
    return [command, v, *req]


def _allowed(kind: str, value: str, outcome: str) -> bool:
    """Whether ``outcome`` is acceptable for a hostile ``value`` of ``kind`` ("dir": a path
    option naming a directory, which may exist)."""
    if outcome in ("traceback", "hang"):
        return False
    refused = {"path": ("", " ", "{fifo}", "{dir}", "{missing}/x.json"), "dir": ("", " ", "{fifo}"),
               "number": ("-1", "1e300", "nan", "1" * 400, "text", "2.5", ""),
               "scheduler": ("", "text", "local" * 100)}
    if value in refused.get(kind, ()):
        return outcome == "exit2"
    return True


def campaign(cases, places, monkeypatch) -> tuple[Counter, list]:
    counts: Counter = Counter()
    bad = []
    with _sentinels(monkeypatch):
        for command, option, kind, value in cases:
            outcome, detail = run_one(_argv(command, option, value, places))
            counts[(command, outcome)] += 1
            if not _allowed(kind, value, outcome):
                bad.append((command, option, value[:40], outcome, detail))
    return counts, bad


_CASES = [(c, o, k, v) for c, o, k in OPTIONS for v in HOSTILE[k]]


def test_the_harness_sees_every_command_and_option():
    """Derived from the parser: a new option is fuzzed without being listed here."""
    commands = {c for c, _, _ in OPTIONS}
    assert commands == set(cli.COMMANDS)
    for must in (("falsify", "--seed", "number"), ("falsify", "--budget", "number"), ("gate", "--json", "path"),
                 ("montecarlo", "--runs", "number"), ("montecarlo", "--scheduler", "scheduler"),
                 ("simulate", "--replay", "path"), ("gate", "--falsify-budget", "number")):
        assert must in OPTIONS, must
    assert len(_CASES) > 300


@settings(max_examples=int(os.environ.get("WINDROWER_FUZZ_EXAMPLES", "90")), derandomize=True, database=None,
          deadline=timedelta(seconds=HANG_SECONDS), suppress_health_check=list(HealthCheck))
@given(case=st.sampled_from(_CASES))
def test_fuzz_every_option_from_the_parser(case, places, monkeypatch):
    counts, bad = campaign([case], places, monkeypatch)
    assert not bad, bad


def test_the_harness_fails_on_a_traceback(places, monkeypatch):
    """The harness can fail: an option whose check raises is reported as a traceback."""
    def broken(text):
        raise RuntimeError("boom")
    real = cli._path_arg
    monkeypatch.setattr(cli, "_path_arg", broken)
    try:
        outcome, detail = run_one(["analyze", "--json", "x.json"])
    finally:
        monkeypatch.setattr(cli, "_path_arg", real)
    assert outcome in ("traceback", "exit2")          # argparse turns a type error into a usage error
    with _sentinels(monkeypatch):
        monkeypatch.setattr(cli, "cmd_claims", lambda args: 1 / 0)
        monkeypatch.setitem(cli.COMMANDS, "claims", lambda args: 1 / 0)
        assert run_one(["claims"])[0] == "traceback"


def test_a_cache_directory_the_file_system_refuses_is_a_usage_error(places):
    """Found by the longer run: ``analyze --cache-dir`` with a 400-character name traced back
    (``OSError: File name too long`` from ``Path.exists``); now exit 2, the name shortened."""
    for d in ("1" * 400, places["fifo"], places["missing"] + "/x"):
        with pytest.raises(cli.UsageError, match="--cache-dir") as exc:
            cli._cache(argparse.Namespace(no_cache=False, cache_dir=d))
        assert len(str(exc.value)) < 300


# --------------------------------------------------------------------------- documents

def _json_paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k in ("figure_data", "per_run", "history", "checks", "config", "versions"):
                continue
            yield prefix + (k,)
            yield from _json_paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:2]):
            yield prefix + (i,)
            yield from _json_paths(v, prefix + (i,))


_DOCS = {k: json.loads(EXAMPLE[k].read_text()) for k in DOCUMENTS}
#: Members of each kind fuzzed: an even spread of at most about 150 per kind (the results
#: document has thousands, and one parse of it costs 30-70 ms).
_DOC_PATHS = {k: (lambda ps: ps[::max(1, len(ps) // 150)])(sorted(_json_paths(d), key=str))
              for k, d in _DOCS.items()}
_HOSTILE_JSON = ("0", "-1", "1e300", "NaN", "1" * 400, '"text"', "null", "[]", "{}", "true", "1e7")


def _mutate(kind: str, path: tuple, literal: str) -> str:
    """The example document of ``kind`` with the member at ``path`` replaced by ``literal``
    (JSON text, so NaN and a 400-digit integer are written as a careless tool would)."""
    import copy
    doc = copy.deepcopy(_DOCS[kind])
    node = doc
    for k in path[:-1]:
        node = node[k]
    marker = "__HOSTILE__"
    node[path[-1]] = marker
    return json.dumps(doc).replace(json.dumps(marker), literal)


def test_every_document_kind_is_fuzzed():
    assert set(_DOCS) == set(DOCUMENTS) and all(len(p) > 10 for p in _DOC_PATHS.values())


@settings(max_examples=int(os.environ.get("WINDROWER_FUZZ_EXAMPLES", "40")), derandomize=True, database=None,
          deadline=timedelta(seconds=HANG_SECONDS), suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_fuzz_every_document_kind(data):
    """A member of each document kind replaced by a hostile value: a ConfigError naming the
    file, or a document that validates (its replay, report and drift then read it)."""
    kind = data.draw(st.sampled_from(sorted(DOCUMENTS)))
    path = data.draw(st.sampled_from(_DOC_PATHS[kind]))
    literal = data.draw(st.sampled_from(_HOSTILE_JSON))
    try:
        doc = parse_document(_mutate(kind, path, literal), kind, file="doc.json")
    except ConfigError as exc:
        assert exc.file == "doc.json" and "Traceback" not in str(exc)
        return
    assert isinstance(doc, dict)


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("WINDROWER_FUZZ_ALL"), reason="the exhaustive run: set WINDROWER_FUZZ_ALL=1")
def test_fuzz_exhaustively_and_count(places, monkeypatch, capsys):
    """Every (command, option, hostile value) and every (document kind, member, hostile value);
    prints the counts per surface: inputs tried / exit 2 / reached the work / tracebacks / hangs."""
    counts, bad = campaign(_CASES, places, monkeypatch)
    docs: Counter = Counter()
    for kind in DOCUMENTS:
        for path in _DOC_PATHS[kind]:
            for literal in _HOSTILE_JSON:
                try:
                    parse_document(_mutate(kind, path, literal), kind, file="doc.json")
                    docs[(kind, "valid")] += 1
                except ConfigError:
                    docs[(kind, "exit2")] += 1
                except Exception as exc:  # noqa: BLE001
                    docs[(kind, "traceback")] += 1
                    bad.append((kind, path, literal, type(exc).__name__))
    with capsys.disabled():
        print("\nsurface: tried / exit2 / work / traceback / hang")
        for command in sorted({c for c, _ in counts}):
            row = {o: counts[(command, o)] for o in ("exit2", "work", "exit0", "exit1", "traceback", "hang")}
            print(f"  {command}: {sum(row.values())} / {row['exit2']} / {row['work'] + row['exit0'] + row['exit1']} "
                  f"/ {row['traceback']} / {row['hang']}")
        for kind in sorted(DOCUMENTS):
            print(f"  document {kind}: {docs[(kind, 'valid')] + docs[(kind, 'exit2')] + docs[(kind, 'traceback')]} "
                  f"/ {docs[(kind, 'exit2')]} / {docs[(kind, 'valid')]} valid / {docs[(kind, 'traceback')]} / 0")
    assert not bad, bad[:10]


# --------------------------------------------------------------------------- the longer run

_COMBO_COUNTS: Counter = Counter()


def _combo_argv(command: str, chosen: list[tuple[str, str]], places: dict) -> list[str]:
    """The command with hostile values for several of its arguments at once (the others the
    valid-looking required ones)."""
    sub = _subparsers()[command]
    names = {o for o, _ in chosen}
    req = _required(command, "")
    # drop a required option (and its value) that is among the hostile ones
    kept, i = [], 0
    while i < len(req):
        if req[i] in names:
            i += 2 if i + 1 < len(req) and not req[i + 1].startswith("--") else 1
            continue
        kept.append(req[i])
        i += 1
    positional, optional = [], []
    for option, value in chosen:
        act = next(a for a in sub._actions if (a.option_strings[-1] if a.option_strings else a.dest) == option)
        v = value.format(**places) if "{" in value else value
        if act.option_strings:
            optional += [option, v]
        else:
            positional.append(v)
            kept = [x for x in kept if x != (next(iter(act.choices)) if act.choices else "current")] \
                if command != "simulate" else [x for x in kept if x != "velocity-step"]
    return [command, *positional, *[x.format(**places) for x in kept], *optional]


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("WINDROWER_FUZZ_ALL"), reason="the longer run: set WINDROWER_FUZZ_ALL=1")
@settings(max_examples=int(os.environ.get("WINDROWER_FUZZ_COMBOS", "600")), derandomize=True, database=None,
          deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_fuzz_option_combinations(data, places, monkeypatch):
    """Hypothesis over every command: one to three of its arguments hostile at once (the
    exhaustive run above takes one at a time); never a traceback or a hang."""
    command = data.draw(st.sampled_from(sorted({c for c, _, _ in OPTIONS})))
    opts = [(o, k) for c, o, k in OPTIONS if c == command]
    chosen = data.draw(st.lists(st.sampled_from(opts), min_size=1, max_size=3, unique_by=lambda x: x[0]))
    picked = [(o, data.draw(st.sampled_from(HOSTILE[k]))) for o, k in chosen]
    with _sentinels(monkeypatch):
        outcome, detail = run_one(_combo_argv(command, picked, places))
    _COMBO_COUNTS[(command, outcome)] += 1
    assert outcome not in ("traceback", "hang"), (command, picked, detail)


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("WINDROWER_FUZZ_ALL"), reason="the longer run: set WINDROWER_FUZZ_ALL=1")
def test_fuzz_option_combinations_counts(capsys):
    """Prints the longer run's counts per command: tried / exit 2 / reached the work / tracebacks / hangs."""
    assert _COMBO_COUNTS, "run with test_fuzz_option_combinations first (the same session)"
    with capsys.disabled():
        print("\ncombinations: tried / exit2 / work / traceback / hang")
        for command in sorted({c for c, _ in _COMBO_COUNTS}):
            row = {o: _COMBO_COUNTS[(command, o)] for o in ("exit2", "work", "exit0", "exit1", "traceback", "hang")}
            print(f"  {command}: {sum(row.values())} / {row['exit2']} / {row['work'] + row['exit0'] + row['exit1']} "
                  f"/ {row['traceback']} / {row['hang']}")
    assert not any(_COMBO_COUNTS[(c, o)] for c, o in _COMBO_COUNTS if o in ("traceback", "hang"))
