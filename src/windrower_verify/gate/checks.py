"""The gate's checks over a results document: stability, margins, specs, the switched-system
certificate and the validation entries.  Each reads the document only."""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

from .. import catalogue
from .blame import Blame, cylinder_candidates, loop_candidates
from .records import FAIL, INCONCLUSIVE, INFO, PASS, Check, _interval_text, _symbol, _val, fmt


def gated_loops(results: Mapping) -> list[tuple[str, Mapping]]:
    """(check-id suffix, LOOP) for every catalogue loop the gate checks, in report order."""
    out = []
    for e in catalogue.entries(gated=True):
        L = e.find(results)
        if L is not None:
            out.append((e.check_id, L))
    return out


def _what(loop_id: str) -> str:
    try:
        e = catalogue.by_check_id(loop_id)
    except KeyError:
        return loop_id
    if e.family == "cylinder":
        return f"cylinder branch {e.branch} in region {e.region}"
    return {"current": "the current loop", "current.with_filter": "the current loop with its filter (hardware)",
            "velocity": "the velocity loop (delay dropped)",
            "velocity.with_delay": "the velocity loop with its delay"}.get(loop_id, loop_id)


def spec_applies(loop_id: str, spec: str, model: str) -> bool | None:
    """Whether a performance spec is gated on a loop: True (gated), None (reported beside, not
    gated: the figure of the other model) or False (does not apply).  Damping and settling read
    the models of ``specs.model`` where a family has both (the current loop); overshoot is gated
    on every velocity model that carries it."""
    e = catalogue.by_check_id(loop_id)
    if spec not in e.specs:
        return False
    if spec == "overshoot":
        return True
    twins = [x for x in catalogue.entries(family=e.family, gated=True) if spec in x.specs and x.model != e.model
             and x.branch == e.branch and x.side == e.side]
    if not twins:
        return True
    return True if e.model == model else None


def _num(x) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _stability_check(loop_id: str, L: Mapping, blame: Blame) -> Check:
    gk = L.get("gain_key")
    key, line = blame.pick(loop_candidates(loop_id))
    gain = L.get("gain")
    itv = L.get("gain_interval")
    flag = L.get("stable")
    sym = _symbol(gk or "K")
    cid = f"stability.{loop_id}"
    if not isinstance(itv, (list, tuple)) or len(itv) != 2 or _num(gain) is None or not isinstance(flag, bool):
        return Check(cid, INCONCLUSIVE, f"{_what(loop_id)}: the results document does not report "
                     f"gain, gain_interval and stable (found gain={gain!r}, gain_interval={itv!r}, "
                     f"stable={flag!r})", gain, itv, key, line)
    lo, hi = (_num(itv[0]), _num(itv[1]))
    inside = (lo is None or gain > lo) and (hi is None or gain < hi)
    rho = _num(L.get("spectral_radius"))
    rho_txt = f"; spectral radius {fmt(rho)}" if rho is not None else ""
    interval = _interval_text(lo, hi, sym)
    dep = ""
    if key and key != gk:
        dep = f" (the interval as configured with {key} = {_val(blame.value(key))})"
    if inside and flag:
        if hi is not None and hi != 0:
            room = f" ({100 * (hi - gain) / abs(hi):.1f} % below the upper bound)"
        elif lo is not None:
            room = f" (above the lower bound by {fmt(gain - lo)})"
        else:
            room = ""
        return Check(cid, PASS, f"{gk} = {_val(gain)} is inside the stable interval {interval}{room}{rho_txt}",
                     gain, [lo, hi], key, line)
    if not inside:
        if hi is not None and gain >= hi:
            by, bound, word = gain - hi, hi, "exceeds the bound"
        else:
            by, bound, word = lo - gain, lo, "is below the bound"
        pct = f", {100 * by / abs(bound):.1f} %" if bound else ""
        status = FAIL if not flag else INCONCLUSIVE
        extra = "" if not flag else ("; but the loop is reported stable: the interval and the poles disagree")
        return Check(cid, status, f"{gk} = {_val(gain)} is outside the stable interval {interval} "
                     f"({word} by {fmt(by)}{pct}){dep}{rho_txt}{extra}", gain, [lo, hi], key, line)
    return Check(cid, INCONCLUSIVE, f"{gk} = {_val(gain)} is inside the stable interval {interval}{dep}, "
                 f"but {_what(loop_id)} is reported unstable{rho_txt}: the interval and the poles disagree",
                 gain, [lo, hi], key, line)


def _margin_check(loop_id: str, L: Mapping, blame: Blame, specs: Mapping, kind: str) -> Check:
    gk = L.get("gain_key")
    key, line = blame.pick(loop_candidates(loop_id))
    m = L.get("margins")
    if kind == "gain":
        cid, field_, spec_key, unit, what = (f"gain_margin.{loop_id}", "gain_margin_db", "min_gain_margin_db",
                                              "dB", "gain margin")
    else:
        cid, field_, spec_key, unit, what = (f"phase_margin.{loop_id}", "phase_margin_deg", "min_phase_margin_deg",
                                              "deg", "phase margin")
    limit = _num(specs.get(spec_key))
    at = f"of {_what(loop_id)} at {gk} = {_val(L.get('gain'))}"
    if limit is None:
        return Check(cid, INCONCLUSIVE, f"specs.{spec_key} is not in the configuration", None, None,
                     f"specs.{spec_key}", None)
    if not isinstance(m, Mapping) or field_ not in m:
        return Check(cid, INCONCLUSIVE, f"the results document reports no margins.{field_} {at}",
                     None, limit, key, line)
    if L.get("stable") is False:
        return Check(cid, FAIL, f"{what} {at}: the loop is unstable, so it has no {what}", None, limit, key, line)
    v = m.get(field_)
    if v is None:
        cross = "phase crossover" if kind == "gain" else "gain crossover"
        return Check(cid, PASS, f"{what} {at}: no {cross}, unbounded (minimum {fmt(limit)} {unit}, "
                     f"specs.{spec_key})", None, limit, key, line)
    v = float(v)
    if not math.isfinite(v):
        return Check(cid, PASS if v > 0 else FAIL, f"{what} {at} is {fmt(v)} {unit}", None, limit, key, line)
    if v >= limit:
        return Check(cid, PASS, f"{what} {at} is {fmt(v)} {unit}, at least the minimum {fmt(limit)} {unit} "
                     f"(specs.{spec_key}) by {fmt(v - limit)} {unit}", v, limit, key, line)
    return Check(cid, FAIL, f"{what} {at} is {fmt(v)} {unit}, below the minimum {fmt(limit)} {unit} "
                 f"(specs.{spec_key}) by {fmt(limit - v)} {unit}", v, limit, key, line)


def _spec_checks(loop_id: str, L: Mapping, blame: Blame, specs: Mapping) -> list[Check]:
    gk = L.get("gain_key")
    key, line = blame.pick(loop_candidates(loop_id))
    at = f"{_what(loop_id)} at {gk} = {_val(L.get('gain'))}"
    out = []
    unstable = L.get("stable") is False
    tol_d = _num(specs.get("damping_tolerance")) or 0.0
    tol_s = _num(specs.get("settling_tolerance")) or 0.0

    def damping(spec_key: str):
        cid = f"spec.{loop_id}.damping"
        spec = _num(specs.get(spec_key))
        if spec is None:
            return Check(cid, INCONCLUSIVE, f"specs.{spec_key} is not in the configuration", None, None, f"specs.{spec_key}")
        limit = spec - tol_d
        v = _num(L.get("damping_ratio"))
        if unstable:
            return Check(cid, FAIL, f"damping ratio of {at}: the loop is unstable (specification {fmt(spec)}, specs.{spec_key})",
                         v, limit, key, line)
        if v is None:
            return Check(cid, INCONCLUSIVE, f"damping ratio of {at} is not reported", None, limit, key, line)
        lim_txt = f"the specification {fmt(spec)} (specs.{spec_key}) - tolerance {fmt(tol_d)} = {fmt(limit)}"
        if v >= limit:
            return Check(cid, PASS, f"damping ratio of {at} is {v:.4g}, at least {lim_txt}", v, limit, key, line)
        return Check(cid, FAIL, f"damping ratio of {at} is {v:.4g}, below {lim_txt} (by {limit - v:.3g})",
                     v, limit, key, line)

    def settling(spec_key: str):
        cid = f"spec.{loop_id}.settling_time"
        spec = _num(specs.get(spec_key))
        if spec is None:
            return Check(cid, INCONCLUSIVE, f"specs.{spec_key} is not in the configuration", None, None, f"specs.{spec_key}")
        limit = spec * (1 + tol_s)
        v = _num(L.get("settling_time_5pct"))
        if unstable:
            return Check(cid, FAIL, f"5 % settling time of {at}: the loop is unstable and never settles "
                         f"(specification {fmt(spec)} s, specs.{spec_key})", v, limit, key, line)
        if v is None:
            return Check(cid, INCONCLUSIVE, f"5 % settling time of {at} is not reported", None, limit, key, line)
        lim_txt = (f"the specification {fmt(spec)} s (specs.{spec_key}) + {100 * tol_s:g} % tolerance "
                   f"= {fmt(limit)} s")
        if v <= limit:
            return Check(cid, PASS, f"5 % settling time (dominant poles) of {at} is {v:.4g} s, within {lim_txt}",
                         v, limit, key, line)
        return Check(cid, FAIL, f"5 % settling time (dominant poles) of {at} is {v:.4g} s, above {lim_txt} "
                     f"(by {fmt(v - limit)} s, {100 * (v - limit) / limit:.1f} %)", v, limit, key, line)

    def overshoot(spec_key: str):
        cid = f"spec.{loop_id}.overshoot"
        limit = _num(specs.get(spec_key))
        if limit is None:
            return Check(cid, INCONCLUSIVE, f"specs.{spec_key} is not in the configuration", None, None, f"specs.{spec_key}")
        step = L.get("step") if isinstance(L.get("step"), Mapping) else {}
        v = _num(step.get("overshoot"))
        if unstable:
            return Check(cid, FAIL, f"step overshoot of {at}: the loop is unstable (specification "
                         f"{100 * limit:g} %, specs.{spec_key})", v, limit, key, line)
        if v is None:
            return Check(cid, INCONCLUSIVE, f"step overshoot of {at} is not reported", None, limit, key, line)
        if v < limit:  # Sec. 3.3: "less than 3 % overshoot"
            return Check(cid, PASS, f"step overshoot of {at} is {100 * v:.2f} %, below the specification "
                         f"{100 * limit:g} % (specs.{spec_key})", v, limit, key, line)
        return Check(cid, FAIL, f"step overshoot of {at} is {100 * v:.2f} %, above the specification "
                     f"{100 * limit:g} % (specs.{spec_key}) by {100 * (v - limit):.2f} percentage points",
                     v, limit, key, line)

    family = catalogue.by_check_id(loop_id).family
    spec_key = {"damping": f"{family}_damping", "settling_time": f"{family}_settling_time",
                "overshoot": f"{family}_overshoot"}
    make = {"damping": damping, "settling_time": settling, "overshoot": overshoot}
    for spec in ("damping", "settling_time", "overshoot"):
        gated = spec_applies(loop_id, spec, str(specs.get("model", "paper")))
        if gated is False:
            continue
        c = make[spec](spec_key[spec])
        if gated is None:
            c = Check(c.id, INFO, f"{c.detail} (reported beside, not gated: specs.model = "
                      f"{specs.get('model', 'paper')!r})", c.value, c.limit, c.key, c.line)
        out.append(c)
    return out


def _lmi_check(results: Mapping, blame: Blame) -> Check:
    key, line = blame.pick(cylinder_candidates())
    cid = "switched.certificate"
    lmi = results.get("lmi")
    if not isinstance(lmi, Mapping) or not lmi:
        return Check(cid, FAIL, "the results document has no 'lmi' section: the switched-system "
                     "(common Lyapunov function) certificate of the cylinder loop was not computed",
                     None, "feasible", key, line)
    status = lmi.get("status")
    verified = lmi.get("certificate_verified")
    extra = []
    for name in ("margin", "decay_rate"):
        if _num(lmi.get(name)) is not None:
            extra.append(f"{name.replace('_', ' ')} {fmt(lmi[name])}" + (" 1/s" if name == "decay_rate" else ""))
    nums = f" ({', '.join(extra)})" if extra else ""
    if status == "feasible" and verified is True:
        return Check(cid, PASS, f"common quadratic Lyapunov function for every cylinder mode found and "
                     f"re-checked independently{nums}", status, "feasible", key, line)
    if status == "feasible":
        return Check(cid, FAIL, f"the LMI solver reports feasible but the certificate did not pass the "
                     f"independent re-check (certificate_verified = {verified!r}){nums}", status, "feasible", key, line)
    if status == "infeasible":
        seq = lmi.get("destabilising_sequence")
        s = ""
        if isinstance(seq, Mapping) and seq:
            s = "; " + str(seq.get("note") or seq.get("description") or "a destabilising switching sequence exists")
        return Check(cid, FAIL, f"no common quadratic Lyapunov function exists for the switched cylinder loop "
                     f"(lmi.status = infeasible), although each branch may be stable on its own{s}{nums}",
                     status, "feasible", key, line)
    if status == "inconclusive":
        solver = lmi.get("solver") if isinstance(lmi.get("solver"), Mapping) else {}
        why = lmi.get("reason") or solver.get("status")
        return Check(cid, INCONCLUSIVE, f"the switched-system LMI is inconclusive (the solver did not reach an "
                     f"accurate answer{': ' + str(why) if why else ''}); inconclusive is not a pass{nums}",
                     status, "feasible", key, line)
    return Check(cid, INCONCLUSIVE, f"lmi.status is {status!r}, expected 'feasible', 'infeasible' or 'inconclusive'",
                 status, "feasible", key, line)


def _validation_checks(results: Mapping) -> list[Check]:
    v = results.get("validation")
    if v is None:
        return [Check("validation", FAIL, "the results document has no 'validation' list: the analysis was "
                      "not checked against the reference implementation", None, None)]
    if not isinstance(v, list) or not v:
        return [Check("validation", FAIL, "the validation list is empty: no analysis prediction was checked "
                      "against the reference implementation", None, None)]
    out = []
    seen: dict = {}
    for i, e in enumerate(v):
        if not isinstance(e, Mapping):
            out.append(Check(f"validation.{i}", INCONCLUSIVE, f"validation entry {i} is not an object: {e!r}"))
            continue
        vid = str(e.get("id") or i)
        seen[vid] = seen.get(vid, 0) + 1
        cid = f"validation.{vid}" + (f".{seen[vid]}" if seen[vid] > 1 else "")
        ana, sim, note = e.get("analysis"), e.get("simulation"), e.get("note")
        body = f"analysis: {short(ana)}; simulation: {short(sim)}" + (f"; {note}" if note else "")
        agrees = e.get("agrees")
        if agrees is True:
            out.append(Check(cid, PASS, f"analysis and reference implementation agree ({body})", sim, ana))
        elif agrees is False and e.get("gating") is False:
            # compares the implementation with the paper's identified model or experiment, not
            # with the suite's analysis: a finding for the claims ledger, reported, not gated
            out.append(Check(cid, INFO, f"reference implementation differs from the paper's model/experiment "
                                        f"(reported, not gated: {body})", sim, ana))
        elif agrees is False:
            out.append(Check(cid, FAIL, f"analysis and reference implementation disagree ({body})", sim, ana))
        else:
            out.append(Check(cid, INCONCLUSIVE, f"validation entry without a boolean 'agrees' ({body})", sim, ana))
    return out


def short(x, n: int = 160) -> str:
    s = x if isinstance(x, str) else json.dumps(x, sort_keys=True, default=str)
    return s if len(s) <= n else s[: n - 3] + "..."


