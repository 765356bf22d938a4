"""Output paths checked before work; atomic files and directories; temporaries always removed."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from windrower_verify import outputs
from windrower_verify.config import ConfigError

SRC = str(Path(outputs.__file__).resolve().parents[1])


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_check_output_path_accepts_and_refuses(tmp_path):
    assert outputs.check_output_path(tmp_path / "a.svg", suffixes=(".svg", ".png")) == tmp_path / "a.svg"
    assert outputs.check_output_path(tmp_path / "A.PNG", suffixes=(".svg", ".png"))
    cases = [
        (tmp_path / "a.jpg", "ending in .svg or .png"),
        (tmp_path / "missing" / "a.svg", "does not exist"),
        (tmp_path, "is a directory"),
        ("", "empty"),
        ("/proc/a.svg", "not writable"),
    ]
    (tmp_path / "file").write_text("x")
    cases.append((tmp_path / "file" / "a.svg", "not a directory"))
    fifo = tmp_path / "pipe.svg"
    os.mkfifo(fifo)
    cases.append((fifo, "FIFO"))
    for path, words in cases:
        with pytest.raises(ConfigError) as exc:
            outputs.check_output_path(path, suffixes=(".svg", ".png"), what="--plot")
        assert words in str(exc.value) and exc.value.key == "--plot", (path, str(exc.value))


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only-mode directories")
def test_check_output_path_unwritable_directory(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(ConfigError, match="not writable"):
            outputs.check_output_path(d / "x.json")
    finally:
        d.chmod(0o700)


def test_atomic_write_replaces_whole_and_leaves_no_temporary(tmp_path):
    f = tmp_path / "out.json"
    outputs.atomic_write_text(f, "old\n")
    outputs.atomic_write_text(f, "new\n")
    assert f.read_text() == "new\n"
    assert f.stat().st_mode & 0o777 == 0o666 & ~outputs._umask()      # not mkstemp's 0o600
    with pytest.raises(RuntimeError):
        with outputs.atomic_path(f) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("killed while writing")
    assert f.read_text() == "new\n"
    assert sorted(os.listdir(tmp_path)) == ["out.json"]


def test_atomic_write_into_missing_directory_is_an_input_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot be written"):
        outputs.atomic_write_bytes(tmp_path / "nope" / "x.bin", b"1")


def test_atomic_path_keeps_the_suffix_for_format_detection(tmp_path):
    import numpy as np
    f = tmp_path / "map.npz"
    with outputs.atomic_path(f) as tmp:
        assert tmp.suffix == ".npz" and tmp.parent == tmp_path
        np.savez(tmp, a=np.arange(3))
    assert np.load(f)["a"].tolist() == [0, 1, 2]
    assert sorted(os.listdir(tmp_path)) == ["map.npz"]


def _report(d: Path, text: str) -> None:
    (d / "figures").mkdir()
    (d / "figures" / "f.svg").write_text(text)
    (d / "index.html").write_text(text)


ALLOWED = ("index.html", "figures", "report.md", "results.json")


def test_atomic_directory_swaps_whole_trees(tmp_path):
    out = tmp_path / "report"
    with outputs.atomic_directory(out, allowed=ALLOWED) as d:
        _report(d, "one")
    assert (out / "figures" / "f.svg").read_text() == "one"
    with outputs.atomic_directory(out, allowed=ALLOWED) as d:
        assert not (d / "index.html").exists()
        _report(d, "two")
    assert (out / "index.html").read_text() == "two" and (out / "figures" / "f.svg").read_text() == "two"
    with pytest.raises(KeyboardInterrupt):
        with outputs.atomic_directory(out, allowed=ALLOWED) as d:
            _report(d, "three")
            raise KeyboardInterrupt
    assert (out / "index.html").read_text() == "two"
    assert sorted(os.listdir(tmp_path)) == ["report"]


def test_atomic_directory_refuses_a_directory_with_other_files(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(ConfigError, match="thesis.tex"):
        outputs.check_output_dir(out, allowed=ALLOWED)
    with pytest.raises(ConfigError, match="thesis.tex"):
        with outputs.atomic_directory(out, allowed=ALLOWED):
            pass
    assert (out / "thesis.tex").read_text() == "precious"
    with pytest.raises(ConfigError, match="does not exist"):
        outputs.check_output_dir(tmp_path / "a" / "b")
    (tmp_path / "plain").write_text("x")
    with pytest.raises(ConfigError, match="not a directory"):
        outputs.check_output_dir(tmp_path / "plain")


def test_atomic_directory_recovers_from_a_kill_between_the_renames(tmp_path):
    """Without an atomic exchange a kill between the two renames leaves the path absent;
    the next call restores the complete new tree (or else the previous one)."""
    out = tmp_path / "report"
    pid = _dead_pid()
    ready = tmp_path / f".report.wv-ready-{pid}-abcd"
    ready.mkdir()
    _report(ready, "new")
    old = tmp_path / f".report.wv-old-{pid}-abcd"
    old.mkdir()
    _report(old, "old")
    with outputs.atomic_directory(out, allowed=ALLOWED) as d:
        assert (out / "index.html").read_text() == "new"     # restored before the next write
        _report(d, "next")
    assert (out / "index.html").read_text() == "next"
    assert sorted(os.listdir(tmp_path)) == ["report"]


def test_sigkill_while_writing_keeps_the_previous_report(tmp_path):
    out = tmp_path / "report"
    with outputs.atomic_directory(out, allowed=ALLOWED) as d:
        _report(d, "before")
    code = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {SRC!r})
        from windrower_verify import outputs
        with outputs.atomic_directory({str(out)!r}, allowed={ALLOWED!r}) as d:
            (d / "index.html").write_text("half")
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    assert subprocess.run([sys.executable, "-c", code]).returncode == -signal.SIGKILL
    assert (out / "index.html").read_text() == "before"
    assert any("wv-tmp" in n for n in os.listdir(tmp_path))       # the killed run's leftover
    with outputs.atomic_directory(out, allowed=ALLOWED) as d:
        _report(d, "after")
    assert sorted(os.listdir(tmp_path)) == ["report"]              # removed by the next run


def test_temporary_directory_is_removed_on_error_and_stale_ones_swept(tmp_path):
    with pytest.raises(ValueError):
        with outputs.temporary_directory("wv-figs-", dir=tmp_path) as d:
            (d / "x").write_text("1")
            raise ValueError
    assert not d.exists()
    stale = tmp_path / f"wv-figs-wv-tmp-{_dead_pid()}-zzzz"
    stale.mkdir()
    old = time.time() - 2 * outputs.STALE_SECONDS
    os.utime(stale, (old, old))
    fresh = tmp_path / f"wv-figs-wv-tmp-{_dead_pid()}-yyyy"
    fresh.mkdir()                                                  # too recent to be judged stale
    with outputs.temporary_directory("wv-figs-", dir=tmp_path):
        pass
    assert not stale.exists() and fresh.exists()


def test_sigterm_removes_the_temporary_directory(tmp_path):
    code = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {SRC!r})
        from windrower_verify import outputs
        with outputs.exit_on_signals():
            with outputs.temporary_directory("wv-figs-", dir={str(tmp_path)!r}) as d:
                print(d, flush=True)
                time.sleep(30)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    path = Path(p.stdout.readline().strip())
    assert path.exists()
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=20) == 128 + signal.SIGTERM
    assert not path.exists()


def test_atomic_directory_without_the_exchange(tmp_path, monkeypatch):
    """File systems without renameat2's exchange: two renames, the same result."""
    monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    out = tmp_path / "report"
    for text in ("one", "two"):
        with outputs.atomic_directory(out, allowed=ALLOWED) as d:
            _report(d, text)
    assert (out / "index.html").read_text() == "two"
    assert sorted(os.listdir(tmp_path)) == ["report"]


def test_exchange_is_atomic_here(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(); b.mkdir()
    (a / "A").write_text("a")
    if not outputs._exchange(a, b):
        pytest.skip("this file system has no renameat2 exchange (the two-rename path is tested above)")
    assert (b / "A").exists() and not (a / "A").exists()
