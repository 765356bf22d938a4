"""The cascade's batch kernel with the run axis innermost (one SIMD lane per run).

:func:`windrower_verify.sim.cascade._run_one` steps one run at a time: every fine step
walks the whole plant of one run, so nothing vectorises and every branch (valve region,
duty limits, dither half-period, idle circuit) is a mispredictable jump.  Here a group of
runs is stepped together: per fine step one loop over the runs for each stage, with the
state of all runs in ``(B,)`` arrays and the parameters in a transposed ``(N_PARAMS, B)``
block, every branch written as a select, so that LLVM vectorises the stages (AVX2 /
AVX-512: 4 or 8 runs per instruction).  The one operation that does not vectorise
without Intel's SVML, ``exp`` of the region-3 return, runs in a separate scalar loop over
the runs whose spool is in region 3.

Same arithmetic, same order: every expression is the one of the per-run blocks
(:mod:`.current_pi`, :mod:`.valve`, :mod:`.cylinder`, :mod:`.vehicle`), evaluated in IEEE
double precision without fast-math (no reassociation, no fused multiply-add contraction),
and ``sqrt``, ``floor`` and division are correctly rounded in vector and scalar form
alike, so each run's trajectory is the per-run kernel's **bit for bit**, whatever its
position in the batch and whatever else is in the batch (``tests/test_sim_lanes.py``
checks every scenario and a Monte-Carlo batch for exact equality).  The controllers (100 Hz
current PI, 20 Hz cylinder and velocity modules) run once per base period per run and
call the per-run step functions themselves.

Without numba (:mod:`._jit`) this module runs as plain Python and is much slower than the
per-run kernel; :func:`windrower_verify.sim.cascade.run_rows` then uses the per-run kernel.
"""

from __future__ import annotations

import math

import numpy as np

from . import current_pi, cylinder, switching, valve, vehicle, velocity_pid
from . import layout as L
from ._jit import njit, njit_simd

CAN_BUF = 17        # = cascade.CAN_BUF
N_COLUMNS = 17      # = len(cascade.COLUMNS)
#: Lanes of one group: a compile-time constant, so that the rows of the state block are a
#: known distance apart and the stage loops need no run-time alias checks to vectorise.
W = 32
# rows of the fine-step state block S[row * W + lane]
XA0, XA1, XA2, XB0, XB1, XB2, SPOOL, Y, V, VF, DIST, RATE, UA, UB, ON_A, ON_B, IREF, DLOAD = range(18)
N_S = 18


@njit
def run_lanes(P, mode, ref, n_steps, table, table_ds, out, decimate, init, logcol):
    """Step the runs of ``P`` (``(B, N_PARAMS)``, B <= :data:`W`) through the same time grid.

    The group is padded to :data:`W` lanes with copies of the last run (whose results are
    dropped).  ``out[b, logcol[c], r]`` receives column ``c`` of :data:`cascade.COLUMNS` at
    sample ``r`` when ``logcol[c] >= 0`` (columns with ``logcol[c] < 0`` are not logged).
    """
    B = P.shape[0]
    Pp = np.empty((W, P.shape[1]))
    for b in range(W):
        Pp[b] = P[min(b, B - 1)]
    Q = np.ascontiguousarray(Pp.T).ravel()   # Q[field * W + b]: a field of all lanes is contiguous
    S = np.zeros(N_S * W)                    # S[row * W + b]: the plant state and the held inputs
    n_sub = int(P[0, L.N_SUB])
    n_cyl = int(P[0, L.N_CYL])
    n_vel = int(P[0, L.N_VEL])
    h = P[0, L.H]
    tc = P[0, L.TC]
    s_cur = np.zeros((W, current_pi.N_STATE))
    s_cyl = np.zeros((W, switching.N_STATE))
    s_vel = np.zeros((W, velocity_pid.N_STATE))
    can = np.zeros((W, CAN_BUF))
    y_ref = np.empty(W)
    u_vel = np.empty(W)
    branch = np.zeros(W)
    uc = np.zeros(W)
    can_head = 0
    n_log = 0
    logc = np.empty(N_COLUMNS, dtype=np.int64)     # logc[j]: the column logged in out[:, j]
    for c in range(N_COLUMNS):
        if logcol[c] >= 0:
            logc[logcol[c]] = c
            n_log += 1
    for b in range(W):
        i0 = init[min(b, B - 1)]
        S[Y * W + b] = i0[0]
        S[V * W + b] = i0[1]
        S[VF * W + b] = i0[1]
        y_ref[b] = i0[0]
        u_vel[b] = i0[0] / Pp[b, L.UNIT_MM]
        for j in range(CAN_BUF):
            can[b, j] = u_vel[b]
    for k in range(n_steps):
        t = k * tc
        # ---- controllers and logging (per run, the per-run step functions)
        new_vel = mode == 2 and k % n_vel == 0
        if new_vel:
            can_head = (can_head + 1) % CAN_BUF
        log = k % decimate == 0
        r = k // decimate
        for b in range(W):
            p = Pp[b]
            meas_a = p[L.EL_MEAS] * S[XA0 * W + b] + p[L.EL_MEAS + 1] * S[XA1 * W + b] + p[L.EL_MEAS + 2] * S[XA2 * W + b]
            meas_b = p[L.EL_MEAS] * S[XB0 * W + b] + p[L.EL_MEAS + 1] * S[XB1 * W + b] + p[L.EL_MEAS + 2] * S[XB2 * W + b]
            y_meas = cylinder.measure_position(S[Y * W + b], p)
            v_meas = S[VF * W + b]
            v_ref = 0.0
            if mode == 2:
                v_ref = ref[k]
                if new_vel:
                    u_vel[b] = velocity_pid.velocity_pid_step(s_vel[b], p, v_ref, v_meas)
                    can[b, can_head] = u_vel[b]
                    y_ref[b] = can[b, (can_head - int(p[L.CAN_N])) % CAN_BUF] * p[L.UNIT_MM]
            elif mode == 1:
                y_ref[b] = ref[k]
            if mode >= 1:
                if k % n_cyl == 0:
                    ir, br, u = switching.cylinder_controller_step(s_cyl[b], p, y_ref[b], y_meas)
                    S[IREF * W + b] = ir
                    branch[b] = br
                    uc[b] = u
            else:
                S[IREF * W + b] = ref[k]
            if p[L.IDEAL_CURRENT] == 0.0:
                ua, ub = current_pi.current_pi_step(s_cur[b], p, S[IREF * W + b], meas_a, meas_b)
                S[UA * W + b] = ua
                S[UB * W + b] = ub
            circuit = s_cur[b, current_pi.S_CIRCUIT]
            S[ON_A * W + b] = 1.0 if circuit > 0.0 else 0.0
            S[ON_B * W + b] = 1.0 if circuit < 0.0 else 0.0
            if log and b < B:
                for c in range(n_log):
                    col = logc[c]
                    if col == 0:
                        x = t
                    elif col == 1:
                        x = S[IREF * W + b]
                    elif col == 2:
                        x = meas_a - meas_b
                    elif col == 3:
                        x = S[XA0 * W + b] - S[XB0 * W + b]
                    elif col == 4:
                        x = S[SPOOL * W + b]
                    elif col == 5:
                        x = y_ref[b]
                    elif col == 6:
                        x = S[Y * W + b]
                    elif col == 7:
                        x = y_meas
                    elif col == 8:
                        x = branch[b]
                    elif col == 9:
                        x = uc[b]
                    elif col == 10:
                        x = v_ref
                    elif col == 11:
                        x = v_meas
                    elif col == 12:
                        x = S[V * W + b]
                    elif col == 13:
                        x = u_vel[b]
                    elif col == 14:
                        x = S[DIST * W + b]
                    elif col == 15:
                        x = p[L.TERRAIN_SCALE] * vehicle.terrain_load(table, table_ds, S[DIST * W + b])
                    else:
                        x = float(valve.region_of(S[SPOOL * W + b], p))
                    out[b, c, r] = x
        # ---- the fine steps, one vectorised pass per stage
        for j in range(n_sub):
            ts = t + j * h
            _electrical_spool(S, Q, ts)
            _cylinder_linear(S, Q, h)
            # scalar per lane: exp of the region-3 return where needed, the terrain load
            for b in range(W):
                rate = S[RATE * W + b]
                if rate > 0.0:
                    S[Y * W + b] = S[Y * W + b] * math.exp(-rate * h)
                sc = Q[L.TERRAIN_SCALE * W + b]
                # a zero scale gives d = +-0 exactly (the table is finite): skip the look-up
                S[DLOAD * W + b] = sc * vehicle.terrain_load(table, table_ds, S[DIST * W + b]) if sc != 0.0 else 0.0
            _vehicle(S, Q, h)


@njit_simd
def _electrical_spool(S, Q, ts):
    """PWM + dither -> both solenoid circuits (exact) -> spool lag; IDEAL_CURRENT runs take i_ref."""
    for b in range(W):
        # current_pi.dither / pwm_output
        amp = Q[(L.DITHER_U) * W + b]
        ph = ts * Q[(L.DITHER_F) * W + b] - math.floor(ts * Q[(L.DITHER_F) * W + b])
        dth = amp if ph < 0.5 else -amp
        dth = 0.0 if amp == 0.0 else dth
        umin = Q[(L.UMIN_I) * W + b]
        umax = Q[(L.UMAX_I) * W + b]
        va = S[UA * W + b] + dth
        va = umin if va < umin else (umax if va > umax else va)
        va = va if S[ON_A * W + b] != 0.0 else 0.0
        vb = S[UB * W + b] + dth
        vb = umin if vb < umin else (umax if vb > umax else vb)
        vb = vb if S[ON_B * W + b] != 0.0 else 0.0
        # current_pi.electrical_step, circuit A then B
        p0, p1, p2 = Q[(L.EL_PHI + 0) * W + b], Q[(L.EL_PHI + 1) * W + b], Q[(L.EL_PHI + 2) * W + b]
        p3, p4, p5 = Q[(L.EL_PHI + 3) * W + b], Q[(L.EL_PHI + 4) * W + b], Q[(L.EL_PHI + 5) * W + b]
        p6, p7, p8 = Q[(L.EL_PHI + 6) * W + b], Q[(L.EL_PHI + 7) * W + b], Q[(L.EL_PHI + 8) * W + b]
        g0, g1, g2 = Q[(L.EL_GAM + 0) * W + b], Q[(L.EL_GAM + 1) * W + b], Q[(L.EL_GAM + 2) * W + b]
        i0, f10, f20 = S[XA0 * W + b], S[XA1 * W + b], S[XA2 * W + b]
        n0 = p0 * i0 + p1 * f10 + p2 * f20 + g0 * va
        n1 = p3 * i0 + p4 * f10 + p5 * f20 + g1 * va
        n2 = p6 * i0 + p7 * f10 + p8 * f20 + g2 * va
        flush = va == 0.0 and abs(n0) < 1e-30 and abs(n1) < 1e-30 and abs(n2) < 1e-30
        n0 = 0.0 if flush else n0
        S[XA0 * W + b] = n0
        S[XA1 * W + b] = 0.0 if flush else n1
        S[XA2 * W + b] = 0.0 if flush else n2
        i0, f10, f20 = S[XB0 * W + b], S[XB1 * W + b], S[XB2 * W + b]
        m0 = p0 * i0 + p1 * f10 + p2 * f20 + g0 * vb
        m1 = p3 * i0 + p4 * f10 + p5 * f20 + g1 * vb
        m2 = p6 * i0 + p7 * f10 + p8 * f20 + g2 * vb
        flush = vb == 0.0 and abs(m0) < 1e-30 and abs(m1) < 1e-30 and abs(m2) < 1e-30
        m0 = 0.0 if flush else m0
        S[XB0 * W + b] = m0
        S[XB1 * W + b] = 0.0 if flush else m1
        S[XB2 * W + b] = 0.0 if flush else m2
        # valve.spool_step
        i_net = n0 - m0
        s_new = i_net + (S[SPOOL * W + b] - i_net) * Q[(L.SPOOL_DECAY) * W + b]
        S[SPOOL * W + b] = S[IREF * W + b] if Q[(L.IDEAL_CURRENT) * W + b] != 0.0 else s_new


@njit_simd
def _cylinder_linear(S, Q, h):
    """valve.region3_rate into S[RATE]; where it is 0, cylinder_step's region-1 / 2 update of y."""
    for b in range(W):
        s = S[SPOOL * W + b]
        yb = S[Y * W + b]
        iat, ibt = Q[(L.I_AT) * W + b], Q[(L.I_BT) * W + b]
        r = Q[(L.R3A) * W + b] if yb > 0.0 else Q[(L.R3B) * W + b]
        in_a = s >= 0.0 and s < iat
        in_b = s > -ibt and s < 0.0
        # one division for whichever side applies (the other side's value is never used)
        num = r * (iat - s) if in_a else r * (ibt + s)
        den = iat - Q[(L.I_AT_MIN) * W + b] if in_a else ibt - Q[(L.I_BT_MIN) * W + b]
        rt = num / den if (in_a or in_b) else 0.0
        S[RATE * W + b] = rt
        # valve.region1_speed: load / ps is the same quotient on both sides, one sqrt for the side used
        iap, ibp = Q[(L.I_AP) * W + b], Q[(L.I_BP) * W + b]
        load = Q[(L.P_SPRING) * W + b] * yb / Q[(L.STROKE) * W + b]
        q = load / Q[(L.P_SUPPLY) * W + b]
        side_a = s >= iap
        drop = 1.0 - q if side_a else 1.0 + q
        root = math.sqrt(0.0 if 0.0 > drop else drop)
        spd_a = Q[(L.G_A) * W + b] * (s - iap) * root
        spd_b = -Q[(L.G_B) * W + b] * (-s - ibp) * root
        spd = spd_a if side_a else (spd_b if s <= -ibp else 0.0)
        y_lin = yb + spd * h
        S[Y * W + b] = yb if rt > 0.0 else y_lin


@njit_simd
def _vehicle(S, Q, h):
    """Stroke limits, drivetrain (terrain load d in S[DLOAD]), speed sensor, travelled distance."""
    for b in range(W):
        yb = S[Y * W + b]
        st = Q[L.STROKE * W + b]
        yb = st if yb > st else (-st if yb < -st else yb)
        S[Y * W + b] = yb
        d = S[DLOAD * W + b]
        target = Q[L.KV * W + b] * yb * (1.0 - d)
        vb = target + (S[V * W + b] - target) * Q[L.DRIVE_DECAY * W + b]
        S[V * W + b] = vb
        S[VF * W + b] = vb + (S[VF * W + b] - vb) * Q[L.SENSOR_DECAY * W + b]
        S[DIST * W + b] = S[DIST * W + b] + vb / 3.6 * h
