"""The environment a results document was computed in: the ``versions`` object.

Everything that can change a number is named: Python, every package the analyses, the
reference implementation, the search and the drawing run on (:data:`PACKAGES`), the BLAS
library numpy calls with the kernel it chose for this processor (:func:`blas`), the
processor architecture, the tool's version and the git commit it runs from
(:func:`git_commit`).  Nothing here raises: what cannot be found is ``None``.

Two documents computed with equal :func:`fingerprint` are expected to be byte-identical
(``tests/test_committed_report.py`` checks it); otherwise they are compared with the
tolerances of :mod:`windrower_verify.reproducibility`.
"""

from __future__ import annotations

import ctypes
import glob
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

from .version import __version__

#: The distributions whose version can change a number of the results (or a byte of the
#: report): the numerical stack, the JIT compiler of the reference implementation and its
#: LLVM, the exact/ball arithmetic, the convex solvers, the search, the STL monitor, the
#: figure and template engines, and the scale-out.
PACKAGES = ("numpy", "scipy", "control", "sympy", "python-flint", "cvxpy", "clarabel", "scs",
            "numba", "llvmlite", "cma", "rtamt", "matplotlib", "jinja2", "dask", "distributed")

#: Members of ``versions`` that name the run, not the environment: they may differ between
#: two documents of one environment.
RUN_KEYS = ("git_commit", "git_dirty", "windrower_verify")


def package_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def blas() -> str | None:
    """numpy's BLAS as ``"<name> <version>, kernel <core>"`` (OpenBLAS picks its kernel for
    the processor at run time, and the kernel can change the last bits of a product), or
    what of it can be found."""
    try:
        import numpy as np
        info = np.__config__.CONFIG["Build Dependencies"]["blas"]
        name, version = str(info.get("name", "?")), str(info.get("version", "?"))
    except Exception:  # noqa: BLE001 - an unusual numpy build: report what there is
        return None
    core = None
    libdir = Path(np.__file__).resolve().parent.parent / "numpy.libs"
    for lib in sorted(glob.glob(str(libdir / "*openblas*"))):
        try:
            handle = ctypes.CDLL(lib)
        except OSError:
            continue
        for symbol in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename64_",
                       "openblas_get_corename"):
            fn = getattr(handle, symbol, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                try:
                    core = fn().decode("ascii", "replace").strip()
                except Exception:  # noqa: BLE001
                    core = None
                break
        if core:
            break
    return f"{name} {version}" + (f", kernel {core}" if core else "")


def git_commit(start: Path | None = None) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git checkout the package runs from; ``(None, None)`` when it
    is not in one (an installed wheel), when git is missing, or when the checkout's top is
    not this project's."""
    here = Path(start) if start is not None else Path(__file__).resolve().parent
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}

    def git(*args: str) -> str | None:
        try:
            r = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10, env=env,
                               stdin=subprocess.DEVNULL)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    top = git("rev-parse", "--show-toplevel")
    if not top or not (Path(top) / "src" / "windrower_verify").is_dir():
        return None, None
    commit = git("rev-parse", "HEAD")
    if not commit:
        return None, None
    status = git("status", "--porcelain", "--untracked-files=no", "--", ":(top)src", ":(top)pyproject.toml")
    return commit, (None if status is None else bool(status))


def environment_versions() -> dict:
    """What of ``versions`` names the environment: Python, the machine, the BLAS and every
    package of :data:`PACKAGES` (no git, no tool version)."""
    out: dict = {"python": platform.python_version(), "machine": platform.machine() or None, "blas": blas()}
    for pkg in PACKAGES:
        out[pkg] = package_version(pkg)
    return out


def versions() -> dict:
    """The ``versions`` object of the results document."""
    commit, dirty = git_commit()
    return {"windrower_verify": __version__, "git_commit": commit, "git_dirty": dirty, **environment_versions()}


def fingerprint(versions_obj: dict) -> dict:
    """The environment part of a ``versions`` object (what makes two runs comparable byte
    for byte): everything but :data:`RUN_KEYS`."""
    return {k: v for k, v in (versions_obj or {}).items() if k not in RUN_KEYS}
