"""Velocity PID of Eq. 14 with its conditional-integration (CI) anti-windup.

Exactly as printed, at the velocity sample time Ts::

    u(k)  = up(k) + ui(k) + ud(k)                                  (14a)
    up(k) = Kp e(k)                                                (14b)
    ui(k) = Kp Ts/(2 tau_i) (e(k) + e(k-1)) + ui(k-1)              (14c, trapezoidal)
    ud(k) = -Kp tau_d/Ts (yv(k) - yv(k-1))                         (14d, tachometric)
    e(k)  = 0      if (un != us) and [(ui > ui_max) or (ui < ui_min)] and ev (un - ubar) > 0
            ev(k)  otherwise                                       (CI)
    us    = sat(un, u_min, u_max),  ubar = (u_min + u_max)/2

Reading of the CI condition: it is evaluated at step k with the nominal control
``un``, its saturated value ``us`` and the integral ``ui`` of step k-1 (the values
known when the new error arrives; the printed condition has no time index), and the
zeroed error replaces ``e(k)`` everywhere it appears (14b and 14c), as printed.  ``ui``
itself is not clamped: ``ui_max`` / ``ui_min`` are thresholds of the condition only.
The output ``us`` is the cylinder reference in Gv's input unit (velocity.input_unit_mm).

State vector (one per run)::

    s[S_UI] ui(k-1)   s[S_E] e(k-1)   s[S_Y] yv(k-1)   s[S_UN] un(k-1)   s[S_US] us(k-1)
    s[S_STARTED]      0 before the first step (the derivative then uses yv(k-1) = yv(k))
"""

from __future__ import annotations

import numpy as np

from . import layout as L
from ._jit import njit

S_UI, S_E, S_Y, S_UN, S_US, S_STARTED = range(6)
N_STATE = 6


@njit
def ci_active(un, us, ui, ev, p):
    """The printed CI condition of Eq. 14."""
    ubar = 0.5 * (p[L.U_MIN] + p[L.U_MAX])
    return (un != us) and ((ui > p[L.UI_MAX]) or (ui < p[L.UI_MIN])) and (ev * (un - ubar) > 0.0)


@njit
def velocity_pid_step(s, p, r, yv):
    """One step.  Returns the saturated control us (cylinder reference in Gv's input unit)."""
    if s[S_STARTED] == 0.0:
        s[S_Y] = yv
        s[S_STARTED] = 1.0
    ev = r - yv
    e = ev
    if p[L.CI_ON] != 0.0 and ci_active(s[S_UN], s[S_US], s[S_UI], ev, p):
        e = 0.0
    kp, ts = p[L.KP], p[L.TV]
    up = kp * e
    ui = kp * ts / (2.0 * p[L.TAU_I]) * (e + s[S_E]) + s[S_UI]
    ud = -kp * p[L.TAU_D] / ts * (yv - s[S_Y])
    un = up + ui + ud
    us = un
    if us > p[L.U_MAX]:
        us = p[L.U_MAX]
    elif us < p[L.U_MIN]:
        us = p[L.U_MIN]
    s[S_UI] = ui
    s[S_E] = e
    s[S_Y] = yv
    s[S_UN] = un
    s[S_US] = us
    return us


class VelocityPID:
    """Eq. 14 for a batch of parameter rows (state ``(B, 6)``)."""

    def __init__(self, rows: np.ndarray):
        self.rows = np.atleast_2d(np.asarray(rows, dtype=float))
        self.state = np.zeros((self.rows.shape[0], N_STATE))

    def step(self, r, yv) -> np.ndarray:
        B = self.rows.shape[0]
        r, yv = (np.broadcast_to(np.asarray(x, dtype=float), (B,)) for x in (r, yv))
        out = np.zeros(B)
        for b in range(B):
            out[b] = velocity_pid_step(self.state[b], self.rows[b], r[b], yv[b])
        return out
