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


# --------------------------------------------------------------------------- deadzone inversion, mismatched

def _crossing(lm, k_crit: float) -> tuple[complex, float]:
    """The closed loop's pole on the unit circle at the bound and its frequency (Hz)."""
    poles = lm.char_poles(k_crit)
    zc = poles[int(np.argmin(np.abs(np.abs(poles) - 1.0)))]
    return complex(zc), abs(float(np.angle(zc))) / (2 * math.pi * lm.dt)


def mismatch_gain(a: float, slope: float, offset: float, *, sampled: bool) -> float:
    """The gain ``N(a)`` of the odd map ``g(u) = sign(u) max(0, slope |u| + offset)`` (the
    mismatched inversion: ``offset > 0`` a relay step at 0 plus a line, ``offset < 0`` a
    deadzone of half width ``-offset/slope``) at amplitude ``a``.  ``sampled``: the exact gain
    ``g(a)/a`` of a period-two sequence ``+-a`` (the only frequency it holds is the Nyquist
    one, so its fundamental is the whole signal); otherwise the describing function of a
    sinusoid (Gelb and Vander Velde 1968: relay ``4 M/(pi a)``, deadzone ``1 - N_sat``)."""
    if a <= 0:
        raise ValueError("the amplitude must be positive")
    if sampled:
        return max(0.0, slope * a + offset) / a
    if offset >= 0:
        return slope + 4.0 * offset / (math.pi * a)
    w = -offset / slope
    return 0.0 if a <= w else slope * (1.0 - saturation_df(a, w))


def inversion_mismatch(params: Params, shift: float, branch: int = 1, side: str = "A") -> LimitCycle:
    """The cylinder loop's limit cycle when the inversion's cracking currents to P lie
    ``shift`` A above the valve's on both sides (a calibration error; the implementation's
    row fields ``INV_SHIFT_A/B``).  On branch 1 (Eq. 6) with the current loop ideal, in units
    of ``uc`` the valve then sees ``g(uc) = sign(uc) max(0, kappa |uc| + delta)`` with
    ``kappa = 1 - shift/span`` and ``delta = shift uc_max/span`` (``span = i_ap_max - i_ap``):
    an inversion that overestimates the crack (``shift > 0``) adds a relay step, one that
    underestimates it leaves a deadzone.  Harmonic balance ``Kcp N(A) = K_crit`` at the
    catalogue loop's upper bound (the exact engine); where that bound is a ``z = -1``
    crossing (branch 1: a period-two cycle of the 20 Hz loop) the sampled gain of
    :func:`mismatch_gain` is exact for the fundamental, elsewhere the describing function.
    A relay step gives ``N`` falling from infinity to ``kappa``: a cycle at every gain below
    ``K_crit/kappa``, stable (Loeb); a deadzone gives ``N`` rising from 0 to ``kappa``: no
    stable cycle (a balance, above ``K_crit/kappa``, would be unstable; below it the loop
    settles inside the deadzone).  The amplitude reported is the cylinder position's,
    ``A / (Kcp |Ccp(e^{j w T})|)``."""
    if side != "A" and side != "B":
        raise ValueError(f"side must be 'A' or 'B', not {side!r}")
    name = f"cylinder.branch{branch}.{side}"
    lm = catalogue.get(name).loop_model(params)
    k = float(lm.gain)
    v = params.cylinder.valve
    span = float(v.i_ap_max - v.i_ap) if side == "A" else float(v.i_bp_max - v.i_bp)
    umax = float(v.uc_max) if side == "A" else -float(v.uc_min)
    kappa, delta = 1.0 - shift / span, shift * umax / span
    gi = exact_range.gain_interval(params, name)
    what = "overestimates" if shift > 0 else "underestimates"
    method = (f"the inversion {what} the cracking current by {abs(shift):g} A (slope {kappa:.4g}, "
              f"{'relay step' if shift > 0 else 'deadzone'} {abs(delta):.4g} in uc) on the {name} loop (ideal "
              "current loop); harmonic balance Kcp N(A) = K_crit at its upper bound")
    nl = "inversion with mismatched cracking currents"
    if gi.upper is None or gi.empty or k <= 0 or shift == 0:
        return LimitCycle(nl, name, lm.gain_key, k, gi.upper, False, None, "cylinder position", None, None, delta,
                          method + ": no mismatch or no bound, no cycle")
    zc, freq = _crossing(lm, gi.upper)
    sampled = (gi.boundary_kinds[1] if gi.boundary_kinds else "") == "z=-1"
    method += (": z = -1 crossing, the sampled (period-two) gain g(A)/A, exact for the fundamental" if sampled else
               ": complex-pair crossing, the sinusoidal describing function")
    target = gi.upper / k
    if shift < 0:
        return LimitCycle(nl, name, lm.gain_key, k, gi.upper, False, None, "cylinder position", freq, None, delta,
                          method + (f"; N(A) rises from 0 to {kappa:.4g}: K_crit/K = {target:.4g} "
                                    + ("above it, the loop settles inside the deadzone, no cycle" if target > kappa else
                                       "below it, an unstable balance (the loop diverges), no limit cycle")))
    if target <= kappa:
        return LimitCycle(nl, name, lm.gain_key, k, gi.upper, False, None, "cylinder position", freq, None, delta,
                          method + f"; K_crit/K = {target:.4g} <= {kappa:.4g}: the loop diverges, no limit cycle")
    a = delta / (target - kappa) if sampled else 4.0 * delta / (math.pi * (target - kappa))
    c = abs(complex(lm.ctrl_unit(zc)))
    return LimitCycle(nl, name, lm.gain_key, k, gi.upper, True, a / (k * c), "cylinder position", freq, a, delta,
                      method + "; N(A) falls from infinity to the slope: a stable cycle (Loeb)")


# --------------------------------------------------------------------------- the velocity PID's anti-windup

#: Quadrature points per period of the dual-input describing function.
DIDF_POINTS = 4096


def _sat_stats(a: float, b: float, lo: float, hi: float) -> tuple[float, float]:
    """(mean, fundamental gain) of ``sat(b + a sin(theta))`` to ``[lo, hi]`` (midpoint rule)."""
    th = (np.arange(DIDF_POINTS) + 0.5) * (2 * math.pi / DIDF_POINTS)
    s = np.sin(th)
    y = np.clip(b + a * s, lo, hi)
    return float(np.mean(y)), float(2.0 * np.mean(y * s) / a)


def _bisect(f, lo: float, hi: float, n: int = 200) -> float:
    """The root of an increasing ``f`` in ``[lo, hi]``."""
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
        if hi - lo <= 1e-13 * max(1.0, abs(hi)):
            break
    return 0.5 * (lo + hi)


def saturation_didf(a: float, u0: float, lo: float, hi: float) -> tuple[float, float]:
    """Dual-input describing function of a saturation to ``[lo, hi]`` whose output must
    average ``u0`` (Gelb and Vander Velde 1968, Ch. 5): the input's bias ``b`` with
    ``mean sat(b + a sin) = u0`` (the loop's integral action holds the mean) and the gain of
    the fundamental at that bias.  Returns ``(b, N)``."""
    if not lo < u0 < hi:
        raise ValueError(f"the operating point {u0:g} lies outside the saturation [{lo:g}, {hi:g}]")
    b = _bisect(lambda x: _sat_stats(a, x, lo, hi)[0] - u0, lo - a, hi + a)
    return b, _sat_stats(a, b, lo, hi)[1]


def velocity_antiwindup(params: Params, speed: float, branch: int = 1, side: str = "A") -> LimitCycle:
    """The velocity loop's limit cycle under the saturation of the velocity module's output
    (``velocity.u_min`` / ``u_max``, Eq. 14) with its conditional-integration anti-windup,
    in a hold at ``speed`` km/h: the lifted cascade of the combination (every loop and the
    CAN delay, :mod:`.cascade`) as the linear part.  The conditional integration keeps the
    integral from winding up while the output is saturated, so Eq. 14 is read as the PID
    followed by the saturation (the usual describing-function reading of an anti-windup,
    as :func:`current_saturation` reads the current PI's clamp).  About the operating point
    ``u0 = speed / (speed_per_mm input_unit_mm)`` the saturation is asymmetric: harmonic
    balance with the dual-input describing function (:func:`saturation_didf`, bias fixed by
    the mean) ``Kp N(A) = K_crit``, ``K_crit`` the cascade's exact upper bound of
    ``velocity.kp``, at the frequency of the cascade's pole on the unit circle there.  The
    amplitude reported is the filtered speed's: ``|H(e^{j w T})| N(A) A`` with ``H`` the
    lifted cascade from the cylinder reference to the filtered speed (velocity loop open)."""
    from . import cascade as ca
    v = params.velocity
    lo, hi = float(v.u_min), float(v.u_max)
    unit = float(v.input_unit_mm)
    u0 = speed / (float(params.sim.vehicle.speed_per_mm) * unit)
    k = float(v.kp)
    rng = ca.gain_range(params, branch, side, "velocity.kp")
    k_crit = rng.cascade[1]
    nl = "velocity PID saturation with conditional integration"
    loop = f"cascade.branch{branch}.1{side}"
    d = min(u0 - lo, hi - u0)
    method = (f"dual-input describing function of the velocity module's output saturation [{lo:g}, {hi:g}] about "
              f"u0 = {u0:.4g} (a hold at {speed:g} km/h; the conditional integration read as the PID followed by the "
              f"saturation) on the lifted cascade {loop}; harmonic balance Kp N(A) = K_crit at the cascade's bound")
    if rng.empty or k_crit is None or not lo < u0 < hi:
        why = ("the cascade has no stable velocity.kp at the other gains (an inner loop unstable), so no balance of "
               "this nonlinearity" if rng.empty else "no upper bound of velocity.kp in the cascade" if k_crit is None
               else f"the hold's output {u0:.4g} outside the limits")
        return LimitCycle(nl, loop, "velocity.kp", k, k_crit, False, None, "filtered speed", None, None, d,
                          method + f": {why}, no cycle predicted")
    m = ca.lifted_model(params, branch, side, gains={"velocity.kp": k_crit})
    ev = np.linalg.eigvals(m.A)
    zc = complex(ev[int(np.argmin(np.abs(np.abs(ev) - 1.0)))])
    theta = abs(float(np.angle(zc)))
    freq = theta / (2 * math.pi * m.frame)
    if k <= k_crit:
        return LimitCycle(nl, loop, "velocity.kp", k, k_crit, False, None, "filtered speed", freq, None, d,
                          method + ": the gain is below the bound, N(A) <= 1 cannot balance, no cycle")
    target = k_crit / k
    # N(A) falls from 1 (the output inside the limits) as A grows: the amplitude where it meets the target
    a_lo, a_hi = 1e-9, d
    while saturation_didf(a_hi, u0, lo, hi)[1] > target and a_hi < 1e6 * (hi - lo):
        a_hi *= 2.0
    a = _bisect(lambda x: target - saturation_didf(x, u0, lo, hi)[1], a_lo, a_hi)
    b, n = saturation_didf(a, u0, lo, hi)
    mo = ca.lifted_model(params, branch, side, outer="cylinder")
    z = np.exp(1j * theta)
    h = abs(complex(mo.output("vf") @ np.linalg.solve(z * np.eye(len(mo.states)) - mo.A, mo.B))) * unit
    return LimitCycle(nl, loop, "velocity.kp", k, k_crit, True, h * n * a, "filtered speed", freq, a, d,
                      method + f"; input bias {b:.4g}, N(A) = {n:.4g} falling with A: a stable cycle (Loeb)")
