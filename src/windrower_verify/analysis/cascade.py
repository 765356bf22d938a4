"""The cascade as one system: the lifted linear model of the three loops together.

In every combination of a Fig. 9 branch and a valve region in which all loops are linear
(:data:`windrower_verify.catalogue.BRANCH_REGIONS`: region 1A or 1B of the valve, the
branch's inversion on its region-1 piece), the reference cascade (:mod:`windrower_verify.sim`)
is a linear multi-rate sampled-data system:

* the current PI ``Ci(z)`` (Eq. 3) at ``current.sample_time`` on the measured current
  (through the anti-aliasing filter Gf of Eq. 2 when ``sim.current.measurement_filter``);
* the solenoid (Eq. 1, DC gain ``current.plant_gain``) and the filter, exactly discretised
  at the fine step ``sim.fine_step``; the spool lag ``sim.valve.spool_time_constant``;
* the valve's region-1 flow gain and the branch's inversion slope (Eqs. 6-8: the speed per
  unit of ``uc`` is ``cylinder.plant.ka1`` / ``kb1`` for branch 1 and that times
  ``uc_max / (uc_max - delta)`` for the branches with a deadband), the cylinder integrator
  (Eq. 9), the branch compensator ``Ccp(z)`` (Eq. 4) at ``cylinder.sample_time``;
* the drivetrain and speed sensor (``sim.vehicle``), the velocity PID of Eq. 14 at
  ``velocity.sample_time`` (the cylinder's) and the CAN delay ``sim.vehicle.can_delay`` between them.

Branch 4 is selected only at a zero reference (``r == 0``, Fig. 9): the velocity loop is
not closed through it, so its combinations are the current and cylinder loops with the
drivetrain driven open loop.

The plant chain is stepped at the fine step in the reference implementation's own order
(solenoid + filter, then the spool with the new current, the cylinder by forward Euler with
the new spool, the drivetrain with the new position, the sensor with the new speed), so the
model is the reference implementation's linear part exactly (the tests compare the two to
1e-9); as the fine step goes to 0 it converges to the continuous plant.  The whole system
is lifted to the frame ``cylinder.sample_time`` (the velocity module's too): ``x[k+1] = Phi x[k] + Gam r[k]``
with ``x`` the dynamic states at the start of a frame and ``r`` the reference (speed, or the
cylinder reference when the velocity loop is open), held over the frame.

The signals are deviations from the operating point of the region (the cracking current of
the region, zero flow): the model is the cascade's linearisation there (the spring's
load-pressure term of :mod:`windrower_verify.sim.valve` is zero at zero flow, and is
dropped with the other nonlinearities).

Everything is built twice from the same configuration keys: in floats (numpy; the model,
poles and responses) and in arb ball arithmetic (python-flint; the characteristic
polynomial that :mod:`.exact_range` and the stability certificate read).  The controllers'
unit realisations are checked against the catalogue's loop models in the tests; the gains
are read at the catalogue entries' ``gain_key``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Mapping, Sequence

import numpy as np

from .. import catalogue
from ..config import Params

#: Where each gain of the cascade comes from (the catalogue entry whose controller it scales).
GAIN_ENTRIES = {"current.kpi": "current.with_filter", "velocity.kp": "velocity.with_delay"}
#: Working precision (bits) of the ball-arithmetic model.
PREC = 256


def combinations() -> tuple[tuple[str, int, str], ...]:
    """``(id, branch, side)`` of every linear combination, in the catalogue's order."""
    return tuple((f"branch{b}.1{s}", b, s) for b, sides in catalogue.BRANCH_REGIONS.items() for s in sides)


def velocity_closed(branch: int) -> bool:
    """Whether the velocity loop is closed through a branch (not branch 4: r == 0)."""
    return branch != 4


def combination_keys(branch: int, side: str) -> tuple[str, ...]:
    """The config keys the lifted model of a combination depends on (the blame order)."""
    plant = "cylinder.plant.ka1" if side == "A" else "cylinder.plant.kb1"
    keys = ["current.kpi", f"cylinder.branch{branch}.kcp"]
    if velocity_closed(branch):
        keys.append("velocity.kp")
    valve = (["cylinder.valve.i_ap", "cylinder.valve.i_ap_max", "cylinder.valve.uc_max"] if side == "A" else
             ["cylinder.valve.i_bp", "cylinder.valve.i_bp_max", "cylinder.valve.uc_min"])
    band = {2: ["cylinder.delta2"], 3: ["cylinder.delta2"], 4: ["cylinder.delta3"]}.get(branch, [])
    keys += ["current.zero", "current.plant_gain", "current.solenoid_pole", "current.filter_num",
             "current.filter_den", "current.sample_time", "sim.current.measurement_filter",
             f"cylinder.branch{branch}.zero", f"cylinder.branch{branch}.pole", "cylinder.sample_time", plant,
             *valve, *band, "sim.valve.spool_time_constant"]
    if velocity_closed(branch):
        keys += ["velocity.tau_i", "velocity.tau_d", "velocity.sample_time", "velocity.input_unit_mm",
                 "sim.vehicle.can_delay"]
    keys += ["sim.vehicle.speed_per_mm", "sim.vehicle.drive_time_constant", "sim.vehicle.sensor_time_constant",
             "sim.fine_step"]
    return tuple(keys)


def gain_keys(branch: int) -> tuple[str, ...]:
    """The loop gains of a combination: Kpi, the branch's Kcp and (velocity closed) Kp."""
    return combination_keys(branch, "A")[:3 if velocity_closed(branch) else 2]


# --------------------------------------------------------------------------- arithmetic

class _Floats:
    """numpy float64 backend."""

    @staticmethod
    def num(x):
        return float(x)

    @staticmethod
    def exp(x):
        return math.exp(x)

    @staticmethod
    def mat(rows):
        return np.array(rows, dtype=float)

    @staticmethod
    def expm(rows):
        """e^M by scaling and squaring of an 18-term Taylor series (the 4x4 solenoid + filter
        block: a few microseconds where scipy's Pade expm costs milliseconds per call)."""
        M = np.array(rows, dtype=float)
        norm = float(np.max(np.sum(np.abs(M), axis=1)))
        s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0 else 0
        X = M / 2.0 ** s
        E = np.eye(M.shape[0])
        term = np.eye(M.shape[0])
        for j in range(1, 19):
            term = term @ X / j
            E = E + term
        for _ in range(s):
            E = E @ E
        return E

    @staticmethod
    def mul(a, b):
        return a @ b

    @staticmethod
    def entry(m, i, j):
        return m[i, j]


class _Balls:
    """python-flint arb backend: every number a ball that provably holds the true value;
    config decimals are read as the exact rationals they print (0.276 -> 69/250)."""

    @staticmethod
    def num(x):
        from flint import arb, fmpq
        if isinstance(x, Fraction):
            return arb(fmpq(x.numerator, x.denominator))
        if isinstance(x, int):
            return arb(x)
        f = Fraction(repr(float(x)))
        return arb(fmpq(f.numerator, f.denominator))

    @staticmethod
    def exp(x):
        return x.exp()

    @staticmethod
    def mat(rows):
        from flint import arb_mat
        return arb_mat([[_Balls.num(v) if not hasattr(v, "mid") else v for v in r] for r in rows])

    @staticmethod
    def expm(rows):
        return _Balls.mat(rows).exp()

    @staticmethod
    def mul(a, b):
        return a * b

    @staticmethod
    def entry(m, i, j):
        return m[i, j]


# --------------------------------------------------------------------------- the model

@dataclass(frozen=True)
class _Layout:
    names: tuple            # every coordinate of the augmented vector
    dynamic: tuple          # indices of the frame-to-frame states

    def ix(self, name: str) -> int:
        return self.names.index(name)


def _layout(can_n: int, closed: bool) -> _Layout:
    names = ["i", "f1", "f2", "spool", "y", "v", "vf", "x_pi", "x_lag"]
    if closed:
        names += ["x_pid", "x_der"] + [f"can{j}" for j in range(can_n)]
    held = ["i_ref", "u", "r"]
    names += held
    return _Layout(tuple(names), tuple(range(len(names) - len(held))))


@dataclass(frozen=True)
class _Consts:
    """The numbers of one combination (from the config keys), in one backend."""

    h: object
    n_sub: int
    n_cur: int              # current periods per frame
    n_cyl: int              # current periods per cylinder sample
    n_vel: int              # current periods per velocity sample
    can_n: int
    el_A: tuple             # continuous solenoid + filter, state [i, f1, f2], input duty
    el_B: tuple
    meas: tuple             # measured current row
    spool_decay: object
    valve_gain: object      # mm/s per A of spool above the crack
    slope: object           # A of i_ref per unit of uc (the inversion's region-1 slope)
    kv: object
    drive_decay: object
    sensor_decay: object
    unit_mm: object
    pi: tuple               # (a, b, c, d) of Ci/Kpi
    lag: tuple              # (a, b, c, d) of Ccp/Kcp
    pid: tuple              # (a, b, c, d) of the error path of Eq. 14 / Kp
    der: tuple              # (a, b, c, d) of the tachometric derivative / Kp


def _ratio(a: float, b: float, what: str) -> int:
    n = round(a / b)
    if n < 1 or abs(n * b - a) > 1e-9 * a:
        raise ValueError(f"{what}: {a:g} s is not a whole multiple of {b:g} s")
    return int(n)


#: Longest exact text kept in the results (an algebraic bound's minimal polynomial is long).
EXACT_TEXT_MAX = 160


def _short_exact(text: str | None) -> str | None:
    """An exact bound's text, its minimal polynomial summarised when it is long."""
    if text is None or len(text) <= EXACT_TEXT_MAX:
        return text
    if text.startswith("root of ") and " in [" in text:
        poly, where = text[len("root of "):].rsplit(" in [", 1)
        import re
        deg = max((int(d) for d in re.findall(r"K\*\*(\d+)", poly)), default=1)
        return f"root of an integer polynomial of degree {deg} in [{where}"
    return text[:EXACT_TEXT_MAX] + "..."


def _rat(x) -> Fraction:
    return Fraction(repr(float(x)))


def _consts(params: Params, branch: int, side: str, be) -> _Consts:
    c, cy, v, s = params.current, params.cylinder, params.velocity, params.sim
    val, plant = cy.valve, cy.plant
    h = _rat(s.fine_step)
    n_sub = _ratio(float(c.sample_time), float(s.fine_step), "current.sample_time over sim.fine_step")
    n_cyl = _ratio(float(cy.sample_time), float(c.sample_time), "cylinder.sample_time over current.sample_time")
    n_vel = _ratio(float(v.sample_time), float(c.sample_time), "velocity.sample_time over current.sample_time")
    n_cur = n_cyl
    if velocity_closed(branch) and n_vel != n_cyl:
        raise ValueError("the lifted cascade models the velocity and cylinder modules at one sample time "
                         f"(velocity.sample_time {float(v.sample_time):g} s, cylinder.sample_time "
                         f"{float(cy.sample_time):g} s)")
    can_n = int(round(float(s.vehicle.can_delay) / float(v.sample_time)))
    # solenoid di/dt = a (g u - i); filter (b1 s + b0)/(s^2 + a1 s + a0) in controllable form
    a = _rat(c.solenoid_pole)
    num = [_rat(x) for x in c.filter_num]
    den = [_rat(x) for x in c.filter_den]
    if len(den) != 3 or len(num) > 2:
        raise ValueError("the cascade model needs a strictly proper second-order anti-aliasing filter")
    num = [Fraction(0)] * (2 - len(num)) + num
    b1, b0 = num[0] / den[0], num[1] / den[0]
    a1, a0 = den[1] / den[0], den[2] / den[0]
    el_A = ((-a, 0, 0), (0, 0, 1), (1, -a0, -a1))
    el_B = (a * _rat(c.plant_gain), 0, 0)
    meas = (0, b0, b1) if s.current.measurement_filter else (1, 0, 0)
    if side == "A":
        span, umax, kside = _rat(val.i_ap_max) - _rat(val.i_ap), _rat(val.uc_max), _rat(plant.ka1)
    else:
        span, umax, kside = _rat(val.i_bp_max) - _rat(val.i_bp), -_rat(val.uc_min), _rat(plant.kb1)
    valve_gain = kside * umax / span           # layout.param_row's G_A / G_B
    band = {1: Fraction(0), 2: _rat(cy.delta2), 3: _rat(cy.delta2), 4: _rat(cy.delta3)}[branch]
    slope = span / (umax - band)                # Eqs. 6-8 on their region-1 piece
    b = cy[f"branch{branch}"]
    zc, pc = _rat(b.zero), _rat(b.pole)
    zi = _rat(c.zero)
    ki = _rat(v.sample_time) / (2 * _rat(v.tau_i))
    kd = _rat(v.tau_d) / _rat(v.sample_time)
    tsp = _rat(s.valve.spool_time_constant)
    tdr = _rat(s.vehicle.drive_time_constant)
    tse = _rat(s.vehicle.sensor_time_constant)
    ex = lambda t: be.exp(-be.num(h / t)) if t > 0 else be.num(0)  # noqa: E731
    N = be.num
    return _Consts(
        h=N(h), n_sub=n_sub, n_cur=n_cur, n_cyl=n_cyl, n_vel=n_vel, can_n=can_n,
        el_A=tuple(tuple(N(x) for x in r) for r in el_A), el_B=tuple(N(x) for x in el_B),
        meas=tuple(N(x) for x in meas), spool_decay=ex(tsp), valve_gain=N(valve_gain), slope=N(slope),
        kv=N(_rat(s.vehicle.speed_per_mm)), drive_decay=ex(tdr), sensor_decay=ex(tse),
        unit_mm=N(_rat(v.input_unit_mm)),
        # (z - zero)/(z - 1) = 1 + (1 - zero)/(z - 1)
        pi=(N(1), N(1), N(1 - zi), N(1)),
        # (z - zero)/(z - pole) = 1 + (pole - zero)/(z - pole)
        lag=(N(pc), N(1), N(pc - zc), N(1)),
        # ((1 + ki) z + ki - 1)/(z - 1) = (1 + ki) + 2 ki/(z - 1)
        pid=(N(1), N(1), N(2 * ki), N(1 + ki)),
        # kd (z - 1)/z = kd - kd/z
        der=(N(0), N(1), N(-kd), N(kd)))


def _eye_rows(n: int, be) -> list:
    one, zero = be.num(1), be.num(0)
    return [[one if i == j else zero for j in range(n)] for i in range(n)]


@dataclass(frozen=True)
class _Plant:
    """The gain-free part of a combination's frame: constants, layout, the current period's plant map."""

    k: _Consts
    L: _Layout
    period: object
    closed: bool
    be: type
    branch: int


def _plant(params: Params, branch: int, side: str, be, outer: str) -> _Plant:
    """The plant map over one current period (``n_sub`` fine steps, the duty held)."""
    k = _consts(params, branch, side, be)
    closed = outer == "velocity"
    L = _layout(k.can_n, closed)
    n = len(L.names)
    ix = L.ix
    N = be.num

    # ---- the fine step: electrical ZOH, then spool, cylinder, drivetrain, sensor (sim order)
    M = [[N(0)] * 4 for _ in range(4)]
    for i in range(3):
        for j in range(3):
            M[i][j] = k.el_A[i][j] * k.h
        M[i][3] = k.el_B[i] * k.h
    E = be.expm(M)
    ops = []
    el = _eye_rows(n, be)
    for i, name in enumerate(("i", "f1", "f2")):
        row = [N(0)] * n
        for j, other in enumerate(("i", "f1", "f2")):
            row[ix(other)] = be.entry(E, i, j)
        row[ix("u")] = be.entry(E, i, 3)
        el[ix(name)] = row
    ops.append(el)

    def lag_op(target, source, decay, gain=None):
        m = _eye_rows(n, be)
        row = [N(0)] * n
        row[ix(target)] = decay
        row[ix(source)] = (N(1) - decay) * (gain if gain is not None else N(1))
        m[ix(target)] = row
        return m
    ops.append(lag_op("spool", "i", k.spool_decay))
    cyl = _eye_rows(n, be)
    cyl[ix("y")][ix("spool")] = k.h * k.valve_gain
    ops.append(cyl)
    ops.append(lag_op("v", "y", k.drive_decay, k.kv))
    ops.append(lag_op("vf", "v", k.sensor_decay))
    fine = be.mat(ops[0])
    for op in ops[1:]:
        fine = be.mul(be.mat(op), fine)
    period, power, m = None, fine, k.n_sub          # fine ** n_sub by squaring
    while m:
        if m & 1:
            period = power if period is None else be.mul(power, period)
        m >>= 1
        if m:
            power = be.mul(power, power)
    return _Plant(k, L, period, closed, be, branch)


def _frame_of(pl: _Plant, gains: Mapping[str, float]):
    """The frame map of the augmented vector (backend matrix) at ``gains``."""
    k, L, be, closed, branch = pl.k, pl.L, pl.be, pl.closed, pl.branch
    n = len(L.names)
    ix = L.ix
    N = be.num
    kpi = N(gains["current.kpi"])
    kcp = N(gains[f"cylinder.branch{branch}.kcp"])
    kp = N(gains.get("velocity.kp", 0.0))
    period = pl.period

    # ---- the controllers
    def pi_op():
        a, b, c, d = k.pi
        m = _eye_rows(n, be)
        e = [N(0)] * n            # e = i_ref - meas
        e[ix("i_ref")] = N(1)
        for j, name in enumerate(("i", "f1", "f2")):
            e[ix(name)] = e[ix(name)] - k.meas[j]
        xrow = [b * x for x in e]
        xrow[ix("x_pi")] = xrow[ix("x_pi")] + a
        urow = [kpi * d * x for x in e]
        urow[ix("x_pi")] = urow[ix("x_pi")] + kpi * c
        m[ix("u")] = urow          # u from the old x_pi, then x_pi advances
        m[ix("x_pi")] = xrow
        return be.mat(m)

    def cyl_op():
        a, b, c, d = k.lag
        m = _eye_rows(n, be)
        e = [N(0)] * n             # e = y_ref - y
        if closed:
            if k.can_n:
                e[ix(f"can{k.can_n - 1}")] = k.unit_mm
            else:
                raise ValueError("a CAN delay of zero samples is not modelled (sim.vehicle.can_delay)")
        else:
            e[ix("r")] = N(1)
        e[ix("y")] = e[ix("y")] - N(1)
        xrow = [b * x for x in e]
        xrow[ix("x_lag")] = xrow[ix("x_lag")] + a
        urow = [kcp * d * k.slope * x for x in e]
        urow[ix("x_lag")] = urow[ix("x_lag")] + kcp * c * k.slope
        m[ix("i_ref")] = urow
        m[ix("x_lag")] = xrow
        return be.mat(m)

    def vel_op():
        # u_vel = Kp (pid(e) - der(vf)), e = r - vf; pushed into the CAN line (oldest last);
        # the cylinder reads the oldest entry at the same instant, so it is read first.
        ap, bp, cp, dp = k.pid
        ad, bd, cd, dd = k.der
        m = _eye_rows(n, be)
        e = [N(0)] * n
        e[ix("r")] = N(1)
        e[ix("vf")] = N(-1)
        u = [kp * dp * x for x in e]
        u[ix("x_pid")] = u[ix("x_pid")] + kp * cp
        u[ix("x_der")] = u[ix("x_der")] - kp * cd
        u[ix("vf")] = u[ix("vf")] - kp * dd
        xp = [bp * x for x in e]
        xp[ix("x_pid")] = xp[ix("x_pid")] + ap
        xd = [N(0)] * n
        xd[ix("x_der")] = ad
        xd[ix("vf")] = bd
        m[ix("x_pid")] = xp
        m[ix("x_der")] = xd
        for j in range(k.can_n - 1, 0, -1):
            row = [N(0)] * n
            row[ix(f"can{j - 1}")] = N(1)
            m[ix(f"can{j}")] = row
        m[ix("can0")] = u
        return be.mat(m)

    PI, CY = pi_op(), cyl_op()
    VE = vel_op() if closed else None
    F = be.mat(_eye_rows(n, be))
    for j in range(k.n_cur):
        if j % k.n_cyl == 0:
            # the cylinder reads the CAN line's oldest value, then the new PID output shifts in
            F = be.mul(CY, F)
            if closed:
                F = be.mul(VE, F)
        F = be.mul(period, be.mul(PI, F))
    return F


def _frame(params: Params, branch: int, side: str, gains: Mapping[str, float], be, outer: str):
    pl = _plant(params, branch, side, be, outer)
    return _frame_of(pl, gains), pl.L, pl.k


@dataclass(frozen=True)
class CascadeModel:
    """The lifted linear cascade of one combination.

    ``x[k+1] = A x[k] + B r[k]`` per frame of ``frame`` seconds; ``states`` names the
    coordinates of ``x`` (plant: coil current, filter states, spool, cylinder position,
    speed, filtered speed; the controllers' states; the CAN line); ``reference`` is what
    ``r`` is (``"v_ref"`` km/h with the velocity loop closed, ``"y_ref"`` mm otherwise).
    """

    combination: str
    branch: int
    side: str
    velocity_closed: bool
    frame: float
    periods: int                     # current-loop periods per frame
    gains: Mapping[str, float]
    states: tuple
    A: np.ndarray
    B: np.ndarray
    reference: str

    def output(self, name: str) -> np.ndarray:
        """The row that reads a state (e.g. ``"vf"``, ``"y"``)."""
        row = np.zeros(len(self.states))
        row[self.states.index(name)] = 1.0
        return row

    def poles(self) -> np.ndarray:
        return np.sort_complex(np.linalg.eigvals(self.A))

    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.A))))

    def response(self, r: Sequence[float], x0: np.ndarray | None = None) -> np.ndarray:
        """States at the start of each frame for the reference ``r[k]`` of frame k: ``(len(r)+1, n)``."""
        x = np.zeros(len(self.states)) if x0 is None else np.asarray(x0, float)
        out = [x]
        for rk in r:
            x = self.A @ x + self.B * float(rk)
            out.append(x)
        return np.array(out)


def configured_gains(params: Params, branch: int) -> dict[str, float]:
    return {key: float(params.get_path(key)) for key in gain_keys(branch)}


def lifted_model(params: Params, branch: int, side: str, *, gains: Mapping[str, float] | None = None,
                 outer: str | None = None) -> CascadeModel:
    """The lifted cascade of ``branch`` in region ``1side`` (floats).  ``gains`` overrides
    the configured loop gains; ``outer="cylinder"`` opens the velocity loop (the reference is
    then the cylinder reference in mm), the default closes it where the branch allows."""
    if side not in catalogue.BRANCH_REGIONS.get(branch, ()):
        raise ValueError(f"branch {branch} has no linear region 1{side}")
    outer = outer or ("velocity" if velocity_closed(branch) else "cylinder")
    if outer not in ("velocity", "cylinder") or (outer == "velocity" and not velocity_closed(branch)):
        raise ValueError(f"outer must be 'velocity' or 'cylinder' (branch 4: 'cylinder'), not {outer!r}")
    g = configured_gains(params, branch)
    g.update(gains or {})
    F, L, k = _frame(params, branch, side, g, _Floats, outer)
    dyn = list(L.dynamic)
    A = F[np.ix_(dyn, dyn)]
    B = F[dyn, L.ix("r")]
    frame = k.n_cur * float(params.current.sample_time)
    return CascadeModel(f"branch{branch}.1{side}", branch, side, outer == "velocity", frame, k.n_cur,
                        dict(g), tuple(L.names[i] for i in dyn), A, B,
                        "v_ref" if outer == "velocity" else "y_ref")


def ball_matrix(params: Params, branch: int, side: str, gains: Mapping[str, float], *, outer: str | None = None,
                prec: int = PREC):
    """The lifted matrix ``A`` in arb ball arithmetic (``prec`` bits): an ``arb_mat``
    whose every entry provably holds the exact value for the configured decimals."""
    import flint
    outer = outer or ("velocity" if velocity_closed(branch) else "cylinder")
    with flint.ctx.workprec(prec):
        F, L, _ = _frame(params, branch, side, gains, _Balls, outer)
        dyn = list(L.dynamic)
        from flint import arb_mat
        return arb_mat([[F[i, j] for j in dyn] for i in dyn])


def ball_charpoly(params: Params, branch: int, side: str, gains: Mapping[str, float], *, prec: int = PREC) -> list:
    """The lifted characteristic polynomial ``det(z I - A)``, arb ball coefficients, ascending."""
    return ball_charpolys(params, branch, side, [gains], prec=prec)[0]


def ball_charpolys(params: Params, branch: int, side: str, gain_sets: Sequence[Mapping[str, float]], *,
                   prec: int = PREC) -> list:
    """:func:`ball_charpoly` for several gain sets, the plant map built once."""
    import flint
    from flint import arb_mat
    outer = "velocity" if velocity_closed(branch) else "cylinder"
    with flint.ctx.workprec(prec):
        pl = _plant(params, branch, side, _Balls, outer)
        dyn = list(pl.L.dynamic)
        out = []
        for g in gain_sets:
            F = _frame_of(pl, g)
            out.append(list(arb_mat([[F[i, j] for j in dyn] for i in dyn]).charpoly().coeffs()))
        return out


def matrix_of_gain(params: Params, branch: int, side: str, key: str, gains: Mapping[str, float] | None = None):
    """A fast ``K -> A(K)`` (floats) for one gain of a combination, the others at ``gains``
    (default configured): the plant map is built once and each controller op is affine in its
    gain, so each call composes the frame only."""
    outer = "velocity" if velocity_closed(branch) else "cylinder"
    g = configured_gains(params, branch)
    g.update(gains or {})
    pl = _plant(params, branch, side, _Floats, outer)
    dyn = np.array(pl.L.dynamic)

    def at(k: float) -> np.ndarray:
        return _frame_of(pl, {**g, key: float(k)})[np.ix_(dyn, dyn)]
    return at


# --------------------------------------------------------------------------- stability

#: Bits of the ball arithmetic tried in turn until every comparison is decided.
PRECISIONS = (128, 256, 512)
#: Largest multiplicity of z = 1 deflated from D(z) (the open integrators at zero gain).
MAX_DEFLATE = 3
#: Relative accuracy of the numerical (bisection) bounds.
BISECT_REL = 1e-7
#: Grid points per uncertain key of the numerical robustness scan (the vertices are certified).
ROBUST_GRID = 3


def schur_stable_balls(coeffs_asc: Sequence) -> bool | None:
    """Schur-Cohn-Jury test in ball arithmetic on ``sum c_k z^k`` (arb balls, ascending):
    True when every root provably lies inside the unit circle, False when one provably does
    not, None when a comparison is undecided at the balls' width.  The same recursion as
    :func:`windrower_verify.analysis.certify.schur_stable_poly` (exact), comparison by
    comparison decided or refused."""
    a = list(coeffs_asc)[::-1]          # descending
    while len(a) > 1:
        an, a0 = abs(a[0]), abs(a[-1])
        if a0 < an:
            rev = a[::-1]
            a = [a[0] * x - a[-1] * y for x, y in zip(a, rev)][:-1]
            continue
        if a0 >= an:
            return False
        return None
    return True


def check_certificate(cert: Mapping) -> bool:
    """Re-check a stability certificate of :func:`analyze_cascade` (``char_poly``: ball texts,
    ascending; ``prec``): the Schur-Cohn recursion re-run on the stored balls.  True only
    when it proves every root inside the unit circle."""
    import flint
    from flint import arb
    with flint.ctx.workprec(int(cert["prec"])):
        balls = [arb(t) for t in cert["char_poly"]]
        return schur_stable_balls(balls) is True


def _ball_text(x) -> str:
    return x.str(radius=True, more=True) if hasattr(x, "str") else str(x)


def certify_stable(params: Params, branch: int, side: str, gains: Mapping[str, float]) -> tuple[bool | None, dict]:
    """Stability of the lifted cascade at ``gains``, proved in ball arithmetic: (verdict,
    certificate).  ``None``: undecided at every precision of :data:`PRECISIONS`."""
    import flint
    for prec in PRECISIONS:
        with flint.ctx.workprec(prec):
            cp = ball_charpoly(params, branch, side, gains, prec=prec)
            verdict = schur_stable_balls(cp)
            if verdict is not None:
                texts = [x.str(40, radius=True) for x in cp]
                return verdict, {"method": "arb ball arithmetic: lifted matrix (exact rationals, certified "
                                 "exponentials), its characteristic polynomial, Schur-Cohn-Jury recursion",
                                 "prec": prec, "char_poly": texts}
    return None, {"method": "undecided at every precision", "prec": PRECISIONS[-1], "char_poly": []}


def _frac_of(b) -> Fraction:
    m, e = b.mid().man_exp()
    m, e = int(m), int(e)
    return Fraction(m) * Fraction(2) ** e if e >= 0 else Fraction(m, 2 ** (-e))


def _deflate_one(asc: list):
    """(quotient, remainder) of an ascending ball polynomial by (z - 1)."""
    desc = asc[::-1]
    q = [desc[0]]
    for c in desc[1:]:
        q.append(c + q[-1])
    rem = q.pop()
    return q[::-1], rem


@dataclass(frozen=True)
class GainRange:
    """One loop gain's stable interval alone (its catalogue loop) and inside the cascade."""

    gain_key: str
    gain: float
    loop: str                            # the catalogue entry of the loop alone
    alone: tuple                         # (lo, hi), None = unbounded
    alone_methods: tuple
    cascade: tuple                       # (lo, hi) with every other gain at its configured value
    cascade_exact: tuple
    method: str                          # how the cascade interval was computed
    note: str = ""
    empty: bool = False                  # no stable gain found (the others as configured)

    def contains(self, k: float) -> bool:
        if self.empty:
            return False
        lo, hi = self.cascade
        return (lo is None or k > lo) and (hi is None or k < hi)

    def to_dict(self) -> dict:
        return {"gain_key": self.gain_key, "gain": self.gain, "loop": self.loop, "alone": list(self.alone),
                "alone_methods": list(self.alone_methods), "cascade": list(self.cascade),
                "cascade_exact": list(self.cascade_exact), "method": self.method, "note": self.note,
                "empty": self.empty, "inside": self.contains(self.gain)}


def _affine_once(branch: int, key: str) -> bool:
    """Whether the lifted matrix is affine (rank-one) in this gain: its controller runs once
    per frame (the cylinder compensator, the velocity PID); Kpi runs every current period."""
    return key != "current.kpi"


def _engine_interval(params: Params, cid: str, branch: int, side: str, key: str, gains: Mapping[str, float]):
    """The cascade interval of an affine gain through :func:`exact_range.interval_of`:
    ``c(z, K) = D(z) + K N(z)`` with ``D`` the lifted characteristic polynomial at K = 0 and
    ``N`` at K = 1 less D, both in ball arithmetic; exact z = 1 roots of D (the loop's
    integrator left open at K = 0) deflated, the midpoints (of balls of radius < 2^-200
    relative) handed to the engine as exact rationals."""
    import flint
    from . import exact_range
    prec = PRECISIONS[1]
    with flint.ctx.workprec(prec):
        c0, c1, c2 = ball_charpolys(params, branch, side, [{**gains, key: x} for x in (0.0, 1.0, 2.0)], prec=prec)
        num = [a - b for a, b in zip(c1, c0)]
        if not all((x2 - x0 - 2 * x1).contains(0) for x2, x0, x1 in zip(c2, c0, num)):
            raise ArithmeticError(f"the lifted cascade is not affine in {key}")
        quot, m = c0, 0
        while m < MAX_DEFLATE:
            q, rem = _deflate_one(quot)
            if not rem.contains(0):
                break
            quot, m = q, m + 1
        den = [_frac_of(x) for x in quot]
        for _ in range(m):                       # times (z - 1), exactly
            den = [-den[0]] + [den[i - 1] - den[i] for i in range(1, len(den))] + [den[-1]]
        numf = [_frac_of(x) for x in num]
    gi = exact_range.interval_of(den[::-1], numf[::-1], float(gains[key]), name=f"cascade.{cid}", gain_key=key)
    exact = tuple(_short_exact(t) for t in (gi.lower_exact, gi.upper_exact))
    note = (f"z = 1 is a {m}-fold root of D(z) (the integrators this gain closes)" if m else "") + \
        (f"; {gi.note}" if gi.note else "")
    return (gi.lower, gi.upper), exact, \
        f"exact engine on the lifted polynomial ({', '.join(str(x) for x in gi.methods)})", note.strip("; "), gi.empty


def _poly_engine_interval(params: Params, cid: str, branch: int, side: str, key: str, gains: Mapping[str, float]):
    """The cascade interval of a gain whose controller runs ``m`` times per frame (Kpi: the
    current PI, ``n_cur`` periods per frame): the lifted matrix is a product of ``m`` factors
    affine in the gain, so ``c(z, K) = sum_{j <= m} K^j C_j(z)``.  The ``C_j`` are interpolated
    from the ball characteristic polynomials at K = 0..m (the (m+1)-th difference at K = m+1
    checked to contain 0: the degree is no higher), the exact z = 1 roots of ``C_0`` (the
    integrators open at K = 0) deflated as in :func:`_engine_interval`, the midpoints (balls
    of radius < 2^-200 relative) handed to :func:`exact_range.interval_of_polynomial` as exact
    rationals."""
    import flint
    from flint import fmpq, fmpq_mat
    from . import exact_range
    m = _consts(params, branch, side, _Floats).n_cur
    prec = PRECISIONS[1]
    with flint.ctx.workprec(prec):
        cps = ball_charpolys(params, branch, side, [{**gains, key: float(x)} for x in range(m + 2)], prec=prec)
        diffs = cps
        for _ in range(m + 1):
            diffs = [[a - b for a, b in zip(hi, lo)] for lo, hi in zip(diffs[:-1], diffs[1:])]
        if not all(x.contains(0) for x in diffs[0]):
            raise ArithmeticError(f"the lifted cascade is not a polynomial of degree {m} in {key}")
        quot, mult = cps[0], 0
        while mult < MAX_DEFLATE:
            q, rem = _deflate_one(quot)
            if not rem.contains(0):
                break
            quot, mult = q, mult + 1
        c0 = [_frac_of(x) for x in quot]
        for _ in range(mult):                     # times (z - 1), exactly
            c0 = [-c0[0]] + [c0[i - 1] - c0[i] for i in range(1, len(c0))] + [c0[-1]]
        at = [c0] + [[_frac_of(x) for x in cp] for cp in cps[1:m + 1]]   # c(z, k) ascending, k = 0..m
    Vinv = fmpq_mat([[fmpq(k ** j) for j in range(m + 1)] for k in range(m + 1)]).inv()
    n = len(at[0])
    cols = [[fmpq(at[k][i].numerator, at[k][i].denominator) for k in range(m + 1)] for i in range(n)]
    coeffs = []                                   # coeffs[j]: C_j(z), highest power first
    for j in range(m + 1):
        asc = [sum((Vinv[j, k] * cols[i][k] for k in range(m + 1)), fmpq(0)) for i in range(n)]
        coeffs.append([Fraction(int(c.p), int(c.q)) for c in reversed(asc)])
    gi = exact_range.interval_of_polynomial(coeffs, float(gains[key]), name=f"cascade.{cid}", gain_key=key)
    exact = tuple(_short_exact(t) for t in (gi.lower_exact, gi.upper_exact))
    note = (f"c(z, K) of degree {m} in this gain (the current PI runs {m} times per frame)"
            + (f"; z = 1 is a {mult}-fold root of C_0(z) (the integrators open at zero gain)" if mult else ""))
    return (gi.lower, gi.upper), exact, \
        f"exact engine on the lifted polynomial, degree {m} in the gain ({', '.join(str(x) for x in gi.methods)})", \
        note, gi.empty


def _bisect_interval(params: Params, branch: int, side: str, key: str, gains: Mapping[str, float]):
    """The stable interval of a gain by eigenvalues of the lifted matrix (only where the exact
    path :func:`_poly_engine_interval` declines): from the configured
    gain, doubling out to the first unstable gain on each side (down to 0), then bisection to
    :data:`BISECT_REL`.  Checked numerically, not proved."""
    k0 = float(gains[key])
    at = matrix_of_gain(params, branch, side, key, gains)

    def stable(k):
        return float(np.max(np.abs(np.linalg.eigvals(at(k))))) < 1.0
    if not stable(k0):
        return (None, None), (None, None), ("checked numerically: unstable at the configured gain, no "
                                            "interval searched"), "", True
    hi_ok, hi_bad = k0, None
    k = k0
    for _ in range(12):
        k *= 2.0
        if not stable(k):
            hi_bad = k
            break
        hi_ok = k
    lo_ok, lo_bad = k0, 0.0
    k = k0
    for _ in range(12):
        k /= 2.0
        if not stable(k):
            lo_bad = k
            break
        lo_ok = k
    else:
        lo_ok, lo_bad = k, 0.0

    def bis(ok, bad):
        while abs(ok - bad) > BISECT_REL * max(abs(ok), 1e-300):
            mid = 0.5 * (ok + bad)
            ok, bad = (mid, bad) if stable(mid) else (ok, mid)
        return 0.5 * (ok + bad)
    upper = None if hi_bad is None else bis(hi_ok, hi_bad)
    lower = bis(lo_ok, lo_bad) if lo_bad > 0 else 0.0
    return (lower, upper), (None, None), ("checked numerically: eigenvalues of the lifted matrix, bisection to "
                                          f"{BISECT_REL:g} (the fallback where the exact path of "
                                          "_poly_engine_interval declines; the note says why)"), \
        ("lower bound 0: at zero gain the loop's integrator is open" if lower == 0.0 else ""), False


def gain_ranges(params: Params, branch: int, side: str) -> tuple[GainRange, ...]:
    """Every gain's interval alone and inside the cascade (:func:`gain_range` per gain key)."""
    return tuple(gain_range(params, branch, side, key) for key in gain_keys(branch))


def gain_range(params: Params, branch: int, side: str, key: str) -> GainRange:
    """One gain's interval alone (its catalogue loop) and inside the cascade, the other gains configured."""
    from . import exact_range
    cid = f"branch{branch}.1{side}"
    gains = configured_gains(params, branch)
    if key not in gains:
        raise ValueError(f"{key} is not a gain of the combination {cid} (its gains: {', '.join(gains)})")
    loop = GAIN_ENTRIES.get(key, f"cylinder.branch{branch}.{side}")
    if key == "current.kpi" and not params.sim.current.measurement_filter:
        loop = "current"
    gi = exact_range.gain_interval(catalogue.get(loop).params_for(params), loop)
    if _affine_once(branch, key):
        itv, exact, method, note, empty = _engine_interval(params, cid, branch, side, key, gains)
    else:
        try:
            itv, exact, method, note, empty = _poly_engine_interval(params, cid, branch, side, key, gains)
        except (ValueError, ArithmeticError) as exc:      # the exact path declined: numerical, said so
            itv, exact, method, note, empty = _bisect_interval(params, branch, side, key, gains)
            note = "; ".join(filter(None, [note, f"exact path declined: {exc}"]))
    return GainRange(key, gains[key], loop, (gi.lower, gi.upper), tuple(gi.methods), itv, exact, method, note,
                     empty)


# --------------------------------------------------------------------------- robustness

def loop_entries(branch: int, side: str, params: Params) -> tuple[str, ...]:
    """The catalogue loops a combination puts together (current, cylinder, velocity)."""
    cur = "current.with_filter" if params.sim.current.measurement_filter else "current"
    out = [cur, f"cylinder.branch{branch}.{side}"]
    if velocity_closed(branch):
        out.append("velocity.with_delay")
    return tuple(out)


def robust_box(params: Params, branch: int, side: str) -> tuple[dict, tuple]:
    """(box, left out): the declared uncertainty of the combination's catalogue loops,
    ``key -> (lo, hi)``, for the keys the lifted model contains; and the declared keys it
    does not contain (Eq. 12's delay: the cascade's drivetrain is the simulation's)."""
    keys = set(combination_keys(branch, side))
    box, left = {}, []
    for name in loop_entries(branch, side, params):
        for key, rel_key in catalogue.get(name).uncertain:
            if key not in keys:
                left.append(key)
                continue
            v, r = float(params.get_path(key)), float(params.get_path(rel_key))
            box[key] = (v * (1 - r), v * (1 + r))
    return box, tuple(sorted(set(left)))


@dataclass(frozen=True)
class CascadeRobust:
    """Stability of the lifted cascade over the declared box at the configured gains."""

    box: Mapping[str, tuple]
    left_out: tuple
    vertices_certified: int              # vertices whose stability is proved
    vertices: int
    grid_points: int                     # points of the numerical grid (vertices included)
    worst_spectral_radius: float
    worst_case: Mapping[str, float]
    stable: bool | None                  # True: every vertex proved and every grid point stable
    method: str

    def to_dict(self) -> dict:
        return {"box": {k: list(v) for k, v in self.box.items()}, "left_out": list(self.left_out),
                "vertices_certified": self.vertices_certified, "vertices": self.vertices,
                "grid_points": self.grid_points, "worst_spectral_radius": self.worst_spectral_radius,
                "worst_case": dict(self.worst_case), "stable": self.stable, "method": self.method}


def robust_stability(params: Params, branch: int, side: str) -> CascadeRobust:
    """The lifted cascade at the configured gains for the plants of the declared box: the
    vertices proved stable in ball arithmetic (:func:`certify_stable`), a grid of
    :data:`ROBUST_GRID` points per key (vertices included) checked by eigenvalues.  Between
    grid points this is numerical, not a proof; the method says so."""
    import itertools
    box, left = robust_box(params, branch, side)
    keys = sorted(box)
    gains = configured_gains(params, branch)
    axes = [np.linspace(box[k][0], box[k][1], ROBUST_GRID) for k in keys]
    worst, worst_at = -1.0, {}
    n_cert, n_vert, n_pts = 0, 0, 0
    undecided = False
    for point in itertools.product(*axes):
        values = dict(zip(keys, (float(x) for x in point)))
        # the box lies inside the keys' declared domains: no re-validation between keys
        p = params.with_overrides(values, check_domain=False) if values else params
        rho = lifted_model(p, branch, side, gains=gains).spectral_radius()
        n_pts += 1
        if rho > worst:
            worst, worst_at = rho, values
        vertex = all(v in (box[k][0], box[k][1]) for k, v in values.items())
        if vertex:
            n_vert += 1
            verdict, _ = certify_stable(p, branch, side, gains)
            n_cert += verdict is True
            undecided |= verdict is None
    stable = (n_cert == n_vert and worst < 1.0) if not undecided else None
    if n_cert < n_vert and not undecided:
        stable = False
    return CascadeRobust(box, left, n_cert, n_vert, n_pts, worst, worst_at, stable,
                         f"the {n_vert} vertices of the box proved in ball arithmetic; {n_pts} grid points "
                         f"({ROBUST_GRID} per key) checked by eigenvalues; between grid points numerical, not a proof")


# --------------------------------------------------------------------------- time scales

def _s_of(z: complex, dt: float) -> complex:
    z = complex(z)
    return complex(np.log(z)) / dt if z != 0 else complex(-np.inf)


@dataclass(frozen=True)
class TimeScales:
    """The cascade's dominant pole against each loop's own (the time-scale separation).

    Rates are ``-Re(s)`` (1/s) of the dominant pole (largest ``|z|``), ``s = ln(z)/T``.
    ``separation`` the ratios of the loops' own rates, inner over outer;
    ``cascade_over_outer`` the cascade's dominant rate over the outermost loop's own: 1 when
    the inner loops leave the slowest pole where the loop alone puts it."""

    loops: Mapping[str, Mapping]          # name -> {"z": [re, im], "dt": T, "rate": r}
    cascade: Mapping                      # {"z": [re, im], "dt": frame, "rate": r}
    separation: Mapping[str, float]
    cascade_over_outer: float

    def to_dict(self) -> dict:
        return {"loops": {k: dict(v) for k, v in self.loops.items()}, "cascade": dict(self.cascade),
                "separation": dict(self.separation), "cascade_over_outer": self.cascade_over_outer}


def _dominant(poles, dt) -> dict:
    p = np.asarray(poles, dtype=complex)
    z = p[int(np.argmax(np.abs(p)))]
    return {"z": [float(z.real), float(z.imag)], "dt": float(dt), "rate": float(-_s_of(z, dt).real)}


def time_scales(params: Params, model: CascadeModel) -> TimeScales:
    import warnings
    from scipy.signal import BadCoefficients
    names = loop_entries(model.branch, model.side, params)
    own = {}
    for name in names:
        with warnings.catch_warnings():      # ZOH(Gs Gf)'s ~1e-17 leading numerator coefficient (models.plants.zoh)
            warnings.simplefilter("ignore", BadCoefficients)
            lm = catalogue.get(name).loop_model(params)
            own[name] = _dominant(lm.poles(), lm.dt)
    cas = _dominant(model.poles(), model.frame)
    rates = [own[n]["rate"] for n in names]
    sep = {f"{names[i]}/{names[i + 1]}": (rates[i] / rates[i + 1] if rates[i + 1] > 0 else float("inf"))
           for i in range(len(names) - 1)}
    outer = rates[-1]
    return TimeScales(own, cas, sep, cas["rate"] / outer if outer > 0 else float("inf"))


# --------------------------------------------------------------------------- one record

@dataclass(frozen=True)
class CombinationResult:
    """The lifted cascade of one combination, analysed."""

    combination: str
    branch: int
    region: str
    velocity_closed: bool
    frame: float
    order: int
    gains: Mapping[str, float]
    spectral_radius: float
    stable: bool | None                  # proved (ball arithmetic) at the configured gains
    certificate: Mapping
    intervals: tuple                     # GainRange per gain key
    robust: CascadeRobust | None
    time_scales: TimeScales
    keys: tuple

    def to_dict(self) -> dict:
        return {"combination": self.combination, "branch": self.branch, "region": self.region,
                "velocity_closed": self.velocity_closed, "frame": self.frame, "order": self.order,
                "gains": dict(self.gains), "spectral_radius": self.spectral_radius, "stable": self.stable,
                "certificate": dict(self.certificate), "intervals": {g.gain_key: g.to_dict() for g in self.intervals},
                "robust": None if self.robust is None else self.robust.to_dict(),
                "time_scales": self.time_scales.to_dict(), "keys": list(self.keys)}


def analyze_combination(params: Params, branch: int, side: str, *, robust: bool = True) -> CombinationResult:
    model = lifted_model(params, branch, side)
    gains = configured_gains(params, branch)
    verdict, cert = certify_stable(params, branch, side, gains)
    return CombinationResult(model.combination, branch, f"1{side}", model.velocity_closed, model.frame,
                             len(model.states), gains, model.spectral_radius(), verdict, cert,
                             gain_ranges(params, branch, side),
                             robust_stability(params, branch, side) if robust else None,
                             time_scales(params, model), combination_keys(branch, side))


@dataclass(frozen=True)
class CascadeLinear:
    """The results document's ``cascade.linear``: every combination."""

    combinations: Mapping[str, CombinationResult]

    def to_dict(self) -> dict:
        return {"method": ("lifted multi-rate model of the reference cascade's linear part per branch and valve "
                           "region (analysis.cascade); stability proved in ball arithmetic at the configured gains"),
                "combinations": {k: v.to_dict() for k, v in self.combinations.items()}}


_MEMO: dict = {}
_MEMO_SIZE = 4


def analyze_cascade(params: Params, *, robust: bool = True) -> CascadeLinear:
    """Every combination of :func:`combinations` analysed (pure; no output).  The last few
    configurations' records are kept (a frozen record of a pure function: the gate, the
    document and the tests ask for the same configuration several times)."""
    from ..cache import memo, untraced
    from ..config import config_hash
    return memo(_MEMO, (config_hash(untraced(params)), robust), params,
                lambda: CascadeLinear({cid: analyze_combination(params, b, s, robust=robust)
                                       for cid, b, s in combinations()}), _MEMO_SIZE)


# --------------------------------------------------------------------------- Eq. 12

#: Length of the step response the reduction reads (s): many times Eq. 12's time constant.
EQ12_DURATION = 10.0


@dataclass(frozen=True)
class Eq12Reduction:
    """The linearised cascade from the velocity module's output (the cylinder reference, in
    Gv's input unit, over the CAN bus) to the filtered speed, reduced to first order plus
    delay as Sec. 2.6 identified Gv: the delay by the Ziegler-Nichols tangent of the step
    response (:func:`windrower_verify.sim.identify.tangent_delay`), the gain as the exact DC
    gain of the lifted model, the time constant as the 63.2 % time less the delay."""

    combination: str
    gain: float
    time_constant: float
    delay: float
    can_delay: float
    kappa_eq12: float                 # Eq. 13's index of Eq. 12 on the cascade's step response
    kappa_reduced: float              # ... of the reduced model
    paper: Mapping[str, float]        # Eq. 12's gain, time constant, delay (the config)

    def to_dict(self) -> dict:
        return {"combination": self.combination, "gain": self.gain, "time_constant": self.time_constant,
                "delay": self.delay, "can_delay": self.can_delay, "kappa_eq12": self.kappa_eq12,
                "kappa_reduced": self.kappa_reduced, "paper": dict(self.paper),
                "method": ("step of the lifted cascade (branch 1, region 1A, velocity loop open) from the velocity "
                           "module's output through the CAN delay to the filtered speed; delay: Ziegler-Nichols "
                           "tangent; gain: exact DC gain; time constant: 63.2 % time less the delay")}


def eq12_reduction(params: Params, branch: int = 1, side: str = "A") -> Eq12Reduction:
    from ..sim import identify
    model = lifted_model(params, branch, side, outer="cylinder")
    T = model.frame
    n = int(round(EQ12_DURATION / T))
    can_n = int(round(float(params.sim.vehicle.can_delay) / float(params.velocity.sample_time)))
    unit = float(params.velocity.input_unit_mm)
    u = np.where(np.arange(n) >= can_n, unit, 0.0)          # one unit of Gv's input, over the CAN bus
    X = model.response(u)[:n]
    vf = X[:, model.states.index("vf")]
    t = np.arange(n) * T
    dc = np.linalg.solve(np.eye(len(model.states)) - model.A, model.B)[model.states.index("vf")] * unit
    delay = identify.tangent_delay(t, vf, 0.0)
    k63 = int(np.argmax(vf >= 0.632 * dc))
    t63 = t[k63 - 1] + (0.632 * dc - vf[k63 - 1]) / (vf[k63] - vf[k63 - 1]) * T
    tau = float(t63 - delay)
    v = params.velocity
    ones = np.ones(n)
    y_eq12 = identify.simulate_fopdt(t, ones, float(v.plant_gain), float(v.time_constant), float(v.delay), u0=0.0)
    y_red = identify.simulate_fopdt(t, ones, float(dc), tau, float(delay), u0=0.0)
    return Eq12Reduction(model.combination, float(dc), tau, float(delay), can_n * float(v.sample_time),
                         identify.kappa(vf, y_eq12), identify.kappa(vf, y_red),
                         {"gain": float(v.plant_gain), "time_constant": float(v.time_constant), "delay": float(v.delay)})
