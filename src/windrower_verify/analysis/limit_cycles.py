"""Limit cycles of the cascade's nonlinearities predicted by the describing function.

Harmonic balance (Gelb and Vander Velde, *Multiple-Input Describing Functions*, 1968;
Khalil, *Nonlinear Systems*, Sec. 7.2): a loop ``1 + K N(A) L(z)`` with a static
nonlinearity of describing function ``N(A)`` has a self-sustained oscillation of amplitude
``A`` at the frequency ``w`` where ``K N(A) L(e^{jwT}) = -1``.

PWM / coil-voltage saturation of the current loop
    The duty of the current PI (Eq. 3, velocity form with its state clamped to the duty
    limits: the anti-windup) is limited to ``[0, sim.current.u_max]``.  About the operating
    point ``u0 = i0 / current.plant_gain`` (``i0`` the A-side cracking current
    ``cylinder.valve.i_ap``: zero cylinder speed in region 1A) the limits leave ``u0`` below
    and ``u_max - u0`` above; the nearer one is taken as a symmetric saturation of level
    ``d`` (``N(A) = 2/pi (asin(d/A) + d/A sqrt(1 - (d/A)^2))`` for ``A > d``, 1 below).  The
    clamped velocity form is read as a PI followed by that saturation (the usual reading of
    an anti-windup clamp).  ``N`` falls from 1 with ``A``, so a cycle exists exactly when the
    loop's linear gain lies above its upper stability bound ``K_crit`` (a complex pair on the
    unit circle), at the bound's frequency, with ``N(A) = K_crit / K``; it is stable (Loeb's
    criterion: ``N`` decreasing).  The coil current's amplitude is ``|ZOH(Gs)(e^{jwT})| N(A) A``.

The predictions are compared with the reference implementation's measured oscillation by
:mod:`windrower_verify.validation` (one-sided: the analysis may not miss an oscillation the
implementation shows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import catalogue
from ..config import Params
from . import exact_range


def saturation_df(a: float, d: float) -> float:
    """Describing function of a unit-slope symmetric saturation of level ``d`` at input amplitude ``a``."""
    if a <= d:
        return 1.0
    r = d / a
    return 2.0 / math.pi * (math.asin(r) + r * math.sqrt(1.0 - r * r))


def saturation_amplitude(n: float, d: float) -> float:
    """The amplitude at which :func:`saturation_df` equals ``n`` (0 < n < 1), by bisection."""
    if not 0.0 < n < 1.0:
        raise ValueError(f"the saturation's describing function takes values in (0, 1), not {n!r}")
    lo, hi = d, d
    while saturation_df(hi, d) > n:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if saturation_df(mid, d) > n else (lo, mid)
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class LimitCycle:
    """A describing-function prediction: ``exists`` with its amplitude and frequency, or none."""

    nonlinearity: str
    loop: str
    gain_key: str
    gain: float
    critical_gain: float | None       # the loop's upper stability bound (linear)
    exists: bool
    amplitude: float | None           # of the named signal, at the fundamental
    signal: str
    frequency_hz: float | None
    input_amplitude: float | None     # at the nonlinearity's input
    level: float                      # the saturation level d
    method: str

    def to_dict(self) -> dict:
        return {"nonlinearity": self.nonlinearity, "loop": self.loop, "gain_key": self.gain_key, "gain": self.gain,
                "critical_gain": self.critical_gain, "exists": self.exists, "amplitude": self.amplitude,
                "signal": self.signal, "frequency_hz": self.frequency_hz, "input_amplitude": self.input_amplitude,
                "level": self.level, "method": self.method}


def current_saturation(params: Params) -> LimitCycle:
    """The current loop's limit cycle under PWM saturation (module docstring)."""
    from ..models import plants
    name = "current.with_filter" if params.sim.current.measurement_filter else "current"
    entry = catalogue.get(name)
    lm = entry.loop_model(params)
    k = float(lm.gain)
    gi = exact_range.gain_interval(params, name)
    u0 = float(params.cylinder.valve.i_ap) / float(params.current.plant_gain)
    d = min(u0, float(params.sim.current.u_max) - u0)
    method = ("describing function of the duty saturation (the nearer limit as a symmetric saturation) on the "
              f"{name} loop; harmonic balance at its upper stability bound")
    if gi.upper is None or gi.empty or "complex" not in (gi.boundary_kinds[1] if gi.boundary_kinds else ""):
        return LimitCycle("PWM saturation", name, lm.gain_key, k, gi.upper, False, None, "coil current", None, None,
                          d, method + ": no complex-pair crossing, no oscillation predicted")
    poles = lm.char_poles(gi.upper)
    zc = poles[int(np.argmin(np.abs(np.abs(poles) - 1.0)))]
    theta = abs(float(np.angle(zc)))
    freq = theta / (2 * math.pi * lm.dt)
    if k <= gi.upper:
        return LimitCycle("PWM saturation", name, lm.gain_key, k, gi.upper, False, None, "coil current", freq, None,
                          d, method + ": the gain is below the bound, N(A) <= 1 cannot balance, no cycle")
    a = saturation_amplitude(gi.upper / k, d)
    coil = plants.zoh(plants.solenoid(params), lm.dt)
    g = abs(complex(coil(np.exp(1j * theta))))
    return LimitCycle("PWM saturation", name, lm.gain_key, k, gi.upper, True, g * saturation_df(a, d) * a,
                      "coil current", freq, a, d, method)


# --------------------------------------------------------------------------- position quantisation

def quantiser_df(a: float, q: float) -> float:
    """Describing function of the rounding (midtread) quantiser of step ``q`` at amplitude ``a``
    (Gelb and Vander Velde 1968): 0 below q/2, else
    ``4 q/(pi a) sum_{i=1}^{n} sqrt(1 - ((2 i - 1) q/(2 a))^2)``, ``n = floor(a/q + 1/2)``."""
    if a < q / 2:
        return 0.0
    n = int(math.floor(a / q + 0.5))
    return 4 * q / (math.pi * a) * sum(math.sqrt(max(0.0, 1 - ((2 * i - 1) * q / (2 * a)) ** 2))
                                       for i in range(1, n + 1))


def quantiser_peak(q: float) -> tuple[float, float]:
    """(largest value of :func:`quantiser_df`, the amplitude where it is reached): 4/pi at q/sqrt(2)."""
    return 4.0 / math.pi, q / math.sqrt(2.0)


def position_quantisation(params: Params, branch: int = 1, side: str = "A") -> LimitCycle:
    """The cylinder loop's limit cycle under the position sensor's quantisation
    (``sim.cylinder.position_resolution``): the catalogue's loop of the branch (ideal current
    loop, region 1), harmonic balance ``Kcp N(A) = K_crit`` at the loop's upper bound, on the
    stable side of the describing function's peak (N falling with A).  A single-sinusoid
    balance: it does not see the slow 'hunting' cycles an integrator and a bias across a
    quantisation step can sustain at lower gains (the validation entry is one-sided)."""
    name = f"cylinder.branch{branch}.{side}"
    lm = catalogue.get(name).loop_model(params)
    k = float(lm.gain)
    q = float(params.sim.cylinder.position_resolution)
    gi = exact_range.gain_interval(params, name)
    method = (f"describing function of the rounding quantiser (step {q:g} mm) on the {name} loop; harmonic balance "
              "at its upper stability bound, single sinusoid")
    if q <= 0 or gi.upper is None or gi.empty or k <= 0:
        return LimitCycle("position quantisation", name, lm.gain_key, k, gi.upper, False, None, "cylinder position",
                          None, None, q, method + ": no quantisation or no bound, no cycle")
    poles = lm.char_poles(gi.upper)
    zc = poles[int(np.argmin(np.abs(np.abs(poles) - 1.0)))]
    freq = abs(float(np.angle(zc))) / (2 * math.pi * lm.dt)
    peak, a_peak = quantiser_peak(q)
    target = gi.upper / k
    if target <= 1.0:  # the gain is at or beyond the bound: the loop diverges, no balance (N(A) > 1 near 1 for large A)
        return LimitCycle("position quantisation", name, lm.gain_key, k, gi.upper, False, None, "cylinder position",
                          freq, None, q, method + f": K_crit/K = {target:.3g} <= 1, the loop is unstable at this "
                          "gain (it diverges; no limit cycle)")
    if target >= peak:
        return LimitCycle("position quantisation", name, lm.gain_key, k, gi.upper, False, None, "cylinder position",
                          freq, None, q, method + f": K_crit/K = {target:.3g} above the peak 4/pi, no balance")
    lo, hi = a_peak, a_peak
    while quantiser_df(hi, q) > target and hi < 1e6 * q:   # N(A) -> 1 < target: a bounded search
        hi *= 1.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if quantiser_df(mid, q) > target else (lo, mid)
    a = 0.5 * (lo + hi)
    return LimitCycle("position quantisation", name, lm.gain_key, k, gi.upper, True, a, "cylinder position", freq, a,
                      q, method)
