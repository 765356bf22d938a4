"""Output files and directories: checked before work, written atomically, temporaries always removed.

* :func:`check_output_path` / :func:`check_output_dir` raise
  :class:`~windrower_verify.config.ConfigError` (exit code 2) *before* any analysis runs
  when an output cannot be written (missing or unwritable directory, wrong suffix, a
  directory where a file is expected).
* :func:`check_distinct` refuses two outputs naming one file; :func:`check_append_path`
  checks a file appended to (``$GITHUB_STEP_SUMMARY``), never blocking on a FIFO.
* :func:`atomic_write_many` writes several files all or none (a command's outputs).
* :func:`atomic_write_bytes`, :func:`atomic_write_text` and :func:`atomic_path` write a
  temporary file in the destination's directory, ``fsync`` it and ``os.replace`` it over
  the destination: a reader (or a run killed at any moment) sees the previous file or
  the new one, never a part.  The temporary is removed on every exit path.
* :func:`atomic_directory` does the same for a whole directory (a report): the new tree
  is written into a hidden sibling and swapped in with one atomic exchange
  (``renameat2(RENAME_EXCHANGE)`` on Linux).  Where the file system lacks the exchange,
  two renames are used; a kill between them (a window of two system calls) leaves the
  destination path absent but both trees whole on disk, and the next
  :func:`atomic_directory` on the same destination restores it (the new tree if it was
  complete, else the previous one).
* :func:`temporary_directory` is removed on exit, on an exception and, inside
  :func:`exit_on_signals`, on SIGINT / SIGTERM / SIGHUP (exit 130 / 143 / 129);
  a directory left by a run killed with SIGKILL is removed by the next run (it is named
  after its process, which must be gone, and untouched for :data:`STALE_SECONDS`).

Notes
-----
Atomicity holds on one local POSIX file system.  ``os.replace`` replaces a symbolic link
at the destination by a regular file; :func:`atomic_directory` follows a symbolic link
to its directory and swaps there.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import secrets
import shutil
import signal
import stat
import tempfile
import threading
import time
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Sequence

from .config.errors import ConfigError

__all__ = ["check_output_path", "check_output_dir", "check_distinct", "check_append_path", "atomic_write_bytes",
           "atomic_write_text", "atomic_write_many", "append_text", "atomic_path", "atomic_directory",
           "temporary_directory", "exit_on_signals", "Interrupted", "SIGNAL_EXIT", "STALE_SECONDS"]

#: A leftover temporary of a dead process is removed once untouched this long (seconds).
STALE_SECONDS = 600.0

_TMP, _OLD, _READY = "wv-tmp", "wv-old", "wv-ready"


# --------------------------------------------------------------------------- checks before work

def _probe_writable(directory: Path) -> str | None:
    """None if a file can be created in ``directory``, else the reason."""
    try:
        fd, name = tempfile.mkstemp(prefix=".wv-probe-", dir=directory)
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)
    return None


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _check_parent(p: Path, what: str) -> None:
    parent = p.parent
    shown = str(parent) if str(parent) else "."
    try:
        st = os.stat(parent)
    except FileNotFoundError:
        raise ConfigError(f"the directory '{shown}' does not exist (create it first)", file=str(p), key=what) from None
    except OSError as exc:
        raise ConfigError(f"the directory '{shown}' cannot be used ({exc.strerror})", file=str(p), key=what) from None
    if not stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"'{shown}' is not a directory", file=str(p), key=what)
    why = _probe_writable(parent)
    if why:
        raise ConfigError(f"the directory '{shown}' is not writable ({why})", file=str(p), key=what)


def check_output_path(path: str | os.PathLike, *, suffixes: Iterable[str] | None = None,
                      what: str = "--out") -> Path:
    """The output file path, checked before any work.

    Parameters
    ----------
    path : path-like
        The file to be written.
    suffixes : iterable of str, optional
        Accepted suffixes with their dot, e.g. ``(".svg", ".png")`` (compared ignoring case).
    what : str
        The option that names the file, used as the key of the error.

    Returns
    -------
    Path
        ``Path(path)``.

    Raises
    ------
    ConfigError
        When the name is empty, the suffix is not one of ``suffixes``, the path is a
        directory or another non-regular file, or its directory is missing or not
        writable (tested by creating and removing a hidden file there).
    """
    text = os.fspath(path) if not isinstance(path, str) else path
    if not text or not str(text).strip():
        raise ConfigError("expected a file name, found an empty string", file="<empty>", key=what)
    p = Path(text)
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        st = None                       # the parent check says what is wrong
    except OSError as exc:
        raise ConfigError(f"cannot be used as an output ({exc.strerror})", file=str(p), key=what) from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"is {_kind(st.st_mode)}, expected a file name (a regular file is replaced)",
                          file=str(p), key=what)
    if suffixes is not None:
        allowed = tuple(x.lower() for x in suffixes)
        if p.suffix.lower() not in allowed:
            raise ConfigError(f"expected a file name ending in {' or '.join(allowed)}, found '{p.name}'",
                              file=str(p), key=what)
    _check_parent(p, what)
    return p


def check_distinct(paths: Mapping[str, str | os.PathLike | None]) -> None:
    """ConfigError when two outputs name one file.

    ``paths`` maps the option (e.g. ``"--json"``) to its path (``None``: not given).  Paths
    are compared after resolving symbolic links and ``..``, so ``a.json`` and ``./x/../a.json``
    are one file; without this check the last writer would silently win.
    """
    seen: dict[str, str] = {}
    for what, path in paths.items():
        if path is None:
            continue
        real = os.path.realpath(os.fspath(path))
        if real in seen:
            raise ConfigError(f"names the same file as {seen[real]}; give each output its own path",
                              file=os.fspath(path), key=what)
        seen[real] = what


def check_append_path(path: str | os.PathLike, *, what: str) -> Path:
    """A file that output is appended to (``$GITHUB_STEP_SUMMARY``), checked before any work.

    It may be missing (it is created) or a regular file; a FIFO, a directory or a device is
    refused (appending to a FIFO would wait for a reader), and so is a missing or
    unwritable directory.  Appending is not atomic: :func:`append_text` writes one block.
    """
    text = os.fspath(path)
    if not text or not text.strip():
        raise ConfigError("expected a file name, found an empty string", file="<empty>", key=what)
    p = Path(text)
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:
        raise ConfigError(f"cannot be used as an output ({exc.strerror})", file=str(p), key=what) from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"is {_kind(st.st_mode)}, expected a regular file to append to", file=str(p), key=what)
    if st is not None and not os.access(p, os.W_OK):
        raise ConfigError("is not writable", file=str(p), key=what)
    _check_parent(p, what)
    return p


def append_text(path: str | os.PathLike, text: str, *, what: str) -> None:
    """Append ``text`` to a regular file (created if missing), never blocking on a FIFO."""
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(os.fspath(path), flags, 0o666)
    except OSError as exc:
        why = "a FIFO (named pipe) without a reader" if exc.errno == errno.ENXIO else exc.strerror
        raise ConfigError(f"cannot be appended to ({why})", file=os.fspath(path), key=what) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"is {_kind(st.st_mode)}, expected a regular file to append to",
                              file=os.fspath(path), key=what)
        data = text.encode("utf-8")
        while data:
            n = os.write(fd, data)
            data = data[n:]
    except OSError as exc:
        raise ConfigError(f"cannot be appended to ({exc.strerror})", file=os.fspath(path), key=what) from None
    finally:
        os.close(fd)


def check_output_dir(path: str | os.PathLike, *, allowed: Iterable[str] | None = None,
                     what: str = "--out") -> Path:
    """The output directory (e.g. a report's), checked before any work.

    The directory itself may be missing (it is created); its parent must exist and be
    writable.  An existing directory is replaced as a whole by :func:`atomic_directory`,
    so it must hold only the entries named in ``allowed`` (e.g. a previous report's),
    or nothing: a directory with other files is refused rather than deleted.

    Raises
    ------
    ConfigError
        On an empty name, a non-directory at the path, other entries in it, or a
        missing or unwritable parent.
    """
    text = os.fspath(path) if not isinstance(path, str) else path
    if not text or not str(text).strip():
        raise ConfigError("expected a directory name, found an empty string", file="<empty>", key=what)
    try:
        p = _real_dir(Path(text))
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:
        raise ConfigError(f"cannot be used as an output directory ({exc.strerror})", file=str(text), key=what) from None
    if st is not None:
        if not stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"exists and is {_kind(st.st_mode)}, not a directory", file=str(text), key=what)
        _check_entries(p, allowed, str(text), what)
    _check_parent(p, what)
    return Path(text)


def _real_dir(p: Path) -> Path:
    """``p`` with a symbolic link at its end followed, and made absolute."""
    p = Path(os.path.abspath(p))
    if p.is_symlink():
        p = Path(os.path.realpath(p))
    return p


def _check_entries(p: Path, allowed: Iterable[str] | None, shown: str, what: str) -> None:
    ok = set(allowed or ())
    try:
        names = sorted(n for n in os.listdir(p) if not _is_ours(n))
    except OSError as exc:
        raise ConfigError(f"cannot be listed ({exc.strerror})", file=shown, key=what) from None
    extra = [n for n in names if n not in ok]
    if extra:
        listed = ", ".join(extra[:5]) + (", ..." if len(extra) > 5 else "")
        raise ConfigError(f"exists and holds entries that are not this output's ({listed}); it would be "
                          "replaced as a whole: choose a new or empty directory", file=shown, key=what)


# --------------------------------------------------------------------------- temporaries

def _is_ours(name: str) -> bool:
    return any(f".{tag}-" in name for tag in (_TMP, _OLD, _READY)) or name.startswith(".wv-probe-")


def _tag(kind: str) -> str:
    return f"{kind}-{os.getpid()}-{secrets.token_hex(4)}"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def _owner_pid(name: str, kind: str) -> int | None:
    i = name.find(f"{kind}-")
    if i < 0:
        return None
    rest = name[i + len(kind) + 1:].split("-", 1)[0]
    return int(rest) if rest.isdigit() else None


def _stale(path: Path, kind: str, now: float, min_age: float = 0.0) -> bool:
    """Left by a process that is gone (and untouched for ``min_age`` seconds)."""
    pid = _owner_pid(path.name, kind)
    if pid is None or _pid_alive(pid):
        return False
    if min_age <= 0:
        return True
    try:
        return now - os.lstat(path).st_mtime > min_age
    except OSError:
        return False


def _remove(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink()


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    """The process's umask, read without changing it where /proc allows (thread-safe)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, what: str = "--out") -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) that replaces ``path`` on success.

    For writers that want a file name (``fig.savefig(tmp)``, ``np.savez(tmp, ...)``): the
    temporary keeps the destination's suffix so that format detection and ``.npz``
    naming behave as for the destination.  On an exception the temporary is removed and
    the destination left as it was.

    Raises
    ------
    ConfigError
        When the temporary cannot be created or moved into place (``OSError``).
    """
    dest = Path(path)
    directory = dest.parent if str(dest.parent) else Path(".")
    tmp = directory / f".{dest.stem}.{_tag(_TMP)}{dest.suffix}"
    try:
        yield tmp
        if not tmp.exists():
            raise ConfigError("the writer produced no file", file=str(dest), key=what)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, dest)
        _fsync_dir(directory)
    except OSError as exc:
        raise ConfigError(f"cannot be written ({exc.strerror or exc})", file=str(dest), key=what) from None
    finally:
        with contextlib.suppress(OSError):
            if tmp.exists():
                tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, what: str = "--out") -> Path:
    """Write ``data`` to ``path`` atomically (temporary in the same directory, fsync, replace).

    Returns
    -------
    Path
        ``Path(path)``.

    Raises
    ------
    ConfigError
        When the file cannot be written (the destination is then unchanged).
    """
    dest = Path(path)
    with atomic_path(dest, what=what) as tmp:
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o600)
        except OSError as exc:
            raise ConfigError(f"cannot be written ({exc.strerror})", file=str(dest), key=what) from None
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return dest


def atomic_write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8",
                      what: str = "--out") -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded (UTF-8 unless told; newlines as given)."""
    return atomic_write_bytes(path, text.encode(encoding), what=what)


def atomic_write_many(items: Sequence[tuple[str | os.PathLike, bytes, str]]) -> list[Path]:
    """Write several files all or none: ``[(path, data, what), ...]``.

    Every file is written to a temporary beside its destination and synced first; only
    when all are on disk are they moved into place, one ``os.replace`` each (a rename,
    which needs no space).  A full disk or any other error while writing leaves every
    destination as it was and removes the temporaries.

    Raises
    ------
    ConfigError
        Naming the file that could not be written (and its option).
    """
    staged: list[tuple[Path, Path, str]] = []
    try:
        for path, data, what in items:
            dest = Path(path)
            directory = dest.parent if str(dest.parent) else Path(".")
            tmp = directory / f".{dest.stem}.{_tag(_TMP)}{dest.suffix}"
            staged.append((tmp, dest, what))
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o600)
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
                os.chmod(tmp, 0o666 & ~_umask())
            except OSError as exc:
                raise ConfigError(f"cannot be written ({exc.strerror or exc}); no output was replaced",
                                  file=str(dest), key=what) from None
        for tmp, dest, what in staged:
            try:
                os.replace(tmp, dest)
            except OSError as exc:
                raise ConfigError(f"cannot be written ({exc.strerror or exc})", file=str(dest), key=what) from None
            _fsync_dir(dest.parent if str(dest.parent) else Path("."))
        return [dest for _, dest, _ in staged]
    finally:
        for tmp, _, _ in staged:
            with contextlib.suppress(OSError):
                if tmp.exists():
                    tmp.unlink()


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux ``renameat2``); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EXDEV, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _siblings(dest: Path, kind: str) -> list[Path]:
    prefix = f".{dest.name}.{kind}-"
    try:
        return sorted(dest.parent / n for n in os.listdir(dest.parent) if n.startswith(prefix))
    except OSError:
        return []


def _recover(dest: Path) -> None:
    """Finish or undo a swap a killed run left half done, then remove its leftovers."""
    now = time.time()
    if not dest.exists():
        for kind in (_READY, _OLD):      # a complete new tree first, else the previous one
            done = [p for p in _siblings(dest, kind) if _stale(p, kind, now)]
            if done:
                os.rename(done[-1], dest)
                break
    for kind in (_TMP, _OLD, _READY):
        for p in _siblings(dest, kind):
            if _stale(p, kind, now):
                _remove(p)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, *, allowed: Iterable[str] | None = None,
                     what: str = "--out") -> Iterator[Path]:
    """A fresh directory to write ``path``'s new contents into, swapped in whole on success.

    Yields a hidden sibling ``.NAME.wv-tmp-PID-XXXX``.  On a normal exit it is renamed
    ready, then exchanged with ``path`` atomically (or, without ``renameat2``, moved in
    with two renames) and the previous tree removed.  On an exception (or a signal under
    :func:`exit_on_signals`) the new tree is removed and ``path`` left as it was.

    Parameters
    ----------
    path : path-like
        The destination directory; created if missing.
    allowed : iterable of str, optional
        Entry names an existing destination may hold (see :func:`check_output_dir`).

    Notes
    -----
    With the exchange, a kill at any moment leaves the previous tree or the new one at
    ``path``.  Without it, a kill between the two renames leaves ``path`` absent for a
    moment; the next call on the same ``path`` restores it.
    """
    dest = _real_dir(Path(path))
    shown = os.fspath(path)
    try:
        _recover(dest)
    except OSError as exc:
        raise ConfigError(f"cannot be prepared ({exc.strerror})", file=shown, key=what) from None
    if dest.exists():
        if not dest.is_dir():
            raise ConfigError("exists and is not a directory", file=shown, key=what)
        _check_entries(dest, allowed, shown, what)
    _check_parent(dest, what)
    tmp = dest.parent / f".{dest.name}.{_tag(_TMP)}"
    ready = None
    try:
        os.mkdir(tmp, 0o777)
        yield tmp
        ready = dest.parent / f".{dest.name}.{_tag(_READY)}"
        os.rename(tmp, ready)
        _fsync_dir(dest.parent)
        if dest.exists() and _exchange(ready, dest):
            _fsync_dir(dest.parent)
            _remove(ready)              # now the previous tree
        elif dest.exists():
            old = dest.parent / f".{dest.name}.{_tag(_OLD)}"
            os.rename(dest, old)
            os.rename(ready, dest)      # the window: between these two renames
            _fsync_dir(dest.parent)
            _remove(old)
        else:
            os.rename(ready, dest)
            _fsync_dir(dest.parent)
        ready = None
    except OSError as exc:
        raise ConfigError(f"cannot be written ({exc.strerror or exc})", file=shown, key=what) from None
    finally:
        _remove(tmp)
        if ready is not None:
            _remove(ready)


@contextlib.contextmanager
def temporary_directory(prefix: str = "wv-", *, dir: str | os.PathLike | None = None) -> Iterator[Path]:
    """A temporary directory, removed on exit whatever happens.

    Named ``PREFIX wv-tmp-PID-XXXX`` in ``dir`` (default the system's temporary
    directory); leftovers of the same prefix from processes that are gone (killed with
    SIGKILL) are removed first, once untouched for :data:`STALE_SECONDS`.
    """
    base = Path(dir) if dir is not None else Path(tempfile.gettempdir())
    now = time.time()
    with contextlib.suppress(OSError):
        for n in os.listdir(base):
            if n.startswith(f"{prefix}{_TMP}-") and _stale(base / n, _TMP, now, STALE_SECONDS):
                _remove(base / n)
    path = Path(tempfile.mkdtemp(prefix=f"{prefix}{_TMP}-{os.getpid()}-", dir=base))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


#: The exit code of each signal :func:`exit_on_signals` handles (128 + the signal's number).
SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}


class Interrupted(SystemExit):
    """Raised in the main thread by a handled signal: ``code`` is 128 + its number."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum

    @property
    def name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:  # pragma: no cover
            return f"signal {self.signum}"


@contextlib.contextmanager
def exit_on_signals(signals: Iterable[int] = tuple(SIGNAL_EXIT)) -> Iterator[None]:
    """Turn SIGINT, SIGTERM and SIGHUP into :class:`Interrupted` (``SystemExit(128 + signum)``)
    so that every ``finally`` block (temporaries, half-written outputs) runs.

    Without it SIGTERM ends Python without running ``finally`` blocks, leaking
    temporaries, and SIGINT prints a ``KeyboardInterrupt`` traceback.  A second signal
    while the first unwinds is ignored, so that the cleanup it started completes.
    Installed only in the main thread; the previous handlers are restored.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired: list[int] = []

    def handler(signum, _frame):
        if fired:
            return                       # already unwinding: let the cleanup finish
        fired.append(signum)
        raise Interrupted(signum)

    previous = {}
    for s in signals:
        with contextlib.suppress(OSError, ValueError):
            previous[s] = signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(s, h)
