"""The cascade's batch kernel with the run axis innermost (one SIMD lane per run).

:func:`windrower_verify.sim.cascade._run_one` steps one run at a time: every fine step
walks the whole plant of one run, so nothing vectorises and every branch (valve region,
duty limits, dither half-period, idle circuit) is a mispredictable jump.  Here a group of
:data:`W` runs (padded with copies of the last run) is stepped together: per fine step one
loop over the runs for each stage, with the state in a flat block ``S[row * W + lane]`` and
the parameters in ``Q[field * W + lane]`` (``W`` a compile-time constant, so the rows are a
known distance apart and no run-time alias checks are needed), every branch written as a
select and every load unconditional, so that LLVM vectorises the stages (4 runs per AVX2
instruction).  Divisions follow numpy's error model (``inf``, not an exception, for a
division by zero, which the validated configuration domain excludes).  The one operation that does not vectorise
without Intel's SVML, ``exp`` of the region-3 return, runs in a separate scalar loop over
the runs whose spool is in region 3.

Same arithmetic, same order: every expression is the one of the per-run blocks
(:mod:`.current_pi`, :mod:`.valve`, :mod:`.cylinder`, :mod:`.vehicle`), evaluated in IEEE
double precision without fast-math (no reassociation, no fused multiply-add contraction),
and ``sqrt``, ``floor`` and division are correctly rounded in vector and scalar form
alike, so each run's trajectory is the per-run kernel's **bit for bit**, whatever its
position in the batch and whatever else is in the batch (``tests/test_sim_lanes.py``
checks every scenario and a Monte-Carlo batch for exact equality).  The measured currents
and the 100 Hz current PI are vectorised passes as well (:mod:`.current_pi`'s arithmetic as
selects); the 20 Hz cylinder and velocity modules, the position sensor and the logging run
once per base period per run and call the per-run step functions themselves.

Work skipped where it provably changes nothing: a solenoid circuit that no lane drives and
whose state is exactly 0 in every lane (a fine step maps 0 to 0), the cylinder stage when
every lane's spool is in a blocked region (rate 0, ``y + 0``), the terrain look-up when
every terrain scale is 0 (``1 - 0 * load = 1`` for the finite table).

Without numba (:mod:`._jit`) this module runs as plain Python and is much slower than the
per-run kernel; :func:`windrower_verify.sim.cascade.run_rows` then uses the per-run kernel.
"""

from __future__ import annotations

import math

import numpy as np

from . import cylinder, switching, valve, vehicle, velocity_pid
from . import layout as L
from ._jit import njit, njit_simd, njit_simd_inline

CAN_BUF = 17        # = cascade.CAN_BUF
N_COLUMNS = 17      # = len(cascade.COLUMNS)
#: Lanes of one group: a compile-time constant, so that the rows of the state block are a
#: known distance apart and the stage loops need no run-time alias checks to vectorise.
W = 32
# rows of the fine-step state block S[row * W + lane]
XA0, XA1, XA2, XB0, XB1, XB2, SPOOL, Y, V, VF, DIST, RATE, UA, UB, ON_A, ON_B, IREF = range(17)
# terrain look-up of the fine step: x = dist/ds, its fraction, inside flag, the two table indices,
# the load (vehicle.terrain_load) and a spare row
TX, TF, TIN, TK0, TK1, LOAD, T1 = range(17, 24)
# measured currents (Gf outputs) and the current PI state (current_pi.S_U, S_E, S_CIRCUIT)
MA, MB, CU, CE, CC = range(24, 29)
# each lane's terrain load before the start and after the end of its table
TFIRST, TFINAL = 29, 30
N_S = 31


@njit
def run_lanes(P, mode, ref, n_steps, table, table_ds, out, decimate, init, logcol, nv, ny, a):
    """Step the runs of ``P`` (``(B, N_PARAMS)``, B <= :data:`W`) through the same time grid.

    The group is padded to :data:`W` lanes with copies of the last run (whose results are
    dropped).  ``out[b, logcol[c], r]`` receives column ``c`` of :data:`cascade.COLUMNS` at
    sample ``r`` when ``logcol[c] >= 0`` (columns with ``logcol[c] < 0`` are not logged).
    ``ref``, ``table``, ``nv`` (speed noise) and ``ny`` (position noise) are the whole
    batch's, 2-D: one row shared by every run, or one row per run of the batch (the group's
    runs are rows ``a`` to ``a + B - 1``); ``nv``, ``ny`` with rows of length 0: no noise.
    """
    B = P.shape[0]
    # the row of each lane in the per-run inputs (one shared row: row 0)
    rr = np.empty(W, dtype=np.int64)
    tr = np.empty(W, dtype=np.int64)
    vr = np.empty(W, dtype=np.int64)
    yr = np.empty(W, dtype=np.int64)
    last = table.shape[1] - 1
    tflat = table.ravel()       # row tr[b] of the table starts at toff[b]
    toff = np.empty(W, dtype=np.int64)
    for b in range(W):
        lb = a + min(b, B - 1)
        rr[b] = lb if ref.shape[0] > 1 else 0
        tr[b] = lb if table.shape[0] > 1 else 0
        vr[b] = lb if nv.shape[0] > 1 else 0
        yr[b] = lb if ny.shape[0] > 1 else 0
        toff[b] = tr[b] * table.shape[1]
    noisy_v = nv.shape[1] > 0
    noisy_y = ny.shape[1] > 0
    Pp = np.empty((W, P.shape[1]))
    for b in range(W):
        Pp[b] = P[min(b, B - 1)]
    Q = np.ascontiguousarray(Pp.T).ravel()   # Q[field * W + b]: a field of all lanes is contiguous
    S = np.zeros(N_S * W)                    # S[row * W + b]: the plant state and the held inputs
    for b in range(W):
        S[TFIRST * W + b] = tflat[toff[b]]
        S[TFINAL * W + b] = tflat[toff[b] + last]
        S[LOAD * W + b] = S[TFIRST * W + b]     # x = 0 until the first look-up: terrain_load gives table[0]
    n_sub = int(P[0, L.N_SUB])
    n_cyl = int(P[0, L.N_CYL])
    n_vel = int(P[0, L.N_VEL])
    h = P[0, L.H]
    tc = P[0, L.TC]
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
    # with every terrain scale 0, d = 0 * (a finite load) = +-0 and 1 - d = 1: no look-up needed
    terrain = False
    for b in range(W):
        if Q[L.TERRAIN_SCALE * W + b] != 0.0:
            terrain = True
    for k in range(n_steps):
        t = k * tc
        # ---- controllers and logging (per run, the per-run step functions)
        new_vel = mode == 2 and k % n_vel == 0
        if new_vel:
            can_head = (can_head + 1) % CAN_BUF
        log = k % decimate == 0
        r = k // decimate
        _measure(S, Q)
        for b in range(W):
            p = Pp[b]
            meas_a = S[MA * W + b]
            meas_b = S[MB * W + b]
            y_read = S[Y * W + b]
            if noisy_y and ny[yr[b], k] != 0.0:
                y_read = y_read + ny[yr[b], k]
            y_meas = cylinder.measure_position(y_read, p)
            v_meas = S[VF * W + b]
            v_read = v_meas            # what the velocity PID reads: the sensor's output + its noise
            if noisy_v and nv[vr[b], k] != 0.0:
                v_read = v_meas + nv[vr[b], k]
            v_ref = 0.0
            if mode == 2:
                v_ref = ref[rr[b], k]
                if new_vel:
                    u_vel[b] = velocity_pid.velocity_pid_step(s_vel[b], p, v_ref, v_read)
                    can[b, can_head] = u_vel[b]
                    y_ref[b] = can[b, (can_head - int(p[L.CAN_N])) % CAN_BUF] * p[L.UNIT_MM]
            elif mode == 1:
                y_ref[b] = ref[rr[b], k]
            if mode >= 1:
                if k % n_cyl == 0:
                    # (the inversion reads the row's INV_SHIFT_A/B: numba inlines it here, so a change of
                    # deadzone.py must touch this file for its cache to be rebuilt)
                    ir, br, u = switching.cylinder_controller_step(s_cyl[b], p, y_ref[b], y_meas)
                    S[IREF * W + b] = ir
                    branch[b] = br
                    uc[b] = u
            else:
                S[IREF * W + b] = ref[rr[b], k]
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
                        x = p[L.TERRAIN_SCALE] * vehicle.terrain_load(table[tr[b]], table_ds, S[DIST * W + b])
                    else:
                        x = float(valve.region_of(S[SPOOL * W + b], p))
                    out[b, c, r] = x
        _current_pi(S, Q)           # 100 Hz current PI of every lane (after the logging: as _run_one)
        # ---- the fine steps, one vectorised pass per stage
        idle_a = _idle(S, XA0, ON_A)
        idle_b = _idle(S, XB0, ON_B)
        for j in range(n_sub):
            ts = t + j * h
            if not idle_a:
                _circuit_a(S, Q, ts)
            if not idle_b:
                _circuit_b(S, Q, ts)
            moving = _spool(S, Q)
            if moving:
                _cylinder_linear(S, Q, h)
                for b in range(W):        # the region-3 return: scalar exp, only where needed
                    rate = S[RATE * W + b]
                    if rate > 0.0:
                        S[Y * W + b] = S[Y * W + b] * math.exp(-rate * h)
            else:
                _blocked(S)
            if terrain:
                _terrain_index(S, table_ds, last)
                for b in range(W):        # the gather of the terrain table and the load (scalar)
                    o = toff[b]
                    f = S[TF * W + b]
                    mid = tflat[o + int(S[TK0 * W + b])] * (1.0 - f) + tflat[o + int(S[TK1 * W + b])] * f
                    S[LOAD * W + b] = S[TFIRST * W + b] if S[TX * W + b] <= 0.0 else \
                        (mid if S[TIN * W + b] != 0.0 else S[TFINAL * W + b])
            _vehicle(S, Q, h)


@njit_simd
def _measure(S, Q):
    """current_pi.measured_current of both return lines, every lane."""
    for b in range(W):
        m0, m1, m2 = Q[(L.EL_MEAS) * W + b], Q[(L.EL_MEAS + 1) * W + b], Q[(L.EL_MEAS + 2) * W + b]
        S[MA * W + b] = m0 * S[XA0 * W + b] + m1 * S[XA1 * W + b] + m2 * S[XA2 * W + b]
        S[MB * W + b] = m0 * S[XB0 * W + b] + m1 * S[XB1 * W + b] + m2 * S[XB2 * W + b]


@njit_simd
def _current_pi(S, Q):
    """current_pi.current_pi_step of every lane as selects (a lane with IDEAL_CURRENT keeps its
    zero state: the per-run kernel never calls the PI for it), then the drivers' on flags."""
    for b in range(W):
        i_ref = S[IREF * W + b]
        c = 1.0 if i_ref > 0.0 else (-1.0 if i_ref < 0.0 else 0.0)       # circuit_of
        # every load unconditional (a load under a condition keeps the loop from vectorising)
        cu, ce, cc0 = S[CU * W + b], S[CE * W + b], S[CC * W + b]
        ma, mb = S[MA * W + b], S[MB * W + b]
        changed = c != cc0
        su = 0.0 if changed else cu
        se = 0.0 if changed else ce
        meas = ma if c > 0.0 else mb
        e = abs(i_ref) - meas
        u = su + Q[(L.KPI) * W + b] * (e - Q[(L.ZERO_I) * W + b] * se)
        umin, umax = Q[(L.UMIN_I) * W + b], Q[(L.UMAX_I) * W + b]
        u = umin if u < umin else (umax if u > umax else u)
        active = c != 0.0
        # a lane with IDEAL_CURRENT never runs the PI: its state and duties stay at their initial 0
        run = Q[(L.IDEAL_CURRENT) * W + b] == 0.0
        S[CU * W + b] = (u if active else su) if run else 0.0
        S[CE * W + b] = (e if active else se) if run else 0.0
        S[CC * W + b] = c if run else 0.0
        S[UA * W + b] = (u if c > 0.0 else 0.0) if run else 0.0
        S[UB * W + b] = (u if c < 0.0 else 0.0) if run else 0.0
        cc = S[CC * W + b]
        S[ON_A * W + b] = 1.0 if cc > 0.0 else 0.0
        S[ON_B * W + b] = 1.0 if cc < 0.0 else 0.0


@njit_simd
def _circuit_a(S, Q, ts):
    for b in range(W):
        _circuit_lane(S, Q, ts, b, XA0, UA, ON_A)


@njit_simd
def _circuit_b(S, Q, ts):
    for b in range(W):
        _circuit_lane(S, Q, ts, b, XB0, UB, ON_B)


@njit_simd_inline
def _circuit_lane(S, Q, ts, b, X, U, ON):
    """PWM + dither -> one solenoid circuit [i, f1, f2] in rows X, X+1, X+2 of lane b
    (current_pi.pwm_output, current_pi.electrical_step: exact per fine step, duty held).
    Called with constant rows, so that the caller's loop sees fixed offsets."""
    if True:
        amp = Q[(L.DITHER_U) * W + b]
        ph = ts * Q[(L.DITHER_F) * W + b] - math.floor(ts * Q[(L.DITHER_F) * W + b])
        dth = amp if ph < 0.5 else -amp
        dth = 0.0 if amp == 0.0 else dth
        umin = Q[(L.UMIN_I) * W + b]
        umax = Q[(L.UMAX_I) * W + b]
        v = S[U * W + b] + dth
        v = umin if v < umin else (umax if v > umax else v)
        v = v if S[ON * W + b] != 0.0 else 0.0
        i0, f10, f20 = S[X * W + b], S[(X + 1) * W + b], S[(X + 2) * W + b]
        n0 = Q[(L.EL_PHI + 0) * W + b] * i0 + Q[(L.EL_PHI + 1) * W + b] * f10 + Q[(L.EL_PHI + 2) * W + b] * f20 \
            + Q[(L.EL_GAM + 0) * W + b] * v
        n1 = Q[(L.EL_PHI + 3) * W + b] * i0 + Q[(L.EL_PHI + 4) * W + b] * f10 + Q[(L.EL_PHI + 5) * W + b] * f20 \
            + Q[(L.EL_GAM + 1) * W + b] * v
        n2 = Q[(L.EL_PHI + 6) * W + b] * i0 + Q[(L.EL_PHI + 7) * W + b] * f10 + Q[(L.EL_PHI + 8) * W + b] * f20 \
            + Q[(L.EL_GAM + 2) * W + b] * v
        flush = v == 0.0 and abs(n0) < 1e-30 and abs(n1) < 1e-30 and abs(n2) < 1e-30
        S[X * W + b] = 0.0 if flush else n0
        S[(X + 1) * W + b] = 0.0 if flush else n1
        S[(X + 2) * W + b] = 0.0 if flush else n2


@njit_simd
def _spool(S, Q):
    """valve.spool_step on the net current; IDEAL_CURRENT runs take i_ref.  Returns the number
    of lanes whose spool is outside the blocked regions 2A / 2B (valve.region_of)."""
    moving = 0
    for b in range(W):
        i_net = S[XA0 * W + b] - S[XB0 * W + b]
        s_new = i_net + (S[SPOOL * W + b] - i_net) * Q[(L.SPOOL_DECAY) * W + b]
        i_ref = S[IREF * W + b]
        s = i_ref if Q[(L.IDEAL_CURRENT) * W + b] != 0.0 else s_new
        S[SPOOL * W + b] = s
        blocked = (s >= Q[(L.I_AT) * W + b] and s < Q[(L.I_AP) * W + b]) or \
            (s > -Q[(L.I_BP) * W + b] and s <= -Q[(L.I_BT) * W + b])
        moving += 0 if blocked else 1
    return moving


@njit_simd
def _blocked(S):
    """cylinder_step with every lane in region 2: rate 0 and y + 0 h (= y + 0.0, as there)."""
    for b in range(W):
        S[RATE * W + b] = 0.0
        S[Y * W + b] = S[Y * W + b] + 0.0


@njit_simd
def _terrain_index(S, ds, last):
    """vehicle.terrain_load's index arithmetic at the travelled distance (the gather follows)."""
    for b in range(W):
        x = S[DIST * W + b] / ds
        fx = math.floor(x)
        inside = x > 0.0 and fx < last
        S[TX * W + b] = x
        S[TF * W + b] = x - fx
        S[TIN * W + b] = 1.0 if inside else 0.0
        S[TK0 * W + b] = fx if inside else 0.0
        S[TK1 * W + b] = fx + 1.0 if inside else 0.0


@njit
def _idle(S, X, ON):
    """True when no lane drives the circuit and its state is exactly 0 in every lane: a fine
    step then maps it to 0 again (Phi 0 + Gamma 0), so it can be skipped for the period."""
    for b in range(W):
        if S[ON * W + b] != 0.0 or S[X * W + b] != 0.0 or S[(X + 1) * W + b] != 0.0 \
                or S[(X + 2) * W + b] != 0.0:
            return False
    return True


@njit_simd
def _cylinder_linear(S, Q, h):
    """valve.region3_rate into S[RATE]; where it is 0, cylinder_step's region-1 / 2 update of y."""
    for b in range(W):
        s = S[SPOOL * W + b]
        yb = S[Y * W + b]
        iat, ibt = Q[(L.I_AT) * W + b], Q[(L.I_BT) * W + b]
        r3a, r3b = Q[(L.R3A) * W + b], Q[(L.R3B) * W + b]
        iatmin, ibtmin = Q[(L.I_AT_MIN) * W + b], Q[(L.I_BT_MIN) * W + b]
        r = r3a if yb > 0.0 else r3b
        in_a = s >= 0.0 and s < iat
        in_b = s > -ibt and s < 0.0
        # one division for whichever side applies (the other side's value is never used)
        num = r * (iat - s) if in_a else r * (ibt + s)
        den = iat - iatmin if in_a else ibt - ibtmin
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
    """Stroke limits, terrain load (row LOAD, from the gather), drivetrain,
    speed sensor, travelled distance."""
    for b in range(W):
        yb = S[Y * W + b]
        st = Q[L.STROKE * W + b]
        yb = st if yb > st else (-st if yb < -st else yb)
        S[Y * W + b] = yb
        d = Q[L.TERRAIN_SCALE * W + b] * S[LOAD * W + b]
        target = Q[L.KV * W + b] * yb * (1.0 - d)
        vb = target + (S[V * W + b] - target) * Q[L.DRIVE_DECAY * W + b]
        S[V * W + b] = vb
        S[VF * W + b] = vb + (S[VF * W + b] - vb) * Q[L.SENSOR_DECAY * W + b]
        S[DIST * W + b] = S[DIST * W + b] + vb / 3.6 * h
