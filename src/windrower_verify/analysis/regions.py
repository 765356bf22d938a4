"""Per-region stability of the cylinder position loop (Sec. 2.5), computed, and the
verdicts of the claims CYL-REGION-2, CYL-REGION-3 and CYL-OTHER-BRANCHES.

Regions 1A / 1B (Sec. 2.5.1, Eq. 9)
    Branch n on ZOH(K/s) at T: (z - 1)(z - pole) + Kcp K T (z - zero) = 0, i.e.
    z^2 + (g - 1 - pole) z + (pole - g zero) with g = Kcp K T.  The second-order Jury
    conditions P(1) > 0, P(-1) > 0, |a0| < 1 are linear in Kcp, so the exact stability
    interval is the intersection of half-lines with exact rational end points (sympy).
    K = ka1 (1A) or kb1 (1B); branches 1 and 4 drive both, 2 drives 1A, 3 drives 1B.
    Numbers enter as the exact rationals of their decimal configuration values.
Regions 2A / 2B (Sec. 2.5.2, Eq. 10)
    dy/dt = 0 while the compensator keeps running: the closed loop x = (y - r, w) has the
    eigenvalue 1 (y frozen) and the compensator pole; the eigenvalue 1 is simple, so the
    region is marginally stable and y is bounded by the stroke.
Regions 3A / 3B (Sec. 2.5.3, Eq. 11)
    dy/dt = KA3 y uc.  The sign conditions under which a branch puts the valve there
    come from the inversions (Eq. 7: uc <= -delta2 opens the port to tank), and
    V = y^2 / 2 has dV/dt = y dy/dt, whose sign sympy decides under those conditions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np
import sympy as sp

from ..config import Params
from .records import SectionRecord
from ..models import loops
from ..catalogue import BRANCH_REGIONS

KCP = sp.Symbol("Kcp", real=True)
POLE_TOL = 1e-9     # python-control vs sympy poles


def _q(x) -> sp.Rational:
    """Exact rational of a configuration float as printed (its shortest repr)."""
    return sp.Rational(repr(float(x)))


def _side_gain(params: Params, side: str) -> tuple[str, float]:
    pl = params.cylinder.plant
    return ("cylinder.plant.ka1", float(pl.ka1)) if side == "A" else ("cylinder.plant.kb1", float(pl.kb1))


# --------------------------------------------------------------------------- exact interval

def jury_interval(K, T, zero, pole) -> dict:
    """Exact Kcp interval of Schur stability of the branch loop with plant gain K (sympy).

    All arguments are sympy Rationals (K may be negative to test sign readings).
    """
    g = KCP * K * T
    a1 = g - 1 - pole
    a0 = pole - g * zero
    conds = {"P(1)": sp.expand(1 + a1 + a0), "P(-1)": sp.expand(1 - a1 + a0),
             "1 - a0": sp.expand(1 - a0), "1 + a0": sp.expand(1 + a0)}
    lo, hi = -sp.oo, sp.oo
    lo_open = hi_open = True
    for expr in conds.values():
        a = expr.coeff(KCP, 1)
        b = expr.subs(KCP, 0)
        if a == 0:
            if not b > 0:
                lo, hi = sp.oo, -sp.oo   # empty
            continue
        bound = -b / a
        if a > 0:
            lo = sp.Max(lo, bound)
        else:
            hi = sp.Min(hi, bound)
    empty = not (lo < hi)
    z = sp.Symbol("z")
    return {
        "char_poly": str(sp.expand(z ** 2 + a1 * z + a0)),
        "jury_conditions": [f"{name} = {sp.sstr(expr)} > 0" for name, expr in conds.items()],
        "gain_interval_exact": None if empty else [str(lo), str(hi)],
        "gain_interval": None if empty else [float(lo), float(hi)],
        "empty": bool(empty),
        "_lo": lo, "_hi": hi,
    }


def _inside(x: sp.Rational, itv: dict) -> bool:
    return (not itv["empty"]) and bool(itv["_lo"] < x < itv["_hi"])


def _public(itv: dict) -> dict:
    return {k: v for k, v in itv.items() if not k.startswith("_")}


def branch_region1(params: Params, branch: int, side: str) -> dict:
    """One branch in region 1A or 1B: exact interval, poles, robustness over the K interval."""
    cyl = params.cylinder
    b = cyl[f"branch{branch}"]
    key, kval = _side_gain(params, side)
    K, T = _q(kval), _q(cyl.sample_time)
    zero, pole, kcp = _q(b.zero), _q(b.pole), _q(b.kcp)
    rel = _q(cyl.plant.ka1_rel_uncertainty)
    itv = jury_interval(K, T, zero, pole)
    g = kcp * K * T
    z = sp.Symbol("z")
    roots = sp.Poly(z ** 2 + (g - 1 - pole) * z + (pole - g * zero), z).nroots(n=30)
    poles = sorted(([float(sp.re(r)), float(sp.im(r))] for r in roots), key=lambda p: (p[0], p[1]))
    rho = max(math.hypot(*p) for p in poles)
    # independent cross-check: python-control closed loop of the LoopModel
    pc = loops.cylinder_loop(params, branch, side).poles()
    pcl = sorted(([float(p.real), float(p.imag)] for p in pc), key=lambda p: (p[0], p[1]))
    diff = max(math.hypot(a[0] - c[0], a[1] - c[1]) for a, c in zip(poles, pcl)) if len(pcl) == len(poles) else math.inf
    k_lo, k_hi = K * (1 - rel), K * (1 + rel)
    itv_hi = jury_interval(k_hi, T, zero, pole)
    itv_lo = jury_interval(k_lo, T, zero, pole)
    # stable for every K in [k_lo, k_hi]: the region in g = Kcp K T is an interval (g_lo, g_hi)
    # with g_lo <= 0 here, so the end points suffice; both are checked exactly.
    robust = _inside(kcp, itv_hi) and _inside(kcp, itv_lo)
    stable = _inside(kcp, itv)
    return {
        "branch": branch, "side": side, "plant_gain_key": key, "plant_gain": kval,
        "kcp": float(b.kcp), "zero": float(b.zero), "pole": float(b.pole),
        **_public(itv),
        "poles": poles, "spectral_radius": rho, "stable": bool(stable),
        "schur_stable_by_poles": bool(rho < 1),
        "cross_check": {"python_control_poles": pcl, "max_abs_diff": diff, "ok": bool(diff < POLE_TOL)},
        "robust": {"K_range": [float(k_lo), float(k_hi)],
                   "gain_interval_at_K_max": _public(itv_hi)["gain_interval"],
                   "gain_interval_at_K_max_exact": _public(itv_hi)["gain_interval_exact"],
                   "stable_over_K_range": bool(robust)},
    }


def _region1(params: Params, side: str) -> dict:
    branches = [n for n in (1, 2, 3, 4) if side in BRANCH_REGIONS[n]]
    res = {str(n): branch_region1(params, n, side) for n in branches}
    all_stable = all(r["stable"] for r in res.values())
    consistent = all(r["cross_check"]["ok"] and r["stable"] == r["schur_stable_by_poles"] for r in res.values())
    robust = all(r["robust"]["stable_over_K_range"] for r in res.values())
    verdict = ("inconclusive" if not consistent else "stable" if all_stable else "unstable")
    parts = []
    for n, r in res.items():
        lo, hi = r["gain_interval"] if r["gain_interval"] else (float("nan"), float("nan"))
        parts.append(f"branch {n}: Kcp = {r['kcp']:g} in ({lo:.6g}, {hi:.6g}) "
                     f"[exact ({r['gain_interval_exact'][0]}, {r['gain_interval_exact'][1]})]"
                     if r["gain_interval_exact"] else f"branch {n}: empty interval")
        parts[-1] += f", poles radius {r['spectral_radius']:.4f}"
    key, k = _side_gain(params, side)
    arg = (f"Region 1{side}, plant ZOH({key.rsplit('.', 1)[1]}/s) with {key.rsplit('.', 1)[1]} = {k:g} 1/s at "
           f"T = {float(params.cylinder.sample_time):g} s; second-order Jury conditions in Kcp: "
           + "; ".join(parts) + ". "
           + ("Every driving branch is Schur stable at its configured gain"
              if all_stable else "At least one driving branch is not Schur stable at its configured gain")
           + (f", also for every plant gain within +/-{float(params.cylinder.plant.ka1_rel_uncertainty):g}."
              if robust else f"; not for every plant gain within +/-{float(params.cylinder.plant.ka1_rel_uncertainty):g}.")
           + " Per-branch stability says nothing about switching between branches (see lmi).")
    return {"verdict": verdict, "argument": arg, "branches": res, "robust": bool(robust),
            "side_gain": {"key": key, "value": k}}


# --------------------------------------------------------------------------- region 2

def _region2(params: Params, side: str) -> dict:
    cyl = params.cylinder
    n = 2 if side == "A" else 3
    b = cyl[f"branch{n}"]
    pole, zero, kcp = _q(b.pole), _q(b.zero), _q(b.kcp)
    # bank realisation (lmi.py): x = (y - r, w), w+ = pole w + e, e = -(y - r); dy/dt = 0
    A = sp.Matrix([[1, 0], [-1, pole]])
    ev = A.eigenvals()
    simple_one = ev.get(sp.Integer(1), 0) == 1
    geo = len((A - sp.eye(2)).nullspace())
    others = [e for e in ev if e != 1]
    inside = all(abs(e) < 1 for e in others)
    on_circle_other = any(abs(e) == 1 for e in others)
    stroke = float(cyl.plant.stroke)
    delta2 = _q(cyl.delta2)
    if pole < 1:
        dc = (1 - zero) / (1 - pole)                  # lag DC gain
        lock_band = delta2 / (kcp * dc)               # |e| for which the blocked state persists
        w_bound = sp.Rational(repr(stroke)) / (1 - pole)
    else:                                             # pole at 1: the compensator integrates
        dc, lock_band, w_bound = sp.oo, sp.Integer(0), sp.oo
    alg_one = ev.get(sp.Integer(1), 0)
    if simple_one and geo == 1 and inside and not on_circle_other:
        verdict = "marginally-stable"
    elif any(abs(e) > 1 for e in ev) or alg_one > geo:
        verdict = "unstable"  # outside the disc, or a Jordan block at 1 (w grows without bound)
    else:
        verdict = "inconclusive"
    eig_list = sorted(float(e) for e, m in ev.items() for _ in range(m))
    if verdict == "marginally-stable":
        what = (f"eigenvalue 1 simple, the rest inside the unit circle: marginally stable, not asymptotically. "
                f"y stays where it entered, |y| <= stroke = {stroke:g} mm, and |w| <= max(|w0|, {float(w_bound):g}). "
                f"With the compensator running its output tends to Kcp*{float(dc):g}*e, so the valve stays blocked "
                f"only while |e| < delta2/(Kcp*{float(dc):g}) = {float(lock_band):.4g} mm; beyond that it leaves region 2.")
    elif verdict == "unstable":
        what = (f"eigenvalue 1 with algebraic multiplicity {alg_one} > geometric multiplicity {geo} (a Jordan "
                f"block: the compensator state grows without bound on a frozen error) or an eigenvalue outside "
                f"the unit circle: not stable, the stroke bounds y but not the controller state.")
    else:
        what = "the eigenvalue structure is not decided."
    arg = (f"Region 2{side} (branch {n}, |uc| < delta2 = {float(cyl.delta2):g}): the flow is blocked, dy/dt = 0 (Eq. 10), "
           f"so y[k+1] = y[k] while the compensator runs on the frozen error; the loop matrix "
           f"[[1, 0], [-1, {pole}]] (state (y - r, w), bank realisation) has eigenvalues {eig_list}: " + what)
    return {"verdict": verdict, "argument": arg, "branch": n,
            "loop_matrix": [[str(v) for v in A.row(i)] for i in range(2)],
            "eigenvalues": eig_list, "eigenvalue_1_simple": bool(simple_one and geo == 1),
            "stroke_mm": stroke, "lock_band_mm": float(lock_band), "lock_band_exact": str(lock_band)}


# --------------------------------------------------------------------------- region 3

def _lyapunov_sign(dy_dt, y, uc, KA3) -> tuple[str, str]:
    """(dV/dt as a string, its sign decided by sympy: 'negative', 'positive' or 'undecided')."""
    dV = sp.simplify(y * dy_dt)
    sign = "negative" if dV.is_negative else "positive" if dV.is_positive else "undecided"
    return str(dV), sign


def _region3(params: Params, side: str) -> dict:
    cyl = params.cylinder
    pl = cyl.plant
    n = 2 if side == "A" else 3
    b = cyl[f"branch{n}"]
    KA3 = sp.Symbol("K_A3", positive=True)
    T = sp.Symbol("T", positive=True)
    # Sign conditions.  Eq. 7: uc in [uc_min, -delta2] maps to the A-to-T opening (region
    # 3A) on branch 2, which is selected only for r > 0 with |e| < delta1; the spring pushes
    # toward neutral, so opening the extend side to tank moves y only if y > 0.
    # Branch 3 (r < 0) mirrors it: 3B needs y < 0 and the controller asking to move toward
    # neutral.  The suite's convention (every branch: uc > 0 extends, the loop model uses
    # +kb1 in region 1B) puts that request at uc >= +delta2.
    if side == "A":
        y = sp.Symbol("y", positive=True)
        uc = sp.Symbol("u_c", negative=True)
        cond = f"branch 2 (r > 0, |e| < delta1 = {float(cyl.delta1):g}), y > 0, uc <= -delta2 = {-float(cyl.delta2):g}"
        literal = _lyapunov_sign(KA3 * y * uc, y, uc, KA3)
        reading = literal
        reading_text = "Eq. 11 as printed"
        step = KA3 * uc * T
    else:
        y = sp.Symbol("y", negative=True)
        uc = sp.Symbol("u_c", positive=True)
        cond = (f"branch 3 (r < 0, |e| < delta1 = {float(cyl.delta1):g}), y < 0, uc >= delta2 = {float(cyl.delta2):g} "
                "(uc > 0 extends on every branch)")
        literal = _lyapunov_sign(KA3 * y * uc, y, uc, KA3)
        reading = _lyapunov_sign(KA3 * sp.Abs(y) * uc, y, uc, KA3)
        reading_text = "Eq. 11 read as dy/dt = KA3 |y| uc (the spring's flow is toward neutral)"
        step = -KA3 * uc * T
    # literal B-substitution of Eq. 7 (uc > 0 retracts on branch 3): 3B at uc <= -delta2,
    # literal Eq. 11 then decreases V, but region 1B's loop has plant gain -kb1:
    alt = None
    if side == "B":
        y2 = sp.Symbol("y", negative=True)
        u2 = sp.Symbol("u_c", negative=True)
        alt_sign = _lyapunov_sign(KA3 * y2 * u2, y2, u2, KA3)
        itv = jury_interval(-_q(pl.kb1), _q(cyl.sample_time), _q(b.zero), _q(b.pole))
        alt = {"reading": "Eq. 7 with the B values literally: uc > 0 retracts on branch 3, 3B at uc <= -delta2",
               "dV_dt": alt_sign[0], "sign": alt_sign[1],
               "region_1B_gain_interval_with_plant_-kb1": itv["gain_interval_exact"],
               "region_1B_stable_at_configured_kcp": _inside(_q(b.kcp), itv)}
    # discrete step over one sample with uc held: y+ = exp(KA3 uc T) y (exact solution of Eq. 11)
    contraction = "log|y[k+1]/y[k]| = " + str(step) + (" < 0" if step.is_negative else " (sign undecided)")
    # the loop about the setpoint: dy/dt = (KA3 |y|) uc is the integrator with gain in (0, KA3max*stroke]
    k3max = _q(pl.ka3) * (1 + _q(pl.ka3_rel_uncertainty)) * _q(pl.stroke)
    itv3 = jury_interval(k3max, _q(cyl.sample_time), _q(b.zero), _q(b.pole))
    lin_ok = _inside(_q(b.kcp), itv3)  # g range (0, g_max]: end point suffices (g_lo = 0 here)
    proved = reading[1] == "negative" and bool(step.is_negative)
    verdict = "stable" if (proved and lin_ok) else ("inconclusive" if reading[1] == "undecided" else "unstable")
    arg = (f"Region 3{side}: dy/dt = KA3 y uc (Eq. 11, KA3 > 0). The valve is there only for {cond}. "
           f"V = y^2/2, dV/dt = y dy/dt; {reading_text}: dV/dt = {reading[0]}, which sympy shows {reading[1]} "
           f"under these conditions" + ("" if side == "A" else
                                        f" (Eq. 11 literally gives {literal[0]}, {literal[1]})")
           + f"; over a sample with uc held, {contraction}. So |y| decreases monotonically toward the neutral "
           f"(not toward the setpoint r) while the valve stays in 3{side}. About the setpoint the region is "
           f"the integrator with the state-dependent gain KA3|y| in (0, {float(k3max):g}] 1/s: branch {n}'s "
           f"Kcp = {float(b.kcp):g} is {'inside' if lin_ok else 'outside'} "
           + ("the exact interval (" + ", ".join(itv3["gain_interval_exact"]) + ")" if not itv3["empty"]
              else "every interval: the loop is unstable at every Kcp")
           + " at the largest gain.")
    return {"verdict": verdict, "argument": arg, "branch": n, "conditions": cond,
            "lyapunov_function": "V = y**2/2",
            "dV_dt": reading[0], "dV_dt_sign": reading[1], "reading": reading_text,
            "literal_eq11": {"dV_dt": literal[0], "sign": literal[1]},
            "literal_B_substitution": alt,
            "sample_contraction": contraction,
            "setpoint_loop": {"K_range": [0.0, float(k3max)], "gain_interval_exact": itv3["gain_interval_exact"],
                              "stable_over_K_range": bool(lin_ok)}}


# --------------------------------------------------------------------------- public

def analyze_regions(params: Params) -> dict:
    """Per-region verdicts 1A, 1B, 2A, 2B, 3A, 3B (JSON-ready, deterministic).

    Each entry: ``verdict`` ("stable" | "marginally-stable" | "unstable" | "inconclusive"),
    ``argument`` (a sentence with the computed numbers) and the numbers:
    1A/1B: ``branches`` {n: {gain_interval, gain_interval_exact, jury_conditions,
    char_poly, poles, spectral_radius, stable, cross_check, robust}}, ``robust``;
    2A/2B: ``eigenvalues``, ``eigenvalue_1_simple``, ``stroke_mm``, ``lock_band_mm``;
    3A/3B: ``conditions``, ``lyapunov_function``, ``dV_dt``, ``dV_dt_sign``, ``reading``,
    ``literal_eq11``, ``literal_B_substitution``, ``setpoint_loop``.
    """
    return {"1A": RegionResult.of(_region1(params, "A")), "1B": RegionResult.of(_region1(params, "B")),
            "2A": RegionResult.of(_region2(params, "A")), "2B": RegionResult.of(_region2(params, "B")),
            "3A": RegionResult.of(_region3(params, "A")), "3B": RegionResult.of(_region3(params, "B"))}


#: The verdicts a region can have.
REGION_VERDICTS = ("stable", "marginally-stable", "unstable", "inconclusive")


@dataclass(frozen=True)
class RegionResult(SectionRecord):
    """One valve region's verdict and argument as a frozen record; the region's whole
    section (``detail``, JSON-ready) is also readable as a mapping (``r["verdict"]``)."""

    verdict: str
    argument: str
    detail: Mapping

    @classmethod
    def of(cls, d: Mapping) -> "RegionResult":
        if d.get("verdict") not in REGION_VERDICTS:
            raise ValueError(f"unknown region verdict {d.get('verdict')!r}")
        return cls(str(d["verdict"]), str(d.get("argument", "")), MappingProxyType(dict(d)))



PAPER = {
    "CYL-REGION-2": "In regions 2A and 2B the flow is blocked, dy/dt = 0, and the system is marginally stable.",
    "CYL-REGION-3": ("In regions 3A and 3B, dy/dt = KA3 y uc with KA3 > 0; on branch 2 with y > 0 the valve "
                     "is in region 3A only if uc < 0, so Eq. 11 is stable; similarly for 3B."),
    "CYL-OTHER-BRANCHES": ("The other branches have minor gain and pole-zero changes in the lag compensator but "
                           "retain the same root locus profile; hence the system is stable in regions 1A and 1B."),
}


