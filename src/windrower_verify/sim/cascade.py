"""The whole cascade: controllers at their own rates, plant at the fine step; batch runs.

One compiled loop (:func:`simulate_rows`) steps every run of a batch through the same
time grid.  Per 100 Hz period k (t = k Tc)::

    sample     measured currents (Gf outputs), cylinder position (quantised), filtered velocity
    20 Hz      velocity PID (mode 'velocity'), its output delayed by the CAN bus
    20 Hz      cylinder controller: Fig. 9 branch, lag bank, inversion -> i_ref
    100 Hz     current PI per circuit -> PWM duties (or the reference itself in mode 'current')
    fine step  PWM + dither -> solenoids + filters (exact) -> spool -> valve -> cylinder
               -> drivetrain + sensor (exact) -> travelled distance

Two kernels step that grid with the same arithmetic and give the same bits: the per-run
kernel (:func:`_run_one`, one run after another, one run per thread) and the lanes kernel
(:mod:`.lanes`: groups of 32 runs stepped together with the run axis innermost, each stage
one vectorised loop), which :func:`run_rows` uses from ``LANES_MIN_BATCH`` runs on.

Modes (what the reference drives): ``current`` (i_ref, A), ``cylinder`` (y_ref, mm,
velocity loop open: the drivetrain still runs), ``velocity`` (v_ref, km/h).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import current_pi, cylinder, lanes, switching, valve, vehicle, velocity_pid
from . import layout as L
from ._jit import HAVE_NUMBA, njit, njit_parallel, prange

MODES = {"current": 0, "cylinder": 1, "velocity": 2}

# logged columns (per 100 Hz sample, taken at the sample instant after the controllers ran)
COLUMNS = ("t", "i_ref", "i", "i_true", "spool", "y_ref", "y", "y_meas", "branch", "uc",
           "v_ref", "v", "v_true", "u_vel", "dist", "disturbance", "region")
C = {name: k for k, name in enumerate(COLUMNS)}
_T, _IREF, _I, _ITRUE, _SPOOL, _YREF, _Y, _YMEAS, _BRANCH, _UC = range(10)
_VREF, _V, _VTRUE, _UVEL, _DIST, _DIST_D, _REGION = range(10, 17)
N_COLUMNS = len(COLUMNS)
CAN_BUF = 17
PARALLEL_MIN_BATCH = 32   # smaller batches run serially (no thread start-up, no parallel compile)
#: Kernels of :func:`run_rows`: ``per-run`` (:func:`_run_one`, one run after another), ``lanes``
#: (:mod:`.lanes`, the run axis innermost), ``auto`` (lanes from LANES_MIN_BATCH runs, with numba).
KERNELS = ("auto", "per-run", "lanes")
LANES_MIN_BATCH = 8


@njit
def _run_one(p, mode, ref, n_steps, table, table_ds, out, decimate, init, nv, ny):
    n_sub = int(p[L.N_SUB])
    n_cyl = int(p[L.N_CYL])
    n_vel = int(p[L.N_VEL])
    h, tc = p[L.H], p[L.TC]
    ideal = p[L.IDEAL_CURRENT] != 0.0
    s_cur = np.zeros(current_pi.N_STATE)
    s_cyl = np.zeros(switching.N_STATE)
    s_vel = np.zeros(velocity_pid.N_STATE)
    xa = np.zeros(3)
    xb = np.zeros(3)
    can = np.zeros(CAN_BUF)
    can_n = int(p[L.CAN_N])
    y = init[0]
    v = init[1]
    vf = init[1]
    spool = 0.0
    dist = 0.0
    i_ref = 0.0
    y_ref = init[0]
    u_vel = init[0] / p[L.UNIT_MM]
    branch = 0
    uc = 0.0
    ua = 0.0
    ub = 0.0
    for j in range(CAN_BUF):
        can[j] = u_vel
    can_head = 0
    scale = p[L.TERRAIN_SCALE]
    noisy_v = nv.shape[0] > 0
    noisy_y = ny.shape[0] > 0
    for k in range(n_steps):
        t = k * tc
        meas_a = current_pi.measured_current(xa, p)
        meas_b = current_pi.measured_current(xb, p)
        y_read = y
        if noisy_y and ny[k] != 0.0:
            y_read = y + ny[k]
        y_meas = cylinder.measure_position(y_read, p)
        v_read = vf                # what the velocity PID reads: the sensor's output + its noise
        if noisy_v and nv[k] != 0.0:
            v_read = vf + nv[k]
        v_ref = 0.0
        if mode == 2:
            v_ref = ref[k]
            if k % n_vel == 0:
                u_vel = velocity_pid.velocity_pid_step(s_vel, p, v_ref, v_read)
                can_head = (can_head + 1) % CAN_BUF
                can[can_head] = u_vel
                y_ref = can[(can_head - can_n) % CAN_BUF] * p[L.UNIT_MM]
        elif mode == 1:
            y_ref = ref[k]
        if mode >= 1:
            if k % n_cyl == 0:
                # (the inversion reads the row's INV_SHIFT_A/B: numba inlines it here, so a change of
                # deadzone.py must touch this file for its cache to be rebuilt)
                i_ref, branch, uc = switching.cylinder_controller_step(s_cyl, p, y_ref, y_meas)
        else:
            i_ref = ref[k]
        if not ideal:
            ua, ub = current_pi.current_pi_step(s_cur, p, i_ref, meas_a, meas_b)
        if k % decimate == 0:
            r = k // decimate
            out[_T, r] = t
            out[_IREF, r] = i_ref
            out[_I, r] = meas_a - meas_b
            out[_ITRUE, r] = xa[0] - xb[0]
            out[_SPOOL, r] = spool
            out[_YREF, r] = y_ref
            out[_Y, r] = y
            out[_YMEAS, r] = y_meas
            out[_BRANCH, r] = branch
            out[_UC, r] = uc
            out[_VREF, r] = v_ref
            out[_V, r] = vf
            out[_VTRUE, r] = v
            out[_UVEL, r] = u_vel
            out[_DIST, r] = dist
            out[_DIST_D, r] = scale * vehicle.terrain_load(table, table_ds, dist)
            out[_REGION, r] = valve.region_of(spool, p)
        for j in range(n_sub):
            ts = t + j * h
            if ideal:
                i_net = i_ref
                spool = i_ref
            else:
                circuit = s_cur[current_pi.S_CIRCUIT]
                current_pi.electrical_step(xa, current_pi.pwm_output(ua, circuit > 0.0, ts, p), p)
                current_pi.electrical_step(xb, current_pi.pwm_output(ub, circuit < 0.0, ts, p), p)
                i_net = xa[0] - xb[0]
                spool = valve.spool_step(spool, i_net, p)
            y = cylinder.cylinder_step(y, spool, p)
            d = scale * vehicle.terrain_load(table, table_ds, dist)
            v = vehicle.drivetrain_step(v, y, d, p)
            vf = vehicle.sensor_step(vf, v, p)
            dist += v / 3.6 * h


@njit
def _row(X, b):
    """Row b of a per-run array, or its one row when it is shared by the batch."""
    i = np.int64(X.shape[0] - 1)
    j = np.int64(b)   # a prange index is unsigned: min() of it and an int64 would be a float
    return X[j if j < i else i]


@njit
def _run_serial(P, mode, ref, n_steps, table, table_ds, out, decimate, init, nv, ny):
    for b in range(P.shape[0]):
        _run_one(P[b], mode, _row(ref, b), n_steps, _row(table, b), table_ds, out[b], decimate, init[b],
                 _row(nv, b), _row(ny, b))


@njit_parallel
def _run_parallel(P, mode, ref, n_steps, table, table_ds, out, decimate, init, nv, ny):
    for b in prange(P.shape[0]):   # runs are independent: one per thread
        _run_one(P[b], mode, _row(ref, b), n_steps, _row(table, b), table_ds, out[b], decimate, init[b],
                 _row(nv, b), _row(ny, b))


def _run_batch(P, mode, ref, n_steps, table, table_ds, out, decimate, init, nv, ny):
    run = _run_parallel if P.shape[0] >= PARALLEL_MIN_BATCH else _run_serial
    run(P, mode, ref, n_steps, table, table_ds, out, decimate, init, nv, ny)


@njit_parallel
def _run_lanes_parallel(P, mode, ref, n_steps, table, table_ds, out, decimate, init, logcol, group, nv, ny):
    B = P.shape[0]
    n_groups = (B + group - 1) // group
    for g in prange(n_groups):   # groups of runs are independent: one per thread
        a = g * group
        b = min(B, a + group)
        lanes.run_lanes(P[a:b], mode, ref, n_steps, table, table_ds, out[a:b], decimate, init[a:b], logcol,
                        nv, ny, a)


@njit
def _run_lanes_serial(P, mode, ref, n_steps, table, table_ds, out, decimate, init, logcol, group, nv, ny):
    B = P.shape[0]
    for a in range(0, B, group):
        b = min(B, a + group)
        lanes.run_lanes(P[a:b], mode, ref, n_steps, table, table_ds, out[a:b], decimate, init[a:b], logcol,
                        nv, ny, a)


def _run_lanes_batch(P, mode, ref, n_steps, table, table_ds, out, decimate, init, logcol, nv, ny):
    run = _run_lanes_parallel if P.shape[0] > lanes.W else _run_lanes_serial
    run(P, mode, ref, n_steps, table, table_ds, out, decimate, init, logcol, lanes.W, nv, ny)


def _uniform_rates(rows: np.ndarray) -> bool:
    return all(np.all(rows[:, i] == rows[0, i]) for i in (L.H, L.TC, L.N_SUB, L.N_CYL, L.N_VEL))


@dataclass(frozen=True)
class BatchResult:
    """Logged signals of a batch: ``data[b, column, sample]``; ``columns`` names them."""

    data: np.ndarray
    mode: str
    columns: tuple = COLUMNS

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name), :]

    @property
    def t(self) -> np.ndarray:
        return self["t"][0]


def _per_run(x, B: int, n: int | None, name: str) -> np.ndarray:
    """``x`` as a C-contiguous 2-D array of one shared row or B rows (of length n if given)."""
    x = np.ascontiguousarray(x, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[0] not in (1, B) or (n is not None and x.shape[1] != n):
        want = f"({n},) or ({B}, {n})" if n is not None else f"(m,) or ({B}, m)"
        raise ValueError(f"{name} must have shape {want}, not {x.shape}")
    return x


_NO_NOISE = np.zeros((1, 0))


def run_rows(rows: np.ndarray, mode: str, ref: np.ndarray, *, table: np.ndarray | None = None,
             table_ds: float = vehicle.TABLE_DS, decimate: int = 1,
             init: np.ndarray | None = None, columns=None, kernel: str = "auto",
             speed_noise: np.ndarray | None = None, position_noise: np.ndarray | None = None) -> BatchResult:
    """Run a batch of parameter rows ``(B, N_PARAMS)``.

    ``ref``: the reference, one value per 100 Hz step: ``(n,)`` shared by every run, or
    ``(B, n)``, one row per run.  ``table``: the terrain table (:func:`vehicle.terrain_table`),
    ``(m,)`` shared or ``(B, m)`` one per run (one length and one ``table_ds`` for the batch).
    ``init[b] = (y0, v0)`` starts a run at a cylinder position and a speed (default rest).
    ``speed_noise``, ``position_noise``: measurement noise added to what the controllers read,
    ``(n,)`` or ``(B, n)`` (km/h, mm; per 100 Hz step, read at the controllers' samples): the
    velocity PID reads the speed sensor's output plus ``speed_noise[k]``, the cylinder
    controller the quantised ``y + position_noise[k]``; a zero sample (and None) adds nothing,
    bit for bit.  The logged ``v`` is the sensor's output without the noise, ``y_meas`` the
    controller's reading.
    ``columns``: the logged columns (names of :data:`COLUMNS`, in that order in the result;
    default all).  ``kernel``: one of :data:`KERNELS`; the two kernels give the same bits
    (:mod:`.lanes`), ``lanes`` is faster from a few runs on and needs numba to be fast, and
    the per-run kernel also takes rows whose rates differ.
    """
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS}, not {kernel!r}")
    if columns is None:
        columns = COLUMNS
    else:
        unknown = [c for c in columns if c not in C]
        if unknown or not columns:
            raise ValueError(f"columns must be names of {COLUMNS}, not {unknown or columns!r}")
        columns = tuple(c for c in COLUMNS if c in set(columns))
    rows = np.ascontiguousarray(np.atleast_2d(rows), dtype=float)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, not {mode!r}")
    B = rows.shape[0]
    ref = _per_run(ref, B, None, "ref")
    n = ref.shape[1]
    if table is None:
        table = np.zeros(2)
    table = _per_run(table, B, None, "table")
    if table.shape[1] < 1:
        raise ValueError("the terrain table needs at least one sample")
    noise = [_NO_NOISE if x is None else _per_run(x, B, n, name)
             for x, name in ((speed_noise, "speed_noise"), (position_noise, "position_noise"))]
    decimate = int(decimate)
    if decimate < 1:
        raise ValueError("decimate must be >= 1")
    # a writable copy: a read-only array (np.broadcast_to's view) would make numba compile every
    # kernel a second time for that type
    init = np.zeros((B, 2)) if init is None else np.array(np.broadcast_to(init, (B, 2)), dtype=float)
    use_lanes = kernel == "lanes" or (kernel == "auto" and HAVE_NUMBA and B >= LANES_MIN_BATCH)
    if use_lanes and _uniform_rates(rows):
        logcol = np.full(N_COLUMNS, -1, dtype=np.int64)
        for j, c in enumerate(columns):
            logcol[C[c]] = j
        out = np.zeros((B, len(columns), (n + decimate - 1) // decimate))
        _run_lanes_batch(rows, MODES[mode], ref, n, table, float(table_ds), out, decimate, init, logcol, *noise)
        return BatchResult(out, mode, columns)
    if kernel == "lanes":
        raise ValueError("the lanes kernel needs one sim.fine_step and one set of sample times for the batch")
    out = np.zeros((B, N_COLUMNS, (n + decimate - 1) // decimate))
    _run_batch(rows, MODES[mode], ref, n, table, float(table_ds), out, decimate, init, *noise)
    if columns != COLUMNS:
        out = np.ascontiguousarray(out[:, [C[c] for c in columns], :])
    return BatchResult(out, mode, columns)


def run_batch(params_seq, mode: str, ref: np.ndarray, *, terrain_scale=0.0, decimate: int = 1,
              overrides_rows: dict | None = None, init=None, columns=None,
              kernel: str = "auto", speed_noise=None, position_noise=None) -> BatchResult:
    """Monte-Carlo entry point: many parameter sets stepped together.

    Parameters
    ----------
    params_seq : a Params tree or a sequence of them (one run each; same rates)
    mode : 'current', 'cylinder' or 'velocity'
    ref : reference at the 100 Hz base rate (A, mm or km/h by mode): ``(n,)`` for every
        run or ``(B, n)``, one row per run
    terrain_scale : float or per-run sequence; 0 = no terrain load
    overrides_rows : {layout field name: value or per-run sequence} set on the rows
        (implementation options that are not config keys, e.g. ``{"IDEAL_CURRENT": 1}``)
    init, columns, kernel, speed_noise, position_noise : as :func:`run_rows`

    Each run's terrain table is built from its own ``sim.terrain`` (one shared table when
    they agree, as in the Monte-Carlo campaign).
    """
    from ..config import Params  # local: avoid a cycle at import time
    if isinstance(params_seq, Params):
        params_seq = [params_seq]
    params_seq = list(params_seq)
    rows = L.param_rows(params_seq)
    rows[:, L.TERRAIN_SCALE] = terrain_scale
    for name, value in (overrides_rows or {}).items():
        rows[:, L.FIELDS[name]] = value
    tables: dict = {}
    which = []
    for p in params_seq:
        key = repr((p.sim.terrain.to_dict(), float(p.sim.vehicle.wheelbase)))
        if key not in tables:
            tables[key] = vehicle.terrain_table(p)
        which.append(key)
    if len(tables) == 1:
        table, ds = next(iter(tables.values()))
    else:
        ds = next(iter(tables.values()))[1]
        if len({t.shape for t, _ in tables.values()}) != 1:
            raise ValueError("the runs' terrain tables differ in length (sim.terrain.segment_length): "
                             "run them in separate batches")
        table = np.stack([tables[k][0] for k in which])
    return run_rows(rows, mode, ref, table=table, table_ds=ds, decimate=decimate, init=init,
                    columns=columns, kernel=kernel, speed_noise=speed_noise, position_noise=position_noise)
