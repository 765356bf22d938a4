"""Incremental analyses: each step of the results document cached by what it read.

A step (a loop's analysis, the valve regions and the LMI, the validation runs, ...) is run
on a :class:`TracedParams` view of the configuration that records every key the step
reads, with its value; the result is stored under the hash of

* the step's name and its other arguments,
* the code version (a hash of every file of the package, :func:`code_version`),
* the environment (every package that can change a number, the BLAS kernel:
  :func:`windrower_verify.environment.fingerprint`),
* and the keys it read with their values.

A later run looks the step up with the values its configuration has at those keys: the
same values give the stored result (the same bytes: results are pickled, floats exactly),
any other value, any change of the code or of a dependency recomputes it.  The keys are
the ones the step actually read, not a declared list that could miss one; a step that
reads a whole section (iterates it, calls ``to_dict``, compares trees) depends on all of
it, and a tree derived with ``with_overrides`` records the keys of every rule between keys
the overridden ones enter.

The cache lives in a directory the user names (``--cache-dir``, or
``WINDROWER_VERIFY_CACHE_DIR``; default under the platform's user cache directory,
``$XDG_CACHE_HOME/windrower_verify`` or ``~/.cache/windrower_verify``) and is switched off
with ``--no-cache``.  CI can persist the directory between runs.  Entries are written
atomically; an unreadable entry is a miss.  Only the cache's own files are read from it:
point it at a directory you own (entries are pickles).
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from .config import Params

#: The root of a section read whole.
WHOLE = ""

ENV_DIR = "WINDROWER_VERIFY_CACHE_DIR"
#: Entries kept per step and code version (the oldest beyond are removed).
MAX_ENTRIES_PER_STEP = 64


def default_directory() -> Path:
    if os.environ.get(ENV_DIR):
        return Path(os.environ[ENV_DIR])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "windrower_verify"


_CODE_VERSION: str | None = None


def code_version() -> str:
    """sha256 of every file of the installed package (sources, shipped configuration,
    templates), in path order: any edit of the code invalidates every entry."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for p in sorted(root.rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts and p.suffix in (".py", ".toml", ".j2", ".css", ".txt"):
                h.update(str(p.relative_to(root)).encode())
                h.update(b"\0")
                h.update(p.read_bytes())
                h.update(b"\0")
        _CODE_VERSION = h.hexdigest()
    return _CODE_VERSION


_ENVIRONMENT: str | None = None


def environment_key() -> str:
    """The environment's fingerprint (package versions, BLAS kernel, Python, machine) as a hash."""
    global _ENVIRONMENT
    if _ENVIRONMENT is None:
        from . import environment
        v = environment.environment_versions()
        _ENVIRONMENT = hashlib.sha256(json.dumps(v, sort_keys=True).encode()).hexdigest()
    return _ENVIRONMENT


# --------------------------------------------------------------------------- tracing

class Tracer:
    """The keys a step read, with the values it saw (canonical JSON text).

    ``captures``: the open :func:`memo` computations; each collects the keys read while it
    runs, so that a later step taking the memo's value without computing it can be charged
    with the same reads."""

    def __init__(self) -> None:
        self.reads: dict[str, str] = {}
        self.captures: list[dict[str, str]] = []

    def record(self, path: str, value: Any) -> None:
        if path in self.reads and all(path in c for c in self.captures):
            return
        self.record_text(path, _canonical(value))

    def record_text(self, path: str, text: str) -> None:
        self.reads.setdefault(path, text)
        for c in self.captures:
            c.setdefault(path, text)


def _canonical(value: Any) -> str:
    if isinstance(value, Params):
        value = value.to_dict()
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=repr)


def _leaves(p: Params, prefix: str) -> Iterator[tuple[str, Any]]:
    for k in p:
        v = Params.__getitem__(p, k)
        sub = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Params):
            yield from _leaves(v, sub)
        else:
            yield sub, v


class TracedParams(Params):
    """A view of a :class:`Params` tree that records each key read into a :class:`Tracer`.

    ``masked`` are keys whose value came from ``with_overrides`` (derived from keys already
    recorded): reading them records nothing."""

    __slots__ = ("_tracer", "_masked")

    def __init__(self, real: Params, tracer: Tracer, masked: frozenset = frozenset()):  # noqa: D107
        object.__setattr__(self, "_data", real._data)
        object.__setattr__(self, "_path", real._path)
        object.__setattr__(self, "_tracer", tracer)
        object.__setattr__(self, "_masked", masked)

    def _is_masked(self, dotted: str) -> bool:
        m = self._masked
        if not m:
            return False
        if dotted in m:
            return True
        parts = dotted.split(".")
        return any(".".join(parts[:i]) in m for i in range(1, len(parts)))

    def _wrap(self, key: str, value: Any) -> Any:
        dotted = f"{self._path}.{key}" if self._path else key
        if isinstance(value, Params):
            return TracedParams(value, self._tracer, self._masked)
        if not self._is_masked(dotted):
            self._tracer.record(dotted, value)
        return value

    def _record_whole(self) -> None:
        """This section read whole: every leaf below it (less the masked ones)."""
        for dotted, value in _leaves(Params(self._data, self._path), self._path):
            if not self._is_masked(dotted):
                self._tracer.record(dotted, value)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            value = self._data[name]
        except KeyError:
            raise AttributeError(f"no parameter {self._path + '.' if self._path else ''}{name}") from None
        return self._wrap(name, value)

    def __getitem__(self, key: str) -> Any:
        return self._wrap(key, self._data[key])

    def __iter__(self):
        self._record_whole()
        return iter(self._data)

    def __len__(self) -> int:
        self._record_whole()
        return len(self._data)

    def __contains__(self, key) -> bool:
        return key in self._data  # the key set is fixed by the code (the shipped tree)

    def __hash__(self) -> int:
        self._record_whole()
        return Params.__hash__(self)

    def __eq__(self, other) -> bool:
        self._record_whole()
        if isinstance(other, TracedParams):
            other._record_whole()
        return Params.__eq__(self, other)

    def __reduce__(self):
        return (Params, (Params(self._data, self._path).to_dict(), self._path))

    def to_dict(self) -> dict:
        self._record_whole()
        return Params.to_dict(self)

    def with_overrides(self, overrides: Mapping[str, Any], *, check_domain: bool = True) -> Params:
        new = untraced(self).with_overrides(overrides, check_domain=check_domain)
        keys = frozenset(overrides)
        if check_domain:  # the rules between keys that the overridden ones enter were checked
            from .config.domains import RULES
            for rule in RULES:
                if any(k in keys or any(k.startswith(o + ".") for o in keys) for k in rule.keys):
                    for k in rule.keys:
                        if k not in keys:
                            try:
                                self.get_path(k)
                            except (KeyError, AttributeError):
                                pass
        return TracedParams(new, self._tracer, self._masked | keys)


def untraced(params: Params) -> Params:
    """The tree behind a :class:`TracedParams` view (reading it records nothing); a plain
    :class:`Params` as it is."""
    if isinstance(params, TracedParams):
        real = object.__new__(Params)
        object.__setattr__(real, "_data", params._data)
        object.__setattr__(real, "_path", params._path)
        return real
    return params


def memo(store: dict, key: Any, params: Params, fn: Callable[[], Any], size: int) -> Any:
    """``store[key]``, computing ``fn()`` when absent (the ``size`` newest kept): the memo of a
    pure function of the tree ``params`` (``key`` names the tree exactly, e.g. the
    :func:`~windrower_verify.config.config_hash` of :func:`untraced` ``params``).

    Under a step's tracing the computation's reads are kept with the value, and a step that
    takes the value from the memo is charged with them: a step depends on what its value was
    computed from, whoever computed it first.  The keys the computing view masked (derived
    by ``with_overrides`` from keys that view's step recorded) are kept too: a later view that
    does not mask them is charged with their values.  A value computed untraced has no record
    of its reads: a traced step taking it depends on the whole tree."""
    tracer = params._tracer if isinstance(params, TracedParams) else None
    if key in store:
        value, reads, masked = store[key]
        if tracer is not None:
            if reads is None:
                params._record_whole()
            else:
                for path, text in reads.items():
                    if not params._is_masked(path):
                        tracer.record_text(path, text)
                root = untraced(params)
                for path in sorted(masked):
                    if not params._is_masked(path):
                        try:
                            tracer.record(path, root.get_path(path))
                        except (KeyError, AttributeError):
                            pass
        return value
    if tracer is None:
        value, reads, masked = fn(), None, frozenset()
    else:
        reads, masked = {}, params._masked
        tracer.captures.append(reads)
        try:
            value = fn()
        finally:
            tracer.captures.pop()
    while len(store) >= size:
        store.pop(next(iter(store)))
    store[key] = (value, reads, masked)
    return value


# --------------------------------------------------------------------------- the cache

@dataclass
class Stats:
    hits: list = field(default_factory=list)
    misses: list = field(default_factory=list)
    #: steps whose value could not be pickled (computed again on every run: a defect)
    unstored: list = field(default_factory=list)


class StepCache:
    """Results of analysis steps, keyed by what each read (see the module's text).

    Parameters
    ----------
    directory : path, optional
        Where the entries live (default :func:`default_directory`).
    code : str, optional
        The code version entries are keyed by (default :func:`code_version`, the hash of the
        package's sources); another value sees none of the entries of this one.
    environment : str, optional
        The environment entries are keyed by (default :func:`environment_key`); likewise.
    """

    def __init__(self, directory: str | Path | None = None, *, code: str | None = None,
                 environment: str | None = None):
        self.directory = Path(directory) if directory is not None else default_directory()
        self.stats = Stats()
        self.code = code
        self.environment = environment

    def _step_dir(self, step: str, extra: str) -> Path:
        code = self.code if self.code is not None else code_version()
        env = self.environment if self.environment is not None else environment_key()
        h = hashlib.sha256("\0".join((step, extra, code, env)).encode()).hexdigest()
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in step)[:60]
        return self.directory / f"{safe}-{h[:24]}"

    @staticmethod
    def _values_hash(reads: Mapping[str, str]) -> str:
        return hashlib.sha256(json.dumps(sorted(reads.items())).encode()).hexdigest()

    def lookup(self, step: str, params: Params, extra: str = "") -> tuple[bool, Any]:
        d = self._step_dir(step, extra)
        try:
            keysets = sorted(d.glob("keys-*.json"))
        except OSError:
            return False, None
        for ks in keysets:
            try:
                keys = json.loads(ks.read_text(encoding="utf-8"))
                current = {}
                for k in keys:
                    current[k] = _canonical(params.get_path(k)) if k != WHOLE else _canonical(params)
                path = d / f"value-{self._values_hash(current)}.pickle"
                if path.exists():
                    with open(path, "rb") as f:
                        return True, pickle.load(f)
            except (OSError, ValueError, KeyError, AttributeError, pickle.UnpicklingError, EOFError, TypeError):
                continue
        return False, None

    def store(self, step: str, extra: str, reads: Mapping[str, str], value: Any) -> None:
        d = self._step_dir(step, extra)
        try:
            data = pickle.dumps(value, protocol=4)
        except (pickle.PicklingError, TypeError, AttributeError):
            self.stats.unstored.append(step)  # the result stands; the step is not kept
            return
        try:
            d.mkdir(parents=True, exist_ok=True)
            keys = sorted(reads)
            kfile = d / f"keys-{hashlib.sha256(json.dumps(keys).encode()).hexdigest()[:24]}.json"
            if not kfile.exists():
                _atomic_write(kfile, json.dumps(keys).encode())
            _atomic_write(d / f"value-{self._values_hash(reads)}.pickle", data)
            values = sorted(d.glob("value-*.pickle"), key=lambda p: p.stat().st_mtime)
            for old in values[:-MAX_ENTRIES_PER_STEP]:
                old.unlink(missing_ok=True)
        except OSError:
            pass  # a cache that cannot be written is no cache: the result stands

    def run(self, step: str, params: Params, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``fn(params, *args, **kwargs)``, from the cache when the step was run before on the
        same values of the keys it read (``args`` and ``kwargs``, exactly, are part of the key)."""
        try:
            extra = json.dumps(key_data([list(args), sorted(kwargs.items())]), sort_keys=True,
                               separators=(",", ":"), allow_nan=True)
        except TypeError as exc:  # a defect of the caller: a step's key must be data
            raise TypeError(f"step {step!r}: its arguments must be data ({exc})") from None
        hit, value = self.lookup(step, params, extra)
        if hit:
            self.stats.hits.append(step)
            return value
        tracer = Tracer()
        value = fn(TracedParams(params, tracer), *args, **kwargs)
        self.stats.misses.append(step)
        self.store(step, extra, tracer.reads, value)
        return value


def key_data(obj: Any) -> Any:
    """JSON data of ``obj`` with every float exact (numpy scalars as Python numbers, complex
    as [re, im], tuples as lists); anything else is a TypeError."""
    import numpy as np
    if isinstance(obj, Mapping):
        return {str(k): key_data(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [key_data(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return key_data(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj)
    if isinstance(obj, (complex, np.complexfloating)):
        return [float(obj.real), float(obj.imag)]
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"{type(obj).__name__} is not data")


def run_step(cache: StepCache | None, step: str, params: Params, fn: Callable[..., Any], *args: Any,
             **kwargs: Any) -> Any:
    """``fn(params, *args, **kwargs)`` through ``cache`` when there is one."""
    if cache is None:
        return fn(params, *args, **kwargs)
    return cache.run(step, params, fn, *args, **kwargs)


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
