"""Optional numba compilation of the fixed-rate step functions.

Every block is plain Python over scalars and small float arrays (C-like: explicit state,
no allocation in the step).  With numba installed they are compiled (``cache=True``);
without it they run unchanged, only slower.
"""

from __future__ import annotations

try:  # pragma: no cover - exercised by whichever environment runs the tests
    import numba as _numba

    HAVE_NUMBA = True

    def njit(fn):
        return _numba.njit(cache=True, nogil=True)(fn)

    def njit_parallel(fn):
        return _numba.njit(cache=True, nogil=True, parallel=True)(fn)

    def njit_simd(fn):
        """As :func:`njit` with numpy's error model: a float division by zero gives inf/nan
        instead of raising, so a loop with divisions has no exit branch and can vectorise."""
        return _numba.njit(cache=True, nogil=True, error_model="numpy")(fn)

    def njit_simd_inline(fn):
        """As :func:`njit_simd`, inlined into its callers by numba (constant arguments of the
        caller then become constants of the inlined body)."""
        return _numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn)

    prange = _numba.prange
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    def njit(fn):
        return fn

    njit_parallel = njit
    njit_simd = njit
    njit_simd_inline = njit
    prange = range


def cold_cache() -> bool:
    """Whether numba has no compiled functions of this package cached yet (the first run
    after an install compiles them, about a minute of CPU; later runs load them): an
    index file (``*.nbi``) in ``$NUMBA_CACHE_DIR`` or beside the sources."""
    if not HAVE_NUMBA:
        return False
    import glob
    import os
    here = os.path.dirname(os.path.abspath(__file__))
    places = [os.path.join(here, "__pycache__")]
    if os.environ.get("NUMBA_CACHE_DIR"):
        places.append(os.environ["NUMBA_CACHE_DIR"])
    return not any(glob.glob(os.path.join(p, "**", "*.nbi"), recursive=True) for p in places)
