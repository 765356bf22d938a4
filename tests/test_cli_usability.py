"""The command line as users meet it: --version, help with descriptions and examples,
options that do not apply, text wrapped at word boundaries, progress on stderr."""

from __future__ import annotations

import argparse
import io
import re

import pytest

from windrower_verify import __version__, progress
from windrower_verify.cli import build_parser, main

STAGE = re.compile(r"^\[\d\d:\d\d:\d\d\] (\w+): \S", re.M)


def _subparsers(parser: argparse.ArgumentParser) -> dict:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


# --------------------------------------------------------------------------- --version, help

def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"windrower-verify {__version__}"


def _options_without_help(p: argparse.ArgumentParser) -> list:
    return [a.option_strings or [a.dest] for a in p._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
            and (not a.help or a.help == argparse.SUPPRESS)]


def test_every_subcommand_has_a_description_an_example_and_help_on_every_option():
    parser = build_parser()
    assert not _options_without_help(parser)
    subs = _subparsers(parser)
    assert {"analyze", "claims", "rlocus", "gate", "report", "simulate", "falsify", "montecarlo", "sweep"} <= set(subs)
    for name, p in subs.items():
        assert p.description and len(p.description.split()) >= 15, f"{name}: no one-paragraph description"
        assert p.epilog and "examples:" in p.epilog, f"{name}: no examples in the epilog"
        assert f"windrower-verify {name}" in p.epilog, f"{name}: the example does not run {name}"
        assert not _options_without_help(p), f"{name}: options without help: {_options_without_help(p)}"
        # the help text keeps the examples' lines as written
        text = p.format_help()
        assert f"  windrower-verify {name}" in text, name


def test_every_key_in_the_help_texts_exists_and_a_near_miss_finds_the_run_key(capsys):
    """Issue 25: `simulate --help` gave `--set sim.terrain.scale=0.5`, an unknown key, and the
    did-you-mean did not suggest `montecarlo.run.terrain_scale`.  Every `--set KEY=` and
    `--grid KEY=` of every command's help (options and examples) names a configuration key."""
    import re
    from windrower_verify.config import known_keys
    keys = set(known_keys())
    seen = []
    for name, p in _subparsers(build_parser()).items():
        for key in re.findall(r"--(?:set|grid)[ =]([a-z_][a-z0-9_]*(?:\.[a-z0-9_]+)+)=", p.format_help()):
            seen.append(key)
            assert key in keys, f"{name} --help names the unknown key {key!r}"
    assert "montecarlo.run.terrain_scale" in seen and len(seen) >= 5, seen
    assert main(["simulate", "montecarlo-run", "--set", "sim.terrain.scale=0.5", "--out", "run.csv"]) == 2
    err = capsys.readouterr().err
    assert "unknown key" in err and "'montecarlo.run.terrain_scale'" in err and "Traceback" not in err, err


def test_help_exits_0_and_shows_the_example(capsys):
    assert main(["rlocus", "--help"]) == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "windrower-verify rlocus cylinder --branch 3" in out
    assert "--branch" in out and "cylinder loop only" in out


# --------------------------------------------------------------------------- options that do not apply

@pytest.mark.parametrize("argv, words", [
    (["rlocus", "velocity", "--branch", "2", "--out", "x.svg"], "apply to the cylinder loop only"),
    (["rlocus", "current", "--region", "A", "--out", "x.svg"], "apply to the cylinder loop only"),
    (["rlocus", "current", "--variant", "with_delay", "--out", "x.svg"], "has variants 'paper', 'with_filter'"),
    (["rlocus", "cylinder", "--branch", "2", "--variant", "with_delay", "--out", "x.svg"], "no variant 'with_delay'"),
    (["sweep", "velocity.with_delay", "--branch", "2", "--grid", "velocity.kp=0:1:3", "--out", "x.json"],
     "full loop name"),
    (["sweep", "cylinder.branch1.B", "--variant", "paper", "--grid", "cylinder.branch1.kcp=0:1:3",
      "--out", "x.json"], "full loop name"),
    (["simulate", "--list", "--out", "x.csv"], "--out does not apply to --list"),
    (["simulate", "--replay", "x.json", "--set", "current.kpi=3"], "--set does not apply to --replay"),
    (["simulate", "montecarlo-run", "--plot", "x.png", "--out", "x.csv"], "--plot does not apply"),
    (["simulate", "velocity-step", "--set", "montecarlo.run.terrain_scale=1", "--out", "x.csv"],
     "read by `windrower-verify simulate montecarlo-run` only"),
    (["analyze", "--set", "montecarlo.run.delay_shift=0.01"], "montecarlo.run.delay_shift is read by"),
    (["gate", "--set", "montecarlo.run.delay_shift=0.01"], "montecarlo.run.delay_shift is read by"),
    (["falsify", "--list", "--budget", "3"], "--budget does not apply to --list"),
    (["falsify", "VEL-SSE", "--all", "--out", "x.json"], "not both"),
])
def test_options_that_do_not_apply_are_rejected(argv, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


# --------------------------------------------------------------------------- words kept whole

def test_truncate_and_wrap_keep_words_whole():
    from windrower_verify.textwrap_words import truncate_words, wrap
    s = "the analysis gives 0.8511 + j0.1301 against the printed poles 0.85 +/- j0.13 within precision"
    for n in range(8, len(s) + 2):
        t = truncate_words(s, n)
        assert len(t) <= n or " " not in t
        kept = t.removesuffix(" …").split()
        assert kept == s.split()[:len(kept)], (n, t)          # whole words, in order
    assert truncate_words("short", 10) == "short"
    long = "x" * 50 + " tail"
    assert truncate_words(long, 10) == "x" * 50 + "…"      # the first word is never cut
    lines = wrap("a-hyphenated-identifier-longer-than-the-width then words", 12)
    assert lines[0] == "a-hyphenated-identifier-longer-than-the-width"


def test_gate_detail_is_shortened_at_a_word():
    from windrower_verify.gate.checks import short
    s = " ".join(f"word{i}" for i in range(80))
    out = short(s, 60)
    assert out.endswith(" …") and len(out) <= 60
    assert out.removesuffix(" …").split() == s.split()[:len(out.removesuffix(" …").split())]


def test_claims_table_wraps_at_word_boundaries(shipped_results):
    from windrower_verify.summary import format_claims
    claims = [dict(c) for c in shipped_results["claims"]]
    claims[0]["note"] = claims[0]["note"] + " " + "a-very-long-hyphenated-token-" * 6 + "end"
    text = format_claims(claims, width=90)
    words_in = set()
    for c in claims:
        words_in.update(c["note"].split())
        words_in.update(str(c["computed"]).split())
        words_in.update((c["id"], c["verdict"]))
    words_out = set(text.split()) - {"id", "verdict", "computed", "verdicts:"}
    words_out = {w for w in words_out if not set(w) <= {"-"} and not re.fullmatch(r"\d+,?", w)}
    cut = sorted(w for w in words_out if w not in words_in and w.rstrip(",") not in
                 {k for c in claims for k in (c["verdict"],)})
    assert not cut, f"words cut mid-word: {cut[:10]}"


def test_markdown_summary_cells_are_not_cut():
    from windrower_verify.gate.outputs import summary_markdown
    from windrower_verify.gate.records import FAIL, PASS, Check, GateResult
    detail = " ".join(f"part{i}" for i in range(120))
    res = GateResult((Check("stability.current", FAIL, detail), Check("margins.current", PASS, "ok")))
    md = summary_markdown(res)
    assert detail in md


# --------------------------------------------------------------------------- progress on stderr

def test_stage_lines_on_stderr_and_quiet(tmp_path, capsys):
    argv = ["sweep", "current", "--grid", "current.kpi=0:40:41", "--out", str(tmp_path / "a.json")]
    assert main(argv) == 0
    cap = capsys.readouterr()
    stages = STAGE.findall(cap.err)
    assert stages and set(stages) == {"sweep"}, cap.err
    assert "[" not in cap.out                                 # stage lines never on stdout
    first = (tmp_path / "a.json").read_bytes()
    for quiet in (["--quiet"] + argv, argv + ["--quiet"], ["-q"] + argv):
        assert main(quiet) == 0
        q = capsys.readouterr()
        assert q.err == "" and q.out == cap.out                # the same stdout, no progress
        assert (tmp_path / "a.json").read_bytes() == first


def test_chunk_lines_and_bar_in_one_facility():
    buf = io.StringIO()
    with progress.session("montecarlo", mode="lines", stream=buf, clock=lambda: "12:01:03"):
        progress.stage("robust intervals ...")
        bar = progress.ChunkBar(False, 20, "montecarlo")
        for _ in range(20):
            bar.advance()
        bar.close()
    lines = buf.getvalue().splitlines()
    assert lines[0] == "[12:01:03] montecarlo: robust intervals ..."
    assert lines[1] == "[12:01:03] montecarlo: montecarlo: 20 chunks"
    assert lines[-1] == "[12:01:03] montecarlo: montecarlo: 20/20 chunks"
    assert 5 <= len(lines) <= 13                              # a line at every tenth, not every chunk
    # outside a session: silent (library use)
    progress.stage("nothing")
    # quiet: silent
    buf = io.StringIO()
    with progress.session("analyze", quiet=True, stream=buf):
        progress.stage("x")
        b = progress.ChunkBar(False, 5, "x")
        b.advance()
        b.close()
    assert buf.getvalue() == ""
    # the rich bar (a terminal): the stage and a chunk task in one display, gone at the end
    buf = io.StringIO()
    with progress.session("report", mode="bar", stream=buf):
        progress.stage("figures")
        b = progress.ChunkBar(False, 3, "sweep")
        b.advance()
        b.close()
    assert "[12:" not in buf.getvalue()


def test_choose_mode():
    class Tty(io.StringIO):
        def isatty(self):
            return True
    assert progress.choose_mode(stream=Tty()) == "bar"
    assert progress.choose_mode(stream=io.StringIO()) == "lines"
    assert progress.choose_mode(quiet=True, stream=Tty()) == "off"
