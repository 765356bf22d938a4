"""Cylinder position control at 20 Hz: Fig. 9 switching over the bank of Fig. 8.

Branch selection (Fig. 9, Sec. 2.4), with ``r`` the cylinder setpoint and ``e = r - y``:

* switching disabled (``sim.switching = false``): branch 1 always;
* ``r == 0``: branch 4 (bring the vehicle to a halt, Eq. 8);
* ``|e| > delta1``: branch 1 (aggressive, Eq. 6);
* ``|e| <= delta1`` and ``r > 0``: branch 2 (Eq. 7 with the A currents);
* ``|e| <= delta1`` and ``r < 0``: branch 3 (Eq. 7 with the B currents).

The paper prints strict inequalities on both sides of delta1 (``> delta1`` for branch 1,
``< delta1`` for 2/3); at exactly ``|e| = delta1`` the fine branch is used (the error
is already inside the deadband).  The test at ``r == 0`` is exact, as printed: a
reference is zero when the operator (or the velocity loop's output) commands neutral.

The bank (``Ccp(n)`` of Fig. 8): all four lag compensators
``uc[k] = pole uc[k-1] + Kcp (e[k] - zero e[k-1])`` (Eq. 4 with the config's z-plane
zero and pole) run on the same error every step, and the selected branch's output goes
through that branch's inversion.  Each lag is stable (|pole| < 1), so a compensator that
is not selected cannot wind up.

State vector (one per run)::

    s[2 (n-1)], s[2 (n-1) + 1]   branch n's last output uc and last error
    s[S_BRANCH]                  branch used at the last step
"""

from __future__ import annotations

import numpy as np

from . import deadzone
from . import layout as L
from ._jit import njit

S_BRANCH = 8
N_STATE = 9


@njit
def select_branch(r, e, delta1, enabled):
    if not enabled:
        return 1
    if r == 0.0:
        return 4
    if abs(e) > delta1:
        return 1
    if r > 0.0:
        return 2
    return 3


@njit
def lag_step(s, j, kcp, zero, pole, e):
    """Eq. 4 in difference form on the state pair s[j], s[j + 1]."""
    uc = pole * s[j] + kcp * (e - zero * s[j + 1])
    s[j] = uc
    s[j + 1] = e
    return uc


@njit
def cylinder_controller_step(s, p, r, y_meas):
    """One 20 Hz step.  Returns (i_ref signed in A, branch 1-4, uc of the selected branch)."""
    e = r - y_meas
    uc1 = lag_step(s, 0, p[L.KCP1], p[L.ZC1], p[L.PC1], e)
    uc2 = lag_step(s, 2, p[L.KCP2], p[L.ZC2], p[L.PC2], e)
    uc3 = lag_step(s, 4, p[L.KCP3], p[L.ZC3], p[L.PC3], e)
    uc4 = lag_step(s, 6, p[L.KCP4], p[L.ZC4], p[L.PC4], e)
    n = select_branch(r, e, p[L.DELTA1], p[L.SWITCHING] != 0.0)
    if n == 1:
        uc = uc1
    elif n == 2:
        uc = uc2
    elif n == 3:
        uc = uc3
    else:
        uc = uc4
    s[S_BRANCH] = float(n)
    # the inversion of Eqs. 6-8, with the row's calibration error INV_SHIFT_A/B (0 unless set)
    return deadzone.inversion_row(n, uc, p), n, uc


class CylinderController:
    """The 20 Hz cylinder position controller for a batch of parameter rows (state ``(B, 9)``)."""

    def __init__(self, rows: np.ndarray):
        self.rows = np.atleast_2d(np.asarray(rows, dtype=float))
        self.state = np.zeros((self.rows.shape[0], N_STATE))

    def step(self, r, y_meas):
        B = self.rows.shape[0]
        r, y_meas = (np.broadcast_to(np.asarray(x, dtype=float), (B,)) for x in (r, y_meas))
        i_ref, branch, uc = np.zeros(B), np.zeros(B, dtype=int), np.zeros(B)
        for b in range(B):
            i_ref[b], branch[b], uc[b] = cylinder_controller_step(self.state[b], self.rows[b], r[b], y_meas[b])
        return i_ref, branch, uc
