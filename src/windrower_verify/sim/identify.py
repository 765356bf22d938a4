"""Identification of Gv as Sec. 2.6 did it: step test for the delay, RLS for gain and lag.

* :func:`step_delay`: time from a step of the input until the output has moved by a
  fraction (default 5 %) of its final change.
* :func:`rls_forgetting`: recursive least squares with exponential forgetting
  (Salgado et al. 1988 without the resetting), in square-root form on the ARX form of a first-order model with
  the delay found by the step test, at the velocity sample time Ts::

      v[k] = a v[k-1] + b u[k-1-d] + c        =>  tau = -Ts / ln a,  K = b / (1 - a)

  ``c`` absorbs an offset of the operating point.
* :func:`kappa`: the fit index of Eq. 13.
"""

from __future__ import annotations

import math

import numpy as np


def step_delay(t: np.ndarray, y: np.ndarray, t_step: float, fraction: float = 0.05,
               t_end: float | None = None) -> float:
    """Delay (s) from ``t_step`` until ``y`` has moved ``fraction`` of its final change."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    k0 = int(np.searchsorted(t, t_step))
    k1 = len(t) if t_end is None else int(np.searchsorted(t, t_end))
    y0 = y[max(k0 - 1, 0)]
    yf = float(np.mean(y[max(k1 - 20, k0 + 1):k1]))
    change = yf - y0
    if change == 0.0:
        return math.nan
    moved = np.nonzero((y[k0:k1] - y0) / change >= fraction)[0]
    if len(moved) == 0:
        return math.nan
    return float(t[k0 + moved[0]] - t_step)


def tangent_delay(t: np.ndarray, y: np.ndarray, t_step: float, t_end: float | None = None) -> float:
    """Ziegler-Nichols step-test dead time: where the tangent at the steepest point of the
    response crosses the initial level, measured from the step (the construction that goes
    with the Ziegler-Nichols tuning of Sec. 2.6)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    k0 = int(np.searchsorted(t, t_step))
    k1 = len(t) if t_end is None else int(np.searchsorted(t, t_end))
    y0 = y[max(k0 - 1, 0)]
    seg_t, seg_y = t[k0:k1], y[k0:k1]
    slope = np.gradient(seg_y, seg_t)
    sign = 1.0 if seg_y[-1] >= y0 else -1.0
    j = int(np.argmax(sign * slope))
    if slope[j] == 0.0:
        return math.nan
    return float(seg_t[j] - (seg_y[j] - y0) / slope[j] - t_step)


def rls_forgetting(phi: np.ndarray, y: np.ndarray, lam: float = 0.995, p0: float = 1e4) -> tuple[np.ndarray, np.ndarray]:
    """RLS with forgetting factor ``lam``: returns (final theta, theta history (N, n)).

    The estimate is that of the textbook recursion (theta_0 = 0, P_0 = p0 I,
    ``g = P f / (lam + f'P f)``, ``P <- (P - g f'P) / lam``), i.e. the minimiser of
    ``sum_k lam^(N-k) (y_k - f_k theta)^2 + lam^N |theta|^2 / p0``, but computed in square-root
    (QR) form: the information matrix is kept as R'R with R upper triangular and R theta = z;
    each sample scales [R | z] by sqrt(lam) and is rotated in with Givens rotations
    (Haykin, Adaptive Filter Theory, the QR-RLS algorithm).  The covariance form loses
    digits on noise-free data, where the forgetting winds P up along the unexcited
    directions: there the estimate depended on the BLAS kernel in its last three digits
    (gain 5.8436 with OpenBLAS's Haswell kernel, 5.8402 with its Prescott kernel; 5.85 on the
    machine that wrote the 0.2 report).  The square-root form is backward stable, and it is
    written in plain float arithmetic (no BLAS call), so it gives the same bits on every
    IEEE machine.
    """
    phi = np.asarray(phi, float)
    y = np.asarray(y, float)
    n = phi.shape[1]
    r0 = 1.0 / math.sqrt(p0)
    R = [[r0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    z = [0.0] * n
    s = math.sqrt(lam)
    hist = np.zeros((len(y), n))
    rows, ys = phi.tolist(), y.tolist()
    for k in range(len(ys)):
        f, e = list(rows[k]), ys[k]
        for i in range(n):
            Ri = R[i]
            for j in range(i, n):
                Ri[j] *= s
            z[i] *= s
        for i in range(n):
            a, b = R[i][i], f[i]
            if b == 0.0:
                continue
            h = math.hypot(a, b)
            c, sn = a / h, b / h
            Ri = R[i]
            for j in range(i, n):
                rij, fj = Ri[j], f[j]
                Ri[j] = c * rij + sn * fj
                f[j] = c * fj - sn * rij
            z[i], e = c * z[i] + sn * e, c * e - sn * z[i]
        theta = [0.0] * n
        for i in range(n - 1, -1, -1):
            acc = z[i]
            for j in range(i + 1, n):
                acc -= R[i][j] * theta[j]
            theta[i] = acc / R[i][i]
        hist[k] = theta
    return (hist[-1].copy() if len(ys) else np.zeros(n)), hist


def fit_first_order(u: np.ndarray, v: np.ndarray, ts: float, delay_samples: int,
                    lam: float = 0.995) -> dict:
    """RLS fit of ``v[k] = a v[k-1] + b u[k-1-d] + c`` on samples at ``ts``."""
    d = int(delay_samples)
    k0 = d + 1
    phi = np.column_stack([v[k0 - 1:-1], u[:len(u) - k0], np.ones(len(v) - k0)])
    theta, hist = rls_forgetting(phi, v[k0:], lam)
    a, b, c = theta
    if not 0.0 < a < 1.0:
        return {"a": a, "b": b, "c": c, "gain": math.nan, "time_constant": math.nan}
    return {"a": float(a), "b": float(b), "c": float(c), "gain": float(b / (1.0 - a)),
            "time_constant": float(-ts / math.log(a)), "history": hist}


def simulate_fopdt(t: np.ndarray, u: np.ndarray, gain: float, tau: float, delay: float,
                   y0: float = 0.0, u0: float | None = None) -> np.ndarray:
    """K e^{-delay s}/(tau s + 1) driven by ``u`` held between the samples of ``t`` (uniform grid)."""
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    dt = float(t[1] - t[0])
    nd = int(round(delay / dt))
    u0 = u[0] if u0 is None else u0
    ud = np.concatenate([np.full(nd, u0), u[:len(u) - nd]]) if nd > 0 else u
    a = math.exp(-dt / tau)
    y = np.empty_like(u)
    x = y0
    for k in range(len(u)):
        y[k] = x
        x = a * x + gain * (1.0 - a) * ud[k]
    return y


def kappa(y: np.ndarray, yhat: np.ndarray) -> float:
    """Eq. 13: 100 (1 - sum (y - yhat)^2 / sum (y - mean y)^2)."""
    y = np.asarray(y, float)
    yhat = np.asarray(yhat, float)
    den = float(np.sum((y - y.mean()) ** 2))
    if den == 0.0:
        return math.nan
    return 100.0 * (1.0 - float(np.sum((y - yhat) ** 2)) / den)


def prbs_hold(n: int, dt: float, low: float, high: float, min_hold: float, max_hold: float,
              seed: int = 3) -> np.ndarray:
    """A deterministic random binary signal with hold times in [min_hold, max_hold] s."""
    rng = np.random.default_rng(seed)
    out = np.empty(n)
    k, level = 0, high
    while k < n:
        m = int(round(rng.uniform(min_hold, max_hold) / dt))
        out[k:k + m] = level
        level = low if level == high else high
        k += m
    return out


def oscillation(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sustained oscillation of ``x[..., k]`` over the samples ``t[k]`` (a window after
    settling): ``(amplitude, frequency)`` per row.

    The amplitude is that of the sinusoid with the same power about the window's mean,
    ``sqrt(2) * std(x)`` (a sinusoid of amplitude A has rms A/sqrt(2); a constant gives 0);
    the frequency (Hz) counts the crossings of the mean, two per period.  A row that is not
    finite gives NaN for both.
    """
    t = np.asarray(t, float)
    x = np.atleast_2d(np.asarray(x, float))
    span = float(t[-1] - t[0]) + (float(t[1] - t[0]) if len(t) > 1 else 0.0)
    ok = np.all(np.isfinite(x), axis=-1)
    xs = np.where(ok[:, None], x, 0.0)
    x0 = xs - xs.mean(axis=-1, keepdims=True)
    amp = math.sqrt(2.0) * np.sqrt(np.mean(x0 ** 2, axis=-1))
    scale = np.maximum(np.max(np.abs(xs), axis=-1, keepdims=True), 1e-300)
    quiet = np.abs(x0) <= 1e-12 * scale       # rounding about a constant is not an oscillation
    sg = np.where(quiet, 0.0, np.sign(x0))
    crossings = np.sum(sg[:, 1:] * sg[:, :-1] < 0, axis=-1)
    freq = crossings / (2.0 * span) if span > 0 else np.zeros(len(x))
    return np.where(ok, amp, np.nan), np.where(ok, freq, np.nan)
