"""The parameter row of the reference implementation: one float64 vector per run.

A C port would make this a ``struct``; here it is a flat vector with named offsets so
that a batch of parameter sets is one ``(B, N_PARAMS)`` array and the compiled step
functions read ``p[KPI]`` like a struct field.  :func:`param_row` builds the row from
the validated :class:`~windrower_verify.config.Params` tree (the only place that reads
config keys), deriving the few implementation constants (exact discretisation of the
solenoid and filter, region-1 flow gains) from the paper's keys.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg import expm

# ---- current loop (100 Hz)
KPI, ZERO_I, UMAX_I, PLANT_GAIN, DITHER_U, DITHER_F, FILTER_ON = range(0, 7)
# exact discretisation of [i, f1, f2] (solenoid + anti-aliasing filter) at the fine step
EL_PHI = 7        # 9 entries, row major
EL_GAM = 16       # 3 entries
EL_MEAS = 19      # 3 entries: measured current = EL_MEAS . x
# ---- cylinder position loop (20 Hz)
KCP1, KCP2, KCP3, KCP4 = range(22, 26)
ZC1, ZC2, ZC3, ZC4 = range(26, 30)
PC1, PC2, PC3, PC4 = range(30, 34)
DELTA1, DELTA2, DELTA3, SWITCHING, POS_RES = range(34, 39)
# ---- valve / inversion constants
UC_MAX, UC_MIN = 39, 40
I_AP, I_AT, I_AP_MAX, I_AT_MIN = range(41, 45)
I_BP, I_BT, I_BP_MAX, I_BT_MIN = range(45, 49)
I_AX, I_BX = 49, 50
SPOOL_DECAY = 51          # exp(-h / tau_spool)
G_A, G_B = 52, 53         # region-1 speed per A above the cracking current, mm/s/A
R3A, R3B = 54, 55         # region-3 return rate at full opening, 1/s
P_SUPPLY, P_SPRING, STROKE = 56, 57, 58
# ---- velocity loop
KP, TAU_I, TAU_D, TV, U_MIN, U_MAX, UI_MIN, UI_MAX, UNIT_MM, CI_ON = range(59, 69)
# ---- vehicle
KV, DRIVE_DECAY, SENSOR_DECAY, CAN_N = range(69, 73)
TERRAIN_SCALE = 73
# ---- rates and options
H, TC, N_SUB, N_CYL, N_VEL = range(74, 79)
IDEAL_CURRENT = 79        # 1: the spool follows i_ref at once (current loop and spool ideal)
UMIN_I = 80               # lower duty limit (0: a PWM driver cannot push negative current)
# the inversions' cracking currents to P less the valve's (a calibration error; 0 in every row
# param_row builds: the inversion and the valve share the currents): Eqs. 6-8 invert with
# I_AP + INV_SHIFT_A and I_BP + INV_SHIFT_B while the valve cracks at I_AP and I_BP
INV_SHIFT_A, INV_SHIFT_B = 81, 82
N_PARAMS = 83

FIELDS = {name: value for name, value in dict(globals()).items()
          if name.isupper() and isinstance(value, int) and name != "N_PARAMS"}


@lru_cache(maxsize=256)
def _expm_cached(data: bytes) -> np.ndarray:
    E = expm(np.frombuffer(data, dtype=float).reshape(4, 4))
    E.setflags(write=False)
    return E


def _expm_memo(data: bytes) -> np.ndarray:
    """``expm`` of the 4x4 matrix whose bytes are ``data``, computed once per matrix (every
    run of a configuration builds the same one; a copy, as expm's own result)."""
    return _expm_cached(data).copy()


def electrical_matrices(params, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation at step ``h`` of the solenoid (Eq. 1) and filter (Eq. 2).

    State ``x = [i, f1, f2]``: ``di/dt = a (g v - i)`` with ``a`` = current.solenoid_pole,
    ``g`` = current.plant_gain, and the filter ``(b1 s + b0)/(s^2 + a1 s + a0)`` in
    controllable form driven by ``i``.  Returns ``Phi`` (3x3), ``Gamma`` (3) and the
    measurement row (``[0, b0, b1]`` with the filter, ``[1, 0, 0]`` without).
    """
    c = params.current
    a = float(c.solenoid_pole)
    num = [float(x) for x in c.filter_num]
    den = [float(x) for x in c.filter_den]
    num = [0.0] * (3 - len(num)) + num   # pad to b2 s^2 + b1 s + b0
    if len(den) != 3:
        raise ValueError("the simulation needs a second-order anti-aliasing filter (current.filter_den of length 3)")
    d2, d1, d0 = den
    b2, b1, b0 = (x / d2 for x in num)
    a1, a0 = d1 / d2, d0 / d2
    A = np.array([[-a, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, -a0, -a1]])
    B = np.array([a * float(c.plant_gain), 0.0, 0.0])
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = A, B
    E = _expm_memo((M * h).tobytes())
    # y = b0 f1 + b1 f2 + b2 f2' ; b2 = 0 for Eq. 2 (strictly proper)
    if b2 != 0.0:
        raise ValueError("the simulation needs a strictly proper anti-aliasing filter")
    with_filter = bool(params.sim.current.measurement_filter)
    meas = np.array([0.0, b0, b1]) if with_filter else np.array([1.0, 0.0, 0.0])
    return E[:3, :3], E[:3, 3], meas


def param_row(params) -> np.ndarray:
    """The implementation's parameter vector for one configuration."""
    p = np.zeros(N_PARAMS)
    c, cyl, v, s = params.current, params.cylinder, params.velocity, params.sim
    val, plant = cyl.valve, cyl.plant
    h = float(s.fine_step)
    tc = float(c.sample_time)
    p[KPI], p[ZERO_I], p[UMAX_I], p[PLANT_GAIN] = c.kpi, c.zero, s.current.u_max, c.plant_gain
    p[DITHER_U] = s.current.dither_amplitude / c.plant_gain
    p[DITHER_F] = s.current.dither_frequency
    p[FILTER_ON] = 1.0 if s.current.measurement_filter else 0.0
    phi, gam, meas = electrical_matrices(params, h)
    p[EL_PHI:EL_PHI + 9] = phi.ravel()
    p[EL_GAM:EL_GAM + 3] = gam
    p[EL_MEAS:EL_MEAS + 3] = meas
    for n, (k, z, q) in enumerate(((KCP1, ZC1, PC1), (KCP2, ZC2, PC2), (KCP3, ZC3, PC3), (KCP4, ZC4, PC4)), start=1):
        b = cyl[f"branch{n}"]
        p[k], p[z], p[q] = b.kcp, b.zero, b.pole
    p[DELTA1], p[DELTA2], p[DELTA3] = cyl.delta1, cyl.delta2, cyl.delta3
    p[SWITCHING] = 1.0 if s.switching else 0.0
    p[POS_RES] = s.cylinder.position_resolution
    p[UC_MAX], p[UC_MIN] = val.uc_max, val.uc_min
    p[I_AP], p[I_AT], p[I_AP_MAX], p[I_AT_MIN] = val.i_ap, val.i_at, val.i_ap_max, val.i_at_min
    p[I_BP], p[I_BT], p[I_BP_MAX], p[I_BT_MIN] = val.i_bp, val.i_bt, val.i_bp_max, val.i_bt_min
    # Fig. 7 caption prints iAx = (iAp - iAt)/2, outside [iAt, iAp]; the midpoint is used.
    p[I_AX], p[I_BX] = 0.5 * (val.i_ap + val.i_at), 0.5 * (val.i_bp + val.i_bt)
    tau_sp = float(s.valve.spool_time_constant)
    p[SPOOL_DECAY] = np.exp(-h / tau_sp) if tau_sp > 0 else 0.0
    # Region 1 (Eq. 9): dy/dt = ka1 uc with the Eq. 6 inversion i - iAp = uc/ucmax (iApmax - iAp)
    # gives a speed per ampere above the crack of ka1 ucmax / (iApmax - iAp) at zero load.
    p[G_A] = plant.ka1 * val.uc_max / (val.i_ap_max - val.i_ap)
    p[G_B] = plant.kb1 * (-val.uc_min) / (val.i_bp_max - val.i_bp)
    # Region 3 (Eq. 11): dy/dt = -ka3 |uc| y, full opening at uc = ucmin; the rod side
    # (y < 0, oil leaves the smaller annulus) moves faster by the area ratio.
    p[R3A] = plant.ka3 * (-val.uc_min)
    p[R3B] = plant.ka3 * (-val.uc_min) * plant.area_ratio
    p[P_SUPPLY], p[P_SPRING], p[STROKE] = s.valve.supply_pressure, s.valve.spring_pressure, plant.stroke
    p[KP], p[TAU_I], p[TAU_D], p[TV] = v.kp, v.tau_i, v.tau_d, v.sample_time
    p[U_MIN], p[U_MAX], p[UI_MIN], p[UI_MAX] = v.u_min, v.u_max, v.ui_min, v.ui_max
    p[UNIT_MM] = v.input_unit_mm
    p[CI_ON] = 1.0
    veh = s.vehicle
    p[KV] = veh.speed_per_mm
    p[DRIVE_DECAY] = np.exp(-h / veh.drive_time_constant)
    p[SENSOR_DECAY] = np.exp(-h / veh.sensor_time_constant) if veh.sensor_time_constant > 0 else 0.0
    p[CAN_N] = round(veh.can_delay / v.sample_time)
    p[TERRAIN_SCALE] = 0.0
    p[H], p[TC] = h, tc
    p[N_SUB] = round(tc / h)
    p[N_CYL] = round(cyl.sample_time / tc)
    p[N_VEL] = round(v.sample_time / tc)
    p[IDEAL_CURRENT] = 0.0
    p[UMIN_I] = 0.0
    return p


def param_rows(params_seq) -> np.ndarray:
    """Stack rows for a batch; every member must share the rates (one time grid)."""
    rows = np.stack([param_row(p) for p in params_seq])
    for idx in (H, N_SUB, N_CYL, N_VEL):
        if not np.all(rows[:, idx] == rows[0, idx]):
            raise ValueError("a batch must share sim.fine_step and the three sample times")
    return rows
