"""The spring-centred cylinder: areas each way, stroke limits, position sensor.

The valve (:mod:`.valve`) gives the speed; the areas enter there (region-1 flow gains
are derived per side from cylinder.plant.ka1 / kb1, whose ratio is the area ratio, and
the rod side returns faster in region 3 by cylinder.plant.area_ratio).  Region 1 is
integrated with the fixed fine step (the speed depends on y only through the spring's
load pressure, a few per cent); region 3 is linear in y and integrated exactly.
"""

from __future__ import annotations

import math

from . import layout as L
from . import valve
from ._jit import njit


@njit
def cylinder_step(y, spool, p):
    """Advance the cylinder position (mm) by one fine step with the spool held."""
    h = p[L.H]
    rate = valve.region3_rate(spool, y, p)
    if rate > 0.0:
        y = y * math.exp(-rate * h)
    else:
        y = y + valve.region1_speed(spool, y, p) * h
    stroke = p[L.STROKE]
    if y > stroke:
        y = stroke
    elif y < -stroke:
        y = -stroke
    return y


@njit
def measure_position(y, p):
    """Rotary potentiometer + ADC: quantised to sim.cylinder.position_resolution."""
    q = p[L.POS_RES]
    if q <= 0.0:
        return y
    return q * math.floor(y / q + 0.5)
