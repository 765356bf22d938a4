"""Stability maps: the closed loop over a grid of one or two configuration keys.

For every grid point the characteristic polynomial ``c(z) = D(z) + K N(z)`` of the loop
is built from the same structure as :mod:`windrower_verify.models.loops` -- ZOH of the
first-order and integrator plants (closed form), ZOH of the anti-aliasing filter
(batched matrix exponential), the PI of Eq. 3, the lag of Eq. 4, the PID of Eq. 14 with
the derivative on the measurement, and for the delay loop the whole-sample shift at the
grid point's own delay or the modified z-transform when the delay is not a whole number
of samples -- as numpy arrays over the whole grid, never one python-control call per
point.

Schur stability (all roots strictly inside the unit circle):

* degree 2: the closed-form Jury conditions ``c(1) > 0``, ``c(-1) > 0``, ``|a0| < a2``;
  the spectral radius from the quadratic formula;
* degree >= 3: a vectorised Schur-Cohn reduction (one numpy pass per degree over the
  whole grid), together with the exact necessary conditions ``c(1) > 0`` and
  ``(-1)^n c(-1) > 0``; the spectral radius from
  :func:`windrower_verify.analysis.spectral_radius.spectral_radius_rows`: Newton on the
  dominant root seeded from the neighbouring grid point along axis1, certified by the
  Schur-Cohn test of ``c(r z)``, the companion matrix's eigenvalues where that fails
  (agreement with ``numpy.linalg.eigvals`` to 1e-11 relative plus LAPACK's own error).

``c(1)`` and ``c(-1)`` are evaluated through the factors (a factor ``z - 1`` gives an
exact zero), so a loop with an integrator is reported marginal, not stable, at ``K = 0``.

Numerical caveats: at a point within rounding of a stability boundary the verdict may go
either way; for degree >= 3 the verdict (Schur-Cohn) and ``spectral_radius < 1``
(radius) may then disagree.  Points with a multiple root carry the usual
``sqrt(eps)`` error in ``spectral_radius`` (``eps^(1/m)`` for an m-fold root).

The grid is processed in chunks of whole rows of ``axis0``; the single-process run and
the Dask run (``scheduler=``) use the same chunks and the same kernel, so on one machine
their results are identical bit for bit.  (The spectral radius of a point is refined from
its neighbour along axis1, or along axis0 for a one-key map, within a chunk; for a
one-key map a different ``chunk_points`` can therefore change the last bits of
``spectral_radius``, never the verdict.)  On a cluster of different machines the
transcendental functions (``exp``) of another numpy build may differ in the last bit.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..progress import ChunkBar as _Bar, progress_enabled as _progress_enabled
from .. import catalogue
from ..config import ConfigError, Params, did_you_mean as _suggest, known_keys

__all__ = ["SweepResult", "sweep", "loop_keys", "loop_names", "gain_key", "loop_model",
           "encode_sweep", "read_sweep", "parse_grid_spec",
           "exact_bounds", "char_coefficients"]

#: Points per chunk (whole rows of axis0): small enough to stay in cache.
CHUNK_POINTS = 1 << 16
#: Largest grid (the configuration's declared limit; the result arrays and the per-chunk
#: coefficient arrays must fit in memory).
from ..config.domains import MAX_GRID_POINTS as MAX_POINTS  # noqa: E402

_LIST_KEYS = ("current.filter_num", "current.filter_den")  # polynomial coefficients, not sweepable


# --------------------------------------------------------------------------- loops and keys

def loop_names() -> list[str]:
    """Every loop name ``sweep`` accepts: the catalogue's models (readings excluded: they are
    a base model on other parameters, sweep that model instead)."""
    return [e.name for e in catalogue.entries() if e.overrides is None]


def check_loop(loop: str) -> None:
    """A ConfigError naming the loops a map can be drawn of, unless ``loop`` is one."""
    if loop not in loop_names():
        hint = _suggest(loop, loop_names())
        raise ConfigError(f"unknown loop {loop!r}{hint}: expected one of {', '.join(loop_names())}",
                          file="sweep")


def gain_key(loop: str) -> str:
    """The config key that is the loop's scalar gain K."""
    check_loop(loop)
    return catalogue.get(loop).gain_key


def loop_keys(loop: str) -> tuple[str, ...]:
    """The numeric config keys the loop's characteristic polynomial depends on."""
    check_loop(loop)
    return tuple(k for k in catalogue.get(loop).keys if k not in _LIST_KEYS)


def loop_model(params: Params, loop: str):
    """The python-control :class:`~windrower_verify.models.loops.LoopModel` of a loop name."""
    check_loop(loop)
    return catalogue.get(loop).loop_model(params)


# --------------------------------------------------------------------------- polynomials

class _Poly:
    """Polynomial with array coefficients (highest power first, each broadcastable over
    the grid) and its exact values at z = 1 and z = -1 carried through the products."""

    __slots__ = ("c", "at1", "atm1")

    def __init__(self, c: list, at1=None, atm1=None):
        self.c = list(c)
        if at1 is None:
            at1, atm1 = _horner(self.c, 1.0), _horner(self.c, -1.0)
        self.at1, self.atm1 = at1, atm1

    @property
    def degree(self) -> int:
        return len(self.c) - 1

    def __mul__(self, other: "_Poly") -> "_Poly":
        out: list = [0.0] * (len(self.c) + len(other.c) - 1)
        for i, a in enumerate(self.c):
            for j, b in enumerate(other.c):
                out[i + j] = out[i + j] + a * b
        return _Poly(out, self.at1 * other.at1, self.atm1 * other.atm1)

    def __add__(self, other: "_Poly") -> "_Poly":
        n = max(len(self.c), len(other.c))
        a = [0.0] * (n - len(self.c)) + self.c
        b = [0.0] * (n - len(other.c)) + other.c
        return _Poly([x + y for x, y in zip(a, b)], self.at1 + other.at1, self.atm1 + other.atm1)

    def scale(self, k) -> "_Poly":
        return _Poly([k * x for x in self.c], k * self.at1, k * self.atm1)


def _horner(c: list, x: float):
    v = 0.0
    for a in c:
        v = v * x + a
    return v


def _zoh_first_order(gain, pole_rate, T):
    """ZOH of gain * r/(s + r): gain (1 - p)/(z - p), p = e^{-r T}."""
    e = np.expm1(-pole_rate * T)          # p - 1, accurate for small r T
    return _Poly([-gain * e]), _Poly([1.0, -(1.0 + e)])


def _charpoly_batched(A: np.ndarray) -> list:
    """det(zI - A) of stacked square matrices (Faddeev-LeVerrier), highest power first."""
    n = A.shape[-1]
    eye = np.broadcast_to(np.eye(n), A.shape)
    coeffs = [np.ones(A.shape[:-2])]
    M = np.zeros_like(A)
    for k in range(1, n + 1):
        M = A @ M + coeffs[-1][..., None, None] * eye
        coeffs.append(-np.trace(A @ M, axis1=-2, axis2=-1) / k)
    return coeffs


def _zoh_rational(num: Sequence[float], den: Sequence[float], T) -> tuple[_Poly, _Poly]:
    """ZOH of a proper rational G(s) at every sample time in ``T`` (any shape):
    controllable canonical form, Phi = e^{A T} and Gamma from one batched matrix
    exponential, then den = det(zI - Phi), num = det(zI - Phi + Gamma C) - den + D den."""
    from scipy.linalg import expm
    den = np.asarray(den, float)
    num = np.asarray(num, float)
    num = np.concatenate([np.zeros(len(den) - len(num)), num]) / den[0]
    den = den / den[0]
    n = len(den) - 1
    D = num[0]
    Cv = (num[1:] - D * den[1:])
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] += np.eye(n - 1)
    Bv = np.zeros(n)
    Bv[0] = 1.0
    Tarr = np.asarray(T, float)
    shape = Tarr.shape
    M = np.zeros(shape + (n + 1, n + 1))
    M[..., :n, :n] = A * Tarr[..., None, None]
    M[..., :n, n] = Bv * Tarr[..., None]
    E = expm(M.reshape((-1, n + 1, n + 1)) if shape else M).reshape(shape + (n + 1, n + 1))
    Phi, Gam = E[..., :n, :n], E[..., :n, n]
    dden = _charpoly_batched(Phi)
    dcl = _charpoly_batched(Phi - Gam[..., :, None] * Cv)
    dnum = [dcl[i] - dden[i] + D * dden[i] for i in range(n + 1)]
    while len(dnum) > 1 and np.all(dnum[0] == 0):
        dnum = dnum[1:]
    return _Poly(dnum), _Poly(dden)


def _delay_split(delay, T):
    """Vectorised :func:`windrower_verify.models.plants.delay_samples`: (d, frac)."""
    ratio = delay / T
    d = np.floor(ratio + 1e-9)
    frac = ratio - d
    whole = (np.abs(frac) < 1e-9) | (np.abs(frac - 1) < 1e-9)
    d = np.where(whole, np.round(ratio), d)
    frac = np.where(whole, 0.0, frac)
    return d.astype(np.int64), frac


def char_coefficients(loop: str, v: Mapping[str, Any]) -> _Poly:
    """The closed-loop characteristic polynomial of ``loop`` with every key in
    :func:`loop_keys` taken from ``v`` (scalars or arrays that broadcast together)."""
    g = lambda k: v[k]  # noqa: E731
    if loop.startswith("current"):
        K, z0, T = g("current.kpi"), g("current.zero"), g("current.sample_time")
        num_p, den_p = _zoh_first_order(g("current.plant_gain"), g("current.solenoid_pole"), T)
        num_c, den_c = _Poly([1.0, -z0]), _Poly([1.0, -1.0])
        if loop == "current.with_filter":
            # the filter acts on the continuous coil current: the loop plant is ZOH(Gs Gf)
            return _filter_loop(K, den_c, num_c, g("current.plant_gain"), g("current.solenoid_pole"),
                                v["current.filter_num"], v["current.filter_den"], T)
        return den_p * den_c + (num_p * num_c).scale(K)
    if loop.startswith("cylinder"):
        _, br, side = loop.split(".")
        K, T = g(f"cylinder.{br}.kcp"), g("cylinder.sample_time")
        ka = g("cylinder.plant.ka1" if side == "A" else "cylinder.plant.kb1")
        num_p, den_p = _Poly([ka * T]), _Poly([1.0, -1.0])
        num_c, den_c = _Poly([1.0, -g(f"cylinder.{br}.zero")]), _Poly([1.0, -g(f"cylinder.{br}.pole")])
        return den_p * den_c + (num_p * num_c).scale(K)
    # velocity, Eq. 14: Kp [ ((1+ki) z - (1-ki))/(z - 1) + kd (z - 1)/z ] on the plant
    K, T = g("velocity.kp"), g("velocity.sample_time")
    ki = T / (2.0 * g("velocity.tau_i"))
    kd = g("velocity.tau_d") / T
    ctrl = _Poly([1.0 + ki, -(1.0 - ki)]) * _Poly([1.0, 0.0]) + _Poly([1.0, -1.0]) * _Poly([1.0, -1.0]).scale(kd)
    cden = _Poly([1.0, -1.0]) * _Poly([1.0, 0.0])
    gain, rate = g("velocity.plant_gain"), 1.0 / g("velocity.time_constant")
    if loop == "velocity":
        num_p, den_p = _zoh_first_order(gain, rate, T)
        return cden * den_p + (num_p * ctrl).scale(K)
    num_p, den_p = _delay_plant(gain, rate, T, g("velocity.delay"), exact=loop == "velocity.with_delay")
    return cden * den_p + (num_p * ctrl).scale(K)


def _filter_loop(K, den_c, num_c, kc, rate, fnum, fden, T) -> "_Poly":
    """(z - 1) den + K (z - zero) num with num/den = ZOH(kc rate/(s + rate) Gf(s)); the
    solenoid pole may vary over the grid (one batched ZOH per distinct value)."""
    rates = np.asarray(rate, float)
    if rates.ndim == 0:
        num_s, den_s = _zoh_rational(float(rates) * np.asarray(fnum, float),
                                     np.polymul([1.0, float(rates)], np.asarray(fden, float)), T)
        return den_c * den_s + (num_c * num_s).scale(K * kc)
    shape = np.broadcast_shapes(rates.shape, np.shape(T), np.shape(K), np.shape(kc))
    rb = np.broadcast_to(rates, shape)
    Tb = np.broadcast_to(np.asarray(T, float), shape)
    out = None
    for r in np.unique(rb):
        mask = rb == r
        num_s, den_s = _zoh_rational(r * np.asarray(fnum, float), np.polymul([1.0, r], np.asarray(fden, float)),
                                     Tb[mask])
        part = den_c * den_s + (num_c * num_s).scale(np.broadcast_to(np.asarray(K * kc, float), shape)[mask])
        if out is None:
            out = [np.zeros(shape) for _ in part.c]
            at1, atm1 = np.zeros(shape), np.zeros(shape)
        for i, c in enumerate(part.c):
            out[i][mask] = c
        at1[mask], atm1[mask] = part.at1, part.atm1
    return _Poly(out, at1, atm1)


def _delay_plant(gain, rate, T, delay, *, exact: bool) -> tuple[_Poly, _Poly]:
    """ZOH of gain/(s/rate + 1) e^{-delay s}, per grid point, padded to the grid's largest
    delay by factors z (roots at z = 0 do not change stability or the spectral radius).

    delay = d T + f T, 0 <= f < 1 (modified z-transform, as plants.zoh_with_delay):
    G(z) = (G0 z + G1) / (z^{d+1} (z - p)),  G0 = gain (1 - e^{-(1-f) T rate}),
    G1 = gain (e^{-(1-f) T rate} - p),  p = e^{-T rate};  f = 0 gives G0/(z^d (z - p)).
    """
    if exact:
        d, frac = _delay_split(delay, T)
    else:
        d = np.round(np.asarray(delay / T, float)).astype(np.int64)
        frac = np.zeros_like(np.asarray(delay / T, float))
    e_all = np.expm1(-rate * T)                 # p - 1
    e_rest = np.expm1(-rate * T * (1.0 - frac))  # e^{-(1-f) T rate} - 1
    G0 = -gain * e_rest
    G1 = gain * (e_rest - e_all)
    frac_any = np.any(frac != 0)
    # exponent of the z-power in front of (z - p), per point
    m = d + 1 if frac_any else d
    mmax = int(np.max(m))
    # numerator z^{mmax - m} (G0 z + G1) when frac_any, else z^{mmax - m} G0
    top = mmax - m + (1 if frac_any else 0)      # power of the G0 term
    ncoef = mmax + (2 if frac_any else 1)         # coefficients of z^{ncoef-1} .. z^0
    shape = np.broadcast(G0, G1, top).shape
    num = []
    for j in range(ncoef - 1, -1, -1):            # power j, highest first
        c = np.where(top == j, G0, 0.0)
        if frac_any:
            c = c + np.where(top - 1 == j, G1, 0.0)
        num.append(np.broadcast_to(c, shape) if shape else float(c))
    zpow = _Poly([1.0] + [0.0] * mmax)
    return _Poly(num), zpow * _Poly([1.0, -(1.0 + e_all)])


# --------------------------------------------------------------------------- Schur stability

def _schur(poly: _Poly, shape: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(stable, spectral radius) of the polynomial at every point of ``shape``."""
    c = [np.asarray(x, float) for x in poly.c]
    p1 = np.asarray(poly.at1, float)
    pm1 = np.asarray(poly.atm1, float)
    # roots at z = 0 (trailing zero coefficients everywhere) change nothing: drop them
    while len(c) > 2 and not np.any(c[-1]):
        c.pop()
        pm1 = -pm1
    n = len(c) - 1
    lead = c[0]
    if np.any(lead == 0):
        raise ValueError("characteristic polynomial loses degree on the grid")
    if lead.ndim == 0 and lead == 1.0:       # monic (every loop here): skip the divisions
        sgn = 1.0
        c = [c[0]] + [np.broadcast_to(x, shape) for x in c[1:]]
    else:
        sgn = np.sign(lead)
        c = [np.broadcast_to(x / lead, shape) for x in c]
        lead = np.ones(())
    ok = np.broadcast_to((sgn * p1 > 0) & ((-1.0) ** n * sgn * pm1 > 0), shape).copy()
    if n == 1:
        root = np.abs(c[1])
        return ok & (root < 1), root
    if n == 2:
        # radius = max((|a1| + sqrt(max(a1^2 - 4 a0, 0)))/2, sqrt|a0|): the first term for
        # real roots, the second for a complex pair (and never above the true radius)
        a1, a0 = c[1], c[2]
        abs_a0 = np.abs(a0)
        ok &= abs_a0 < 1
        disc = a1 * a1
        disc -= 4.0 * a0
        np.maximum(disc, 0.0, out=disc)
        np.sqrt(disc, out=disc)
        disc += np.abs(a1)
        disc *= 0.5
        np.sqrt(abs_a0, out=abs_a0)
        return ok, np.maximum(disc, abs_a0, out=disc)
    a = np.stack([np.broadcast_to(x, shape) for x in c])   # monic, shape (n+1, *shape)
    for k in range(n, 0, -1):                       # Schur-Cohn reduction
        gam = a[k]
        ok &= np.abs(gam) < 1
        q = a[:k] - gam * a[k:0:-1]
        denom = np.where(ok, q[0], 1.0)
        a = q / denom
    from .spectral_radius import spectral_radius_rows
    coeffs = np.stack([np.broadcast_to(x, shape) for x in c])
    rows = coeffs.reshape((n + 1, 1, -1) if len(shape) < 2 else (n + 1, shape[0], -1))
    radius = spectral_radius_rows(rows).reshape(shape)
    return ok, radius


# --------------------------------------------------------------------------- the sweep

@dataclass(frozen=True, eq=False)
class SweepResult:
    """A stability map.

    Attributes
    ----------
    names : tuple of str        the swept config keys (one or two)
    axis0, axis1 : ndarray      the grid values (``axis1`` is None for one key)
    stable : bool ndarray       shape ``[len(axis0)]`` or ``[len(axis0), len(axis1)]``
    spectral_radius : ndarray   largest closed-loop root magnitude, same shape
    loop : str                  the loop name (see :func:`loop_names`)
    shipped : tuple of float    the configured design's values of the swept keys
    shipped_stable, shipped_radius : the verdict and spectral radius at that point
    gain_key : str              the loop's scalar gain key
    """

    names: tuple
    axis0: np.ndarray
    axis1: np.ndarray | None
    stable: np.ndarray
    spectral_radius: np.ndarray
    loop: str
    shipped: tuple
    shipped_stable: bool
    shipped_radius: float
    gain_key: str

    @property
    def shape(self) -> tuple:
        return self.stable.shape

    def to_dict(self) -> dict:
        """The contract's fields (plus loop and the design point) as plain JSON values."""
        d = {"names": list(self.names), "axis0": self.axis0.tolist(),
             "stable": self.stable.tolist(), "spectral_radius": self.spectral_radius.tolist(),
             "loop": self.loop, "shipped": list(self.shipped)}
        if self.axis1 is not None:
            d["axis1"] = self.axis1.tolist()
        return d


def _grid_axes(grids) -> tuple[tuple, list]:
    names, axes = [], []
    for g in grids:
        key, lo, hi, n = g
        names.append(str(key))
        axes.append(np.linspace(float(lo), float(hi), int(n)))
    return tuple(names), axes


def _validate_grids(params: Params, loop: str, grids) -> None:
    if not 1 <= len(grids) <= 2:
        raise ConfigError(f"expected one or two grid keys, found {len(grids)}", file="--grid")
    deps = loop_keys(loop)
    seen = set()
    for g in grids:
        if len(g) != 4:
            raise ConfigError(f"expected a grid (key, lo, hi, n), found {g!r}", file="--grid")
        key, lo, hi, n = g
        if key not in known_keys():
            raise ConfigError("unknown key" + _suggest(key, known_keys()), file="--grid", key=key)
        if key not in deps:
            raise ConfigError(f"loop {loop!r} does not depend on this key; expected one of "
                              f"{', '.join(deps)}", file="--grid", key=key)
        if key in seen:
            raise ConfigError("swept twice; expected two different keys", file="--grid", key=key)
        seen.add(key)
        for what, x in (("LO", lo), ("HI", hi)):
            if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(float(x)):
                raise ConfigError(f"expected a finite number for {what}, found {x!r}", file="--grid", key=key)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f"expected a whole number of points N >= 1, found {n!r}", file="--grid", key=key)
        if n > 1 and not float(lo) < float(hi):
            raise ConfigError(f"expected LO < HI, found {lo!r} >= {hi!r}", file="--grid", key=key)
        if n == 1 and float(lo) != float(hi):
            raise ConfigError(f"expected LO == HI for a single point, found {lo!r} and {hi!r}",
                              file="--grid", key=key)
    total = math.prod(int(g[3]) for g in grids)
    from ..config.domains import check_size
    check_size("grid points", total, MAX_POINTS, file="--grid", key=grids[-1][0],
               hint="use a coarser grid or sweep in pieces")
    # every corner of the grid must be a valid configuration (the domains are convex)
    corners = [[]]
    for key, lo, hi, _ in grids:
        corners = [c + [(key, float(x))] for c in corners for x in (lo, hi)]
    for c in corners:
        try:
            override(params, dict(c))
        except ConfigError as exc:
            where = ", ".join(f"{k} = {x!r}" for k, x in c)
            raise ConfigError(f"grid corner {where} is outside the configuration's domain: {exc.reason}",
                              file="--grid", key=exc.key) from None


def override(params: Params, values: Mapping[str, float]) -> Params:
    """``params`` with ``values`` set, checked by the loader's own domain rules.

    The reference implementation's rules (the ``[sim]`` table, e.g. sample times that are
    whole multiples of each other) do not bind a linear-loop analysis and are left out.
    """
    from ..config import loader
    data = params.to_dict()
    data.pop("sim", None)
    for dotted, value in values.items():
        node = data
        *head, leaf = dotted.split(".")
        for part in head:
            node = node[part]
        node[leaf] = float(value)
    loader.validate(data, source="--grid", lines={})
    if "sim" in params:
        data["sim"] = params.to_dict()["sim"]
    return Params(data)


def fixed_values(params: Params, loop: str) -> dict:
    vals = {k: float(params.get_path(k)) for k in loop_keys(loop)}
    if loop == "current.with_filter":
        vals["current.filter_num"] = tuple(float(x) for x in params.current.filter_num)
        vals["current.filter_den"] = tuple(float(x) for x in params.current.filter_den)
    return vals


def _block(spec: dict, axis0: np.ndarray, axis1: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The kernel: stability and spectral radius on axis0 x axis1 (picklable arguments)."""
    v = dict(spec["fixed"])
    names = spec["names"]
    if axis1 is None:
        v[names[0]] = axis0
        shape = (len(axis0),)
    else:
        v[names[0]] = axis0[:, None]
        v[names[1]] = axis1[None, :]
        shape = (len(axis0), len(axis1))
    with np.errstate(all="ignore"):
        poly = char_coefficients(spec["loop"], v)
        return _schur(poly, shape)


def _chunks(n0: int, n1: int, chunk_points: int) -> list[tuple[int, int]]:
    rows = max(1, chunk_points // max(1, n1))
    return [(i, min(n0, i + rows)) for i in range(0, n0, rows)]




def sweep(params: Params, loop: str, grids: Sequence[tuple], *, scheduler=None,
          chunk_points: int = CHUNK_POINTS, progress: bool | None = None) -> SweepResult:
    """Stability map of ``loop`` over one or two config keys.

    Parameters
    ----------
    params : Params
        The configuration; keys not swept keep their configured values.
    loop : str
        ``"current"``, ``"current.with_filter"``, ``"cylinder.branchN.A|B"``, ``"velocity"``,
        ``"velocity.with_delay"`` (exact delay) or ``"velocity.with_delay.samples"``.
    grids : list of (key, lo, hi, n)
        One or two grids, ``np.linspace(lo, hi, n)`` each; any key of :func:`loop_keys`.
    scheduler : None, "local", "tcp://host:port", or a ``distributed.Client``
        None runs in this process; otherwise the chunks run on Dask (``"local"``: a
        LocalCluster started and closed here).  The results are the same either way.
    chunk_points : int
        Grid points per chunk (whole rows of axis0).
    progress : bool or None
        A rich progress bar on stderr; None: only on a terminal, never when CI is set.

    Returns
    -------
    SweepResult
    """
    check_loop(loop)
    grids = [tuple(g) for g in grids]
    _validate_grids(params, loop, grids)
    names, axes = _grid_axes(grids)
    axis0 = axes[0]
    axis1 = axes[1] if len(axes) == 2 else None
    spec = {"loop": loop, "names": names, "fixed": fixed_values(params, loop)}
    n1 = 1 if axis1 is None else len(axis1)
    chunks = _chunks(len(axis0), n1, int(chunk_points))
    bar = _Bar(_progress_enabled(progress, len(chunks)), len(chunks), f"sweep {loop}")
    try:
        if scheduler is None:
            parts = []
            for a, b in chunks:
                parts.append(_block(spec, axis0[a:b], axis1))
                bar.advance()
        else:
            parts = _run_dask(scheduler, spec, axis0, axis1, chunks, bar)
    finally:
        bar.close()
    stable = np.concatenate([p[0] for p in parts], axis=0)
    radius = np.concatenate([p[1] for p in parts], axis=0)
    shipped = tuple(float(params.get_path(k)) for k in names)
    s0, r0 = _block(spec, np.array([shipped[0]]), None if axis1 is None else np.array([shipped[1]]))
    for arr in (axis0, stable, radius) + (() if axis1 is None else (axis1,)):
        arr.setflags(write=False)
    return SweepResult(names, axis0, axis1, stable, radius, loop, shipped,
                       bool(s0.ravel()[0]), float(r0.ravel()[0]), gain_key(loop))


def _run_dask(scheduler, spec, axis0, axis1, chunks, bar) -> list:
    from ..scaleout import run_chunks
    return run_chunks(scheduler, _block, [(spec, axis0[a:b], axis1) for a, b in chunks],
                      advance=bar.advance, source="sweep")


# --------------------------------------------------------------------------- encoding

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def encode_sweep(result: SweepResult, fmt: str) -> bytes:
    """The bytes of a map as ``fmt`` ``"npz"`` or ``"json"`` (deterministic: JSON keys sorted,
    the zip entries in name order with a fixed date); written by the caller
    (:func:`windrower_verify.outputs.atomic_write_bytes`)."""
    if fmt == "json":
        text = json.dumps(result.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return (text + "\n").encode("utf-8")
    if fmt != "npz":
        raise ConfigError(f"expected an output file ending in .npz or .json, found {fmt!r}", file="--out")
    arrays = {"names": np.array(result.names), "axis0": np.asarray(result.axis0, float),
              "stable": np.asarray(result.stable, bool),
              "spectral_radius": np.asarray(result.spectral_radius, float),
              "loop": np.array(result.loop), "shipped": np.array(result.shipped, float)}
    if result.axis1 is not None:
        arrays["axis1"] = np.asarray(result.axis1, float)
    data = io.BytesIO()
    with zipfile.ZipFile(data, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            info.create_system = 3
            zf.writestr(info, buf.getvalue())
    return data.getvalue()


def read_sweep(path: str | Path) -> dict:
    """The arrays of a written map (``.npz`` or ``.json``) as a dict of numpy arrays."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        d = json.loads(path.read_text(encoding="utf-8"))
        out = {k: np.asarray(v) for k, v in d.items() if k not in ("loop", "names")}
        out["names"] = np.asarray(d["names"])
        out["loop"] = d.get("loop")
        return out
    with np.load(path, allow_pickle=False) as f:
        out = {k: f[k] for k in f.files}
    out["loop"] = str(out["loop"]) if "loop" in out else None
    return out


# --------------------------------------------------------------------------- exact bounds

def exact_bounds(params: Params, result: SweepResult, interval_fn=None, *, samples: int | None = None):
    """Exact gain bounds to overlay on :func:`plot_sweep`, from an interval function
    (default: ``windrower_verify.analysis.exact_range.gain_interval``).

    1-D sweep of the gain key: the interval object itself.  2-D sweep with the gain on
    one axis: ``{label: (x, y)}`` curves of the lower and upper bound along the other axis,
    one interval per sampled value of the other axis (``samples`` values, default 41);
    with ``samples=0`` the interval at the design point, drawn as marks on the design's
    line.  Otherwise (the gain not swept) None.

    Only bounds that came within the interval function's time budget are drawn: an
    interval with ``budget_exceeded`` True (or ``empty``: no stable gain) leaves a gap
    (NaN) in the curves, and is not returned for a 1-D sweep.
    """
    if interval_fn is None:
        from . import exact_range
        interval_fn = exact_range.gain_interval
    import inspect
    try:
        n_args = len([p for p in inspect.signature(interval_fn).parameters.values()
                      if p.default is inspect.Parameter.empty])
    except (TypeError, ValueError):  # pragma: no cover
        n_args = 1

    def call(p: Params):
        iv = interval_fn(p, result.loop) if n_args >= 2 else interval_fn(loop_model(p, result.loop))
        if getattr(iv, "budget_exceeded", False) or getattr(iv, "empty", False):
            return None
        return iv

    gk = result.gain_key
    if gk not in result.names:
        return None
    if result.axis1 is None:
        return call(params)
    if samples is None:
        samples = 41
    if samples <= 0:
        return call(params)
    gi = result.names.index(gk)
    other_key = result.names[1 - gi]
    other_axis = result.axis1 if gi == 0 else result.axis0
    vals = np.unique(np.linspace(other_axis[0], other_axis[-1], min(samples, len(other_axis))))
    lows, highs = [], []
    for x in vals:
        iv = call(override(params, {other_key: float(x)}))
        lows.append(np.nan if iv is None or iv.lower is None else float(iv.lower))
        highs.append(np.nan if iv is None or iv.upper is None else float(iv.upper))
    lows, highs = np.array(lows), np.array(highs)
    curves = {}
    for label, g in (("exact lower bound", lows), ("exact upper bound", highs)):
        if np.all(np.isnan(g)):
            continue
        curves[label] = (g, vals) if gi == 0 else (vals, g)
    return curves


# --------------------------------------------------------------------------- CLI

def parse_grid_spec(text: str) -> tuple[str, float, float, int]:
    """``"KEY=LO:HI:N"`` -> (key, lo, hi, n); ConfigError naming the key otherwise."""
    if "=" not in text:
        raise ConfigError(f"expected KEY=LO:HI:N, found {text!r}", file="--grid")
    key, rng = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ConfigError(f"expected KEY=LO:HI:N with a dotted key, found {text!r}", file="--grid")
    parts = [s.strip() for s in rng.split(":")]
    if len(parts) != 3:
        raise ConfigError(f"expected LO:HI:N after '=', found {rng!r}", file="--grid", key=key)
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"expected numbers LO and HI, found {parts[0]!r} and {parts[1]!r}",
                          file="--grid", key=key) from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"expected finite LO and HI, found {parts[0]!r} and {parts[1]!r}",
                          file="--grid", key=key)
    try:
        n = int(parts[2])
    except ValueError:
        raise ConfigError(f"expected a whole number of points N, found {parts[2]!r}", file="--grid", key=key) from None
    return key, lo, hi, n


