"""Deadzone inversions of Eqs. 6-8: the printed maps and the consistent ones.

Sign convention (one, used by the whole implementation): the valve current setpoint
``i_ref`` is **signed**: ``i_ref > 0`` drives solenoid A (port A to P, the cylinder
extends, y grows), ``i_ref < 0`` drives solenoid B with the current ``|i_ref|``.  This is
the convention of Eqs. 6-8, which put the A-side currents at ``uc > 0`` and whose
Eq. 8 writes the B piece with a minus sign.  Sec. 3.1 states the opposite pairing
("when the current reference is negative, the PWM driver for solenoid A is
activated"); with Eqs. 6-8's assignment that would extend the cylinder for a negative
error, so the circuit switch (``current_pi.circuit_of``) follows Eqs. 6-8 and Sec. 3.1's
sentence is read as a naming slip.  :func:`sec31_circuit` keeps the printed pairing so
a test can show the flaw.

The printed maps (``printed_eq6/7/8``) are kept as printed so the claims ledger can
evaluate them:

* Eq. 6 writes the B piece unsigned (``+iBp``, ``iBpmax``) while Eq. 8 signs it;
* Eq. 7's lower piece ``((uc + d2)/(ucmin - d2))(iAt - iAtmin) + iAt`` raises the
  current above ``iAt`` (into the blocked band 2A) as ``uc`` falls, and reaches
  ``iAt + (ucmin + d2)/(ucmin - d2) (iAt - iAtmin)`` at ``ucmin``, not the saturation
  value ``iAtmin`` (discontinuous);
* Eq. 7's deadband value ``iAx = (iAp - iAt)/2`` (Fig. 7 caption) lies outside
  ``[iAt, iAp]``: the consistent map uses the midpoint ``(iAp + iAt)/2``;
* Eq. 8's B piece ``((uc + d3)/(ucmin - d3))(iBpmax - iBp) - iBp`` has the wrong
  denominator and moves away from its saturation value ``iBpmax``.

The consistent maps (``eq6/7/8``) are continuous at every breakpoint except where the
inversion must jump across the deadzone (Eq. 6 at 0, Eqs. 7/8 at +/-delta), and meet
their saturation values at ``ucmax`` / ``ucmin``.  Branch 3 is Eq. 7 with the B values
mirrored: ``eq7(uc, B) = -eq7core(-uc)`` with the B currents, so that a negative ``uc``
drives the cylinder further from neutral (region 1B) and a positive ``uc`` lets the
spring return it (region 3B).

A calibration error of the cracking currents (row fields ``INV_SHIFT_A`` / ``INV_SHIFT_B``,
0 in every row :func:`.layout.param_row` builds) shifts the consistent maps' cracking
currents to P away from the valve's (the limit-cycle analysis of a mismatched inversion,
:mod:`windrower_verify.analysis.limit_cycles`); a zero shift is bit for bit the unshifted map.

Every function takes the scalar ``uc`` and the parameter row ``p`` (see
:mod:`.layout`); the public wrappers accept arrays and a :class:`Params` tree too.
"""

from __future__ import annotations

import numpy as np

from . import layout as L
from ._jit import njit


# --------------------------------------------------------------------------- consistent

@njit
def eq6_row(uc, p):
    """Branch 1 (Eq. 6), signed: A above 0, B (negative current) below."""
    if uc > p[L.UC_MAX]:
        return p[L.I_AP_MAX]
    if uc >= 0.0:
        iap = p[L.I_AP] + p[L.INV_SHIFT_A]
        return uc / p[L.UC_MAX] * (p[L.I_AP_MAX] - iap) + iap
    if uc >= p[L.UC_MIN]:
        ibp = p[L.I_BP] + p[L.INV_SHIFT_B]
        return -(uc / p[L.UC_MIN] * (p[L.I_BP_MAX] - ibp) + ibp)
    return -p[L.I_BP_MAX]


@njit
def eq7_core(u, d2, umax, umin, ip, ipmax, ix, it, itmin):
    """Eq. 7 on one side, consistent: region 1 above d2, blocked band, region 3 below -d2."""
    if u > umax:
        return ipmax
    if u >= d2:
        return (u - d2) / (umax - d2) * (ipmax - ip) + ip
    if u > -d2:
        return ix
    if u >= umin:
        return it - (u + d2) / (umin + d2) * (it - itmin)
    return itmin


@njit
def eq7a_row(uc, p):
    """Branch 2 (r > 0): Eq. 7 with the A currents (all positive)."""
    return eq7_core(uc, p[L.DELTA2], p[L.UC_MAX], p[L.UC_MIN], p[L.I_AP] + p[L.INV_SHIFT_A], p[L.I_AP_MAX],
                    p[L.I_AX], p[L.I_AT], p[L.I_AT_MIN])


@njit
def eq7b_row(uc, p):
    """Branch 3 (r < 0): Eq. 7 with the B currents, mirrored (all negative)."""
    return -eq7_core(-uc, p[L.DELTA2], -p[L.UC_MIN], -p[L.UC_MAX], p[L.I_BP] + p[L.INV_SHIFT_B], p[L.I_BP_MAX],
                     p[L.I_BX], p[L.I_BT], p[L.I_BT_MIN])


@njit
def eq8_row(uc, p):
    """Branch 4 (r = 0), signed: A above d3, zero current in |uc| < d3, B below -d3."""
    d3 = p[L.DELTA3]
    if uc > p[L.UC_MAX]:
        return p[L.I_AP_MAX]
    if uc >= d3:
        iap = p[L.I_AP] + p[L.INV_SHIFT_A]
        return (uc - d3) / (p[L.UC_MAX] - d3) * (p[L.I_AP_MAX] - iap) + iap
    if uc > -d3:
        return 0.0
    if uc >= p[L.UC_MIN]:
        ibp = p[L.I_BP] + p[L.INV_SHIFT_B]
        return -ibp - (uc + d3) / (p[L.UC_MIN] + d3) * (p[L.I_BP_MAX] - ibp)
    return -p[L.I_BP_MAX]


@njit
def inversion_row(branch, uc, p):
    """DZinv(n) of Fig. 8: the inversion of the selected branch."""
    if branch == 1:
        return eq6_row(uc, p)
    if branch == 2:
        return eq7a_row(uc, p)
    if branch == 3:
        return eq7b_row(uc, p)
    return eq8_row(uc, p)


# --------------------------------------------------------------------------- as printed

def printed_eq6_row(uc, p):
    if uc > p[L.UC_MAX]:
        return p[L.I_AP_MAX]
    if uc >= 0.0:
        return uc / p[L.UC_MAX] * (p[L.I_AP_MAX] - p[L.I_AP]) + p[L.I_AP]
    if uc >= p[L.UC_MIN]:
        return uc / p[L.UC_MIN] * (p[L.I_BP_MAX] - p[L.I_BP]) + p[L.I_BP]
    return p[L.I_BP_MAX]


def printed_iax(p, side="A"):
    """Fig. 7 caption: iAx = (iAp - iAt)/2 (and iBx likewise)."""
    if side == "A":
        return 0.5 * (p[L.I_AP] - p[L.I_AT])
    return 0.5 * (p[L.I_BP] - p[L.I_BT])


def printed_eq7_row(uc, p, side="A"):
    """Eq. 7 as printed; side 'B' substitutes the B values literally (Sec. 2.4)."""
    d2 = p[L.DELTA2]
    if side == "A":
        ip, ipmax, it, itmin = p[L.I_AP], p[L.I_AP_MAX], p[L.I_AT], p[L.I_AT_MIN]
    else:
        ip, ipmax, it, itmin = p[L.I_BP], p[L.I_BP_MAX], p[L.I_BT], p[L.I_BT_MIN]
    umax, umin = p[L.UC_MAX], p[L.UC_MIN]
    if uc > umax:
        return ipmax
    if uc >= d2:
        return (uc - d2) / (umax - d2) * (ipmax - ip) + ip
    if abs(uc) < d2:
        return printed_iax(p, side)
    if uc >= umin:
        return (uc + d2) / (umin - d2) * (it - itmin) + it
    return itmin


def printed_eq8_row(uc, p):
    d3 = p[L.DELTA3]
    umax, umin = p[L.UC_MAX], p[L.UC_MIN]
    if uc > umax:
        return p[L.I_AP_MAX]
    if uc >= d3:
        return (uc - d3) / (umax - d3) * (p[L.I_AP_MAX] - p[L.I_AP]) + p[L.I_AP]
    if abs(uc) < d3:
        return 0.0
    if uc >= umin:
        return (uc + d3) / (umin - d3) * (p[L.I_BP_MAX] - p[L.I_BP]) - p[L.I_BP]
    return p[L.I_BP_MAX]


def sec31_circuit(i_ref: float) -> int:
    """Sec. 3.1 as printed: a negative reference activates solenoid A (+1), positive B (-1)."""
    if i_ref < 0:
        return 1
    if i_ref > 0:
        return -1
    return 0


# --------------------------------------------------------------------------- public API

def _row(params_or_row) -> np.ndarray:
    if isinstance(params_or_row, np.ndarray):
        return params_or_row
    return L.param_row(params_or_row)


def _apply(fn, uc, p, *extra):
    arr = np.asarray(uc, dtype=float)
    out = np.array([fn(float(u), p, *extra) for u in arr.ravel()]).reshape(arr.shape)
    return float(out) if out.ndim == 0 else out


def _side_fn(side, a_fn, b_fn):
    if side not in ("A", "B"):
        raise ValueError(f"side must be 'A' or 'B', not {side!r}")
    return a_fn if side == "A" else b_fn


def eq6(uc, params):
    """Consistent Eq. 6 (branch 1), signed current in A."""
    return _apply(eq6_row, uc, _row(params))


def eq7(uc, params, side: str = "A"):
    """Consistent Eq. 7: side 'A' = branch 2, side 'B' = branch 3 (mirrored, negative)."""
    return _apply(_side_fn(side, eq7a_row, eq7b_row), uc, _row(params))


def eq8(uc, params):
    """Consistent Eq. 8 (branch 4), signed."""
    return _apply(eq8_row, uc, _row(params))


def printed_eq6(uc, params):
    return _apply(printed_eq6_row, uc, _row(params))


def printed_eq7(uc, params, side: str = "A"):
    _side_fn(side, None, None)
    return _apply(printed_eq7_row, uc, _row(params), side)


def printed_eq8(uc, params):
    return _apply(printed_eq8_row, uc, _row(params))


def blocking_current(params, side: str = "A", printed: bool = False) -> float:
    """iAx / iBx: the printed (iAp - iAt)/2 or the consistent midpoint (iAp + iAt)/2."""
    p = _row(params)
    _side_fn(side, None, None)
    if printed:
        return float(printed_iax(p, side))
    return float(p[L.I_AX] if side == "A" else p[L.I_BX])


def breakpoints(params, eq: str) -> list[tuple[str, float]]:
    """Named uc breakpoints of an inversion (for tests and the ledger)."""
    p = _row(params)
    umax, umin, d2, d3 = p[L.UC_MAX], p[L.UC_MIN], p[L.DELTA2], p[L.DELTA3]
    if eq == "eq6":
        return [("ucmin", umin), ("zero", 0.0), ("ucmax", umax)]
    if eq == "eq7":
        return [("ucmin", umin), ("-delta2", -d2), ("delta2", d2), ("ucmax", umax)]
    if eq == "eq8":
        return [("ucmin", umin), ("-delta3", -d3), ("delta3", d3), ("ucmax", umax)]
    raise ValueError(f"eq must be 'eq6', 'eq7' or 'eq8', not {eq!r}")


# --------------------------------------------------------------------------- ledger checks
