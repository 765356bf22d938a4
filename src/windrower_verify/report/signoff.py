"""The report's sign-off section: one verdict for the design and what it rests on.

Read from the results document only (the gate's checks, the loops' exact and robust
intervals with their methods, the region verdicts, the switched-system certificate, the
validation runs, the Monte-Carlo campaign, the falsification search and the assumption
sensitivity study); nothing is computed here beyond counting and choosing words.

The lists:

* **proved**: a statement with an exact or certified argument (exact rational or
  closed-form bounds, certified enclosures, a Lyapunov certificate checked in rational
  arithmetic, region arguments), each with its method; a loop interval, robust interval,
  switching certificate or circle criterion counts only when the independent checker
  (``results["certification"]["holds"]``, :mod:`windrower_verify.certcheck`) accepted it;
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
from ..catalogue import gain_symbol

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


def _checks(results: Mapping) -> list[Mapping]:
    return [c for c in results.get("checks") or [] if isinstance(c, Mapping)]


#: The statuses a gate check can have, in the order the counts are written: the gated ones
#: (``waived``: a failure a policy accepts, when the gate writes it) then ``info`` (reported,
#: not gated).  A status outside this list is counted under its own name and blocks the sign-off.
GATED_STATUSES = ("pass", "waived", "fail", "inconclusive")
STATUSES = GATED_STATUSES + ("info",)
#: The words of the one verdict.
READY, NOT_READY = "Ready to sign", "Not ready to sign"


def _plural(n: int, word: str, plural: str | None = None) -> str:
    return f"{n} {word if n == 1 else (plural or word + 's')}"


def _status(c: Mapping) -> str:
    """A check's status (a document without statuses: from ``passed``)."""
    return str(c.get("status", "pass" if c.get("passed") else "fail"))


def check_counts(checks: list) -> dict:
    """Counts of the checks by status (every status of :data:`STATUSES`, and any other
    under its own name), ``gated`` (all but ``info``) and ``total``: the counts add up,
    ``sum(by status) == total`` and ``total - info == gated``."""
    n = {s: 0 for s in STATUSES}
    for c in checks:
        s = _status(c)
        n[s] = n.get(s, 0) + 1
    n["total"] = len(checks)
    n["gated"] = n["total"] - n["info"]
    return n


def families(results: Mapping) -> list[dict]:
    """One row per check family (the id's first part: ``stability``, ``spec``, ``falsify``...)
    in the gate's order, with the counts by status: the verdict of every family, so that two
    documents can be compared over the checks they share."""
    order: dict[str, list] = {}
    for c in _checks(results):
        order.setdefault(str(c.get("id", "")).split(".", 1)[0], []).append(c)
    return [dict(check_counts(cs), family=f) for f, cs in order.items()]


def _short_hash(h: Any) -> str:
    return str(h)[:12] if h else "—"


def _date(sec: Mapping) -> str | None:
    for k in ("generated", "date", "created"):
        if isinstance(sec.get(k), str) and sec.get(k):
            return sec[k]
    return None


def _tool_version(sec: Mapping) -> str | None:
    for k in ("windrower_verify", "tool_version"):
        if isinstance(sec.get(k), str) and sec.get(k):
            return sec[k]
    return None


def _point_hashes(fal: Mapping) -> list[str]:
    return sorted({str(pt.get("config_hash")) for e in fal.values() if isinstance(e, Mapping)
                   for pt in (e.get("counterexample") or e.get("closest"),)
                   if isinstance(pt, Mapping) and pt.get("config_hash")})


def staleness(results: Mapping) -> dict[str, str]:
    """The attached studies that do not describe this document's design, each with why:
    ``{"falsification search": "searched on configuration 1a2b... (this document's: 3c4d...)", ...}``.

    An attachment is stale when the configuration hash it records differs from the
    document's ``config_hash`` (the falsification search: any of its points'; the Monte-Carlo
    campaign: its ``config_hash``; the sensitivity study: its ``stale`` flag, set when it was
    attached, since its hash leaves some tables out), or when it records a tool version
    (``windrower_verify``) other than the document's (``versions.windrower_verify``).  A stale
    attachment is *not included* in the verdict's scope (:func:`scope`), and a stale
    attachment that carries gated checks (the ``falsify.REQ`` checks) makes the document not
    ready to sign: those checks are of another design."""
    own = results.get("config_hash")
    versions = results.get("versions") if isinstance(results.get("versions"), Mapping) else {}
    own_version = versions.get("windrower_verify")
    out: dict[str, str] = {}

    def version_reason(sec: Mapping) -> str | None:
        v = _tool_version(sec)
        if v and own_version and v != own_version:
            return f"computed by windrower-verify {v} (this document's: {own_version})"
        return None

    fal = results.get("falsification")
    if isinstance(fal, Mapping) and fal:
        hashes = _point_hashes(fal)
        reasons = []
        if hashes and hashes != [str(own)]:
            reasons.append(f"searched on configuration {', '.join(_short_hash(h) for h in hashes)} "
                           f"(this document's: {_short_hash(own)})")
        versions_seen = sorted({v for e in fal.values() if isinstance(e, Mapping) for v in (_tool_version(e),) if v})
        if own_version and any(v != own_version for v in versions_seen):
            reasons.append(f"computed by windrower-verify {', '.join(versions_seen)} (this document's: {own_version})")
        if reasons:
            out["falsification search"] = "; ".join(reasons)
    rob = results.get("robustness")
    if isinstance(rob, Mapping) and rob.get("runs"):
        reasons = []
        if rob.get("config_hash") and rob.get("config_hash") != own:
            reasons.append(f"run on configuration {_short_hash(rob.get('config_hash'))} "
                           f"(this document's: {_short_hash(own)})")
        if version_reason(rob):
            reasons.append(version_reason(rob))
        if reasons:
            out["Monte-Carlo campaign"] = "; ".join(reasons)
    sens = results.get("sensitivity")
    if isinstance(sens, Mapping) and sens:
        reasons = []
        if sens.get("stale"):
            reasons.append(f"computed for configuration {_short_hash(sens.get('config_hash'))}, not this document's")
        if version_reason(sens):
            reasons.append(version_reason(sens))
        if reasons:
            out["sensitivity study"] = "; ".join(reasons)
    return out


def scope(results: Mapping) -> list[dict]:
    """What the document includes and what it does not: the analyses, the falsification
    search, the Monte-Carlo campaign, the sensitivity study and the cascade, each with the
    configuration hash it was computed for, its date when it records one, whether the gate
    checks it (and with how many checks) and a one-line description.  A stale attachment
    (:func:`staleness`) is listed as not included, with ``stale`` and the reason."""
    checks = _checks(results)
    own = results.get("config_hash")
    stale = staleness(results)

    def gated(prefixes) -> int:
        return sum(1 for c in checks if str(c.get("id", "")).startswith(prefixes))

    def row(name, included, detail, href, *, checks=0, hash=None, date=None):
        why = stale.get(name) if included else None
        if why:
            detail = f"stale, not included: {why}; rerun it on this configuration. It holds: {detail}"
        return {"name": name, "included": included and not why, "checks": checks,
                "hash": hash if included else None, "date": date, "stale": bool(why), "detail": detail, "href": href}

    cascade_ids = ("spec.cascade.", "stability.cascade.", "robust_stability.cascade.")
    rows = [row("analyses: loops, valve regions, switching certificate, validation, claims", True,
                f"results schema {results.get('schema_version', '—')}, scope {results.get('scope', 'full')}",
                "#current", hash=_short_hash(own),
                checks=sum(1 for c in checks if not str(c.get("id", "")).startswith(("falsify.",) + cascade_ids)))]
    fal = results.get("falsification")
    if isinstance(fal, Mapping) and fal:
        entries = [e for e in fal.values() if isinstance(e, Mapping)]
        hashes = _point_hashes(fal)
        budgets = sorted({e.get("budget") for e in entries if e.get("budget") is not None})
        seeds = sorted({e.get("seed") for e in entries if e.get("seed") is not None})
        n_f = sum(1 for e in entries if e.get("falsified"))
        rows.append(row("falsification search", True,
                        f"{n_f} of {_plural(len(entries), 'requirement')} falsified; "
                        f"{', '.join(map(str, budgets)) or '—'} simulations each, seed {', '.join(map(str, seeds)) or '—'}",
                        "#falsification", checks=gated("falsify."),
                        hash=", ".join(_short_hash(h) for h in hashes) or "—",
                        date=next((d for d in map(_date, entries) if d), None)))
    else:
        rows.append(row("falsification search", False, "not run: `windrower-verify report --falsify-budget N` or "
                        "`--falsification FILE`", "#falsification", checks=gated("falsify.")))
    rob = results.get("robustness")
    if isinstance(rob, Mapping) and rob.get("runs"):
        frac = rob.get("fraction_meeting") or {}
        worst = sorted((v, k) for k, v in frac.items() if k != "all" and isinstance(v, (int, float)))
        rows.append(row("Monte-Carlo campaign", True, f"{rob.get('runs')} runs, seed {rob.get('seed')}; reported, not "
                        "gated" + (f"; least met: {worst[0][1]} in {100 * worst[0][0]:.3g} % of runs" if worst else ""),
                        "#montecarlo", hash=_short_hash(rob.get("config_hash") or own), date=_date(rob)))
    else:
        rows.append(row("Monte-Carlo campaign", False, "not in this document (`windrower-verify report` runs it)",
                        "#montecarlo"))
    sens = results.get("sensitivity")
    if isinstance(sens, Mapping) and sens:
        skip = ", ".join(str(t) for t in sens.get("skip_tables") or [])
        rows.append(row("sensitivity study", True, f"{sens.get('evaluations')} configurations decided"
                        + (f", tool {sens['windrower_verify']}" if sens.get("windrower_verify") else "")
                        + "; reported, not gated"
                        + (f"; its hash is of the configuration without the tables it leaves out ({skip})" if skip
                           else ""), "#sensitivity", hash=_short_hash(sens.get("config_hash")),
                        date=_date(sens)))
    else:
        rows.append(row("sensitivity study", False, "not attached: `windrower-verify sensitivity --out FILE`, then "
                        "`report --sensitivity FILE`", "#sensitivity"))
    cas = results.get("cascade")
    if isinstance(cas, Mapping) and cas:
        parts = ["reference-implementation responses" if any(k != "linear" for k in cas) else None,
                 "lifted linear model (cascade.linear)" if isinstance(cas.get("linear"), Mapping) else None]
        rows.append(row("whole cascade", True, " and ".join(p for p in parts if p)
                        + (f"; error: {cas['error']}" if cas.get("error") else ""), "#cascade",
                        checks=gated(cascade_ids), hash=_short_hash(own), date=_date(cas)))
    else:
        rows.append(row("whole cascade", False, "no cascade section in this document", "#cascade",
                        checks=gated(cascade_ids)))
    return rows


def _verdict(results: Mapping) -> dict:
    """The one verdict: "Ready to sign" when the document carries gate checks and none of the
    gated ones fails, is inconclusive or has an unknown status; else "Not ready to sign".
    Always over the checks the document carries, with what it does not include."""
    checks = _checks(results)
    n = check_counts(checks)
    rows = scope(results)
    missing = [r["name"] + (" (stale)" if r["stale"] else "") for r in rows if not r["included"]]
    scope_text = (f"over the {_plural(n['total'], 'check')} this document carries"
                  + (f" ({n['info']} of them reported without gating)" if n["info"] else "")
                  + (f"; not included: {', '.join(missing)}" if missing else "; nothing left out"))
    unknown = sorted(s for s in n if s not in STATUSES + ("total", "gated") and n[s])
    bad = [c for c in checks if _status(c) in ("fail", "inconclusive") or _status(c) in unknown]
    waived = f", {n['waived']} waived" if n["waived"] else ""
    if not checks:
        return {"ok": False, "word": NOT_READY, "counts": n, "scope": scope_text,
                "text": f"{NOT_READY}: the results document carries no gate checks.",
                "detail": "Run `windrower-verify report` (which runs the gate) or `gate --json`."}
    why = staleness(results)
    stale_gated = [r for r in rows if r["stale"] and r["checks"]]
    if stale_gated and not bad:
        names = ", ".join(f"the {r['name']} ({r['checks']} gated checks)" for r in stale_gated)
        return {"ok": False, "word": NOT_READY, "counts": n, "scope": scope_text,
                "text": f"{NOT_READY}: {names} is stale, so its checks are of another design; "
                        f"the other gated checks pass{waived and ' or are waived'}, {scope_text}.",
                "detail": "Rerun the stale part on this configuration (or leave it out) and regenerate the report; "
                          + "; ".join(f"the {r['name']} was {why[r['name']]}" if why[r["name"]].startswith("searched")
                                      else f"the {r['name']}: {why[r['name']]}" for r in stale_gated) + "."}
    if bad:
        searched = [c for c in bad if str(c.get("id", "")).startswith("falsify.")]
        detail = "Each is listed under “needs attention” with a link to its row."
        if stale_gated:
            detail = (", ".join(f"The {r['name']} is stale: its {r['checks']} gated checks are of another design"
                                for r in stale_gated) + ". " + detail)
        if searched and len(searched) == len(bad):
            detail = (f"All {len(bad)} are counterexamples of the falsification search to the paper's requirements "
                      f"(each replays with windrower-verify simulate --replay); the other {n['gated'] - len(bad)} "
                      f"gated checks pass{' or are waived' if n['waived'] else ''}. " + detail)
        extra = "".join(f", {n[s]} with status {s!r}" for s in unknown)
        return {"ok": False, "word": NOT_READY, "counts": n, "scope": scope_text,
                "text": f"{NOT_READY}: {n['fail']} of the {n['gated']} gated checks fail and {n['inconclusive']} "
                        f"are inconclusive{extra} ({n['pass']} pass{waived}), {scope_text}.",
                "detail": detail}
    return {"ok": True, "word": READY, "counts": n, "scope": scope_text,
            "text": f"{READY}: all {n['gated']} gated checks pass"
                    + (f" or are waived ({n['pass']} pass{waived})" if n["waived"] else "") + f", {scope_text}.",
            "detail": "What this rests on follows: what is proved, what is only checked numerically or by "
                      "simulation, the assumptions, and what is not covered."}


def assumption_keys(results: Mapping) -> list[str]:
    """The assumptions of a results document: the configuration values the paper does not
    print (its ``assumptions`` member, the shipped design's ``[assumptions]`` table), sorted.
    Their number is the one count of assumptions every output states."""
    a = results.get("assumptions")
    return sorted(a) if isinstance(a, Mapping) else []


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
    anchors = {"falsification search": "#falsification", "Monte-Carlo campaign": "#montecarlo",
               "sensitivity study": "#sensitivity"}
    for name, why in staleness(results).items():
        out.append({"what": f"the {name} is stale", "detail": f"{why}; it is not included in the verdict's scope: "
                    "rerun it on this configuration", "href": anchors.get(name, "#sign-off"),
                    "group": "gate", "short": f"{name} stale"})
    return out


def _proved(results: Mapping) -> tuple[list[dict], list[dict]]:
    proved, numeric = [], []
    cert = results.get("certification")
    holds = set(cert.get("holds") or []) if isinstance(cert, Mapping) else None

    def accepted(check_id: str) -> bool:
        """Proved means the independent checker accepted the certificate (documents without a
        certification section: the analyses' own methods, as before)."""
        return holds is None or check_id in holds
    for e in catalogue.entries():
        if not e.gated:
            continue
        L = e.find(results)
        if not isinstance(L, Mapping) or L.get("error"):
            continue
        sym = gain_symbol(L.get("gain_key"))
        methods = [m for m in L.get("gain_interval_methods") or [] if m]
        href = "#" + anchor("check", f"stability.{e.check_id}")
        if methods and all(m in _EXACT for m in methods) and not accepted(f"stability.{e.check_id}"):
            numeric.append({"what": f"{e.label}: stable for {_interval(L.get('gain_interval'), sym)} (its certificate "
                                    "was not accepted by the checker)", "how": "bounds " + " / ".join(methods),
                            "href": href})
        elif methods and all(m in _EXACT for m in methods):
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
            ok = "numerical" not in str(rob.get("method", "")) and accepted(f"robust_stability.{e.check_id}")
            (proved if ok else numeric).append(item)
    for name, r in sorted((results.get("regions") or {}).items()):
        if isinstance(r, Mapping) and r.get("verdict"):
            arg = str(r.get("argument", ""))
            arg = arg if len(arg) <= 240 else arg[:arg.rfind(" ", 0, 240)] + " …"
            if accepted(f"regions.{name}"):
                proved.append({"what": f"valve region {name}: {r.get('verdict')}", "how": arg, "href": "#regions"})
            else:   # an exact argument of the analysis that the certificate checker does not re-verify
                numeric.append({"what": f"valve region {name}: {r.get('verdict')} (exact in the analysis; no "
                                        "certificate that `certify` re-checks, so not listed as proved)",
                                "how": arg, "href": "#regions"})
    lmi = results.get("lmi")
    if isinstance(lmi, Mapping) and lmi:
        ex = lmi.get("exact_check") or {}
        items = [i for i in ex.get("items") or [] if isinstance(i, Mapping)]
        pivots = [i.get("min_pivot") for i in items if isinstance(i.get("min_pivot"), (int, float))]
        if lmi.get("certificate_verified") and accepted("switched.certificate"):
            proved.append({"what": "switching among the cylinder branches and regions: a common quadratic Lyapunov "
                                   f"function for all {len(lmi.get('modes') or [])} modes (stable under arbitrary "
                                   "switching, bank realisation)",
                           "how": f"LMI solved with {(lmi.get('solver') or {}).get('name', 'the solver')}, then "
                                  f"{len(items)} matrix inequalities checked in exact rational arithmetic (least "
                                  f"pivot {_num(min(pivots) if pivots else None)})", "href": "#certificate"})
        else:
            numeric.append({"what": "switching among the cylinder branches: no verified certificate",
                            "how": str(lmi.get("status", "")), "href": "#certificate"})
    lin = (results.get("cascade") or {}).get("linear") if isinstance(results.get("cascade"), Mapping) else None
    combos = lin.get("combinations") if isinstance(lin, Mapping) else None
    for comb, c in sorted(combos.items()) if isinstance(combos, Mapping) else ():
        if not isinstance(c, Mapping) or not isinstance(c.get("certificate"), Mapping):
            continue
        item = {"what": f"the lifted linear cascade ({comb}): stable at the configured gains",
                "how": str(c["certificate"].get("method", "")), "href": "#cascade"}
        # proved only when the checker accepted its certificate
        (proved if holds is not None and f"stability.cascade.{comb}" in holds else numeric).append(item)
    sat = ((results.get("loops") or {}).get("velocity") or {}).get("saturation")
    if isinstance(sat, Mapping):
        circ = sat.get("circle") or {}
        for d, c in (circ.items() if isinstance(circ, Mapping) else ()):
            if not isinstance(c, Mapping) or not c.get("certified"):
                continue
            cid = (c.get("certificate") or {}).get("check", "")
            item = {"what": f"velocity loop with actuator saturation (delay {d}): absolute stability by the circle "
                            f"criterion, sector [{_num((c.get('sector') or [None])[0])}, 1]",
                    "how": str(c.get("certificate_method", "")), "href": "#saturation"}
            (proved if accepted(cid) else numeric).append(item)
        for s in sat.get("checked_numerically") or []:
            numeric.append({"what": f"velocity loop: {s}", "how": "frequency response on a grid",
                            "href": "#saturation"})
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
    for key in assumption_keys(results):
        a = flips.get(key)
        if a and a.get("flips"):
            fl = a["flips"]
            nearest = fl[0]
            what = (f"{key}: {len(fl)} verdict{'s' * (len(fl) != 1)} flip within {a.get('stated')}; nearest: "
                    f"{nearest.get('item')} ({nearest.get('nominal')} → {nearest.get('flipped')}) at "
                    f"{_num(nearest.get('at'))}" + (f", {100 * nearest['margin']:+.3g} %" if
                                                     isinstance(nearest.get("margin"), (int, float)) else ""))
            out.append({"key": key, "what": what, "how": "sensitivity study", "href": "#" + anchor("sens", key),
                        "flips": True, "read": True})
        else:
            read = key in readers
            rests = ("read by " + ", ".join(sorted(set(readers[key]))) if read
                     else "read by no gated loop directly")
            how = (f"nothing flips within {a.get('stated')}" if a else
                   ("not in the sensitivity study" if sens else "no sensitivity study in this document"))
            out.append({"key": key, "what": f"{key}: {rests}", "how": how,
                        "href": "#" + anchor("sens", key) if a else "#" + anchor("assumption", key),
                        "flips": False, "read": read})
    out.sort(key=lambda a: (not a["flips"], not a["read"]))  # those a verdict flips under first (stable)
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


#: The packages the title block names first (the rest of ``versions`` follows, sorted).
_TOOL_KEYS = ("windrower_verify", "git_commit", "python")


def title_block(results: Mapping, *, generated: str | None = None) -> dict:
    """The title block: tool version and commit (``versions``: whatever it records), the
    configuration hash, the gain file (``inputs``, written by ``report``) and how the
    configuration differs from the shipped design, the environment, the generation time
    (``generated``: from ``SOURCE_DATE_EPOCH`` only, so that a report is reproducible)."""
    from ..config import differences_from_shipped
    versions = results.get("versions") if isinstance(results.get("versions"), Mapping) else {}
    inputs = results.get("inputs") if isinstance(results.get("inputs"), Mapping) else {}
    diff = differences_from_shipped(results.get("config") or {}) if results.get("config") else None
    commit = versions.get("git_commit")
    if "git_commit" not in versions:
        commit_text = "not recorded in this document"
    else:
        commit_text = str(commit) if commit else "none (not run from a git checkout)"
    config_file = inputs.get("config_file")
    overrides = [str(o) for o in inputs.get("overrides") or []]
    if config_file:
        gain_file = str(config_file)
    elif diff == [] and not overrides:
        gain_file = "none: the shipped design"
    elif inputs:
        gain_file = "none: the shipped design with --set overrides"
    else:
        gain_file = "not recorded in this document"
    env = [(k, "—" if v is None else str(v)) for k, v in sorted(versions.items()) if k not in _TOOL_KEYS]
    return {"tool": versions.get("windrower_verify"), "commit": commit_text, "python": versions.get("python"),
            "config_hash": results.get("config_hash"), "gain_file": gain_file, "overrides": overrides,
            "diff": [(k, "—" if a is None else str(a), "—" if b is None else str(b)) for k, a, b in diff or []],
            "diff_known": diff is not None, "environment": env, "generated": generated}


def sign_off(results: Mapping, *, generated: str | None = None) -> dict:
    """The sign-off section's content (see the module docstring)."""
    proved, numeric = _proved(results)
    attention = _attention(results)
    assumed = _assumed(results)
    glance = [{"title": title, "empty": empty, "items": [a for a in attention if a.get("group") == g]}
              for g, title, empty in ATTENTION_GROUPS]
    # a stale study is not of this design: its flips are not this design's nearest failures
    sens_current = isinstance(results.get("sensitivity"), Mapping) and "sensitivity study" not in staleness(results)
    return {"verdict": _verdict(results), "attention": attention, "glance": glance, "scope": scope(results),
            "families": families(results), "title": title_block(results, generated=generated),
            "nearest": _nearest_gate_flips(results) if sens_current else [], "proved": proved,
            "numeric": numeric + _simulated(results), "assumed": assumed,
            "assumptions_total": len(assumption_keys(results)),
            "assumed_read": sum(1 for a in assumed if a.get("read")),
            "assumed_flipping": sum(1 for a in assumed if a.get("flips")),
            "sensitivity": sens_current, "not_covered": _not_covered(results)}
