"""The gate's checks over a results document: stability, margins, specs, the switched-system
certificate and the validation entries.  Each reads the document only."""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

from .. import catalogue
from .blame import Blame, cylinder_candidates, loop_candidates
from ..catalogue import gain_symbol
from ..specs import damping_limit, settling_limit
from .records import FAIL, INCONCLUSIVE, INFO, PASS, Check, _interval_text, _val, fmt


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
    sym = gain_symbol(gk or "K")
    cid = f"stability.{loop_id}"
    if L.get("error"):
        return Check(cid, INCONCLUSIVE, f"{_what(loop_id)} could not be analysed: {L['error']}", gain, None, key, line)
    if L.get("unstable_at_every_gain") is True or (isinstance(itv, (list, tuple)) and len(itv) == 0):
        rho = _num(L.get("spectral_radius"))
        return Check(cid, FAIL, f"{_what(loop_id)} is unstable at every gain {sym}: its stable set is empty "
                     f"(configured {gk} = {_val(gain)}" + (f", spectral radius {fmt(rho)}" if rho is not None else "")
                     + "); change the other keys of the loop, not the gain", gain, [], key, line)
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
        if by == 0:
            word, pct = "lies on the bound: a closed-loop pole on the unit circle, marginal", ""
        status = FAIL if not flag else INCONCLUSIVE
        extra = "" if not flag else ("; but the loop is reported stable: the interval and the poles disagree")
        return Check(cid, status, f"{gk} = {_val(gain)} is outside the stable interval {interval} "
                     f"({word}{'' if by == 0 else ' by ' + fmt(by)}{pct}){dep}{rho_txt}{extra}", gain, [lo, hi], key, line)
    return Check(cid, INCONCLUSIVE, f"{gk} = {_val(gain)} is inside the stable interval {interval}{dep}, "
                 f"but {_what(loop_id)} is reported unstable{rho_txt}: the interval and the poles disagree",
                 gain, [lo, hi], key, line)


def _outside_interval(L: Mapping) -> bool:
    """The configured gain is outside (or on the bound of) the loop's stable interval."""
    itv, gain = L.get("gain_interval"), _num(L.get("gain"))
    if isinstance(itv, (list, tuple)) and len(itv) == 0:
        return True
    if gain is None or not isinstance(itv, (list, tuple)) or len(itv) != 2:
        return False
    lo, hi = _num(itv[0]), _num(itv[1])
    return (lo is not None and gain <= lo) or (hi is not None and gain >= hi)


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
    if L.get("stable") is False or _outside_interval(L):
        return Check(cid, FAIL, f"{what} {at}: the loop is unstable, so it has no {what}", None, limit, key, line)
    v = m.get(field_)
    if v is None:
        cross = "phase crossover" if kind == "gain" else "gain crossover"
        return Check(cid, PASS, f"{what} {at}: no {cross}, unbounded (minimum {fmt(limit)} {unit}, "
                     f"specs.{spec_key})", None, limit, key, line)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return Check(cid, INCONCLUSIVE, f"{what} {at} is not a number in the results document ({short(v, 40)})",
                     None, limit, key, line)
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
        limit = damping_limit(spec, tol_d)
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
        limit = settling_limit(spec, tol_s)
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


def _validation_checks(results: Mapping, blame: Blame | None = None) -> list[Check]:
    """``validation.ID`` per entry, one-sided: an entry fails only where the analysis is
    optimistic about the machine (finding "optimistic"); where it is conservative the entry
    is INFO with its figures.  Each blames the first of its ``keys`` the configuration
    changes."""
    blame = blame or Blame(None, None)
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
        finding = e.get("finding")
        keys = [k for k in (e.get("keys") if isinstance(e.get("keys"), list) else []) if isinstance(k, str)]
        key, line = blame.pick(keys)
        val = _num(e.get("value"))
        sense = e.get("sense") if e.get("sense") in ("min", "max") else None
        if e.get("error"):
            out.append(Check(cid, INCONCLUSIVE, f"not decided: {e['error']} ({note})", None, None, key, line))
        elif agrees is True and finding == "conservative":
            out.append(Check(cid, INFO, f"the analysis is conservative about the reference implementation "
                                        f"(no risk on the machine; reported, not gated: {body})", val, None, key, line))
        elif agrees is True:
            out.append(Check(cid, PASS, f"analysis and reference implementation agree ({body})", val, None, key, line))
        elif agrees is False and e.get("gating") is False:
            # compares the implementation with the paper's identified model or experiment, not
            # with the suite's analysis: a finding for the claims ledger, reported, not gated
            out.append(Check(cid, INFO, f"reference implementation differs from the paper's model/experiment "
                                        f"(reported, not gated: {body})", val, None, key, line))
        elif agrees is False:
            out.append(Check(cid, FAIL, f"the analysis is optimistic about the reference implementation: a risk on "
                                        f"the machine ({body})", val, None, key, line, sense=sense))
        else:
            out.append(Check(cid, INCONCLUSIVE, f"validation entry without a boolean 'agrees' ({body})", val, None,
                             key, line))
    return out


def short(x, n: int = 160) -> str:
    """``x`` as text, shortened at a word boundary with an ellipsis to at most ``n`` characters."""
    from ..textwrap_words import truncate_words
    s = x if isinstance(x, str) else json.dumps(x, sort_keys=True, default=str)
    return truncate_words(s, n)




# --------------------------------------------------------------------------- robust stability

def _robust_check(loop_id: str, L: Mapping, blame: Blame) -> Check:
    """``robust_stability.LOOP``: the configured gain inside the interval that is stable for
    every plant of the declared uncertainty box (``L["robust"]``)."""
    cid = f"robust_stability.{loop_id}"
    gk = L.get("gain_key")
    key, line = blame.pick(loop_candidates(loop_id))
    rob = L.get("robust")
    gain = _num(L.get("gain"))
    if not isinstance(rob, Mapping) or not isinstance(rob.get("gain_interval"), (list, tuple)):
        return Check(cid, FAIL, f"{_what(loop_id)}: the results document has no robust interval (loops' 'robust' "
                     "object): robustness over the declared plant uncertainty was not proved", None, None, key, line)
    lo, hi = (_num(x) for x in rob["gain_interval"])
    sym = gain_symbol(gk or "K")
    box = rob.get("box") or {}
    box_txt = ", ".join(f"{k} in [{fmt(v[0])}, {fmt(v[1])}]" for k, v in sorted(box.items())) or "no declared uncertainty"
    worst = rob.get("worst_case") or {}
    worst_txt = ", ".join(f"{k} = {fmt(v)}" for k, v in sorted(worst.items()))
    if rob.get("empty"):
        return Check(cid, FAIL, f"{_what(loop_id)} is unstable at every gain for some plant of the box ({box_txt})"
                     + (f"; worst case {worst_txt}" if worst_txt else ""), gain, [lo, hi], key, line)
    if gain is None:
        return Check(cid, INCONCLUSIVE, f"{_what(loop_id)}: the configured gain is not reported", None, [lo, hi],
                     key, line)
    interval = _interval_text(lo, hi, sym)
    inside = (lo is None or gain > lo) and (hi is None or gain < hi)
    gm = (rob.get("worst_case_margins") or {}).get("gain_margin")
    extra = f"; worst-case gain margin {fmt(gm)}" if _num(gm) is not None else ""
    if inside:
        return Check(cid, PASS, f"{gk} = {_val(gain)} is inside {interval}, stable for every plant with {box_txt}"
                     + (f" (the bound is reached at {worst_txt})" if worst_txt else "") + extra,
                     gain, [lo, hi], key, line)
    by = gain - hi if hi is not None and gain >= hi else (lo - gain if lo is not None else 0.0)
    where = "on its bound" if by == 0 else f"by {fmt(by)}"
    return Check(cid, FAIL, f"{gk} = {_val(gain)} is outside {interval}, the interval stable for every plant with "
                 f"{box_txt} ({where}); the loop loses stability at {worst_txt or 'the nominal plant'}",
                 gain, [lo, hi], key, line)


def _unstable_in_box(L: Mapping, rob: Mapping) -> str | None:
    """Why the loop is unstable at its configured gain for the nominal plant or some plant of
    its uncertainty box (the robust interval does not contain the gain), or None."""
    gk, gain = L.get("gain_key"), _num(L.get("gain"))
    at = f"{gk} = {_val(L.get('gain'))}"
    if L.get("stable") is False:
        return f"the loop is unstable at {at} for the nominal plant"
    if rob.get("empty"):
        return f"the loop is unstable at every gain for some plant of the box"
    itv = rob.get("gain_interval")
    if gain is not None and isinstance(itv, (list, tuple)) and len(itv) == 2:
        lo, hi = _num(itv[0]), _num(itv[1])
        if (lo is not None and gain <= lo) or (hi is not None and gain >= hi):
            return (f"{at} is outside {_interval_text(lo, hi, gain_symbol(str(gk or 'K')))}, the interval stable for every "
                    "plant of the box, so a plant of the box is unstable there")
    return None


def _robust_margin_check(loop_id: str, L: Mapping, blame: Blame, specs: Mapping) -> list[Check]:
    """Worst-case gain and phase margins over the box (``robust_gain_margin.LOOP``,
    ``robust_phase_margin.LOOP``), against the same minimums as the nominal margins."""
    rob = L.get("robust") if isinstance(L.get("robust"), Mapping) else {}
    m = rob.get("worst_case_margins") or {}
    key, line = blame.pick(loop_candidates(loop_id))
    out = []
    for kind, field_, spec_key, unit in (("gain", "gain_margin_db", "min_gain_margin_db", "dB"),
                                         ("phase", "phase_margin_deg", "min_phase_margin_deg", "deg")):
        cid = f"robust_{kind}_margin.{loop_id}"
        limit = _num(specs.get(spec_key))
        v = _num(m.get(field_))
        at = m.get("phase_margin_at") if kind == "phase" else rob.get("worst_case")
        at_txt = ", ".join(f"{k} = {fmt(x)}" for k, x in sorted((at or {}).items())) or "the nominal plant"
        if not rob or limit is None:
            out.append(Check(cid, FAIL if not rob else INCONCLUSIVE,
                             f"worst-case {kind} margin of {_what(loop_id)} is not reported" if not rob else
                             f"specs.{spec_key} is not in the configuration", None, limit, key, line))
            continue
        where = _unstable_in_box(L, rob)
        if where is not None:
            # a margin is a property of a stable loop: none passes where the loop is unstable
            out.append(Check(cid, FAIL, f"worst-case {kind} margin of {_what(loop_id)}: {where}, so it has no "
                             f"{kind} margin (minimum {fmt(limit)} {unit}, specs.{spec_key})", None, limit, key, line))
            continue
        if v is None:
            unstable = rob.get("empty") or (kind == "phase" and m.get("phase_margin_at") and m.get("phase_margin_deg") is None
                                            and not m.get("gain_margin"))
            if unstable:
                out.append(Check(cid, FAIL, f"worst-case {kind} margin of {_what(loop_id)}: a plant of the box is "
                                 f"unstable at the configured gain ({at_txt})", None, limit, key, line))
            else:
                out.append(Check(cid, PASS, f"worst-case {kind} margin of {_what(loop_id)}: no crossover, unbounded",
                                 None, limit, key, line))
            continue
        st = PASS if v >= limit else FAIL
        word = "at least" if st == PASS else "below"
        out.append(Check(cid, st, f"worst-case {kind} margin of {_what(loop_id)} over the uncertainty box is "
                         f"{fmt(v)} {unit} (at {at_txt}), {word} the minimum {fmt(limit)} {unit} (specs.{spec_key})",
                         v, limit, key, line))
    return out


# --------------------------------------------------------------------------- cascade responses

def _replay(scenario: str, blame: Blame) -> str:
    """The command that reruns the scenario on this configuration (every key it changes from
    the shipped design as a ``--set``)."""
    sets = " ".join(f"--set {k}={_val(blame.value(k))}" for k in sorted(blame.changed)
                    if not isinstance(blame.value(k), (list, tuple, dict)))
    return f"windrower-verify simulate {scenario}{(' ' + sets) if sets else ''} --out run.csv"


def _cascade_checks(results: Mapping, blame: Blame, specs: Mapping) -> list[Check]:
    """The response specs on the reference cascade: velocity overshoot (Sec. 3.3), zero
    steady-state speed error (Sec. 3.3), cylinder tracking within +/-1 mm (Sec. 3.2)."""
    cas = results.get("cascade")
    if isinstance(cas, Mapping) and cas.get("error"):
        return [Check("spec.cascade", INCONCLUSIVE, f"the response specs could not be measured on the reference "
                      f"cascade: {cas['error']}")]
    vkeys = [k for k in ("velocity.kp", "velocity.tau_i", "velocity.tau_d", "velocity.sample_time")]
    ckeys = list(catalogue.cylinder_keys())
    if not isinstance(cas, Mapping):
        return [Check("spec.cascade", FAIL, "the results document has no 'cascade' section: the response specs were "
                      "not checked on the reference implementation")]
    out = []
    vel = cas.get("velocity_step") if isinstance(cas.get("velocity_step"), Mapping) else {}
    key, line = blame.pick(vkeys)
    run = _replay(str(vel.get("scenario", "velocity-step")), blame)
    step = f"the reference cascade's speed step {fmt(vel.get('from'))} -> {fmt(vel.get('to'))} km/h"
    lim = _num(specs.get("velocity_overshoot"))
    if vel.get("diverges"):
        peak = _num(vel.get("peak"))
        msg = f"{step}: unstable, the response diverges" + (f" (peak {fmt(peak)} km/h)" if peak is not None else "")
        out.append(Check("spec.cascade.velocity.overshoot", FAIL, f"{msg}; replay: {run}", None, lim, key, line))
        out.append(Check("spec.cascade.velocity.steady_state_error", FAIL, f"{msg}; replay: {run}", None, None, key,
                         line, derived_from="spec.cascade.velocity.overshoot"))
    elif vel.get("settles") is False:
        msg = f"{step}: the response does not settle within its window, so it has no overshoot or error figure"
        out.append(Check("spec.cascade.velocity.overshoot", FAIL, f"{msg}; replay: {run}", None, lim, key, line))
        out.append(Check("spec.cascade.velocity.steady_state_error", FAIL, f"{msg}; replay: {run}", None, None, key,
                         line, derived_from="spec.cascade.velocity.overshoot"))
    else:
        os_ = _num(vel.get("overshoot"))
        if lim is None or os_ is None:
            out.append(Check("spec.cascade.velocity.overshoot", INCONCLUSIVE, f"{step}: overshoot or "
                             "specs.velocity_overshoot not reported", os_, lim, key, line))
        else:
            st = PASS if os_ < lim else FAIL
            out.append(Check("spec.cascade.velocity.overshoot", st,
                             f"{step} overshoots {100 * os_:.2f} %, {'below' if st == PASS else 'not below'} the "
                             f"specification {100 * lim:g} % (specs.velocity_overshoot, Sec. 3.3); replay: {run}",
                             os_, lim, key, line))
        ss, ss_lim = _num(vel.get("steady_state_error")), _num(vel.get("steady_state_limit"))
        if ss is None or ss_lim is None:
            out.append(Check("spec.cascade.velocity.steady_state_error", INCONCLUSIVE, f"{step}: steady-state error "
                             "not reported", ss, ss_lim, key, line))
        else:
            st = PASS if ss <= ss_lim else FAIL
            out.append(Check("spec.cascade.velocity.steady_state_error", st,
                             f"{step}: steady-state error {100 * ss:.3g} % of the setpoint over the last 2 s, "
                             f"{'within' if st == PASS else 'above'} {100 * ss_lim:.3g} % "
                             f"(specs.velocity_steady_state_error or one position-resolution step, Sec. 3.3 'zero'); "
                             f"replay: {run}", ss, ss_lim, key, line))
    cyl = cas.get("cylinder_steps") if isinstance(cas.get("cylinder_steps"), Mapping) else {}
    key, line = blame.pick(ckeys)
    run = _replay(str(cyl.get("scenario", "cylinder-steps")), blame)
    lim = _num(specs.get("cylinder_tracking_mm"))
    if cyl.get("diverges"):
        peak = _num(cyl.get("peak_mm"))
        out.append(Check("spec.cascade.cylinder.tracking", FAIL, "the reference cascade's cylinder steps: unstable, "
                         "the position diverges or runs into the stroke limit"
                         + (f" (peak {fmt(peak)} mm)" if peak is not None else "") + f"; replay: {run}",
                         None, lim, key, line))
    else:
        v = _num(cyl.get("max_steady_state_error_mm"))
        if v is None or lim is None:
            out.append(Check("spec.cascade.cylinder.tracking", INCONCLUSIVE, "cylinder tracking error or "
                             "specs.cylinder_tracking_mm not reported", v, lim, key, line))
        else:
            st = PASS if v <= lim else FAIL
            out.append(Check("spec.cascade.cylinder.tracking", st,
                             f"the reference cascade's cylinder steps hold their setpoints within {fmt(v)} mm over the "
                             f"last 1 s before each change, {'within' if st == PASS else 'outside'} +/-{fmt(lim)} mm "
                             f"(specs.cylinder_tracking_mm, Sec. 3.2){_run_oscillation_text(cyl.get('oscillation'))}; "
                             f"replay: {run}", v, lim, key, line))
    return out


def _run_oscillation_text(rec) -> str:
    """'; sustained oscillation after settling (t = a .. b s): cylinder 0.01 mm at 2 Hz, ...' of
    a run's oscillation record (validation.run_oscillation), '' where there is none."""
    if not isinstance(rec, Mapping) or not isinstance(rec.get("signals"), Mapping):
        return ""
    lo, hi = _pair_of(rec.get("window"))
    parts = []
    for name, m in rec["signals"].items():
        if not isinstance(m, Mapping):
            continue
        a, f = _num(m.get("amplitude")), _num(m.get("frequency_hz"))
        if m.get("diverges") is True:
            parts.append(f"{name} diverges")
        elif a is not None:
            parts.append(f"{name} {fmt(a)} {m.get('unit') or ''}".rstrip() + (f" at {fmt(f)} Hz" if f and a > 0 else ""))
    if not parts:
        return ""
    return f"; sustained oscillation after settling (t = {fmt(lo)} .. {fmt(hi)} s): " + ", ".join(parts)


#: The limit-cycle checks: signal -> (config keys to blame, what it is)
LIMIT_CYCLE = {"current": (("current.kpi", "current.zero", "sim.current.dither_amplitude"), "valve current"),
               "cylinder": (("cylinder.branch1.kcp", "current.kpi", "cylinder.branch2.kcp", "cylinder.branch3.kcp",
                             "cylinder.branch4.kcp"), "cylinder position"),
               "velocity": (("velocity.kp", "velocity.tau_i", "velocity.tau_d", "cylinder.branch1.kcp", "current.kpi"),
                            "speed")}


def _limit_cycle_checks(results: Mapping, blame: Blame, specs: Mapping) -> list[Check]:
    """``spec.cascade.limit_cycle.SIGNAL``: the sustained oscillation after settling in the
    reference cascade's speed step (amplitude of the tracking error) against ``specs.limit_cycle_*``."""
    cas = results.get("cascade") if isinstance(results.get("cascade"), Mapping) else {}
    osc = cas.get("oscillation")
    if cas.get("error"):
        return []  # spec.cascade already reports the error
    out = []
    for name, (keys, what) in LIMIT_CYCLE.items():
        cid = f"spec.cascade.limit_cycle.{name}"
        key, line = blame.pick(list(keys))
        m = osc.get(name) if isinstance(osc, Mapping) else None
        if not isinstance(m, Mapping):
            out.append(Check(cid, FAIL, "the results document has no cascade.oscillation."
                             f"{name}: sustained oscillation of the {what} was not measured", None, None, key, line))
            continue
        spec = str(m.get("spec") or "").removeprefix("specs.")
        lim = _num(specs.get(spec))
        unit = m.get("unit") or ""
        win = osc.get("window") if isinstance(osc.get("window"), list) and len(osc.get("window")) == 2 else [None, None]
        where = (f"the {what}'s tracking error in {osc.get('scenario', 'velocity-step')}, "
                 f"t = {fmt(_num(win[0]))} .. {fmt(_num(win[1]))} s after settling")
        run = _replay(str(osc.get("scenario", "velocity-step")), blame)
        if m.get("diverges"):
            out.append(Check(cid, FAIL, f"{where}: the response diverges, no amplitude; replay: {run}", None, lim,
                             key, line, sense="max"))
            continue
        a, f = _num(m.get("amplitude")), _num(m.get("frequency_hz"))
        if lim is None or a is None:
            out.append(Check(cid, INCONCLUSIVE, f"{where}: amplitude or specs.{spec} not reported", a, lim, key, line))
            continue
        ftxt = f" at {fmt(f)} Hz" if f is not None and a > 0 else ""
        if a <= lim:
            out.append(Check(cid, PASS, f"{where}: sustained oscillation of amplitude {fmt(a)} {unit}{ftxt}, within "
                             f"{fmt(lim)} {unit} (specs.{spec})", a, lim, key, line, sense="max"))
        else:
            out.append(Check(cid, FAIL, f"{where}: a limit cycle of amplitude {fmt(a)} {unit}{ftxt}, above "
                             f"{fmt(lim)} {unit} (specs.{spec}) by {fmt(a - lim)} {unit}; replay: {run}",
                             a, lim, key, line, sense="max"))
    return out


SPEC_TAILS = ("damping", "settling_time", "overshoot")


def mark_derived(checks: list[Check]) -> list[Check]:
    """One bad gain gives the failures that explain it: a margin, spec or robust check of a
    loop whose nominal stability check failed is marked ``derived_from`` that check (it still
    fails), as is a validation entry of a loop that is unstable."""
    from dataclasses import replace
    unstable = {c.id.removeprefix("stability."): c.id for c in checks
                if c.id.startswith("stability.") and c.status == FAIL}
    out = []
    for c in checks:
        if c.status == FAIL and c.derived_from is None and not c.id.startswith("stability."):
            tail = c.id.split(".", 1)[1] if "." in c.id else ""
            own = c.id.startswith(("gain_margin.", "phase_margin.", "robust_stability.", "robust_gain_margin.",
                                   "robust_phase_margin.", "spec."))
            match = [lid for lid in unstable if own and (tail == lid or tail.startswith(lid + ".")
                                                         and tail.removeprefix(lid + ".") in SPEC_TAILS)]
            if match:
                sid = unstable[max(match, key=len)]
                c = replace(c, derived_from=sid, detail=c.detail + f" (follows from {sid})")
            if c.derived_from is None and c.id.startswith("validation."):
                fam = {"CUR": "current", "CYL": "cylinder", "VEL": "velocity"}.get(c.id.split(".", 1)[1].split("-")[0])
                sid = next((s for lid, s in unstable.items() if fam and lid.split(".")[0] == fam), None)
                if sid:
                    c = replace(c, derived_from=sid, detail=c.detail + f" (follows from {sid}: the loop is unstable)")
        out.append(c)
    return out


# --------------------------------------------------------------------------- falsification

def _falsify_checks(results: Mapping, replay_file: str | None) -> list[Check]:
    """``falsify.REQ`` for each requirement searched (``results["falsification"]``, present
    when the gate ran with ``--falsify-budget``); none otherwise."""
    sec = results.get("falsification")
    if sec is None:
        return []
    if not isinstance(sec, Mapping) or not sec:
        return [Check("falsify", FAIL, "the falsification section is empty: no requirement was searched")]
    from ..falsify import falsify_checks
    return [Check(cid, status, detail) for cid, status, detail in falsify_checks(dict(sec), replay_file)]


# --------------------------------------------------------------------------- the lifted cascade

def _pair_of(x) -> tuple:
    """(lo, hi) of a two-item list of numbers (None where absent or not a number)."""
    if isinstance(x, (list, tuple)) and len(x) == 2:
        return _num(x[0]), _num(x[1])
    return None, None


def _mapping(x) -> Mapping:
    return x if isinstance(x, Mapping) else {}


def _cascade_gain_text(c: Mapping) -> str:
    """The gains outside their stable interval inside the cascade (or every gain, inside)."""
    parts, outside = [], []
    for key, g in sorted(_mapping(c.get("intervals")).items()):
        if not isinstance(g, Mapping):
            continue
        sym = gain_symbol(str(key))
        lo, hi = _pair_of(g.get("cascade"))
        if g.get("empty") is True:
            txt = f"{key} = {_val(g.get('gain'))}: no stable {sym} in the cascade with the other gains as configured"
        else:
            txt = f"{key} = {_val(g.get('gain'))} in the cascade's {_interval_text(lo, hi, sym)}"
        alo, ahi = _pair_of(g.get("alone"))
        txt += f" (alone {_interval_text(alo, ahi, sym)})"
        (parts if g.get("inside") is True else outside).append(txt)
    return "; ".join(outside) if outside else "; ".join(parts)


def _box_text(box: Mapping) -> str:
    items = []
    for k, v in sorted(box.items()):
        lo, hi = _pair_of(v)
        items.append(f"{k} in [{fmt(lo)}, {fmt(hi)}]")
    return ", ".join(items) or "no box"


def _linear_cascade_checks(results: Mapping, blame: Blame) -> list[Check]:
    """``stability.cascade.COMB`` and ``robust_stability.cascade.COMB`` for every combination of
    branch and valve region of ``cascade.linear`` (:mod:`windrower_verify.analysis.cascade`): the
    three loops together, proved stable at the configured gains, and over the declared box."""
    cas = _mapping(results.get("cascade"))
    lin = cas.get("linear")
    if not isinstance(lin, Mapping):
        return [Check("stability.cascade", FAIL, "the results document has no 'cascade.linear' section: the "
                      "three loops' stability together was not checked")]
    if lin.get("error"):
        return [Check("stability.cascade", INCONCLUSIVE, f"the lifted cascade could not be analysed: "
                      f"{short(lin['error'])}")]
    combos = lin.get("combinations")
    if not isinstance(combos, Mapping) or not combos:
        return [Check("stability.cascade", FAIL, "cascade.linear reports no combination of branch and region")]
    out = []
    for cid, c in combos.items():
        if not isinstance(c, Mapping):
            out.append(Check(f"stability.cascade.{cid}", INCONCLUSIVE, "malformed cascade.linear entry"))
            out.append(Check(f"robust_stability.cascade.{cid}", INCONCLUSIVE, "malformed cascade.linear entry"))
            continue
        keys = [k for k in (c.get("keys") if isinstance(c.get("keys"), list) else []) if isinstance(k, str)]
        key, line = blame.pick(keys)
        where = f"branch {_val(c.get('branch'))} in region {_val(c.get('region'))}"
        what = ("current, cylinder and velocity loops together" if c.get("velocity_closed") is True
                else "current and cylinder loops together (branch 4: r = 0, velocity loop open)")
        rho = _num(c.get("spectral_radius"))
        gains = _cascade_gain_text(c)
        stable = c.get("stable")
        cert = _mapping(c.get("certificate"))
        if stable is True:
            st, msg = PASS, (f"the {what} in {where} are proved stable at the configured gains (ball arithmetic, "
                             f"{_val(cert.get('prec'))} bits; spectral radius {fmt(rho)}): {gains}")
        elif stable is False:
            st, msg = FAIL, (f"the machine's {what} in {where} are unstable at the configured gains although each "
                             f"loop may be stable alone (lifted cascade, spectral radius {fmt(rho)}, proved in ball "
                             f"arithmetic): {gains}; keys: {', '.join(keys[:4])}")
        else:
            st, msg = INCONCLUSIVE, (f"the stability of the {what} in {where} was not decided in ball arithmetic "
                                     f"(spectral radius {fmt(rho)})")
        out.append(Check(f"stability.cascade.{cid}", st, msg, rho, 1.0, key, line))
        rob = c.get("robust")
        rid = f"robust_stability.cascade.{cid}"
        if not isinstance(rob, Mapping):
            out.append(Check(rid, FAIL, f"the lifted cascade in {where}: no robust result, robustness over the "
                             "declared plant uncertainty was not checked", None, 1.0, key, line))
            continue
        box = _mapping(rob.get("box"))
        box_txt = _box_text(box)
        worst = ", ".join(f"{k} = {fmt(_num(v))}" for k, v in sorted(_mapping(rob.get("worst_case")).items()))
        wr = _num(rob.get("worst_spectral_radius"))
        method = short(rob.get("method", ""))
        rkey, rline = blame.pick(sorted(str(k) for k in box) + keys)
        if rob.get("stable") is True:
            out.append(Check(rid, PASS, f"the {what} in {where} stay stable for every plant with {box_txt} "
                             f"({method}; worst spectral radius {fmt(wr)} at {worst})", wr, 1.0, key, line))
        elif rob.get("stable") is False:
            out.append(Check(rid, FAIL, f"the machine's {what} in {where} lose stability for a plant of the declared "
                             f"box ({box_txt}): spectral radius {fmt(wr)} at {worst} ({method})",
                             wr, 1.0, rkey, rline))
        else:
            out.append(Check(rid, INCONCLUSIVE, f"the robustness of the {what} in {where} over {box_txt} was not "
                             f"decided ({method})", wr, 1.0, rkey, rline))
    return out


# --------------------------------------------------------------------------- admissible intervals

def attach_admissible(checks: list[Check], results: Mapping) -> list[Check]:
    """Each failing check that depends on one gain -- a check of a loop whose gain key it
    blames, a lifted-cascade check or a limit-cycle check blaming that gain -- carries the gain's ``admissible``
    record of the results document (where every gated check of the gain's loops passes)."""
    from dataclasses import replace
    adm = results.get("admissible")
    if not isinstance(adm, Mapping) or not adm:
        return checks
    loop_gain = {lid: L.get("gain_key") for lid, L in gated_loops(results)}
    out = []
    for c in checks:
        rec = adm.get(c.key) if c.status == FAIL and c.key else None
        if (isinstance(rec, Mapping) and isinstance(rec.get("interval"), list)
                and _single_gain(c.id, c.key, loop_gain)):
            c = replace(c, admissible={"key": rec.get("key", c.key), "interval": list(rec.get("interval") or []),
                                       "method": rec.get("method")})
        out.append(c)
    return out


_LOOP_CHECKS = ("stability.", "robust_stability.", "gain_margin.", "phase_margin.", "robust_gain_margin.",
                "robust_phase_margin.", "spec.")


def _single_gain(cid: str, key: str, loop_gain: Mapping) -> bool:
    if cid.startswith("spec.cascade.limit_cycle."):
        return key in LIMIT_CYCLE.get(cid.rsplit(".", 1)[-1], ((),))[0]
    if cid.startswith(("stability.cascade.", "robust_stability.cascade.")):
        # the lifted cascade of a combination blaming one of its gains: the admissible search
        # decides these checks too (admissible._cascade_predicate)
        from ..analysis.cascade import combinations, gain_keys
        comb = cid.split(".cascade.", 1)[1]
        return any(c == comb and key in gain_keys(b) for c, b, _s in combinations())
    loop_gain = {lid: gk for lid, gk in loop_gain.items() if isinstance(gk, str)}
    for prefix in _LOOP_CHECKS:
        if cid.startswith(prefix):
            tail = cid.removeprefix(prefix)
            for lid, gk in loop_gain.items():
                if gk == key and (tail == lid or (tail.startswith(lid + ".") and tail.removeprefix(lid + ".")
                                                  in SPEC_TAILS)):
                    return True
    return False
