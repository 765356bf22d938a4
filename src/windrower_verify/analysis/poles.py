"""Closed-loop poles, damping, settling and margins of a loop.

Damping and natural frequency come from the equivalent continuous pole of a z-plane
pole, ``s = ln(z)/T`` (z = e^{sT}): ``zeta = -Re(s)/|s|``, ``wn = |s|``.  The 5 %
settling time from the poles is the time the dominant envelope ``e^{-sigma t}``
(sigma = -ln|z|/T of the slowest pole) takes to fall to 5 %, ``ln(20)/sigma``
(the familiar "3/sigma").  Separately, the settling time and overshoot of the
simulated linear step response (python-control ``step_response``) are measured:
the last instant the response is outside +/-5 % of its final value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from ..models.loops import LoopModel


def s_from_z(zp: complex, T: float) -> complex:
    return complex(np.log(complex(zp))) / T


def damping_ratio(zp: complex, T: float) -> float:
    s = s_from_z(zp, T)
    return float(-s.real / abs(s)) if abs(s) > 0 else float("nan")


def natural_frequency(zp: complex, T: float) -> float:
    return float(abs(s_from_z(zp, T)))


def dominant_pole(poles: np.ndarray) -> complex:
    """The slowest pole: the largest magnitude; on ties the one with Im >= 0."""
    poles = np.asarray(poles, dtype=complex)
    r = np.abs(poles)
    cand = poles[np.isclose(r, r.max(), rtol=1e-9, atol=1e-12)]
    return complex(sorted(cand, key=lambda p: (-p.imag >= 0, -p.imag))[0]) if len(cand) else complex("nan")


def envelope_settling(zp: complex, T: float, band: float = 0.05) -> float:
    mag = abs(zp)
    if mag >= 1:
        return float("inf")
    if mag == 0:
        return T
    return float(math.log(1 / band) / (-math.log(mag) / T))


@dataclass(frozen=True)
class StepMetrics:
    settling_time_5pct: float
    overshoot: float
    steady_state_error: float
    final_value: float


def step_metrics(sys, T_end: float, band: float = 0.05) -> StepMetrics:
    """Settling (last exit from the +/-band of the final value), overshoot, steady-state error."""
    dt = sys.dt
    n = int(round(T_end / dt)) + 1
    t = np.arange(n) * dt
    resp = ct.step_response(sys, T=t)
    y = np.asarray(resp.outputs).reshape(-1)
    yf = float(np.real(ct.dcgain(sys)))
    if not np.isfinite(yf) or abs(yf) < 1e-12:
        return StepMetrics(float("nan"), float("nan"), float("nan"), yf)
    outside = np.nonzero(np.abs(y - yf) > band * abs(yf))[0]
    ts = 0.0 if len(outside) == 0 else float(t[min(outside[-1] + 1, n - 1)])
    over = max(0.0, float((np.max(y) - yf) / abs(yf))) if yf > 0 else max(0.0, float((np.min(y) - yf) / abs(yf)))
    return StepMetrics(ts, over, float(1.0 - yf), yf)


@dataclass(frozen=True)
class Margins:
    gain_margin: float        # factor; inf when no phase crossover
    gain_margin_db: float
    phase_margin_deg: float
    wpc: float                # phase crossover, rad/s
    wgc: float                # gain crossover, rad/s


def _freq(loop, w: np.ndarray, T: float) -> np.ndarray:
    return frequency_response(loop, np.exp(1j * np.asarray(w) * T))


def frequency_response(loop, z) -> np.ndarray:
    """``loop(z)`` of a SISO LTI object at the points ``z`` (1-D complex array).

    A state-space loop is evaluated as python-control 0.10 does without Slycot
    (``StateSpace.horner``: ``C solve(zI - A, B) + D`` at each point, with LAPACK's gesv),
    the points batched in one call of each (the same routine on each point: the same numbers) and
    without python-control's per-call attempt to import Slycot; anything else, and a point
    where ``zI - A`` is singular, by python-control itself."""
    z = np.atleast_1d(np.asarray(z)).astype(complex, copy=False)
    if isinstance(loop, ct.StateSpace) and loop.nstates > 1 and loop.ninputs == 1 and loop.noutputs == 1 \
            and z.ndim == 1:
        n = loop.nstates
        A, B, C, D = (np.asarray(m) for m in (loop.A, loop.B, loop.C, loop.D))
        eye = np.eye(n)
        try:
            xr = np.linalg.solve(z[:, None, None] * eye - A, np.broadcast_to(B, (len(z),) + B.shape))
        except np.linalg.LinAlgError:
            pass
        else:
            return (C @ xr + D)[:, 0, 0]
    return np.asarray(loop(z), dtype=complex).reshape(-1)


def _refine(f, a: float, b: float) -> float:
    from scipy.optimize import brentq
    return float(brentq(f, a, b, xtol=1e-13, rtol=1e-13, maxiter=200))


def margins(model: LoopModel, n_grid: int = 6000) -> Margins:
    """Gain and phase margins of K L(z) at the configured gain, up to the Nyquist frequency.

    The frequency response comes from python-control (evaluating the LTI object at
    z = e^{j w T}); crossovers are bracketed on a log grid and refined with Brent's
    method, and w = pi/T itself is checked as a phase crossover (where L is real):
    python-control's ``stability_margins`` (0.10) misses a crossover exactly at the
    Nyquist frequency, which is where the cylinder and undelayed velocity loops go
    unstable.  The tests cross-check against ``stability_margins`` where it applies and
    against the exact gain interval (GM = K_upper / K).
    """
    T = model.dt
    loop = model.open_loop(model.gain)
    wn = math.pi / T
    w = np.concatenate([np.logspace(math.log10(wn) - 6, math.log10(wn), n_grid)[:-1], [wn]])
    L = _freq(loop, w, T)
    # phase crossovers: Im L = 0 with Re L < 0
    im = lambda x: float(_freq(loop, [x], T)[0].imag)
    gms, wpcs = [], []
    for i in np.nonzero(np.sign(L.imag[:-1]) * np.sign(L.imag[1:]) < 0)[0]:
        x = _refine(im, w[i], w[i + 1])
        v = _freq(loop, [x], T)[0]
        if v.real < 0:
            gms.append(1.0 / abs(v)); wpcs.append(x)
    if abs(L[-1].imag) <= 1e-9 * max(1.0, abs(L[-1])) and L[-1].real < 0:
        gms.append(1.0 / abs(L[-1])); wpcs.append(wn)
    # gain crossovers: |L| = 1
    mag = lambda x: float(abs(_freq(loop, [x], T)[0]) - 1.0)
    pms, wgcs = [], []
    m = np.abs(L) - 1.0
    for i in np.nonzero(np.sign(m[:-1]) * np.sign(m[1:]) < 0)[0]:
        x = _refine(mag, w[i], w[i + 1])
        ph = math.degrees(np.angle(_freq(loop, [x], T)[0]))
        pms.append((ph + 180.0 + 180.0) % 360.0 - 180.0); wgcs.append(x)
    if gms:
        j = int(np.argmin(gms)); gm, wpc = gms[j], wpcs[j]
        gm_db = 20 * math.log10(gm)
    else:
        gm, wpc, gm_db = float("inf"), float("nan"), float("inf")
    if pms:
        j = int(np.argmin(pms)); pm, wgc = pms[j], wgcs[j]
    else:
        pm, wgc = float("inf"), float("nan")
    return Margins(float(gm), float(gm_db), float(pm), float(wpc), float(wgc))


@dataclass(frozen=True)
class PoleAnalysis:
    poles: tuple
    spectral_radius: float
    dominant: complex
    damping_ratio: float
    natural_frequency: float
    settling_time_5pct: float
    stable: bool
    step: StepMetrics
    margins: Margins


def analyze_poles(model: LoopModel) -> PoleAnalysis:
    poles = model.poles()
    rho = float(np.max(np.abs(poles)))
    dom = dominant_pole(poles)
    T = model.dt
    ts = envelope_settling(dom, T)
    stable = bool(rho < 1)
    horizon = max(10 * ts, 50 * T) if np.isfinite(ts) else 200 * T
    step = step_metrics(model.closed_loop(), min(horizon, 20000 * T))
    return PoleAnalysis(tuple(complex(p) for p in poles), rho, dom, damping_ratio(dom, T),
                        natural_frequency(dom, T), ts, stable, step, margins(model))
