"""The proportional directional valve of Fig. 7: spool lag and flow versus current.

The spool follows the net solenoid force, i.e. the signed net current ``i = iA - iB``
(:mod:`.deadzone` convention: A positive), through a first-order lag
(``sim.valve.spool_time_constant``, exact per fine step).  The spool position ``s``
(expressed in A of steady current) selects the region of Fig. 7::

    s >= iAp          1A  A to P: the cylinder extends, speed gA (s - iAp) sqrt(1 - pL/pS)
    iAt <= s < iAp    2A  ports blocked: dy/dt = 0
    0 <= s < iAt      3A  A cracked to T: the centring spring returns the cylinder,
                          dy/dt = -R3 o y, opening o = (iAt - s)/(iAt - iAtmin)
    -iBt < s < 0      3B  the same with the B currents
    -iBp < s <= -iBt  2B  blocked
    s <= -iBp         1B  B to P: the cylinder retracts, speed -gB (|s| - iBp) sqrt(1 - pL/pS)

``pS`` is the supply pressure, ``pL`` the load pressure of the centring spring
(``sim.valve.spring_pressure`` at full stroke, opposing motion away from neutral and
aiding motion toward it), so region-1 flow is proportional to the current above the
cracking current and to the square root of the pressure drop (Sec. 2.3: "proportional to
the current and the supply pressure").  At y = 0 the speed per ampere is exactly the
region-1 gain of the analysis (Eq. 9 with cylinder.plant.ka1 / kb1 and the Eq. 6
inversion); the return in region 3 is Eq. 11's bilinear law with cylinder.plant.ka3.
"""

from __future__ import annotations

import math

from . import layout as L
from ._jit import njit

REGION_1A, REGION_2A, REGION_3A, REGION_3B, REGION_2B, REGION_1B = 1, 2, 3, -3, -2, -1
REGION_NAMES = {1: "1A", 2: "2A", 3: "3A", -3: "3B", -2: "2B", -1: "1B"}


@njit
def region_of(s, p):
    if s >= p[L.I_AP]:
        return 1
    if s >= p[L.I_AT]:
        return 2
    if s >= 0.0:
        return 3
    if s > -p[L.I_BT]:
        return -3
    if s > -p[L.I_BP]:
        return -2
    return -1


@njit
def spool_step(spool, i_net, p):
    """First-order spool lag over one fine step (exact for i_net held)."""
    a = p[L.SPOOL_DECAY]
    return i_net + (spool - i_net) * a


@njit
def load_pressure(y, p):
    """Spring pressure (bar) against extension; negative when the spring helps."""
    return p[L.P_SPRING] * y / p[L.STROKE]


@njit
def region1_speed(s, y, p):
    """dy/dt (mm/s) in regions 1A (s >= iAp) and 1B (s <= -iBp); 0 elsewhere."""
    ps = p[L.P_SUPPLY]
    if s >= p[L.I_AP]:
        drop = 1.0 - load_pressure(y, p) / ps
        return p[L.G_A] * (s - p[L.I_AP]) * math.sqrt(max(drop, 0.0))
    if s <= -p[L.I_BP]:
        drop = 1.0 + load_pressure(y, p) / ps
        return -p[L.G_B] * (-s - p[L.I_BP]) * math.sqrt(max(drop, 0.0))
    return 0.0


@njit
def region3_rate(s, y, p):
    """Return rate R3 o (1/s) toward neutral in regions 3A / 3B; 0 elsewhere."""
    r = p[L.R3A] if y > 0.0 else p[L.R3B]
    if 0.0 <= s < p[L.I_AT]:
        return r * (p[L.I_AT] - s) / (p[L.I_AT] - p[L.I_AT_MIN])
    if -p[L.I_BT] < s < 0.0:
        return r * (p[L.I_BT] + s) / (p[L.I_BT] - p[L.I_BT_MIN])
    return 0.0
