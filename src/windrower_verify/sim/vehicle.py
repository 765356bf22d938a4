"""Drivetrain from cylinder position to ground speed, speed sensor, terrain of Fig. 17.

Hydrostatic ground drive (Sec. 2.1): the pump displacement, hence the commanded wheel
speed, is proportional to the cylinder position (``sim.vehicle.speed_per_mm``).  The
load of the terrain costs speed (leakage grows with loop pressure, the engine droops):
the steady speed is ``kv y (1 - d)`` with ``d`` the terrain disturbance (a fraction of
the speed), and the speed follows it with the time constant of the hydrostatic loop and
the vehicle's inertia::

    drive_time_constant dv/dt = kv y (1 - d) - v          v in km/h, y in mm
    sensor_time_constant dvf/dt = v - vf                  the filtered velocity (Sec. 2.6)

both discretised exactly at the fine step.  The velocity module samples ``vf``; its
output reaches the cylinder module ``sim.vehicle.can_delay`` later (CAN bus).

Terrain (Fig. 17, not to scale): segments of asphalt, gravel and grass, a gully, a hill
and asphalt at the top (``sim.terrain.segment_*``), then back down the same way.  The
load per unit weight along the travelled distance is grade + rolling resistance + bumps;
grade changes are rounded over ``sim.terrain.transition_length``, and the load is averaged
over the front and rear axle (``sim.vehicle.wheelbase``), and
``d = scale * load``.  ``scale`` is the one calibrated quantity (VEL-FIELD).
"""

from __future__ import annotations

import math

import numpy as np

from . import layout as L
from ._jit import njit

TABLE_DS = 0.05     # m, resolution of the precomputed terrain table


@njit
def drivetrain_step(v, y, d, p):
    a = p[L.DRIVE_DECAY]
    target = p[L.KV] * y * (1.0 - d)
    return target + (v - target) * a


@njit
def sensor_step(vf, v, p):
    a = p[L.SENSOR_DECAY]
    return v + (vf - v) * a


@njit
def terrain_load(table, ds, dist):
    """Linear interpolation of the terrain table at the travelled distance (m)."""
    x = dist / ds
    if x <= 0.0:
        return table[0]
    n = table.shape[0]
    k = int(math.floor(x))
    if k >= n - 1:
        return table[n - 1]
    f = x - k
    return table[k] * (1.0 - f) + table[k + 1] * f


def path_length(params) -> float:
    return float(sum(params.sim.terrain.segment_length))


def _profile(params):
    """Segment ends (m), elevation at the ends (m), resistance and roughness per segment."""
    t = params.sim.terrain
    lengths = np.asarray(t.segment_length, dtype=float)
    ends = np.concatenate([[0.0], np.cumsum(lengths)])
    elev = np.concatenate([[0.0], np.cumsum(lengths * np.asarray(t.segment_grade, dtype=float))])
    return ends, elev, np.asarray(t.segment_resistance, float), np.asarray(t.segment_roughness, float)


def _along(x, ends, values):
    idx = np.clip(np.searchsorted(ends, x, side="right") - 1, 0, len(values) - 1)
    return values[idx]


def terrain_table(params, distance: float | None = None) -> tuple[np.ndarray, float]:
    """The load per unit weight along the travelled route (out, then back), sampled at TABLE_DS.

    Returns ``(table, TABLE_DS)``; ``table[k]`` is the load at travelled distance
    ``k * TABLE_DS``.  Before the start and after the return the road is level asphalt
    (the first segment's resistance, no bumps).
    """
    ends, _, res, rough = _profile(params)
    Lp = ends[-1]
    # grade changes are rounded over sim.terrain.transition_length (a box average of the
    # segment grades along the path); the elevation is its integral
    xg = np.arange(0.0, Lp + TABLE_DS, TABLE_DS)
    g_raw = _along(xg, ends, np.asarray(params.sim.terrain.segment_grade, float))
    w = max(int(round(float(params.sim.terrain.transition_length) / TABLE_DS)), 1)
    padded = np.concatenate([np.zeros(w), g_raw, np.zeros(w)])
    g_smooth = np.convolve(padded, np.ones(w) / w, mode="same")[w:w + len(xg)]
    elev_grid = np.concatenate([[0.0], np.cumsum(0.5 * (g_smooth[1:] + g_smooth[:-1]) * TABLE_DS)])
    if distance is None:
        distance = 2.0 * Lp + 20.0
    s = np.arange(0.0, distance + TABLE_DS, TABLE_DS)
    wb = float(params.sim.vehicle.wheelbase)

    def position(route):   # travelled distance -> position on the path (m)
        return np.where(route <= Lp, route, 2.0 * Lp - route)

    def height(route):
        x = np.clip(position(route), 0.0, Lp)
        return np.interp(x, xg, elev_grid)

    def surface(route, values, outside):
        x = position(route)
        inside = (x >= 0.0) & (x <= Lp) & (route >= 0.0) & (route <= 2.0 * Lp)
        return np.where(inside, _along(np.clip(x, 0.0, Lp), ends, values), outside)

    front, rear = s, s - wb
    grade = (height(front) - height(rear)) / wb
    resistance = 0.5 * (surface(front, res, res[0]) + surface(rear, res, res[0]))
    rough_amp = 0.5 * (surface(front, rough, 0.0) + surface(rear, rough, 0.0))
    waves = np.zeros_like(s)
    for j, lam in enumerate(params.sim.terrain.roughness_wavelengths):
        waves += np.sin(2.0 * np.pi * position(s) / lam + 1.3 * j) / len(params.sim.terrain.roughness_wavelengths)
    return grade + resistance + rough_amp * waves * np.sqrt(3.0), TABLE_DS


def level_load(params) -> float:
    """The load on smooth level ground (the first segment, asphalt)."""
    return float(params.sim.terrain.segment_resistance[0])


def hold_position(params, scale: float, speed: float) -> float:
    """Cylinder position (mm) that gives ``speed`` on smooth level ground (uncontrolled run)."""
    d = scale * level_load(params)
    return speed / (params.sim.vehicle.speed_per_mm * (1.0 - d))
