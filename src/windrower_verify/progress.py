"""Progress bars for long runs (rich, on stderr): on a terminal only, never when CI is set."""

from __future__ import annotations

import os
import sys


def progress_enabled(progress: bool | None, n_chunks: int) -> bool:
    """``progress`` True/False forces it (for more than one chunk); None: only on a
    terminal, with CI unset, for 16 chunks or more."""
    if progress is not None:
        return bool(progress) and n_chunks > 1
    if os.environ.get("CI"):
        return False
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    return tty and n_chunks >= 16


class ChunkBar:
    """A transient rich bar counting chunks; a no-op when disabled."""

    def __init__(self, enabled: bool, total: int, label: str):
        self.p = None
        if enabled:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
            self.p = Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed}/{task.total} chunks"),
                              TimeRemainingColumn(), console=Console(stderr=True), transient=True)
            self.p.start()
            self.t = self.p.add_task(label, total=total)

    def advance(self):
        if self.p is not None:
            self.p.advance(self.t)

    def close(self):
        if self.p is not None:
            self.p.stop()
