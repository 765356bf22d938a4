"""The input error (exit code 2) and the one safe way to read an input file.

:class:`ConfigError` carries the file, the line where it is known and the key; the CLI
prints it and exits with 2.  :func:`read_input_text` reads a small text input (a TOML
configuration, a policy, a baseline) without ever blocking or exhausting memory: the
path is opened non-blocking and checked to be a regular file *before* anything is read,
so a FIFO, a directory or a device is an error rather than a hang.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path


class ConfigError(ValueError):
    """A configuration or input error (exit code 2 at the CLI)."""

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None,
                 key: str | None = None):
        self.file, self.line, self.key, self.reason = file, line, key, message
        where = file or "<config>"
        if line is not None:
            where += f":{line}"
        prefix = f"{where}: " + (f"key '{key}': " if key else "")
        super().__init__(prefix + message)


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_input_text(path: str | Path, *, what: str, max_bytes: int, key: str | None = None) -> str:
    """The UTF-8 text (without a byte-order mark) of a regular file of at most ``max_bytes``
    bytes, or :class:`ConfigError`.

    Parameters
    ----------
    path : str or Path
        The file to read.
    what : str
        What the file is, for messages (e.g. ``"configuration"``, ``"baseline"``).
    max_bytes : int
        Larger files are refused (inputs of this suite are small; the limit keeps a
        mistaken path, e.g. a disk image, from being read into memory).
    key : str, optional
        The option that named the file (e.g. ``"--baseline"``), named in messages.

    Notes
    -----
    The file is opened with ``O_NONBLOCK`` and checked with ``fstat`` on the open
    descriptor, so a FIFO is refused without waiting for a writer and no other file can
    be swapped in between the check and the read.
    """
    p = str(path)
    if not p:
        raise ConfigError(f"expected a {what} file name, found an empty string", file="<empty>", key=key)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        raise ConfigError(f"{what} file not found", file=p, key=key) from None
    except IsADirectoryError:
        raise ConfigError(f"{what} path is a directory, expected a file", file=p, key=key) from None
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(f"{what} file cannot be opened ({reason})", file=p, key=key) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{what} path is {_kind(st.st_mode)}, expected a regular file", file=p, key=key)
        if st.st_size > max_bytes:
            raise ConfigError(f"{what} file has {st.st_size} bytes, more than the limit of {max_bytes}",
                              file=p, key=key)
        chunks, total = [], 0
        while True:
            try:
                chunk = os.read(fd, 1 << 16)
            except OSError as exc:
                raise ConfigError(f"{what} file cannot be read ({exc.strerror})", file=p, key=key) from None
            if not chunk:
                break
            total += len(chunk)
            if total > max_bytes:
                raise ConfigError(f"{what} file has more than the limit of {max_bytes} bytes", file=p, key=key)
            chunks.append(chunk)
    finally:
        os.close(fd)
    data = b"".join(chunks)
    try:
        return data.decode("utf-8-sig")     # a leading byte-order mark is dropped
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} file is not UTF-8 text ({exc.reason} at byte {exc.start})",
                          file=p, key=key) from None
