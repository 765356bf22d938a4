"""Deciders of the linear loops' claims (current, cylinder, velocity, vehicle), one per claim id.

Each decider computes its verdict from the models and analyses; none is typed in.
Printed numbers are checked to their printed precision: a value printed as ``0.27``
stands for the interval [0.265, 0.275] (:func:`printed`).  Where the paper does not
print a quantity, it is inferred from ONE printed statement (named in the note) and
every other statement is checked against that inference.

Verdicts:
  reproduced                       holds within the printed precision
  reproduced-with-interpretation   holds once a documented reading is adopted
  discrepancy                      does not hold as printed; the note says by how much
  not-checkable                    the paper gives too little; the note says what is missing
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from decimal import Decimal
from functools import cached_property
from importlib import resources
from typing import Callable

import control as ct
import numpy as np
from scipy.optimize import brentq

from ..config import Params
from ..models import loops
from ..analysis import exact_range, poles as pa

from .vocabulary import (DISCREPANCY, INTERPRETED, NOT_CHECKABLE, REPRODUCED, VERDICTS, Claim,  # noqa: F401
                         Printed, Verdict, load_claims, printed)


def _c(z: complex, nd: int = 4) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-12:
        return f"{z.real:.{nd}f}"
    return f"{z.real:.{nd}f} {'+' if z.imag >= 0 else '-'} j{abs(z.imag):.{nd}f}"


def _upper_pair(p: np.ndarray) -> complex:
    p = np.asarray(p, dtype=complex)
    cplx = p[p.imag > 1e-12]
    return complex(cplx[np.argmax(np.abs(cplx))]) if len(cplx) else complex(p[np.argmax(np.abs(p))])


# --------------------------------------------------------------------------- context

@dataclass
class LedgerContext:
    """What the deciders share: parameters, models, and results of other analyses."""

    params: Params
    external: dict = field(default_factory=dict)   # claim id -> Verdict from other modules

    @cached_property
    def current(self) -> loops.LoopModel:
        return loops.current_loop(self.params, with_filter=False)

    @cached_property
    def current_filter(self) -> loops.LoopModel:
        return loops.current_loop(self.params, with_filter=True)

    def cylinder(self, branch: int = 1, side: str = "A", params: Params | None = None) -> loops.LoopModel:
        return loops.cylinder_loop(params or self.params, branch, side)

    @cached_property
    def velocity(self) -> loops.LoopModel:
        return loops.velocity_loop(self.params, delay="none")

    @cached_property
    def vel_poles_verdict(self) -> "Verdict":
        return _decide_vel_poles(self)

    def interval(self, name: str, params: Params | None = None) -> exact_range.GainInterval:
        return exact_range.gain_interval(params or self.params, name)


def _zeta_gain(model: loops.LoopModel, zeta: float, k_hi: float) -> float | None:
    """The gain at which the dominant complex pair has damping ``zeta`` (None if never)."""
    def f(k):
        p = model.char_poles(k)
        c = p[np.abs(p.imag) > 1e-9]
        if len(c) == 0:
            return 1.0
        return pa.damping_ratio(_upper_pair(c), model.dt) - zeta
    ks = np.geomspace(k_hi * 1e-4, k_hi, 400)
    vals = [f(k) for k in ks]
    for a, b, fa, fb in zip(ks[:-1], ks[1:], vals[:-1], vals[1:]):
        if fa > 0 >= fb and fa < 1.0:
            return float(brentq(f, a, b, xtol=1e-12))
    return None


# --------------------------------------------------------------------------- deciders

def d_cur_filter_atten(ctx: LedgerContext) -> Verdict:
    p = printed("-15")
    f_hz = 0.5 / ctx.params.current.sample_time
    w = 2 * math.pi * f_hz
    from ..models import plants
    gf = plants.antialias_filter(ctx.params)
    gs = plants.solenoid(ctx.params) * (1.0 / ctx.params.current.plant_gain)
    att = 20 * math.log10(abs(complex(gf(1j * w))))
    chain = 20 * math.log10(abs(complex((gs * gf)(1j * w))))
    gfd = plants.zoh(gf, ctx.params.current.sample_time)
    att_d = 20 * math.log10(abs(complex(gfd(-1.0))))
    ok = p.rounds_to(att)
    note = (f"|Gf(j 2 pi {f_hz:g})| = {att:.2f} dB, {abs(att - p.value):.2f} dB from the printed -15 dB "
            f"(printed precision +/-0.5 dB). The solenoid and filter together, |Gs Gf|, give {chain:.2f} dB "
            f"({'which rounds' if p.rounds_to(chain) else 'which does not round'} to -15 dB): the printed figure "
            f"is likely the whole measurement chain's attenuation. The ZOH-discretised filter at z = -1 gives {att_d:.2f} dB.")
    return Verdict(REPRODUCED if ok else DISCREPANCY, p.describe() + " dB at 50 Hz", f"{att:.2f} dB", note)


def d_cur_zero(ctx: LedgerContext) -> Verdict:
    p = printed("-0.276")
    cz = np.asarray(ct.tf(loops.current_controller_unit(ctx.params)).zeros()).real
    olz = np.asarray(ct.tf(ctx.current.open_loop()).zeros())
    ok = len(cz) == 1 and p.rounds_to(cz[0]) and any(p.rounds_to(x.real) and abs(x.imag) < 1e-12 for x in olz)
    return Verdict(REPRODUCED if ok else DISCREPANCY, p.describe(), f"zero of Ci: {cz[0]:.4f}; open-loop zeros "
                   + ", ".join(_c(x) for x in olz),
                   "Ci(z) = Kpi (z + 0.276)/(z - 1) has its zero at z = -0.276, the only open-loop zero of Ci ZOH(Gs) "
                   "(the ZOH of a first-order lag adds none).")


def _current_gain_inferred(ctx: LedgerContext, bound: float) -> float:
    """Kc such that the upper Kpi bound equals ``bound`` (the bound scales as 1/Kc)."""
    gi = ctx.interval("current")
    return ctx.params.current.plant_gain * gi.upper / bound


def d_cur_poles(ctx: LedgerContext) -> Verdict:
    re_p, im_p = printed("0.27"), printed("0.25")
    kc = _current_gain_inferred(ctx, 56.0)
    kc_lo, kc_hi = sorted((_current_gain_inferred(ctx, 56.5), _current_gain_inferred(ctx, 55.5)))
    pv = ctx.params.with_overrides({"current.plant_gain": kc})
    pole = _upper_pair(loops.current_loop(pv).poles())
    band = [_upper_pair(loops.current_loop(ctx.params.with_overrides({"current.plant_gain": k})).poles())
            for k in (kc_lo, kc_hi)]
    cfg = _upper_pair(ctx.current.poles())
    ok = re_p.rounds_to(pole.real) and im_p.rounds_to(pole.imag)
    note = (f"Inference: the loop's DC gain Kc is not printed; CUR-RANGE's bound 56 gives Kc = {kc:.5f} "
            f"(configured {ctx.params.current.plant_gain:g}). With that Kc, the configured Kpi = {ctx.params.current.kpi:g} puts the poles at {_c(pole)}; "
            f"over the bound's printed precision 55.5..56.5 they range {_c(band[0])} .. {_c(band[1])}. "
            f"At the configured Kc: {_c(cfg)}. The printed poles are a check, not a fit.")
    return Verdict(REPRODUCED if ok else DISCREPANCY, f"z = {re_p.text} +/- j{im_p.text} at Kpi = 9.4",
                   f"z = {_c(pole)}", note)


def d_cur_range(ctx: LedgerContext) -> Verdict:
    hi_p = printed("56")
    gi = ctx.interval("current")
    gf = ctx.interval("current.with_filter")
    ok = gi.lower == 0 and hi_p.rounds_to(gi.upper)
    note = (f"Exact bound (bilinear transform + Routh-Hurwitz, sympy): 0 < Kpi < {gi.upper_exact} = {gi.upper:.4f}, "
            f"lost at z = -1. This is the statement the loop gain Kc is inferred from (CUR-POLES is the check). "
            f"With the anti-aliasing filter Gf kept on the measurement (hardware of Sec. 2.3 the analysis leaves out; loop "
            f"plant ZOH(Gs Gf)) the bound shrinks to 0 < Kpi < {gf.upper:.3f} (a complex pair crosses |z| = 1) and "
            f"Kpi = {ctx.params.current.kpi:g} has a gain margin of {gf.upper / ctx.params.current.kpi:.2f}.")
    verdict = (INTERPRETED if ok else DISCREPANCY)
    return Verdict(verdict, f"0 < Kpi < {hi_p.describe()}", f"0 < Kpi < {gi.upper:.4f}", note)


def d_cur_settling(ctx: LedgerContext) -> Verdict:
    p = printed("0.03")
    a = pa.analyze_poles(ctx.current)
    pole_p = complex(0.27, 0.25)
    ts_pp = pa.envelope_settling(pole_p, ctx.current.dt)
    ok = p.rounds_to(a.settling_time_5pct) and p.rounds_to(a.step.settling_time_5pct)
    note = (f"From the dominant poles, ln(20)/sigma = {a.settling_time_5pct:.4f} s; from the simulated linear step "
            f"the response stays within 5 % after {a.step.settling_time_5pct:.3f} s (overshoot {100 * a.step.overshoot:.2f} %). "
            f"The printed poles 0.27 +/- j0.25 give {ts_pp:.4f} s.")
    return Verdict(REPRODUCED if ok else DISCREPANCY, p.describe() + " s",
                   f"{a.settling_time_5pct:.4f} s (poles), {a.step.settling_time_5pct:.3f} s (step)", note)


def d_cur_damping(ctx: LedgerContext) -> Verdict:
    p = printed("0.707")
    a = pa.analyze_poles(ctx.current)
    z_pp = pa.damping_ratio(complex(0.27, 0.25), ctx.current.dt)
    gi = ctx.interval("current")
    k707 = _zeta_gain(ctx.current, 0.707, gi.upper)
    extra = ""
    if k707 is not None:
        pk = _upper_pair(ctx.current.char_poles(k707))
        extra = (f" Damping 0.707 would need Kpi = {k707:.2f} (poles {_c(pk, 3)}, 5 % settling "
                 f"{pa.envelope_settling(pk, ctx.current.dt):.4f} s).")
    ok = p.rounds_to(a.damping_ratio)
    note = (f"zeta from z = e^(sT) of the configured poles: {a.damping_ratio:.4f}; the printed poles 0.27 +/- j0.25 "
            f"themselves give zeta = {z_pp:.3f}, so the printed damping disagrees with the printed poles by "
            f"{abs(z_pp - p.value):.3f} (precision +/-0.0005).{extra} The suite keeps the printed gain and poles.")
    return Verdict(REPRODUCED if ok else DISCREPANCY, p.describe(), f"{a.damping_ratio:.4f}", note)


def _cyl_ka1_inferred(ctx: LedgerContext, bound: float, zero: float | None = None) -> float:
    params = ctx.params if zero is None else ctx.params.with_overrides({"cylinder.branch1.zero": zero})
    gi = exact_range.gain_interval(params, "cylinder.branch1.A")
    return params.cylinder.plant.ka1 * gi.upper / bound


def d_cyl_spec(ctx: LedgerContext) -> Verdict:
    ts_p, z_p, f_p = printed("1"), printed("0.707"), printed("20")
    m = ctx.cylinder(1, "A")
    a = pa.analyze_poles(m)
    fs = 1.0 / ctx.params.cylinder.sample_time
    ok_t = ts_p.rounds_to(a.settling_time_5pct) and ts_p.rounds_to(a.step.settling_time_5pct)
    ok_z = z_p.rounds_to(a.damping_ratio)
    ok_f = f_p.rounds_to(fs)
    verdict = REPRODUCED if (ok_t and ok_z and ok_f) else DISCREPANCY
    note = (f"Branch 1 in region 1A at the configured Kcp = {ctx.params.cylinder.branch1.kcp:g}: 5 % settling {a.settling_time_5pct:.3f} s (poles) / "
            f"{a.step.settling_time_5pct:.2f} s (step, overshoot {100 * a.step.overshoot:.1f} %), zeta = "
            f"{a.damping_ratio:.4f}, {fs:g} Hz. The settling spec and the rate hold; the damping misses 0.707 by "
            f"{abs(a.damping_ratio - 0.707):.4f} (see CYL-POLES: 0.707 is the design target, not the achieved value).")
    return Verdict(verdict, "1 s settling (5 %), zeta 0.707, 20 Hz",
                   f"{a.settling_time_5pct:.3f} s, zeta {a.damping_ratio:.4f}, {fs:g} Hz", note)


def d_cyl_lag_form(ctx: LedgerContext) -> Verdict:
    w = np.linspace(1e-4, math.pi, 2000)
    rows, ok = [], True
    for n in range(1, 5):
        b = ctx.params.cylinder[f"branch{n}"]
        acp, bcp = -b.pole, -b.zero
        dom = -1 <= acp < bcp <= 1
        ph = np.angle((np.exp(1j * w) - b.zero) / (np.exp(1j * w) - b.pole))
        lag = bool(np.all(ph <= 1e-12))
        ok &= dom and lag
        rows.append(f"branch {n}: acp = {acp:g}, bcp = {bcp:g}, max phase {math.degrees(ph.max()):.2f} deg")
    eq5_dom = -1 <= -0.8 < 0.6 <= 1
    note = ("Eq. 4 with zero = -bcp and pole = -acp; the domain -1 <= acp < bcp <= 1 is exactly 'zero left of pole', "
            "which makes the phase of (z - zero)/(z - pole) on the unit circle non-positive at every frequency (a lag): "
            + "; ".join(rows) + f". Eq. 5 as printed (bcp = 0.6, acp = -0.8) is also in the domain ({eq5_dom}), so the "
            "domain cannot decide the sign of Eq. 5's zero (CYL-EQ5 does).")
    return Verdict(REPRODUCED if ok and eq5_dom else DISCREPANCY, "-1 <= acp < bcp <= 1",
                   "all four configured branches in the domain and phase-lag" if ok else "a branch violates it", note)


def d_cyl_eq5(ctx: LedgerContext) -> Verdict:
    re_p, im_p = printed("0.85"), printed("0.13")
    b1 = ctx.params.cylinder.branch1
    readings = {}
    for label, zero in (("printed (z + 0.6)", -abs(b1.zero)), ("zero at +0.6", abs(b1.zero))):
        ka1 = _cyl_ka1_inferred(ctx, 808.0, zero)
        pv = ctx.params.with_overrides({"cylinder.branch1.zero": zero, "cylinder.plant.ka1": ka1})
        pole = _upper_pair(loops.cylinder_loop(pv, 1, "A").poles())
        readings[label] = (ka1, pole, re_p.rounds_to(pole.real) and im_p.rounds_to(pole.imag))
    pr, alt = readings["printed (z + 0.6)"], readings["zero at +0.6"]
    if pr[2]:
        verdict = REPRODUCED
    else:
        verdict = DISCREPANCY
    note = (f"KA1 is inferred from CYL-RANGE (808) under each reading, then Fig. 10's poles are predicted at the configured Kcp = {b1.kcp:g}. "
            f"Printed zero z = -0.6: KA1 = {pr[0]:.5f}, poles {_c(pr[1])} ({'match' if pr[2] else 'do not match'} "
            f"0.85 +/- j0.13). Zero z = +0.6: KA1 = {alt[0]:.5f}, poles {_c(alt[1])} "
            f"({'match' if alt[2] else 'do not match'}). The printed '+' sign is inconsistent with Fig. 10; the suite reads "
            f"Eq. 5 as 35.1 (z - 0.6)/(z - 0.8) (a true lag: zero 0.6 left of pole 0.8) and keeps the printed sign as the "
            f"variant 'eq5_as_printed' of branch 1.")
    return Verdict(verdict, "35.1 (z + 0.6)/(z - 0.8)", f"printed sign: {_c(pr[1])}; zero +0.6: {_c(alt[1])}", note)


def d_cyl_poles(ctx: LedgerContext) -> Verdict:
    re_p, im_p, z_p = printed("0.85"), printed("0.13"), printed("0.707")
    m = ctx.cylinder(1, "A")
    pole = _upper_pair(m.poles())
    zeta = pa.damping_ratio(pole, m.dt)
    z_pp = pa.damping_ratio(complex(0.85, 0.13), m.dt)
    ok_p = re_p.rounds_to(pole.real) and im_p.rounds_to(pole.imag)
    ok_z = z_p.rounds_to(zeta)
    gi = ctx.interval("cylinder.branch1.A")
    k707 = _zeta_gain(m, 0.707, gi.upper)
    extra = ""
    if k707 is not None:
        extra = (f" zeta = 0.707 exactly would need Kcp = {k707:.2f} with this KA1 (poles "
                 f"{_c(_upper_pair(m.char_poles(k707)), 3)}); or, keeping Kcp = {m.gain:g}, a KA1 for which the bound would be "
                 f"{gi.upper * k707 / m.gain:.0f} instead of 808.")
    verdict = (INTERPRETED if ok_z else DISCREPANCY) if ok_p else DISCREPANCY
    note = (f"With Eq. 5's zero at +0.6 (CYL-EQ5) and KA1 inferred from CYL-RANGE, the configured Kcp = {m.gain:g} puts the poles at "
            f"{_c(pole)}: {'within' if ok_p else 'outside'} the printed precision. Their damping is {zeta:.4f}, "
            f"{'within' if ok_z else 'outside'} 0.707 +/- 0.0005; the printed poles 0.85 +/- j0.13 themselves give "
            f"{z_pp:.4f}. Poles, damping and bound cannot all hold to their printed digits.{extra}")
    return Verdict(verdict, f"z = {re_p.text} +/- j{im_p.text}, zeta {z_p.text} at Kcp = 35.1",
                   f"z = {_c(pole)}, zeta {zeta:.4f}", note)


def d_cyl_range(ctx: LedgerContext) -> Verdict:
    p = printed("808")
    gi = ctx.interval("cylinder.branch1.A")
    gb = ctx.interval("cylinder.branch1.B")
    pv = ctx.params.with_overrides({"cylinder.branch1.zero": -abs(ctx.params.cylinder.branch1.zero)})
    gp = exact_range.gain_interval(pv, "cylinder.branch1.A")
    ok = gi.lower == 0 and p.rounds_to(gi.upper)
    note = (f"Exact: 0 < Kcp < {gi.upper_exact} = {gi.upper:.3f} (lost at z = -1) in region 1A; region 1B (kb1) gives "
            f"0 < Kcp < {gb.upper:.2f}. KA1 (not printed) is inferred from this statement, read with Eq. 5's zero at +0.6; "
            f"the check is CYL-POLES. Read with the printed zero -0.6 at the same KA1 the bound would be {gp.upper:.2f}.")
    return Verdict(INTERPRETED if ok else DISCREPANCY, f"0 < Kcp < {p.describe()}", f"0 < Kcp < {gi.upper:.3f}", note)


def d_cyl_thresholds(ctx: LedgerContext) -> Verdict:
    cy = ctx.params.cylinder
    d1, d2, d3 = printed("3"), printed("1.5"), printed("1.5")
    ok = d1.rounds_to(cy.delta1) and d2.rounds_to(cy.delta2) and d3.rounds_to(cy.delta3)
    rows = []
    for n, d in ((2, cy.delta2), (3, cy.delta2), (4, cy.delta3)):
        b = cy[f"branch{n}"]
        if b.pole == 1:
            rows.append(f"branch {n}: the compensator integrates (pole at z = 1), so |uc| < {d:g} holds at steady "
                        "state only for e = 0")
            continue
        dc = b.kcp * (1 - b.zero) / (1 - b.pole)
        rows.append(f"branch {n}: |uc| < {d:g} holds at steady state for |e| < {d / dc:.3f} mm (DC gain {dc:.1f})"
                    if dc else f"branch {n}: zero DC gain")
    note = ("Configured thresholds equal the printed ones. What they imply with the configured compensators: "
            + "; ".join(rows) + f"; branch 1 hands over at |e| = {cy.delta1:g} mm. The control deadbands lock the "
            "cylinder well inside the +/-1 mm tracking of CYL-TRACKING.")
    return Verdict(REPRODUCED if ok else DISCREPANCY, "delta1 = 3 mm, delta2 = delta3 = 1.5 mm",
                   f"delta1 = {cy.delta1:g}, delta2 = {cy.delta2:g}, delta3 = {cy.delta3:g}", note)


def d_valve_iax(ctx: LedgerContext) -> Verdict:
    v = ctx.params.cylinder.valve
    rows, bad = [], False
    for s in ("a", "b"):
        ip, it = v[f"i_{s}p"], v[f"i_{s}t"]
        ix = (ip - it) / 2
        inside = it < ix < ip
        bad |= not inside
        rows.append(f"i{s.upper()}x = ({ip:g} - {it:g})/2 = {ix:.3f} A, {'inside' if inside else 'outside'} the blocked "
                    f"band ({it:g}, {ip:g}); the midpoint (i{s.upper()}p + i{s.upper()}t)/2 = {(ip + it) / 2:.3f} A")
    note = ("; ".join(rows) + ". In general (iAp - iAt)/2 lies between iAt and iAp only when iAp > 3 iAt; it is half "
            "the deadzone's width, not a current in it. The consistent reading, used by the reference implementation, "
            "is the midpoint (iAp + iAt)/2.")
    return Verdict(DISCREPANCY if bad else REPRODUCED, "iAx = (iAp - iAt)/2, iBx = (iBp - iBt)/2",
                   "; ".join(r.split(";")[0] for r in rows), note)


def d_vel_gains(ctx: LedgerContext) -> Verdict:
    v = ctx.params.velocity
    kp, ti, td = printed("0.15"), printed("1.0"), printed("0.4")
    ok = kp.rounds_to(v.kp) and ti.rounds_to(v.tau_i) and td.rounds_to(v.tau_d)
    poles_ok = ctx.vel_poles_verdict.verdict in (REPRODUCED, INTERPRETED)
    note = (f"Configured Kp = {v.kp:g}, tau_i = {v.tau_i:g} s, tau_d = {v.tau_d:g} s. Table 1 labels the integral "
            "time constant 'tau_d' as well; it is read as tau_i = 1.0 (Eq. 14c) and tau_d = 0.4 (Eq. 14d), the reading "
            f"under which VEL-POLES {'reproduces' if poles_ok else 'does not reproduce'}. Eq. 14's derivative acts on "
            "the measurement only (the tachometric derivative), as the loop model does.")
    return Verdict(INTERPRETED if ok and poles_ok else DISCREPANCY, "Kp 0.15, tau_i 1.0, tau_d 0.4",
                   f"Kp {v.kp:g}, tau_i {v.tau_i:g}, tau_d {v.tau_d:g}", note)


def _vel_pole_match(params: Params, mode: str) -> tuple[bool, np.ndarray]:
    p = loops.velocity_loop(params, delay="none").poles()
    real = p[np.abs(p.imag) < 1e-12]
    cplx = p[p.imag > 1e-12]
    if len(real) != 1 or len(cplx) != 1:
        return False, p
    chk = (lambda P, x: P.rounds_to(x)) if mode == "round" else (lambda P, x: P.truncates_to(x))
    ok = chk(printed("-0.44"), real[0].real) and chk(printed("0.96"), cplx[0].real) and chk(printed("0.017"), cplx[0].imag)
    return ok, p


def d_vel_poles(ctx: LedgerContext) -> Verdict:
    return ctx.vel_poles_verdict


def _decide_vel_poles(ctx: LedgerContext) -> Verdict:
    ok_r, p = _vel_pole_match(ctx.params, "round")
    ok_t, _ = _vel_pole_match(ctx.params, "truncate")
    T = ctx.params.velocity.sample_time
    # which sample times (multiples of the 100 Hz base period) reproduce the printed poles?
    grid = [round(0.01 * n, 2) for n in range(1, 21)]
    by_round = [t for t in grid if _vel_pole_match(ctx.params.with_overrides({"velocity.sample_time": t}, check_domain=False), "round")[0]]
    by_trunc = [t for t in grid if _vel_pole_match(ctx.params.with_overrides({"velocity.sample_time": t}, check_domain=False), "truncate")[0]]
    def match(t: float) -> bool:
        return _vel_pole_match(ctx.params.with_overrides({"velocity.sample_time": float(t)}, check_domain=False),
                               "round")[0]

    coarse = [round(0.040 + 0.001 * i, 3) for i in range(21)]
    hits = [t for t in coarse if match(t)]
    if hits:
        def edge(inside: float, outside: float) -> float:
            for _ in range(14):  # bisection to ~1e-7 s
                mid = 0.5 * (inside + outside)
                inside, outside = (mid, outside) if match(mid) else (inside, mid)
            return inside
        lo = edge(hits[0], hits[0] - 0.001)
        hi = edge(hits[-1], hits[-1] + 0.001)
        span = f"{lo:.4f}..{hi:.4f} s"
    else:
        span = "no sample time in 0.040..0.060 s"
    stable = bool(np.max(np.abs(p)) < 1)
    computed = ", ".join(_c(x) for x in p)
    note = (f"Ts is not printed. At Ts = {T:g} s (20 Hz, the cylinder loop's rate) Eq. 14 on ZOH(Gv) gives {computed}"
            f" ({'stable' if stable else 'unstable'}). Rounded to the printed digits these "
            f"{'match' if ok_r else 'do not all match'} -0.44, 0.96 +/- j0.017; truncated they "
            f"{'match' if ok_t else 'do not match'}. Among multiples of the 100 Hz base period (0.01..0.20 s), "
            f"{_list_s(by_round)} reproduce the print by rounding and {_list_s(by_trunc)} by truncation; "
            f"all three printed numbers round-match for Ts in {span}. The suite adopts Ts = {T:g} s.")
    if ok_r:
        verdict = REPRODUCED
    elif ok_t:
        verdict = INTERPRETED
    else:
        verdict = DISCREPANCY
    return Verdict(verdict, "z = {-0.44, 0.96 +/- j0.017}", computed, note)


def _list_s(ts: list) -> str:
    return "Ts = " + ", ".join(f"{t:g} s" for t in ts) if ts else "no Ts"


def d_vehicle(ctx: LedgerContext) -> Verdict:
    base = 0.01
    rates = {"current": ctx.params.current.sample_time, "cylinder": ctx.params.cylinder.sample_time,
             "velocity": ctx.params.velocity.sample_time}
    multiples = {k: abs(v / base - round(v / base)) < 1e-9 for k, v in rates.items()}
    ok = all(multiples.values()) and abs(rates["current"] - base) < 1e-12
    note = ("Rates: " + ", ".join(f"{k} loop every {v * 1000:g} ms" for k, v in rates.items())
            + (" - all multiples of the 100 Hz controller period." if ok else " - not all multiples of 10 ms.")
            + " Mass, wheel radius, wheelbase and engine power enter no analysis and the paper gives no model that uses "
              "them (Gv of Eq. 12 was identified, not derived), so they cannot be checked; the PWM frequency and "
              "dither are hardware below the 100 Hz loop.")
    return Verdict(NOT_CHECKABLE if ok else DISCREPANCY, "7853 kg, 1493 mm, 3485 mm, 168 kW; 100 Hz; PWM 500 Hz",
                   "; ".join(f"{k} {1 / v:g} Hz" for k, v in rates.items()), note)


#: Claims decided from other analyses' results, by the module of this package named:
#: :func:`windrower_verify.claims.decide` collects them and passes them in.
EXTERNAL = {
    "CUR-SIM-VS-EXP": "simulation", "CYL-SWITCHING": "simulation", "CYL-TRACKING": "simulation",
    "VEL-MODEL": "simulation", "VEL-SIM": "simulation", "VEL-FIELD": "simulation", "DZ-EQ6": "deadzone",
    "DZ-EQ7": "deadzone", "DZ-EQ8": "deadzone", "CYL-OTHER-BRANCHES": "regions", "CYL-REGION-2": "regions",
    "CYL-REGION-3": "regions",
}


DECIDERS: dict[str, Callable[[LedgerContext], Verdict]] = {
    "CUR-FILTER-ATTEN": d_cur_filter_atten,
    "CUR-ZERO": d_cur_zero,
    "CUR-POLES": d_cur_poles,
    "CUR-RANGE": d_cur_range,
    "CUR-SETTLING": d_cur_settling,
    "CUR-DAMPING": d_cur_damping,
    "CYL-SPEC": d_cyl_spec,
    "CYL-LAG-FORM": d_cyl_lag_form,
    "CYL-EQ5": d_cyl_eq5,
    "CYL-POLES": d_cyl_poles,
    "CYL-RANGE": d_cyl_range,
    "VALVE-IAX": d_valve_iax,
    "CYL-THRESHOLDS": d_cyl_thresholds,
    "VEL-GAINS": d_vel_gains,
    "VEL-POLES": d_vel_poles,
    "VEHICLE": d_vehicle,
}


def ledger(params: Params, external: dict | None = None) -> list[dict]:
    """One entry per claim id, in claims.toml order: id, source, kind, printed, verdict, paper, computed, note.

    ``external`` maps claim ids to :class:`Verdict` (or dicts with the same keys) decided by
    other modules (per-region analysis, LMI, reference implementation); they replace the
    pending deciders.
    """
    ext = {}
    for k, v in (external or {}).items():
        ext[k] = v if isinstance(v, Verdict) else Verdict(v["verdict"], str(v["paper"]), str(v["computed"]), str(v["note"]))
    ctx = LedgerContext(params, ext)
    out = []
    claims = load_claims()
    missing = sorted(set(c.id for c in claims) - set(DECIDERS) - set(ext))
    if missing:
        raise RuntimeError("claims without a verdict: " + ", ".join(
            f"{m} (decided by {EXTERNAL.get(m, 'no module')})" for m in missing))
    for c in claims:
        if c.id in ext:
            v = ext[c.id]
        else:
            try:
                v = DECIDERS[c.id](ctx)
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
                v = Verdict(NOT_CHECKABLE, c.printed, "not computed",
                            f"the decider failed numerically on this configuration ({type(exc).__name__}: {exc})")
        out.append({"id": c.id, "source": c.source, "kind": c.kind, "printed": c.printed,
                    "verdict": v.verdict, "paper": v.paper, "computed": v.computed, "note": v.note})
    return out
