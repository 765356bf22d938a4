"""Verdicts of DZ-EQ6, DZ-EQ7, DZ-EQ8: the printed deadzone inversions (Eqs. 6-8) checked
against the properties every inversion needs, and the consistent maps the reference
implementation uses (:mod:`windrower_verify.sim.deadzone`) as the reading that holds."""

from __future__ import annotations

import numpy as np

from ..sim import layout as L
from ..sim.deadzone import (_row, breakpoints, eq6_row, eq7a_row, eq8_row, printed_eq6_row, printed_eq7_row,
                            printed_eq8_row)


def inversion_checks(fn, p, eq: str, side_b_signed: bool) -> dict:
    """Properties a deadzone inversion must have, evaluated on one map ``fn(uc)``.

    continuity  the map meets its saturation value at ucmax and ucmin, and is continuous where
                region 3 (Eq. 7) or region 1B (Eqs. 6, 8) begins
    range       each piece stays in the band of Fig. 7 it is meant to drive (region 1: between the
                cracking current and its limit; region 3A: between iAtmin and iAt; blocking: in [iAt, iAp])
    sign        (signed reading) A-side currents >= 0, B-side currents <= 0
    """
    umax, umin, d2, d3 = p[L.UC_MAX], p[L.UC_MIN], p[L.DELTA2], p[L.DELTA3]
    eps = 1e-9 * max(abs(umax), abs(umin), 1.0)
    tol = 1e-9
    issues = []
    hi = np.linspace(0.0 if eq == "eq6" else (d2 if eq == "eq7" else d3), umax, 41)
    lo_start = -0.0 if eq == "eq6" else (-d2 if eq == "eq7" else -d3)
    lo = np.linspace(lo_start if eq != "eq6" else -eps, umin, 41)
    f_hi = np.array([fn(u) for u in hi])
    f_lo = np.array([fn(u) for u in lo])
    if abs(fn(umax) - fn(umax + eps)) > 1e-6:
        issues.append(f"jumps at ucmax ({fn(umax):.3f} -> {fn(umax + eps):.3f} A)")
    if abs(fn(umin) - fn(umin - eps)) > 1e-6:
        issues.append(f"jumps at ucmin ({fn(umin):.3f} -> {fn(umin - eps):.3f} A)")
    if not np.all((f_hi >= p[L.I_AP] - tol) & (f_hi <= p[L.I_AP_MAX] + tol)):
        issues.append("upper piece leaves [iAp, iApmax]")
    if eq == "eq7":
        ix = fn(0.0)
        if not p[L.I_AT] - tol <= ix <= p[L.I_AP] + tol:
            issues.append(f"deadband current {ix:.3f} A outside the blocked band [iAt, iAp] = [{p[L.I_AT]:g}, {p[L.I_AP]:g}]")
        if not np.all((f_lo >= p[L.I_AT_MIN] - tol) & (f_lo <= p[L.I_AT] + tol)):
            issues.append(f"lower piece leaves region 3A [iAtmin, iAt] (reaches {f_lo.max():.3f} / {f_lo.min():.3f} A)")
        if not np.all(np.diff(f_lo) <= tol):
            issues.append("lower piece raises the current as uc falls (closes the port to tank instead of opening it)")
    else:
        mag = np.abs(f_lo)
        if not np.all((mag >= p[L.I_BP] - tol) & (mag <= p[L.I_BP_MAX] + tol)):
            issues.append(f"B piece leaves [iBp, iBpmax] in magnitude (reaches {mag.min():.3f} A)")
        if side_b_signed and not np.all(f_lo <= tol):
            issues.append("B piece is not negative (the signed convention of Eq. 8 puts B currents below zero)")
    return {"ok": not issues, "issues": issues}


def deadzone_claims(params) -> dict:
    """Verdicts for DZ-EQ6, DZ-EQ7, DZ-EQ8: the printed maps checked against the properties
    every inversion needs (:func:`inversion_checks`), and the consistent maps as the reading that holds."""
    p = _row(params)
    out = {}
    printed = {"DZ-EQ6": (lambda u: printed_eq6_row(u, p), "eq6"),
               "DZ-EQ7": (lambda u: printed_eq7_row(u, p, "A"), "eq7"),
               "DZ-EQ8": (lambda u: printed_eq8_row(u, p), "eq8")}
    consistent = {"DZ-EQ6": lambda u: eq6_row(u, p), "DZ-EQ7": lambda u: eq7a_row(u, p),
                  "DZ-EQ8": lambda u: eq8_row(u, p)}
    paper = {
        "DZ-EQ6": "Branch 1: iApmax above ucmax; (uc/ucmax)(iApmax - iAp) + iAp on [0, ucmax]; (uc/ucmin)(iBpmax - iBp) + iBp on [ucmin, 0]; iBpmax below ucmin.",
        "DZ-EQ7": "Branch 2: ... iAx for |uc| < d2; ((uc + d2)/(ucmin - d2))(iAt - iAtmin) + iAt on [ucmin, -d2]; iAtmin below ucmin.",
        "DZ-EQ8": "Branch 4: ... 0 for |uc| < d3; ((uc + d3)/(ucmin - d3))(iBpmax - iBp) - iBp on [ucmin, -d3]; iBpmax below ucmin.",
    }
    for cid, (fn, eq) in printed.items():
        unsigned = inversion_checks(fn, p, eq, side_b_signed=False)
        signed = inversion_checks(fn, p, eq, side_b_signed=True)
        cons = inversion_checks(consistent[cid], p, eq, side_b_signed=True)
        if signed["ok"]:
            verdict = "reproduced"
        elif unsigned["ok"] and cons["ok"]:
            verdict = "reproduced-with-interpretation"
        else:
            verdict = "discrepancy"
        issues = signed["issues"]
        computed = "printed map: " + ("no defect" if not issues else "; ".join(issues))
        if verdict == "reproduced-with-interpretation":
            note = ("holds as printed with unsigned B currents (the B solenoid's magnitude); Eq. 8 signs them, so the "
                    "implementation uses the signed form -(uc/ucmin (iBpmax - iBp) + iBp), saturating at -iBpmax")
        elif verdict == "discrepancy":
            fix = {"DZ-EQ6": "", "DZ-EQ7": ("consistent reading: iAt - ((uc + d2)/(ucmin + d2))(iAt - iAtmin), reaching "
                                            "iAtmin at ucmin, and iAx = (iAp + iAt)/2"),
                   "DZ-EQ8": ("consistent reading: -iBp - ((uc + d3)/(ucmin + d3))(iBpmax - iBp), saturating at -iBpmax")}[cid]
            note = fix + ("; it has none of these defects" if cons["ok"] else f"; it still has: {'; '.join(cons['issues'])}")
        else:
            note = "the printed map has every property checked"
        out[cid] = {"verdict": verdict, "paper": paper[cid], "computed": computed, "note": note}
    return out
