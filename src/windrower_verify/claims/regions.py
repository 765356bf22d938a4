"""Verdicts of the valve-region claims: CYL-REGION-2, CYL-REGION-3 and CYL-OTHER-BRANCHES,
from the per-region analysis (:mod:`windrower_verify.analysis.regions`) and the switched
system's certificate (:mod:`windrower_verify.analysis.lmi`)."""

from __future__ import annotations

from ..analysis.regions import PAPER, analyze_regions
from ..config import Params


def _realisation_words(var) -> str:
    """A realisation's own description (its ``realisation`` text up to the formula), in lower case."""
    text = str(var.get("realisation") or "its own compensator state").split(": ", 1)[0].rstrip(".")
    return text[:1].lower() + text[1:]


def stability_claims(params: Params, regions: dict | None = None, lmi: dict | None = None) -> dict:
    """Verdicts for CYL-REGION-2, CYL-REGION-3, CYL-OTHER-BRANCHES, each computed:
    {id: {"verdict", "paper", "computed", "note"}}."""
    if regions is None:
        regions = analyze_regions(params)
    if lmi is None:
        from ..analysis.lmi import analyze_lmi
        lmi = analyze_lmi(params, simulate=False)
    out = {}
    # ---- region 2
    r2 = [regions["2A"], regions["2B"]]
    ok2 = all(r["verdict"] == "marginally-stable" for r in r2)
    out["CYL-REGION-2"] = {
        "verdict": "reproduced" if ok2 else ("discrepancy" if any(r["verdict"] == "unstable" for r in r2) else "not-checkable"),
        "paper": PAPER["CYL-REGION-2"],
        "computed": "; ".join(f"2{s}: eigenvalues {r['eigenvalues']}, eigenvalue 1 simple: {r['eigenvalue_1_simple']}, "
                              f"verdict {r['verdict']}" for s, r in zip("AB", r2)),
        "note": ((f"Marginal (Lyapunov, not asymptotic) stability of the blocked loop with y bounded by the stroke "
                  f"({r2[0]['stroke_mm']:g} mm). The blocked state is an equilibrium only for |e| < "
                  f"{r2[0]['lock_band_mm']:.4g} mm (2A) / {r2[1]['lock_band_mm']:.4g} mm (2B): the running "
                  f"compensator drives uc out of the deadband for larger errors.") if ok2 else
                 " ".join(r["argument"] for r in r2 if r["verdict"] != "marginally-stable")),
    }
    # ---- region 3
    a, b = regions["3A"], regions["3B"]
    lit_a = a["literal_eq11"]["sign"] == "negative"
    lit_b = b["literal_eq11"]["sign"] == "negative"
    alt = b["literal_B_substitution"] or {}
    alt_consistent = alt.get("sign") == "negative" and bool(alt.get("region_1B_stable_at_configured_kcp"))
    both = a["verdict"] == "stable" and b["verdict"] == "stable"
    if both and lit_a and (lit_b or alt_consistent):
        v3 = "reproduced"
    elif both:
        v3 = "reproduced-with-interpretation"
    elif "unstable" in (a["verdict"], b["verdict"]):
        v3 = "discrepancy"
    else:
        v3 = "not-checkable"
    out["CYL-REGION-3"] = {
        "verdict": v3, "paper": PAPER["CYL-REGION-3"],
        "computed": (f"3A: dV/dt = {a['dV_dt']} ({a['dV_dt_sign']}) for {a['conditions']}; "
                     f"3B: Eq. 11 literally gives dV/dt = {b['literal_eq11']['dV_dt']} ({b['literal_eq11']['sign']}), "
                     f"read as KA3|y|uc: {b['dV_dt']} ({b['dV_dt_sign']}); literal Eq. 7 B-substitution "
                     f"(uc > 0 retracts): dV/dt {alt.get('sign')}, but region 1B with plant -kb1 is stable "
                     f"at the configured Kcp: {alt.get('region_1B_stable_at_configured_kcp')}"),
        "note": ("3A holds as printed. For 3B no literal reading is consistent: with uc > 0 extending on every "
                 "branch Eq. 11 would push y away from neutral; with Eq. 7's B values literally the branch-3 loop "
                 "in 1B has the wrong sign. Eq. 11 read as dy/dt = KA3 |y| uc (the spring always pushes toward "
                 "neutral, Sec. 2.5.3) makes 3B the mirror of 3A. V = y^2/2 shows motion toward the neutral, not "
                 "convergence to the setpoint; the latter is the switched-system question (lmi)."
                 if v3 != "reproduced" else "Both regions hold as printed."),
    }
    # ---- other branches
    per_branch = all(r["verdict"] == "stable" for r in (regions["1A"], regions["1B"]))
    robust = all(regions[s]["robust"] for s in ("1A", "1B"))
    st = lmi.get("status")
    verified = bool(lmi.get("certificate_verified"))
    seq = lmi.get("destabilising_sequence")
    groups_ok = bool(lmi.get("all_groups_verified"))
    variants = lmi.get("variants") or {}
    if not per_branch:
        v = "discrepancy"
    elif (st == "feasible" and verified) or groups_ok:
        v = "reproduced-with-interpretation"
    elif seq and seq.get("proved_exact"):
        v = "discrepancy"
    else:
        v = "not-checkable"
    br = "; ".join(f"1{s} branch {n}: Kcp {r['kcp']:g} in ({r['gain_interval'][0]:.6g}, {r['gain_interval'][1]:.6g})"
                   for s in "AB" for n, r in regions[f"1{s}"]["branches"].items() if r["gain_interval"])
    computed = (f"per-branch root-locus (Jury) stability: {per_branch} ({br}); robust over the plant-gain "
                f"uncertainty: {robust}; switched system (bank realisation): one common P for all modes: "
                f"{st}, certificate_verified = {verified}"
                + (f", guaranteed contraction {lmi['contraction']:.6g} per sample ({lmi['decay_rate']:.4g} 1/s), "
                   f"margin {lmi['margin']:.3g}" if lmi.get("contraction") and lmi.get("decay_rate") else "")
                + f"; one P per Fig. 9 setpoint group verified: {groups_ok}"
                + "".join(f"; {name} realisation: joint {var['joint_status']}, per group verified "
                          f"{var['all_groups_verified']}" for name, var in sorted(variants.items()))
                + (f"; destabilising sequence of length {seq['length']} with product spectral radius "
                   f"{seq['spectral_radius_product']:.6g}" if seq else ""))
    if v == "reproduced-with-interpretation":
        how = ("one common quadratic Lyapunov function V = x'Px for every mode" if (st == "feasible" and verified)
               else "a common quadratic Lyapunov function for each Fig. 9 setpoint group")
        var_txt = "".join(
            f" Under the {name} realisation ({_realisation_words(var)}) "
            + ("a single P for all modes also exists" if var["joint_status"] == "feasible" else
               "no single P covers all modes" + (", but one exists for each setpoint group (verified exactly), which is "
                                                 "what Fig. 9 needs between setpoint changes" if var["all_groups_verified"]
                                                 else " and not every setpoint group is certified")) + "."
            for name, var in sorted(variants.items()))
        note = ("The root-locus argument does not prove it: per-branch stability does not imply stability under "
                "switching (lmi.loop_negative_control: branch gains that each pass the root-locus test give a "
                "destabilising switching sequence). What proves the shipped design stable is " + how +
                ", found with Clarabel and verified exactly in rational arithmetic over every branch-region mode "
                f"({len(lmi.get('modes', []))} distinct matrices, plant gains at their uncertainty vertices, regions 2 "
                "and 3 included), under the stated bank realisation of the compensators (all four updated every "
                "sample)." + var_txt + " The realisation is a reading: the paper does not say how the compensator "
                "state is carried across a switch.")
    elif v == "discrepancy" and per_branch:
        dw = lmi.get("dwell_time") or {}
        note = ("Each branch passes its root-locus test but the switched system is not stable: no common quadratic "
                "Lyapunov function exists and the exhibited switching sequence diverges (its product's spectral "
                "radius > 1, proved exactly); nothing proves stability under the switching Fig. 9 allows"
                + (f"; mode-dependent Lyapunov functions (region-2 modes left out) give a minimum dwell time of "
                   f"{dw['samples']} samples" if dw.get("verified") else "") + ".")
    elif v == "discrepancy":
        note = "At least one branch is not Schur stable in a region it drives at its configured gain."
    else:
        note = (f"Per-branch stability holds but the switched-system analysis is {st}: "
                f"{lmi.get('reason', 'no verified certificate')}; nothing proves stability under switching.")
    out["CYL-OTHER-BRANCHES"] = {"verdict": v, "paper": PAPER["CYL-OTHER-BRANCHES"], "computed": computed, "note": note}
    return out
