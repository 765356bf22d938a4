"""Continuous plants of the paper as python-control objects, and their discretisation.

Eq. 1  Gs(s) = 500/(s + 500)                      solenoid (R-L), times the loop's DC gain
Eq. 2  Gf(s) = (49.4 s + 44444)/(s^2 + 733 s + 44444)   anti-aliasing filter
Eq. 9  dy/dt = KA1 uc                              cylinder in regions 1A/1B (integrator)
Eq. 12 Gv(s) = 6 e^{-0.15 s}/(0.85 s + 1)          velocity plant (first order plus delay)
"""

from __future__ import annotations

import math
from fractions import Fraction

import control as ct
import numpy as np
from scipy.linalg import expm

from ..config import Params


def solenoid(params: Params) -> ct.TransferFunction:
    """Gs(s) of Eq. 1 scaled by the loop's DC gain ``current.plant_gain``."""
    c = params.current
    return ct.tf([c.plant_gain * c.solenoid_pole], [1.0, c.solenoid_pole])


def antialias_filter(params: Params) -> ct.TransferFunction:
    """Gf(s) of Eq. 2."""
    c = params.current
    return ct.tf(list(c.filter_num), list(c.filter_den))


def cylinder_plant(params: Params, side: str) -> ct.TransferFunction:
    """Eq. 9: y(s)/uc(s) = K/s with K = ka1 (side 'A', extend) or kb1 (side 'B', retract)."""
    k = side_gain(params, side)
    return ct.tf([k], [1.0, 0.0])


def side_gain(params: Params, side: str) -> float:
    if side == "A":
        return float(params.cylinder.plant.ka1)
    if side == "B":
        return float(params.cylinder.plant.kb1)
    raise ValueError(f"side must be 'A' or 'B', not {side!r}")


def velocity_plant(params: Params) -> ct.TransferFunction:
    """Gv(s) of Eq. 12 without its transport delay."""
    v = params.velocity
    return ct.tf([v.plant_gain], [v.time_constant, 1.0])


def zoh(sys: ct.TransferFunction, dt: float) -> ct.TransferFunction:
    """Zero-order-hold discretisation (python-control ``c2d``).

    scipy warns 'BadCoefficients' when the discretised numerator's leading coefficient is
    ~1e-17 (a relative-degree-one filter); the tiny coefficient is harmless and the tests
    cross-check the result against the exact ZOH of exact_range.
    """
    import copy
    if isinstance(sys, ct.TransferFunction) and sys.isctime() and sys.ninputs == 1 and sys.noutputs == 1:
        key = (np.asarray(sys.num[0][0], dtype=float).tobytes(), np.asarray(sys.den[0][0], dtype=float).tobytes(),
               float(dt))
        hit = _ZOH_MEMO.get(key)
        if hit is None:
            hit = _ZOH_MEMO[key] = _c2d(sys, dt)
            while len(_ZOH_MEMO) > 512:
                _ZOH_MEMO.pop(next(iter(_ZOH_MEMO)))
        return copy.deepcopy(hit)
    return _c2d(sys, dt)


#: zoh's results by the continuous coefficients and the step (the same plant is discretised
#: for every loop, gain and box point that uses it; each caller gets its own copy).
_ZOH_MEMO: dict = {}


def _c2d(sys, dt: float):
    import warnings
    from scipy.signal import BadCoefficients
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BadCoefficients)
        return ct.c2d(sys, dt, method="zoh")


def shift(d: int, dt: float) -> ct.TransferFunction:
    """z^-d as a discrete transfer function."""
    return ct.tf([1.0], [1.0] + [0.0] * d, dt)


def delay_split(delay: float, dt: float) -> tuple[int, Fraction]:
    """The exact split of a configured delay into whole samples and a fraction.

    Both numbers are read as the decimals they print (``repr``: 0.15 -> 3/20, the
    configuration's reading), so ``delay = (d + frac) * dt`` holds exactly with
    ``0 <= frac < 1`` a rational: no float ratio, no snapping (0.15000000004 s at 0.05 s
    is 3 samples and 4/5000000000 of one, not 3 samples)."""
    ratio = Fraction(repr(float(delay))) / Fraction(repr(float(dt)))
    d = math.floor(ratio)
    return int(d), ratio - d


def delay_samples(delay: float, dt: float) -> tuple[int, float]:
    """Split a delay into whole samples d and a fraction: delay = d*dt + frac*dt, 0 <= frac < 1.

    The split is :func:`delay_split`'s exact one; ``frac`` is its nearest float, and it is
    0.0 only when the configured decimal is a whole number of samples."""
    d, frac = delay_split(delay, dt)
    return d, float(frac)


def zoh_with_delay(sys: ct.TransferFunction, dt: float, delay: float) -> ct.StateSpace:
    """Exact ZOH discretisation of ``sys`` preceded by a transport delay.

    The delay is split as ``delay = d*dt + tau`` with ``0 <= tau < dt``.  Over one period
    the held input is ``u[k-d-1]`` for the first ``tau`` seconds and ``u[k-d]`` after, so
    (Astrom & Wittenmark, Computer-Controlled Systems, Sec. 2.3, the modified z-transform
    in state form)::

        x[k+1] = Phi x[k] + G1 u[k-d-1] + G0 u[k-d]
        Phi = e^{A dt},  G0 = int_0^{dt-tau} e^{A s} ds B,  G1 = e^{A (dt-tau)} int_0^{tau} e^{A s} ds B

    The past inputs are kept as extra states, so the result is a python-control
    ``StateSpace`` with ``dt``.  A whole-sample delay gives ``zoh(sys) * z^-d`` exactly.
    """
    ss = ct.ss(sys)
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (ss.A, ss.B, ss.C, ss.D))
    if np.any(D != 0):
        raise ValueError("zoh_with_delay needs a strictly proper plant")
    n = A.shape[0]
    d, frac = delay_samples(delay, dt)
    if frac == 0.0:
        return ct.ss(zoh(sys, dt) * shift(d, dt))
    tau = frac * dt

    def integral(t: float) -> tuple[np.ndarray, np.ndarray]:
        # [[A, B], [0, 0]] exponential gives e^{At} and int_0^t e^{As} ds B
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n:] = A, B
        E = expm(M * t)
        return E[:n, :n], E[:n, n:]

    Phi, _ = integral(dt)
    Phi_rest, G0 = integral(dt - tau)
    _, Gt = integral(tau)
    G1 = Phi_rest @ Gt
    # Delay line of m = d + 1 stored inputs: w1 = u[k-1], ..., wm = u[k-m].
    m = d + 1
    N = n + m
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, 1))
    Ad[:n, :n] = Phi
    # G0 multiplies u[k-d]: u[k] itself when d == 0, else w_d; G1 multiplies u[k-d-1] = w_{d+1}.
    if d == 0:
        Bd[:n] = G0
    else:
        Ad[:n, n + d - 1:n + d] = G0
    Ad[:n, n + d:n + d + 1] = G1
    Bd[n, 0] = 1.0
    for j in range(1, m):
        Ad[n + j, n + j - 1] = 1.0
    Cd = np.hstack([C, np.zeros((1, m))])
    return ct.ss(Ad, Bd, Cd, np.zeros((1, 1)), dt)
