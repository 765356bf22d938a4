"""Current loop at 100 Hz (Eq. 3, Fig. 4): circuit switch, PI, measurement filter, dither.

Per circuit the PI is the velocity form of ``Ci(z) = Kpi (z - zero)/(z - 1)``::

    u[k] = u[k-1] + Kpi (e[k] - zero e[k-1]),   e = |i_ref| - i_measured(active circuit)

with the output (the PWM duty in controller units, plant_gain * u = steady current in A)
clamped to ``[0, u_max]`` (row fields UMIN_I, UMAX_I): a PWM driver cannot push negative
current, and clamping the velocity-form state is its anti-windup.  (The validation's
linear-equivalence runs lift both limits, which Eq. 3's analysis does not have.)

Circuit switch (Fig. 4, sign convention in :mod:`.deadzone`): ``i_ref > 0`` drives
solenoid A, ``i_ref < 0`` solenoid B, ``i_ref == 0`` drives neither.  On a change of
circuit the PI state is reset (the newly active solenoid starts from zero duty) and the
inactive driver outputs zero, so its current decays through the R-L.

State vector (one per run; a batch is ``(B, N_STATE)``)::

    s[S_U]        last duty u[k-1]
    s[S_E]        last error e[k-1]
    s[S_CIRCUIT]  active circuit: +1 A, -1 B, 0 none

The anti-aliasing filter Gf (Eq. 2) is analogue hardware on each return line; it is
integrated with the solenoid (exact discretisation, :func:`electrical_step`).  The dither
is a square wave added to the PWM output of the active circuit at the fine step.
"""

from __future__ import annotations

import math

import numpy as np

from . import layout as L
from ._jit import njit

S_U, S_E, S_CIRCUIT = 0, 1, 2
N_STATE = 3


@njit
def circuit_of(i_ref):
    """+1 (solenoid A) for i_ref > 0, -1 (solenoid B) for i_ref < 0, 0 for exactly zero."""
    if i_ref > 0.0:
        return 1
    if i_ref < 0.0:
        return -1
    return 0


@njit
def current_pi_step(s, p, i_ref, meas_a, meas_b):
    """One 100 Hz step.  Returns the duties (u_a, u_b) for the two PWM drivers."""
    c = circuit_of(i_ref)
    if c != int(s[S_CIRCUIT]):
        s[S_U] = 0.0
        s[S_E] = 0.0
        s[S_CIRCUIT] = float(c)
    if c == 0:
        return 0.0, 0.0
    meas = meas_a if c > 0 else meas_b
    e = abs(i_ref) - meas
    u = s[S_U] + p[L.KPI] * (e - p[L.ZERO_I] * s[S_E])
    if u < p[L.UMIN_I]:
        u = p[L.UMIN_I]
    elif u > p[L.UMAX_I]:
        u = p[L.UMAX_I]
    s[S_U] = u
    s[S_E] = e
    if c > 0:
        return u, 0.0
    return 0.0, u


@njit
def dither(t, amp, freq):
    """Square-wave dither: +amp in the first half of each period, -amp in the second."""
    if amp == 0.0:
        return 0.0
    phase = t * freq - math.floor(t * freq)
    return amp if phase < 0.5 else -amp


@njit
def pwm_output(duty, on, t, p):
    """Duty of one driver plus dither while the driver is on, within the duty limits."""
    if not on:
        return 0.0
    v = duty + dither(t, p[L.DITHER_U], p[L.DITHER_F])
    if v < p[L.UMIN_I]:
        return p[L.UMIN_I]
    if v > p[L.UMAX_I]:
        return p[L.UMAX_I]
    return v


@njit
def electrical_step(x, v, p):
    """Advance one solenoid circuit [i, f1, f2] by one fine step with the duty v held (exact)."""
    i0, f10, f20 = x[0], x[1], x[2]
    b = L.EL_PHI
    g = L.EL_GAM
    x[0] = p[b + 0] * i0 + p[b + 1] * f10 + p[b + 2] * f20 + p[g + 0] * v
    x[1] = p[b + 3] * i0 + p[b + 4] * f10 + p[b + 5] * f20 + p[g + 1] * v
    x[2] = p[b + 6] * i0 + p[b + 7] * f10 + p[b + 8] * f20 + p[g + 2] * v
    # An idle circuit decays towards 0 for ever and ends in denormal numbers (~1e-323 A), whose
    # arithmetic is many times slower; flush a state far below any measurable current to exactly
    # 0, as flush-to-zero would on the C target.
    if v == 0.0 and abs(x[0]) < 1e-30 and abs(x[1]) < 1e-30 and abs(x[2]) < 1e-30:
        x[0] = 0.0
        x[1] = 0.0
        x[2] = 0.0


@njit
def measured_current(x, p):
    """What the ADC reads on one return line: Gf's output (or the current without the filter)."""
    m = L.EL_MEAS
    return p[m] * x[0] + p[m + 1] * x[1] + p[m + 2] * x[2]


class CurrentController:
    """The 100 Hz current controller for a batch of parameter rows (state ``(B, 3)``)."""

    def __init__(self, rows: np.ndarray):
        self.rows = np.atleast_2d(np.asarray(rows, dtype=float))
        self.state = np.zeros((self.rows.shape[0], N_STATE))

    def step(self, i_ref, meas_a, meas_b) -> tuple[np.ndarray, np.ndarray]:
        B = self.rows.shape[0]
        i_ref, meas_a, meas_b = (np.broadcast_to(np.asarray(x, dtype=float), (B,)) for x in (i_ref, meas_a, meas_b))
        ua, ub = np.zeros(B), np.zeros(B)
        for b in range(B):
            ua[b], ub[b] = current_pi_step(self.state[b], self.rows[b], i_ref[b], meas_a[b], meas_b[b])
        return ua, ub
