"""The report's sign-off section: one verdict for the design and what it rests on.

Read from the results document only (the gate's checks, the loops' exact and robust
intervals with their methods, the region verdicts, the switched-system certificate, the
validation runs, the Monte-Carlo campaign, the falsification search and the assumption
sensitivity study); nothing is computed here beyond counting and choosing words.

The lists:

* **proved**: a statement with an exact or certified argument (exact rational or
  closed-form bounds, certified enclosures, a Lyapunov certificate checked in rational
  arithmetic, region arguments), each with its method;
* **checked numerically or by simulation**: evidence that is not a proof (robust bounds
  located on a grid, margins from frequency responses, runs of the reference
  implementation, the Monte-Carlo campaign, the falsification search), with the runs;
* **assumed**: each assumption (a value the paper does not print) that a verdict rests
  on, with the verdicts the sensitivity study saw flip and where;
* **not covered**: what no argument or run in this document covers.

Every failing, inconclusive or disagreeing item is listed under "attention" with a link
to the row that reports it (``#check-ID``, ``#claim-ID``, ``#validation-ID``, ...).
"""

from __future__ import annotations

from typing import Any, Mapping

from .. import catalogue

_EXACT = {"exact-rational", "exact-closed-form", "exact-algebraic", "certified-interval"}

#: What the suite does not prove, whatever the document holds (its scope).
SCOPE_LIMITS = (
    "The nonlinear cascade as a whole (PWM current loop, deadzone inversion, branch switching, vehicle) "
    "has no proof of stability: it is covered by the runs of the reference implementation only.",
    "The loops are proved on their sampled linear models; quantisation, sensor noise and CAN jitter "
    "are outside every proof.",
)


def _num(x: Any, digits: int = 4) -> str:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return "—" if x is None else str(x)
    return f"{float(x):.{digits}g}"


def anchor(kind: str, ident: str) -> str:
    """The HTML id of a report row (``check-ID``, ``claim-ID``, ``validation-ID``, ``sens-KEY``):
    one spelling for the rows (the templates' ``anchor`` filter) and the links to them."""
    import re
    return f"{kind}-" + re.sub(r"[^A-Za-z0-9_.-]", "_", str(ident))


def _interval(itv, sym: str) -> str:
    if not itv:
        return "no stable gain"
    lo, hi = itv[0], itv[1]
    return f"{_num(lo, 5)} < {sym} < {_num(hi, 5)}" if hi is not None else f"{sym} > {_num(lo, 5)}"


def _symbol(gain_key: str | None) -> str:
    from .render import _symbol as sym
    return sym(gain_key)


def _checks(results: Mapping) -> list[Mapping]:
    return [c for c in results.get("checks") or [] if isinstance(c, Mapping)]


def _verdict(results: Mapping) -> dict:
    checks = _checks(results)
    n = {s: sum(1 for c in checks if c.get("status") == s) for s in ("pass", "fail", "inconclusive", "info", "waived")}
    if not checks:
        return {"ok": False, "text": "Not signable: the results document carries no gate checks.",
                "detail": "Run `windrower-verify report` (which runs the gate) or `gate --json`.", "counts": n}
    if n["fail"] or n["inconclusive"]:
        bad = [c for c in checks if c.get("status") in ("fail", "inconclusive")]
        searched = [c for c in bad if str(c.get("id", "")).startswith("falsify.")]
        detail = "Each is listed below under “needs attention”, with a link to its row."
        if searched and len(searched) == len(bad):
            gated = [c for c in checks if c.get("status") not in ("info", "waived")
                     and not str(c.get("id", "")).startswith("falsify.")]
            detail = (f"All {len(searched)} are counterexamples of the falsification search to the paper's requirements "
                      f"(each replays with windrower-verify simulate --replay); the other {len(gated)} gated checks "
                      "(stability, robustness, margins, specs, certificate, validation: the gate without "
                      "--falsify-budget) pass. " + detail)
        return {"ok": False, "counts": n,
                "text": f"Not ready to sign: {n['fail']} gate check{'s' * (n['fail'] != 1)} failed and "
                        f"{n['inconclusive']} inconclusive (of {len(checks)}).",
                "detail": detail}
    return {"ok": True, "counts": n,
            "text": f"The gate passes: {n['pass']} gated checks hold, on the hardware models and over the declared "
                    f"plant uncertainty, with the reference implementation's responses"
                    + (f"; {n['waived']} known deviations are waived by the policy, each within its limit"
                       if n["waived"] else "")
                    + (f"; {n['info']} more are reported without gating" if n["info"] else "") + ".",
            "detail": "What this rests on is below: what is proved, what is only checked numerically or by "
                      "simulation, the assumptions, and what is not covered."}


def _attention(results: Mapping) -> list[dict]:
    out = []
    for c in _checks(results):
        if c.get("status") in ("fail", "inconclusive"):
            out.append({"what": f"gate check {c.get('id')}: {c.get('status')}", "detail": c.get("detail", ""),
                        "href": "#" + anchor("check", c.get("id")), "group": "gate",
                        "short": f"{c.get('id')} ({c.get('status')})"})
    for c in results.get("claims") or []:
        if isinstance(c, Mapping) and c.get("verdict") in ("discrepancy", "not-checkable"):
            out.append({"what": f"claim {c.get('id')}: {c.get('verdict')}", "detail": c.get("computed", ""),
                        "href": "#" + anchor("claim", c.get("id")), "group": "claims",
                        "short": str(c.get("id")) + (" (not checkable)" if c.get("verdict") == "not-checkable" else "")})
    for e in results.get("validation") or []:
        if isinstance(e, Mapping) and not e.get("agrees"):
            gated = e.get("gating") is not False
            out.append({"what": f"validation {e.get('id')}: disagrees" + ("" if gated else " (informational: "
                        "compares with the paper's identified model or experiment)"),
                        "detail": e.get("note", ""), "href": "#" + anchor("validation", e.get("id")),
                        "group": "simulation", "short": f"{e.get('id')}" + ("" if gated else " (informational)")})
    rob = results.get("robustness")
    if isinstance(rob, Mapping):
        for m, spec in sorted((rob.get("specs") or {}).items()):
            frac = (spec or {}).get("fraction_meeting")
            if isinstance(frac, (int, float)) and frac < 1:
                out.append({"what": f"Monte-Carlo: {m} met in {100 * frac:.3g} % of {rob.get('runs')} runs",
                            "detail": f"spec {spec.get('sense', '')} {_num(spec.get('limit'))} ({spec.get('source', '')})",
                            "href": "#montecarlo", "group": "simulation",
                            "short": f"Monte-Carlo {m}: {100 * frac:.3g} % of runs"})
    fal = results.get("falsification")
    if isinstance(fal, Mapping):
        for rid, e in sorted(fal.items()):
            if isinstance(e, Mapping) and e.get("falsified"):
                out.append({"what": f"requirement {rid}: falsified", "detail":
                            f"least robustness {_num(e.get('min_robustness'))} after "
                            f"{e.get('simulations_to_violation')} simulations", "href": "#falsification",
                            "group": "simulation", "short": f"{rid} falsified"})
    if isinstance(fal, Mapping):
        hashes = {pt.get("config_hash") for e in fal.values() if isinstance(e, Mapping)
                  for pt in (e.get("counterexample") or e.get("closest"),) if isinstance(pt, Mapping)}
        if hashes and hashes != {results.get("config_hash")}:
            out.append({"what": "the falsification search is stale", "detail": "its points were searched on another "
                        "configuration; rerun `windrower-verify falsify --all`", "href": "#falsification",
                        "group": "gate", "short": "falsification search stale"})
    sens = results.get("sensitivity")
    if isinstance(sens, Mapping) and sens.get("stale"):
        out.append({"what": "the sensitivity study is stale", "detail": "it was computed for another configuration "
                    f"(hash {sens.get('config_hash')}); rerun `windrower-verify sensitivity`", "href": "#sensitivity",
                    "group": "gate", "short": "sensitivity study stale"})
    return out


def _proved(results: Mapping) -> tuple[list[dict], list[dict]]:
    proved, numeric = [], []
    for e in catalogue.entries():
        if not e.gated:
            continue
        L = e.find(results)
        if not isinstance(L, Mapping) or L.get("error"):
            continue
        sym = _symbol(L.get("gain_key"))
        methods = [m for m in L.get("gain_interval_methods") or [] if m]
        href = "#" + anchor("check", f"stability.{e.check_id}")
        if methods and all(m in _EXACT for m in methods):
            proved.append({"what": f"{e.label}: stable for {_interval(L.get('gain_interval'), sym)}, the design "
                                   f"{sym} = {_num(L.get('gain'))} {'inside' if L.get('gain_in_interval') else 'OUTSIDE'}",
                           "how": "bounds " + " / ".join(methods) + f" ({e.model} model, {e.section})", "href": href})
        rob = L.get("robust")
        if (isinstance(rob, Mapping) and rob.get("gain_interval") is not None
                and not str(rob.get("method", "")).startswith("no declared uncertainty")):
            text = (f"{e.label}: robustly stable for {_interval(rob.get('gain_interval'), sym)} over "
                    + ", ".join(f"{k} in [{_num(v[0])}, {_num(v[1])}]" for k, v in sorted((rob.get("box") or {}).items())
                                if isinstance(v, (list, tuple)) and len(v) == 2))
            item = {"what": text if rob.get("box") else f"{e.label}: {rob.get('method', '')}",
                    "how": rob.get("method", ""), "href": "#" + anchor("check", f"robust_stability.{e.check_id}")}
            (numeric if "numerical" in str(rob.get("method", "")) else proved).append(item)
    for name, r in sorted((results.get("regions") or {}).items()):
        if isinstance(r, Mapping) and r.get("verdict"):
            arg = str(r.get("argument", ""))
            proved.append({"what": f"valve region {name}: {r.get('verdict')}",
                           "how": arg if len(arg) <= 240 else arg[:arg.rfind(" ", 0, 240)] + " …", "href": "#regions"})
    lmi = results.get("lmi")
    if isinstance(lmi, Mapping) and lmi:
        ex = lmi.get("exact_check") or {}
        items = [i for i in ex.get("items") or [] if isinstance(i, Mapping)]
        pivots = [i.get("min_pivot") for i in items if isinstance(i.get("min_pivot"), (int, float))]
        if lmi.get("certificate_verified"):
            proved.append({"what": "switching among the cylinder branches and regions: a common quadratic Lyapunov "
                                   f"function for all {len(lmi.get('modes') or [])} modes (stable under arbitrary "
                                   "switching, bank realisation)",
                           "how": f"LMI solved with {(lmi.get('solver') or {}).get('name', 'the solver')}, then "
                                  f"{len(items)} matrix inequalities checked in exact rational arithmetic (least "
                                  f"pivot {_num(min(pivots) if pivots else None)})", "href": "#certificate"})
        else:
            numeric.append({"what": "switching among the cylinder branches: no verified certificate",
                            "how": str(lmi.get("status", "")), "href": "#certificate"})
    sat = ((results.get("loops") or {}).get("velocity") or {}).get("saturation")
    if isinstance(sat, Mapping):
        for s in sat.get("proved") or []:
            numeric.append({"what": f"velocity loop with actuator saturation: {s}",
                            "how": "circle criterion on a frequency grid", "href": "#saturation"})
    for e in catalogue.entries():
        if e.gated:
            L = e.find(results)
            if isinstance(L, Mapping) and isinstance(L.get("margins"), Mapping):
                m = L["margins"]
                numeric.append({"what": f"{e.label}: gain margin {_num(m.get('gain_margin_db'), 3)} dB, phase margin "
                                        f"{_num(m.get('phase_margin_deg'), 3)}°",
                                "how": "frequency response of the sampled loop (python-control)",
                                "href": "#" + anchor("check", f"gain_margin.{e.check_id}")})
    return proved, numeric


def _simulated(results: Mapping) -> list[dict]:
    out = []
    val = [e for e in results.get("validation") or [] if isinstance(e, Mapping)]
    if val:
        agree = [e for e in val if e.get("agrees")]
        out.append({"what": f"reference implementation against the analyses: {len(agree)} of {len(val)} entries agree",
                    "how": ", ".join(str(e.get("id")) for e in val), "href": "#validation"})
    for c in _checks(results):
        if str(c.get("id", "")).startswith("spec.cascade."):
            out.append({"what": f"{c.get('id')}: {c.get('status')}", "how": c.get("detail", ""),
                        "href": "#" + anchor("check", c.get("id"))})
    lmi = results.get("lmi")
    sim = (lmi or {}).get("simulation") if isinstance(lmi, Mapping) else None
    if isinstance(sim, Mapping) and sim:
        out.append({"what": f"switched cylinder modes: {sim.get('random_runs')} random switching sequences of "
                            f"{sim.get('steps')} steps (seed {sim.get('seed')}), never diverging: "
                            f"{'yes' if sim.get('never_diverges') else 'NO'}",
                    "how": f"largest norm ratio {_num(sim.get('random_max_norm_ratio'))} (worst case "
                           f"{_num(sim.get('worst_case_max_norm_ratio'))}, Lyapunov bound {_num(sim.get('lyapunov_bound'))})",
                    "href": "#certificate"})
    rob = results.get("robustness")
    if isinstance(rob, Mapping) and rob.get("runs"):
        frac = (rob.get("fraction_meeting") or {}).get("all")
        out.append({"what": f"Monte-Carlo campaign: {rob.get('runs')} runs (seed {rob.get('seed')}), every spec met "
                            f"together in {_num(100 * frac if isinstance(frac, (int, float)) else None, 3)} %",
                    "how": "plants drawn within the declared ranges", "href": "#montecarlo"})
    fal = results.get("falsification")
    if isinstance(fal, Mapping) and fal:
        n_f = sum(1 for e in fal.values() if isinstance(e, Mapping) and e.get("falsified"))
        budget = next((e.get("budget") for e in fal.values() if isinstance(e, Mapping)), None)
        out.append({"what": f"falsification search: {n_f} of {len(fal)} requirements falsified within {budget} "
                            "simulations each", "how": "CMA-ES after a uniform warm-up; STL robustness (rtamt)",
                    "href": "#falsification"})
    return out


def _assumed(results: Mapping) -> list[dict]:
    """Each assumption with the verdicts that rest on it: those the sensitivity study saw
    flip (and where), else the gated loops whose keys include it."""
    assumptions = results.get("assumptions") or {}
    sens = results.get("sensitivity") if isinstance(results.get("sensitivity"), Mapping) else None
    flips = {}
    if sens:
        for a in sens.get("assumptions") or []:
            if isinstance(a, Mapping):
                flips[a.get("key")] = a
    readers: dict[str, list[str]] = {}
    for e in catalogue.entries():
        if not e.gated:
            continue
        keys = {e.gain_key, *e.dependent_keys, *(k for pair in e.uncertain for k in pair)}
        for k in keys:
            if k in assumptions:
                readers.setdefault(k, []).append(e.check_id)
    out = []
    for key in sorted(assumptions):
        a = flips.get(key)
        if a and a.get("flips"):
            fl = a["flips"]
            nearest = fl[0]
            what = (f"{key}: {len(fl)} verdict{'s' * (len(fl) != 1)} flip within {a.get('stated')}; nearest: "
                    f"{nearest.get('item')} ({nearest.get('nominal')} → {nearest.get('flipped')}) at "
                    f"{_num(nearest.get('at'))}" + (f", {100 * nearest['margin']:+.3g} %" if
                                                     isinstance(nearest.get("margin"), (int, float)) else ""))
            out.append({"what": what, "how": "sensitivity study", "href": "#" + anchor("sens", key), "flips": True})
        elif key in readers:
            how = (f"nothing flips within {a.get('stated')}" if a else "no sensitivity study in this document")
            out.append({"what": f"{key}: read by " + ", ".join(sorted(set(readers[key]))), "how": how,
                        "href": "#assumptions", "flips": False})
    out.sort(key=lambda a: not a["flips"])  # those a verdict flips under first (stable: key order within)
    return out


def _not_covered(results: Mapping) -> list[dict]:
    out = [{"what": s, "href": "#validation"} for s in SCOPE_LIMITS]
    sat = ((results.get("loops") or {}).get("velocity") or {}).get("saturation")
    if isinstance(sat, Mapping):
        out += [{"what": f"velocity loop with saturation: not proved: {s}", "href": "#saturation"}
                for s in sat.get("not_proved") or []]
    lmi = results.get("lmi")
    if isinstance(lmi, Mapping):
        for name, v in sorted((lmi.get("variants") or {}).items()):
            if isinstance(v, Mapping) and not v.get("joint_certificate_verified"):
                out.append({"what": f"switching in the {name} realisation of the compensators: no common quadratic "
                                    f"Lyapunov function ({v.get('joint_reason', v.get('joint_status', ''))}); "
                                    "stability under arbitrary switching is not established for it",
                            "href": "#certificate"})
    for e in catalogue.entries():
        if e.gated:
            L = e.find(results)
            rob = (L or {}).get("robust") if isinstance(L, Mapping) else None
            if isinstance(rob, Mapping) and "no declared uncertainty" in str(rob.get("method", "")):
                out.append({"what": f"{e.label}: no plant uncertainty is declared, so its robust interval is the "
                                    "nominal one", "href": "#" + anchor("check", f"robust_stability.{e.check_id}")})
    for c in results.get("claims") or []:
        if isinstance(c, Mapping) and c.get("verdict") == "not-checkable":
            out.append({"what": f"claim {c.get('id')}: not checkable ({c.get('note', '')})",
                        "href": "#" + anchor("claim", c.get("id"))})
    for e in results.get("validation") or []:
        if isinstance(e, Mapping) and e.get("gating") is False:
            out.append({"what": f"validation {e.get('id')} compares with the paper's identified model or experiment "
                                "and is reported, not gated", "href": "#" + anchor("validation", e.get("id"))})
    for sec, text, cmd in (("falsification", "no falsification search", "report --falsify-budget N"),
                           ("sensitivity", "no assumption sensitivity study", "sensitivity --out FILE; report "
                                                                              "--sensitivity FILE"),
                           ("robustness", "no Monte-Carlo campaign", "report")):
        if not results.get(sec):
            out.append({"what": f"{text} in this document (`windrower-verify {cmd}`)", "href": f"#{sec}"})
    sens = results.get("sensitivity")
    if isinstance(sens, Mapping) and sens.get("skip_tables"):
        out.append({"what": "the sensitivity study leaves out the tables " + ", ".join(sens["skip_tables"])
                            + " (they configure searches that run only on request)", "href": "#sensitivity"})
    return out


def _nearest_gate_flips(results: Mapping, n: int = 4) -> list[dict]:
    """The ``n`` smallest relative assumption changes (sensitivity study) under which a gate
    check that passes fails: how close the design is to a red gate."""
    sens = results.get("sensitivity")
    if not isinstance(sens, Mapping):
        return []
    found = []
    for a in sens.get("assumptions") or []:
        if not isinstance(a, Mapping):
            continue
        for f in a.get("flips") or []:
            if (isinstance(f, Mapping) and str(f.get("item", "")).startswith("check ") and f.get("nominal") == "pass"
                    and f.get("flipped") in ("fail", "inconclusive") and isinstance(f.get("margin"), (int, float))):
                found.append((abs(f["margin"]), str(a.get("key")), f))
    found.sort(key=lambda t: (t[0], t[1], str(t[2].get("item"))))
    out, seen = [], set()
    for m, key, f in found:
        check = str(f["item"]).split(" ", 1)[1]
        if check in seen:
            continue
        seen.add(check)
        out.append({"short": f"{check}: {key} {100 * f['margin']:+.3g} %", "href": "#" + anchor("sens", key)})
        if len(out) == n:
            break
    return out


#: The at-a-glance rows of the attention list: (group, heading, text when empty).
ATTENTION_GROUPS = (("gate", "Failing or inconclusive gate checks", "none"),
                    ("claims", "The paper's statements found in disagreement (claims ledger)", "none"),
                    ("simulation", "Simulations that disagree or miss a spec", "none"))


def sign_off(results: Mapping) -> dict:
    """The sign-off section's content (see the module docstring)."""
    proved, numeric = _proved(results)
    attention = _attention(results)
    assumed = _assumed(results)
    glance = [{"title": title, "empty": empty, "items": [a for a in attention if a.get("group") == g]}
              for g, title, empty in ATTENTION_GROUPS]
    return {"verdict": _verdict(results), "attention": attention, "glance": glance,
            "nearest": _nearest_gate_flips(results), "proved": proved,
            "numeric": numeric + _simulated(results), "assumed": assumed,
            "assumed_flipping": sum(1 for a in assumed if a.get("flips")),
            "sensitivity": isinstance(results.get("sensitivity"), Mapping), "not_covered": _not_covered(results)}
