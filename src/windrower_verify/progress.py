"""Progress on stderr: the one facility every command uses.

A command's stages and chunk counts go to **stderr only** (stdout and every output file
are the same bytes with or without it), in one of three modes:

``"bar"``
    a rich progress display (the current stage, a bar for chunked work, the elapsed
    time), transient: it is gone when the command ends.  Chosen when stderr is a terminal.
``"lines"``
    plain timestamped stage lines, e.g. ``[12:01:03] analyze: robust intervals ...``,
    and for chunked work a line at every tenth of the chunks, so that a CI log never
    looks hung.  Chosen when stderr is not a terminal.
``"off"``
    nothing (``--quiet``), and the default for library calls: only the command line
    (:func:`windrower_verify.cli.main`) turns progress on, with :func:`session`.

Code anywhere in the suite reports through the module functions :func:`stage` (a new
stage) and :class:`ChunkBar` (chunks of a long loop); both are no-ops outside a session,
except that a :class:`ChunkBar` outside a session keeps its library behaviour (a rich
bar when stderr is a terminal, :func:`progress_enabled`).
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from typing import Iterator, TextIO

MODES = ("bar", "lines", "off")

__all__ = ["MODES", "Reporter", "session", "stage", "current", "ChunkBar", "progress_enabled", "choose_mode"]


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def choose_mode(*, quiet: bool = False, stream: TextIO | None = None) -> str:
    """``"off"`` when quiet; ``"bar"`` on a terminal; ``"lines"`` otherwise."""
    if quiet:
        return "off"
    return "bar" if _isatty(sys.stderr if stream is None else stream) else "lines"


class Reporter:
    """Progress of one command (``label``, e.g. ``"analyze"``) in one mode.

    ``clock`` returns the wall-clock text of a stage line (``HH:MM:SS`` by default);
    ``stream`` is stderr unless given (tests pass a StringIO)."""

    def __init__(self, label: str, mode: str, *, stream: TextIO | None = None, clock=None):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
        self.label = label
        self.mode = mode
        self.stream = stream
        self.clock = clock or (lambda: time.strftime("%H:%M:%S"))
        self._live = None
        self._stage_task = None
        if mode == "bar":
            from rich.console import Console
            from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
            console = Console(file=self.stream, stderr=self.stream is None)
            self._live = Progress(SpinnerColumn(), TextColumn(f"[bold]{label}[/] {{task.description}}"),
                                  BarColumn(), TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                                  console=console, transient=True,
                                  redirect_stdout=False, redirect_stderr=False)
            self._live.start()
            self._stage_task = self._live.add_task("", total=None)

    def _out(self) -> TextIO:
        return sys.stderr if self.stream is None else self.stream

    def line(self, msg: str) -> None:
        """One timestamped line (lines mode); nothing in the other modes."""
        if self.mode == "lines":
            out = self._out()
            out.write(f"[{self.clock()}] {self.label}: {msg}\n")
            out.flush()

    def stage(self, msg: str) -> None:
        """A new stage of the command."""
        if self.mode == "bar":
            self._live.update(self._stage_task, description=msg)
        else:
            self.line(msg)

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None


_CURRENT: Reporter | None = None


def current() -> Reporter | None:
    """The reporter of the running command, or None outside a :func:`session`."""
    return _CURRENT


@contextmanager
def session(label: str, *, quiet: bool = False, mode: str | None = None, stream: TextIO | None = None,
            clock=None) -> Iterator[Reporter]:
    """Progress for one command: :func:`stage` and :class:`ChunkBar` report to it."""
    global _CURRENT
    rep = Reporter(label, mode or choose_mode(quiet=quiet, stream=stream), stream=stream, clock=clock)
    prev, _CURRENT = _CURRENT, rep
    try:
        yield rep
    finally:
        _CURRENT = prev
        rep.close()


def stage(msg: str) -> None:
    """Report a new stage of the running command (nothing outside a session); usable as
    the ``progress`` callback of :func:`windrower_verify.results.build_results`."""
    if _CURRENT is not None:
        _CURRENT.stage(msg)


def progress_enabled(progress: bool | None, n_chunks: int) -> bool:
    """Whether a :class:`ChunkBar` outside a session draws a rich bar: ``progress``
    True/False forces it (for more than one chunk); None: only on a terminal, with CI
    unset, for 16 chunks or more."""
    if progress is not None:
        return bool(progress) and n_chunks > 1
    if os.environ.get("CI"):
        return False
    return _isatty(sys.stderr) and n_chunks >= 16


class ChunkBar:
    """Chunks of a long loop (``advance()`` after each, ``close()`` at the end).

    Inside a session: a bar in the session's display (bar mode), a line at every tenth
    of the chunks (lines mode), nothing (off).  Outside one: a transient rich bar when
    ``enabled`` (see :func:`progress_enabled`), else nothing."""

    def __init__(self, enabled: bool, total: int, label: str):
        self.total, self.label, self.done = int(total), label, 0
        self.p = None
        self.rep = _CURRENT
        self._own = False
        self._next_line = 1
        if self.rep is not None:
            if self.rep.mode == "bar":
                self.p = self.rep._live
                self.t = self.p.add_task(label, total=self.total)
            elif self.rep.mode == "lines" and self.total > 1:
                self.rep.line(f"{label}: {self.total} chunks")
        elif enabled:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
            self.p = Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed}/{task.total} chunks"),
                              TimeRemainingColumn(), console=Console(stderr=True), transient=True,
                              redirect_stdout=False, redirect_stderr=False)
            self.p.start()
            self._own = True
            self.t = self.p.add_task(label, total=total)

    def advance(self):
        self.done += 1
        if self.p is not None:
            self.p.advance(self.t)
        elif self.rep is not None and self.rep.mode == "lines" and self.total > 1:
            # a line at every tenth of the chunks (and at the last)
            if self.done * 10 >= self._next_line * self.total or self.done == self.total:
                self.rep.line(f"{self.label}: {self.done}/{self.total} chunks")
                while self._next_line * self.total <= self.done * 10:
                    self._next_line += 1

    def close(self):
        if self.p is not None:
            if self._own:
                self.p.stop()
            else:
                self.p.remove_task(self.t)
            self.p = None
