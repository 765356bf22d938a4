"""The paper's three linear loops as python-control objects.

Every loop is written as ``1 + K * L(z) = 0`` with ``K`` the loop's scalar gain (the
config key in ``gain_key``) and ``L`` the open loop at unit gain, so that the root
locus, the exact interval and the margins all speak about the same ``K``.

current   Ci(z) = Kpi (z - zero)/(z - 1) on ZOH(Gs) at 100 Hz (Eq. 3); with_filter=True keeps the
          anti-aliasing filter on the measurement, loop plant ZOH(Gs Gf) (the hardware the
          paper's Fig. 5 leaves out).

Which of these models exist, and what they are called, is the catalogue's business
(:mod:`windrower_verify.catalogue`); this module only builds them.
cylinder  Ccp(z) = Kcp (z - zero)/(z - pole) on ZOH(K/s) at 20 Hz (Eqs. 4, 5, 9), with
          K = ka1 (region 1A) or kb1 (region 1B).
velocity  Eq. 14 on ZOH(Gv): u = Kp [1 + Ts/(2 tau_i) (z+1)/(z-1)] e - Kp tau_d/Ts (1 - 1/z) y,
          e = r - y; the loop gain is Kp with tau_i, tau_d fixed (a common scaling of the
          P, I and D gains). With the delay dropped, kept as whole samples, or exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..config import Params
from . import plants

CURRENT = "current"
VELOCITY = "velocity"
VELOCITY_DELAY = "velocity.with_delay"


@dataclass(frozen=True)
class LoopModel:
    """A linear sampled-data loop ``1 + K L(z) = 0``.

    Attributes
    ----------
    name : str           e.g. ``"current"``, ``"cylinder.branch1.A"``, ``"velocity.with_delay"``
    title : str          one line for figures and the report
    gain_key : str       the config key that is the scalar loop gain K
    gain : float         its configured value
    dt : float           sample time, s
    plant : LTI          discrete plant from controller output to measured output
    ctrl_unit : LTI      controller in the error path at K = 1 (reference -> u)
    fb_unit : LTI        extra feedback at K = 1 acting on the measurement only
                         (tachometric derivative), or None
    """

    name: str
    title: str
    gain_key: str
    gain: float
    dt: float
    plant: object
    ctrl_unit: object
    fb_unit: object = None
    notes: tuple = field(default_factory=tuple)

    def open_loop(self, k: float = 1.0):
        """K * L(z), broken at the plant input: plant * (ctrl + fb)."""
        c = self.ctrl_unit if self.fb_unit is None else ct.parallel(self.ctrl_unit, self.fb_unit)
        return k * ct.series(c, self.plant)

    def closed_loop(self, k: float | None = None) -> ct.StateSpace:
        """Reference -> measured output at gain ``k`` (default: the configured gain)."""
        k = self.gain if k is None else k
        c = k * ct.ss(self.ctrl_unit)
        fb = None if self.fb_unit is None else k * ct.ss(self.fb_unit)
        return _close(ct.ss(self.plant), _two_input_controller(c, fb))

    def poles(self, k: float | None = None) -> np.ndarray:
        return np.sort_complex(self.closed_loop(k).poles())

    def char_poles(self, k: float | None = None) -> np.ndarray:
        """Roots of 1 + K L(z) (python-control ``feedback(K L, 1).poles()``)."""
        k = self.gain if k is None else k
        return np.sort_complex(ct.feedback(self.open_loop(k), 1).poles())


def _two_input_controller(c: ct.StateSpace, fb: ct.StateSpace | None) -> ct.StateSpace:
    """u = c (r - y) - fb y  as one state-space system with inputs [r, y]."""
    if fb is None:
        A, B, C, D = c.A, c.B, c.C, c.D
        return ct.ss(A, np.hstack([B, -B]), C, np.hstack([D, -D]), c.dt)
    n1, n2 = c.nstates, fb.nstates
    A = np.block([[c.A, np.zeros((n1, n2))], [np.zeros((n2, n1)), fb.A]])
    B = np.block([[c.B, -c.B], [np.zeros((n2, 1)), fb.B]])
    C = np.hstack([c.C, -fb.C])
    D = np.hstack([c.D, -c.D - fb.D])
    return ct.ss(A, B, C, D, c.dt)


def _close(P: ct.StateSpace, K2: ct.StateSpace) -> ct.StateSpace:
    """Close y = P u, u = K2 [r, y]; output y, input r (P strictly proper: no algebraic loop)."""
    if np.any(np.asarray(P.D) != 0):
        raise ValueError("plant must be strictly proper")
    Ap, Bp, Cp = P.A, P.B, P.C
    Ak, Bk, Ck, Dk = K2.A, K2.B, K2.C, K2.D
    Bkr, Bky = Bk[:, :1], Bk[:, 1:]
    Dkr, Dky = Dk[:, :1], Dk[:, 1:]
    m = Ak.shape[0]
    # u = Ck xk + Dkr r + Dky Cp xp
    A = np.block([[Ap + Bp @ Dky @ Cp, Bp @ Ck], [Bky @ Cp, Ak]])
    B = np.vstack([Bp @ Dkr, Bkr])
    C = np.hstack([Cp, np.zeros((1, m))])
    return ct.ss(A, B, C, np.zeros((1, 1)), P.dt)


# --------------------------------------------------------------------------- current

def current_controller_unit(params: Params) -> ct.TransferFunction:
    """Ci(z)/Kpi = (z - zero)/(z - 1)  (Eq. 3; the config holds the zero's z-plane location)."""
    c = params.current
    return ct.tf([1.0, -c.zero], [1.0, -1.0], c.sample_time)


def current_loop(params: Params, *, with_filter: bool = False) -> LoopModel:
    """The current loop.  With the filter, the controller sees the sampled output of
    Gs Gf driven by the held command, so the loop plant is ZOH(Gs Gf) (the filter's input,
    the coil current, is not held: ZOH(Gs) ZOH(Gf) would be wrong) and the output is the
    measured (filtered) current."""
    c = params.current
    dt = c.sample_time
    if with_filter:
        plant = plants.zoh(ct.series(plants.solenoid(params), plants.antialias_filter(params)), dt)
        title = "Current loop, Ci(z) on ZOH(Gs Gf): the anti-aliasing filter kept on the measurement"
    else:
        plant = plants.zoh(plants.solenoid(params), dt)
        title = "Current loop, Ci(z) on ZOH(Gs)"
    return LoopModel(CURRENT + (".with_filter" if with_filter else ""), title, "current.kpi",
                     float(c.kpi), dt, plant, current_controller_unit(params))


# --------------------------------------------------------------------------- cylinder

def lag_unit(params: Params, branch: int, *, zero: float | None = None) -> ct.TransferFunction:
    """Ccp(z)/Kcp = (z - zero)/(z - pole) for a branch (Eq. 4)."""
    b = params.cylinder[f"branch{branch}"]
    z0 = b.zero if zero is None else zero
    return ct.tf([1.0, -z0], [1.0, -b.pole], params.cylinder.sample_time)


def cylinder_loop(params: Params, branch: int, side: str, *, zero: float | None = None) -> LoopModel:
    dt = params.cylinder.sample_time
    plant = plants.zoh(plants.cylinder_plant(params, side), dt)
    b = params.cylinder[f"branch{branch}"]
    z0 = b.zero if zero is None else zero
    name = f"cylinder.branch{branch}.{side}"
    title = (f"Cylinder loop, branch {branch}, region 1{side}: "
             f"Kcp (z - {z0:g})/(z - {b.pole:g}) on ZOH(K{side}1/s)")
    return LoopModel(name, title, f"cylinder.branch{branch}.kcp", float(b.kcp), dt, plant,
                     lag_unit(params, branch, zero=z0))


# --------------------------------------------------------------------------- velocity

def pid_units(params: Params) -> tuple[ct.TransferFunction, ct.TransferFunction]:
    """Eq. 14 at Kp = 1: the error path 1 + Ts/(2 tau_i)(z+1)/(z-1) and the tachometric
    derivative on the measurement tau_d/Ts (z-1)/z."""
    v = params.velocity
    T = v.sample_time
    ki = T / (2.0 * v.tau_i)
    ctrl = ct.tf([1.0 + ki, -1.0 + ki], [1.0, -1.0], T)
    deriv = ct.tf([v.tau_d / T, -v.tau_d / T], [1.0, 0.0], T)
    return ctrl, deriv


def velocity_plant_discrete(params: Params, delay: str):
    v = params.velocity
    T = v.sample_time
    g = plants.velocity_plant(params)
    if delay == "none":
        return plants.zoh(g, T)
    if delay == "samples":
        d = int(round(sum(plants.delay_split(v.delay, T))))  # the exact decimal ratio, half to even
        return plants.zoh(g, T) * plants.shift(d, T)
    if delay == "exact":
        return plants.zoh_with_delay(g, T, v.delay)
    raise ValueError(f"delay must be 'none', 'samples' or 'exact', not {delay!r}")


def velocity_loop(params: Params, *, delay: str = "none") -> LoopModel:
    v = params.velocity
    ctrl, deriv = pid_units(params)
    plant = velocity_plant_discrete(params, delay)
    name = VELOCITY if delay == "none" else (VELOCITY_DELAY if delay == "exact" else VELOCITY_DELAY + ".samples")
    what = {"none": "delay dropped", "samples": "delay rounded to whole samples",
            "exact": "delay kept exactly (modified z-transform)"}[delay]
    return LoopModel(name, f"Velocity loop, Eq. 14 PID (tachometric D) on ZOH(Gv), {what}",
                     "velocity.kp", float(v.kp), v.sample_time, plant, ctrl, deriv)
