"""The CI gate: checks over the results document, an exit code, and CI-readable outputs.

The gate never re-derives what an analysis already returned: it reads the results
document (:func:`windrower_verify.results.build_results`) and compares the reported
numbers with the thresholds of the configuration's ``[specs]`` table.

Checks (each with a stable id; ``LOOP`` is ``current``, ``cylinder.branchN.1A`` /
``cylinder.branchN.1B`` for every branch in its active regions, ``velocity`` and
``velocity.with_delay``):

=================================  =====================================================
id                                 passes when
=================================  =====================================================
``stability.LOOP``                 the configured gain lies inside the loop's reported
                                   ``gain_interval`` and the loop's ``stable`` flag is
                                   true (the two disagreeing is *inconclusive*)
``gain_margin.LOOP``               ``margins.gain_margin_db >= specs.min_gain_margin_db``
                                   (no phase crossover: infinite margin, passes)
``phase_margin.LOOP``              ``margins.phase_margin_deg >= specs.min_phase_margin_deg``
                                   (no gain crossover: infinite margin, passes)
``spec.current.damping``           ``damping_ratio >= specs.current_damping - specs.damping_tolerance``
``spec.current.settling_time``     ``settling_time_5pct <= specs.current_settling_time * (1 + specs.settling_tolerance)``
``spec.cylinder.branchN.1X.damping``  as for the current loop with ``specs.cylinder_damping``,
                                   every branch and region
``spec.cylinder.branchN.1X.settling_time``  with ``specs.cylinder_settling_time``, branches
                                   1 and 4 only (the Eq. 5 design the paper specifies;
                                   branches 2 and 3 are deliberately overdamped near the
                                   setpoint, Sec. 2.4, and are slower by design)
``spec.velocity.overshoot``        ``step.overshoot <= specs.velocity_overshoot`` (Sec. 3.3)
``spec.velocity.with_delay.overshoot``  the same with the delay kept
``switched.certificate``           ``lmi.status == "feasible"`` and ``lmi.certificate_verified``
                                   (inconclusive is a failure; a missing section fails)
``validation.ID``                  the validation entry's ``agrees`` is true (an absent
                                   or empty list fails as ``validation``)
``drift.PATH``                     with a baseline: ``|new - old| <= abs + rel * |old|``
                                   per :data:`DRIFT_TOLERANCES`
``gate.no_checks``                 added (failing) when no other check ran
=================================  =====================================================

The damping and settling specs read the dominant-pole figures (``damping_ratio``,
``settling_time_5pct``), as the paper does (Sec. 2.3: poles -> damping and settling);
the overshoot spec reads the simulated linear step (``step.overshoot``), as Sec. 3.3
reads a step response.  Variants (``variants``: other readings or fuller hardware
models) are reported, not gated.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from .config import ConfigError, Params, load_config
from .config.loader import _flatten, key_lines, paper_defaults

__all__ = ["Check", "GateResult", "run_gate", "load_baseline", "DRIFT_TOLERANCES",
           "format_table", "print_table", "junit_xml", "write_junit", "summary_markdown",
           "write_summary", "github_annotations", "write_results_json", "cmd_gate"]

PASS, FAIL, INCONCLUSIVE, INFO = "pass", "fail", "inconclusive", "info"

#: Drift tolerances per metric (leaf name, or "step.x" / "margins.x" / "lmi.x"):
#: (relative, absolute); a number passes when ``|new - old| <= abs + rel * |old|``.
#: ``"dt"`` as the absolute part means one sample of the loop.  Inputs (``gain``, ``dt``)
#: are not drift: they are the configuration, whose change shows in ``config_hash``.
DRIFT_TOLERANCES: dict[str, tuple[float, float | str]] = {
    "gain_interval": (1e-6, 1e-9),          # exact derivations
    "poles": (0.0, 1e-6),                   # max |p_new - p_old| over the sorted poles
    "spectral_radius": (0.0, 1e-6),
    "damping_ratio": (0.0, 1e-4),
    "natural_frequency": (1e-4, 1e-9),
    "settling_time_5pct": (1e-3, 1e-9),     # from the dominant poles
    "step.settling_time_5pct": (0.0, "dt"),  # sampled step: one sample
    "step.overshoot": (0.0, 1e-4),
    "step.steady_state_error": (0.0, 1e-6),
    "margins.gain_margin": (1e-4, 1e-9),
    "margins.gain_margin_db": (0.0, 0.01),
    "margins.phase_margin_deg": (0.0, 0.01),
    "margins.wgc": (1e-4, 1e-9),
    "margins.wpc": (1e-4, 1e-9),
    "lmi.margin": (1e-2, 1e-9),             # solver-dependent
    "lmi.decay_rate": (1e-2, 1e-9),         # solver-dependent
    "lmi.*": (1e-2, 1e-9),                  # any other top-level number of the LMI section
    "*": (1e-6, 1e-9),                      # every other reported number
}

_NOT_DRIFT = {"gain", "dt"}

#: Config keys a loop's numbers depend on (the blame candidates, gain first).
_CYL_SIDE_KEY = {"A": "cylinder.plant.ka1", "B": "cylinder.plant.kb1"}


# --------------------------------------------------------------------------- records

@dataclass(frozen=True)
class Check:
    """One gate check.  Also readable as a mapping: ``check["id"]``."""

    id: str
    status: str                  # "pass" | "fail" | "inconclusive" | "info" (reported, not gated)
    detail: str
    value: Any = None
    limit: Any = None
    key: str | None = None       # config key to blame
    line: int | None = None      # its line in the user's file, when known

    @property
    def passed(self) -> bool:
        return self.status == PASS

    def __getitem__(self, name: str) -> Any:
        return self.to_dict()[name]

    def to_dict(self) -> dict:
        return {"id": self.id, "passed": self.passed, "status": self.status, "detail": self.detail,
                "value": _jsonable(self.value), "limit": _jsonable(self.limit), "key": self.key,
                "line": self.line}


@dataclass(frozen=True)
class GateResult:
    checks: tuple
    config_path: str | None = None
    config_hash: str | None = None
    results: Mapping | None = field(default=None, compare=False, repr=False)

    @property
    def passed(self) -> bool:
        gated = [c for c in self.checks if c.status != INFO]
        return bool(gated) and all(c.passed for c in gated)

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    def counts(self) -> dict:
        n = {PASS: 0, FAIL: 0, INCONCLUSIVE: 0, INFO: 0}
        for c in self.checks:
            n[c.status] += 1
        return {"tests": len(self.checks), "passed": n[PASS], "failures": n[FAIL],
                "inconclusive": n[INCONCLUSIVE], "info": n[INFO]}

    def failing(self) -> list:
        return [c for c in self.checks if not c.passed and c.status != INFO]

    def to_list(self) -> list:
        return [c.to_dict() for c in self.checks]

    def results_with_checks(self) -> dict:
        doc = dict(self.results or {})
        doc["checks"] = self.to_list()
        return doc


# --------------------------------------------------------------------------- formatting

def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, tuple):
        return [_jsonable(x) for x in v]
    return v


def fmt(x: Any) -> str:
    """A number for a message: 2 decimals from 1 up, 4 significant digits below."""
    if x is None:
        return "n/a"
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    if x == 0:
        return "0"
    if abs(x) >= 1e5 or abs(x) < 1e-3:
        return f"{x:.4g}"
    if abs(x) >= 1:
        return f"{x:.2f}"
    return f"{x:.4g}"


def _val(x: Any) -> str:
    """A configured value as the user wrote it (9.4, 60, 0.15)."""
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x) if isinstance(x, float) else str(x)


def _symbol(gain_key: str) -> str:
    leaf = gain_key.rsplit(".", 1)[-1]
    return {"kpi": "Kpi", "kcp": "Kcp", "kp": "Kp"}.get(leaf, leaf)


def _interval_text(lo, hi, sym: str) -> str:
    if lo is None and hi is None:
        return f"every {sym}"
    if lo is None:
        return f"{sym} < {fmt(hi)}"
    if hi is None:
        return f"{fmt(lo)} < {sym}"
    return f"{fmt(lo)} < {sym} < {fmt(hi)}"


# --------------------------------------------------------------------------- blame

class _Blame:
    """Chooses the config key to blame: the first candidate the configuration changes
    from the shipped design, else the first candidate; and its line in the user's file."""

    def __init__(self, params: Params | None, config_path: str | None):
        self.changed: set = set()
        if params is not None:
            shipped = _flatten(paper_defaults())
            mine = _flatten(params.to_dict())
            self.changed = {k for k, v in mine.items() if shipped.get(k) != v}
        self.lines: dict = {}
        if config_path is not None:
            try:
                self.lines = key_lines(Path(config_path).read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError):
                self.lines = {}
        self.params = params

    def pick(self, candidates: Sequence[str]) -> tuple[str | None, int | None]:
        cands = [c for c in candidates if c]
        if not cands:
            return None, None
        for c in cands:
            if c in self.changed:
                return c, self.lines.get(c)
        return cands[0], self.lines.get(cands[0])

    def value(self, key: str):
        if self.params is None:
            return None
        try:
            return self.params.get_path(key)
        except (KeyError, TypeError):
            return None


def _loop_candidates(loop_id: str, gain_key: str | None) -> list:
    if loop_id.startswith("current"):
        keys = ["current.kpi", "current.zero", "current.sample_time", "current.plant_gain",
                "current.solenoid_pole"]
    elif loop_id.startswith("cylinder"):
        _, br, region = loop_id.split(".")[:3]
        keys = [f"cylinder.{br}.kcp", f"cylinder.{br}.zero", f"cylinder.{br}.pole",
                "cylinder.sample_time", _CYL_SIDE_KEY.get(region[-1:], "cylinder.plant.ka1")]
        if region.endswith("B"):
            keys.append("cylinder.plant.area_ratio")
    else:
        keys = ["velocity.kp", "velocity.tau_i", "velocity.tau_d", "velocity.sample_time",
                "velocity.plant_gain", "velocity.time_constant"]
        if "with_delay" in loop_id:
            keys.append("velocity.delay")
    if gain_key and gain_key in keys:
        keys.remove(gain_key)
        keys.insert(0, gain_key)
    return keys


def _cylinder_candidates() -> list:
    keys = []
    for n in range(1, 5):
        keys += [f"cylinder.branch{n}.kcp", f"cylinder.branch{n}.zero", f"cylinder.branch{n}.pole"]
    return keys + ["cylinder.sample_time", "cylinder.plant.ka1", "cylinder.plant.kb1",
                   "cylinder.plant.area_ratio", "cylinder.plant.ka1_rel_uncertainty",
                   "cylinder.plant.ka3", "cylinder.plant.ka3_rel_uncertainty",
                   "cylinder.delta1", "cylinder.delta2", "cylinder.delta3"]


# --------------------------------------------------------------------------- loops

def gated_loops(results: Mapping) -> list[tuple[str, Mapping]]:
    """(check-id suffix, LOOP) for every loop the gate checks, in report order."""
    loops = results.get("loops") or {}
    out = []
    if isinstance(loops.get("current"), Mapping):
        out.append(("current", loops["current"]))
    branches = ((loops.get("cylinder") or {}).get("branches") or {})
    for b in sorted(branches, key=lambda s: int(s) if str(s).isdigit() else str(s)):
        regions = (branches[b] or {}).get("regions") or {}
        for r in sorted(regions):
            out.append((f"cylinder.branch{b}.{r}", regions[r]))
    vel = loops.get("velocity")
    if isinstance(vel, Mapping):
        out.append(("velocity", vel))
        if isinstance(vel.get("with_delay"), Mapping):
            out.append(("velocity.with_delay", vel["with_delay"]))
    return out


def _what(loop_id: str) -> str:
    if loop_id == "current":
        return "the current loop"
    if loop_id.startswith("cylinder."):
        _, br, region = loop_id.split(".")
        return f"cylinder {br.replace('branch', 'branch ')} in region {region}"
    if loop_id == "velocity":
        return "the velocity loop (delay dropped)"
    if loop_id == "velocity.with_delay":
        return "the velocity loop with its delay"
    return loop_id


def _num(x) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _stability_check(loop_id: str, L: Mapping, blame: _Blame) -> Check:
    gk = L.get("gain_key")
    key, line = blame.pick(_loop_candidates(loop_id, gk))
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


def _margin_check(loop_id: str, L: Mapping, blame: _Blame, specs: Mapping, kind: str) -> Check:
    gk = L.get("gain_key")
    key, line = blame.pick(_loop_candidates(loop_id, gk))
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


def _spec_checks(loop_id: str, L: Mapping, blame: _Blame, specs: Mapping) -> list[Check]:
    gk = L.get("gain_key")
    key, line = blame.pick(_loop_candidates(loop_id, gk))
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

    if loop_id == "current":
        out += [damping("current_damping"), settling("current_settling_time")]
    elif loop_id.startswith("cylinder."):
        out.append(damping("cylinder_damping"))
        if loop_id.split(".")[1] in ("branch1", "branch4"):
            out.append(settling("cylinder_settling_time"))
    elif loop_id.startswith("velocity"):
        out.append(overshoot("velocity_overshoot"))
    return out


def _lmi_check(results: Mapping, blame: _Blame) -> Check:
    key, line = blame.pick(_cylinder_candidates())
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
        body = f"analysis: {_short(ana)}; simulation: {_short(sim)}" + (f"; {note}" if note else "")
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


def _short(x, n: int = 160) -> str:
    s = x if isinstance(x, str) else json.dumps(x, sort_keys=True, default=str)
    return s if len(s) <= n else s[: n - 3] + "..."


# --------------------------------------------------------------------------- drift

def _tolerance(path: str) -> tuple[str, tuple]:
    parts = path.split(".")
    leaf = parts[-1]
    if parts[0] == "lmi":
        name = f"lmi.{leaf}"
        return (name, DRIFT_TOLERANCES[name]) if name in DRIFT_TOLERANCES else ("lmi.*", DRIFT_TOLERANCES["lmi.*"])
    if len(parts) >= 2 and parts[-2] in ("step", "margins"):
        name = f"{parts[-2]}.{leaf}"
        if name in DRIFT_TOLERANCES:
            return name, DRIFT_TOLERANCES[name]
    if leaf in DRIFT_TOLERANCES:
        return leaf, DRIFT_TOLERANCES[leaf]
    return "*", DRIFT_TOLERANCES["*"]


def _loop_numbers(prefix: str, L: Mapping, out: dict) -> None:
    """Numbers of a LOOP object (and its nested regions / variants / with_delay)."""
    for k in sorted(L):
        v = L[k]
        path = f"{prefix}.{k}"
        if k in _NOT_DRIFT:
            continue
        if k == "poles" and isinstance(v, list):
            out[path] = ("poles", v, L.get("dt"))
        elif k == "gain_interval" and isinstance(v, list):
            for i, x in enumerate(v):
                out[f"{path}.{'lower' if i == 0 else 'upper' if i == 1 else i}"] = ("num", x, L.get("dt"))
        elif k in ("step", "margins") and isinstance(v, Mapping):
            for kk in sorted(v):
                if _num(v[kk]) is not None or v[kk] is None:
                    out[f"{path}.{kk}"] = ("num", v[kk], L.get("dt"))
        elif k in ("regions", "variants") and isinstance(v, Mapping):
            for name in sorted(v):
                if isinstance(v[name], Mapping):
                    _loop_numbers(f"{path}.{name}", v[name], out)
        elif k == "with_delay" and isinstance(v, Mapping):
            _loop_numbers(path, v, out)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[path] = ("num", v, L.get("dt"))


def reported_numbers(results: Mapping) -> dict:
    """{dotted path: (kind, value, dt)} of every number the drift check compares."""
    out: dict = {}
    loops = results.get("loops") or {}
    if isinstance(loops.get("current"), Mapping):
        _loop_numbers("loops.current", loops["current"], out)
    branches = (loops.get("cylinder") or {}).get("branches") or {}
    for b in sorted(branches):
        if isinstance(branches[b], Mapping):
            _loop_numbers(f"loops.cylinder.branches.{b}", branches[b], out)
    if isinstance(loops.get("velocity"), Mapping):
        _loop_numbers("loops.velocity", loops["velocity"], out)
    lmi = results.get("lmi")
    if isinstance(lmi, Mapping):
        for k in sorted(lmi):
            if isinstance(lmi[k], (int, float)) and not isinstance(lmi[k], bool):
                out[f"lmi.{k}"] = ("num", lmi[k], None)
    return out


def _drift_checks(results: Mapping, baseline: Mapping, blame: _Blame) -> list[Check]:
    new = reported_numbers(results)
    old = reported_numbers(baseline)
    out = []
    for path in sorted(old):
        kind, ov, dt = old[path]
        cid = f"drift.{path}"
        name, (rel, ab) = _tolerance(path)
        key = None
        if path not in new:
            out.append(Check(cid, FAIL, f"{path} is in the baseline ({_short(ov, 60)}) but missing from the new results",
                             None, ov, key))
            continue
        nv = new[path][1]
        ndt = new[path][2]
        abs_tol = float(ndt or dt or 0.0) * 1.0001 if ab == "dt" else float(ab)
        tol_txt = (f"tolerance {'one sample' if ab == 'dt' else fmt(abs_tol)}"
                   + (f" + {rel:g} x |baseline|" if rel else "") + f" ({name})")
        if kind == "poles":
            diff = _pole_distance(ov, nv)
            if diff is None:
                out.append(Check(cid, FAIL, f"{path}: the number of poles changed from {len(ov or [])} to "
                                 f"{len(nv or [])}", nv, ov, key))
                continue
            scale = max([math.hypot(*p) for p in ov] or [0.0])
            limit = abs_tol + rel * scale
            st = PASS if diff <= limit else FAIL
            out.append(Check(cid, st, f"{path}: largest pole change {fmt(diff)}, {tol_txt}", diff, limit, key))
            continue
        o, n = _num(ov), _num(nv)
        if o is None or n is None:
            same = (ov is None and nv is None)
            out.append(Check(cid, PASS if same else FAIL,
                             f"{path}: baseline {fmt(ov)}, now {fmt(nv)}" + ("" if same else " (one of them not a finite number)"),
                             nv, ov, key))
            continue
        limit = abs_tol + rel * abs(o)
        d = abs(n - o)
        if d <= limit:
            out.append(Check(cid, PASS, f"{path}: {n:.6g} (baseline {o:.6g}, change {fmt(d)}, {tol_txt})", n, o, key))
        else:
            pct = f", {100 * d / abs(o):.2f} %" if o else ""
            out.append(Check(cid, FAIL, f"{path} drifted from the baseline {o:.6g} to {n:.6g} (by {fmt(d)}{pct}; "
                             f"{tol_txt} = {fmt(limit)})", n, o, key))
    # claim verdicts
    bclaims = {c.get("id"): c.get("verdict") for c in baseline.get("claims") or [] if isinstance(c, Mapping)}
    nclaims = {c.get("id"): c.get("verdict") for c in results.get("claims") or [] if isinstance(c, Mapping)}
    for cid_ in sorted(k for k in bclaims if k is not None):
        a, b = bclaims[cid_], nclaims.get(cid_)
        st = PASS if a == b else FAIL
        out.append(Check(f"drift.claims.{cid_}", st, f"claim {cid_}: verdict {b!r}" +
                         ("" if st == PASS else f", baseline {a!r}"), b, a, None))
    return out


def _pole_distance(a, b) -> float | None:
    if not isinstance(a, list) or not isinstance(b, list) or len(a) != len(b):
        return None
    try:
        pa = [complex(float(p[0]), float(p[1])) for p in a]
        pb = [complex(float(p[0]), float(p[1])) for p in b]
    except (TypeError, ValueError, IndexError):
        return None
    if not pa:
        return 0.0
    # greedy nearest matching is enough for drift (the poles are close or it fails anyway)
    rest = list(pb)
    worst = 0.0
    for p in pa:
        j = min(range(len(rest)), key=lambda i: abs(rest[i] - p))
        worst = max(worst, abs(rest.pop(j) - p))
    return worst


# --------------------------------------------------------------------------- the gate

def load_baseline(path: str | Path) -> dict:
    """A baseline results document, or ConfigError (exit 2) naming the file."""
    p = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("baseline file not found", file=p, key="--baseline") from None
    except IsADirectoryError:
        raise ConfigError("baseline is a directory, expected a results.json file", file=p, key="--baseline") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"baseline is not UTF-8 text ({exc.reason})", file=p, key="--baseline") from None
    except OSError as exc:
        raise ConfigError(f"baseline cannot be read ({exc.strerror})", file=p, key="--baseline") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"baseline is not JSON: {exc.msg} (column {exc.colno})", file=p, line=exc.lineno,
                          key="--baseline") from None
    if not isinstance(doc, dict) or "schema_version" not in doc or not isinstance(doc.get("loops"), dict):
        raise ConfigError("baseline is not a results document (expected a JSON object with 'schema_version' "
                          "and 'loops', as written by 'windrower-verify analyze --json' or 'report')",
                          file=p, key="--baseline")
    if doc["schema_version"] != 1:
        raise ConfigError(f"baseline has schema_version {doc['schema_version']!r}, this gate reads 1",
                          file=p, key="--baseline")
    return doc


def run_gate(params: Params | None, *, config_path: str | Path | None = None,
             baseline: Mapping | str | Path | None = None, results: Mapping | None = None) -> GateResult:
    """Every gate check over the results document of ``params``.

    Parameters
    ----------
    params : Params
        The resolved configuration (its ``[specs]`` table gives the thresholds).
    config_path : path, optional
        The user's TOML file; failing checks point at the blamed key's line in it.
    baseline : mapping or path, optional
        A results document to compare with (drift checks).
    results : mapping, optional
        The results document; built with :func:`windrower_verify.results.build_results`
        when not given.
    """
    if results is None:
        if params is None:
            raise ValueError("run_gate needs params or results")
        from .results import build_results
        if isinstance(baseline, (str, Path)):
            baseline = load_baseline(baseline)
        # without a baseline the gate needs only what it checks (no claims ledger, no
        # per-region arguments, no LMI side studies); with one, every number for drift
        results = build_results(params, scope="full" if baseline is not None else "gate")
    if isinstance(baseline, (str, Path)):
        baseline = load_baseline(baseline)
    if params is None:
        specs = (results.get("config") or {}).get("specs") or {}
    else:
        specs = params.specs
    blame = _Blame(params, str(config_path) if config_path is not None else None)
    checks: list[Check] = []
    loops = gated_loops(results)
    if not loops:
        checks.append(Check("stability.loops", FAIL, "the results document reports no loops "
                            "(expected loops.current, loops.cylinder.branches, loops.velocity)"))
    for lid, L in loops:
        checks.append(_stability_check(lid, L, blame))
    for lid, L in loops:
        checks.append(_margin_check(lid, L, blame, specs, "gain"))
        checks.append(_margin_check(lid, L, blame, specs, "phase"))
    for lid, L in loops:
        checks.extend(_spec_checks(lid, L, blame, specs))
    checks.append(_lmi_check(results, blame))
    checks.extend(_validation_checks(results))
    if baseline is not None:
        checks.extend(_drift_checks(results, baseline, blame))
    if not checks:
        checks.append(Check("gate.no_checks", FAIL, "no check ran: a gate that checks nothing does not pass"))
    ids = [c.id for c in checks]
    if len(ids) != len(set(ids)):  # pragma: no cover - a defect of the results document
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise RuntimeError(f"duplicate check ids: {dup}")
    return GateResult(tuple(checks), str(config_path) if config_path is not None else None,
                      results.get("config_hash"), results)


# --------------------------------------------------------------------------- outputs

_MARK = {PASS: "PASS", FAIL: "FAIL", INCONCLUSIVE: "INCONCLUSIVE", INFO: "INFO"}


def _verdict_line(res: GateResult) -> str:
    n = res.counts()
    word = "PASSED" if res.passed else "FAILED"
    return (f"gate {word}: {n['passed']} of {n['tests']} checks passed, {n['failures']} failed, "
            f"{n['inconclusive']} inconclusive" + (f", {n['info']} reported without gating" if n["info"] else ""))


def _ordered(res: GateResult) -> list:
    order = {FAIL: 0, INCONCLUSIVE: 1, INFO: 2, PASS: 3}
    return sorted(res.checks, key=lambda c: order[c.status])  # stable: keeps check order within status


def format_table(res: GateResult, *, only_failing: bool = False) -> str:
    """The plain-text table (failing checks first)."""
    rows = [c for c in _ordered(res) if not (only_failing and c.passed)]
    w = max([len(c.id) for c in rows] + [5])
    lines = [f"{'STATUS':<12}  {'CHECK':<{w}}  DETAIL"]
    for c in rows:
        where = f" [{c.key}" + (f", line {c.line}" if c.line else "") + "]" if (c.key and not c.passed) else ""
        lines.append(f"{_MARK[c.status]:<12}  {c.id:<{w}}  {c.detail}{where}")
    lines.append("")
    lines.append(_verdict_line(res))
    return "\n".join(lines) + "\n"


def print_table(res: GateResult, file=None) -> None:
    """The table on ``file`` (stdout): rich on a terminal, plain otherwise."""
    file = sys.stdout if file is None else file
    tty = hasattr(file, "isatty") and file.isatty() and not os.environ.get("NO_COLOR")
    if not tty:
        file.write(format_table(res))
        return
    from rich.console import Console
    from rich.table import Table

    con = Console(file=file)
    t = Table(show_lines=False, header_style="bold")
    t.add_column("status", no_wrap=True)
    t.add_column("check", no_wrap=True)
    t.add_column("detail")
    style = {PASS: "green", FAIL: "bold red", INCONCLUSIVE: "bold yellow", INFO: "cyan"}
    for c in _ordered(res):
        where = f" [{c.key}" + (f", line {c.line}" if c.line else "") + "]" if (c.key and not c.passed) else ""
        t.add_row(f"[{style[c.status]}]{_MARK[c.status]}[/]", c.id, c.detail + where)
    con.print(t)
    con.print(f"[{'green' if res.passed else 'bold red'}]{_verdict_line(res)}[/]")


def junit_xml(res: GateResult, *, elapsed: float = 0.0) -> bytes:
    """JUnit XML: <testsuites><testsuite> with one <testcase> per check; a failed check is
    a <failure>, an inconclusive one an <error> (both with message and text)."""
    import xml.etree.ElementTree as ET

    n = res.counts()
    attrs = {"name": "windrower-verify gate", "tests": str(n["tests"]), "failures": str(n["failures"]),
             "errors": str(n["inconclusive"]), "skipped": str(n["info"]), "time": f"{elapsed:.3f}"}
    root = ET.Element("testsuites", attrs)
    suite = ET.SubElement(root, "testsuite", dict(attrs, id="0", package="windrower_verify.gate"))
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", {"name": "config_hash", "value": str(res.config_hash or "")})
    ET.SubElement(props, "property", {"name": "config_file", "value": str(res.config_path or "<paper defaults>")})
    for c in res.checks:
        group = c.id.split(".", 1)[0]
        tc = ET.SubElement(suite, "testcase", {"classname": f"windrower_verify.gate.{group}", "name": c.id,
                                               "time": "0.000"})
        if c.status == FAIL:
            el = ET.SubElement(tc, "failure", {"message": c.detail, "type": "CheckFailed"})
            el.text = _junit_text(c)
        elif c.status == INCONCLUSIVE:
            el = ET.SubElement(tc, "error", {"message": c.detail, "type": "Inconclusive"})
            el.text = _junit_text(c)
        elif c.status == INFO:
            ET.SubElement(tc, "skipped", {"message": "reported, not gated: " + c.detail})
        else:
            out = ET.SubElement(tc, "system-out")
            out.text = c.detail
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def _junit_text(c: Check) -> str:
    parts = [c.detail]
    if c.key:
        parts.append(f"key: {c.key}" + (f" (line {c.line})" if c.line else ""))
    if c.value is not None:
        parts.append(f"value: {_short(c.value, 200)}")
    if c.limit is not None:
        parts.append(f"limit: {_short(c.limit, 200)}")
    return "\n".join(parts)


def write_junit(res: GateResult, path: str | Path, *, elapsed: float = 0.0) -> None:
    Path(path).write_bytes(junit_xml(res, elapsed=elapsed))


def _md_cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def summary_markdown(res: GateResult) -> str:
    """The Markdown summary (for --summary and $GITHUB_STEP_SUMMARY)."""
    n = res.counts()
    icon = {PASS: "✅", FAIL: "❌", INCONCLUSIVE: "⚠️", INFO: "ℹ️"}
    lines = [f"## windrower-verify gate: {'passed' if res.passed else 'FAILED'}", "",
             f"{icon[PASS if res.passed else FAIL]} {_verdict_line(res)}.", "",
             f"Configuration: `{res.config_path or '<paper defaults>'}` (hash `{(res.config_hash or '')[:16]}`)", ""]
    bad = res.failing()
    if bad:
        lines += ["### Failing checks", "", "| | check | key | detail |", "|---|---|---|---|"]
        for c in bad:
            k = f"`{c.key}`" + (f" (line {c.line})" if c.line else "") if c.key else ""
            lines.append(f"| {icon[c.status]} | `{c.id}` | {k} | {_md_cell(c.detail)} |")
        lines.append("")
    lines += ["<details><summary>All checks</summary>", "", "| | check | detail |", "|---|---|---|"]
    for c in res.checks:
        lines.append(f"| {icon[c.status]} | `{c.id}` | {_md_cell(c.detail)} |")
    lines += ["", "</details>", ""]
    return "\n".join(lines)


def write_summary(res: GateResult, path: str | Path, *, append: bool = False) -> None:
    text = summary_markdown(res)
    with open(path, "a" if append else "w", encoding="utf-8") as f:
        f.write(text)


def _esc_data(s: str) -> str:
    return s.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _esc_prop(s: str) -> str:
    return _esc_data(s).replace(":", "%3A").replace(",", "%2C")


def github_annotations(res: GateResult) -> list[str]:
    """``::error file=...,line=...,title=...::message`` for every check that did not pass."""
    out = []
    for c in res.failing():
        props = []
        if res.config_path and c.line:
            props.append(f"file={_esc_prop(res.config_path)}")
            props.append(f"line={c.line}")
        elif res.config_path:
            props.append(f"file={_esc_prop(res.config_path)}")
        props.append(f"title={_esc_prop('windrower-verify ' + c.id)}")
        msg = c.detail + (f" [{c.key}]" if c.key else "")
        out.append(f"::error {','.join(props)}::{_esc_data(msg)}")
    return out


def write_results_json(res: GateResult, path: str | Path) -> None:
    doc = res.results_with_checks()
    try:
        from .results import write_json
    except ImportError:  # pragma: no cover - until results.py lands
        Path(path).write_text(json.dumps(doc, sort_keys=True, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        return
    write_json(doc, path)


# --------------------------------------------------------------------------- command

def cmd_gate(args) -> int:
    """``windrower-verify gate [FILE] [--set K=V]... [--baseline PATH] [--junit PATH]
    [--summary PATH] [--json PATH]``: 0 every check passed, 1 otherwise; bad input raises
    ConfigError (exit 2 at the CLI)."""
    import time

    t0 = time.perf_counter()
    file = getattr(args, "file", None)
    sets = list(getattr(args, "set", None) or [])
    params = load_config(file, sets)
    baseline = None
    if getattr(args, "baseline", None):
        baseline = load_baseline(args.baseline)
    for opt in ("junit", "summary", "json"):
        target = getattr(args, opt, None)
        if target:
            parent = Path(target).resolve().parent
            if not parent.is_dir():
                raise ConfigError(f"the directory {str(parent)!r} for --{opt} does not exist", file=str(target),
                                  key=f"--{opt}")
    res = run_gate(params, config_path=file, baseline=baseline)
    elapsed = time.perf_counter() - t0
    print_table(res)
    if getattr(args, "junit", None):
        write_junit(res, args.junit, elapsed=elapsed)
    if getattr(args, "summary", None):
        write_summary(res, args.summary)
    step = os.environ.get("GITHUB_STEP_SUMMARY")
    if step:
        try:
            write_summary(res, step, append=True)
        except OSError as exc:
            print(f"windrower-verify gate: cannot append to GITHUB_STEP_SUMMARY ({exc})", file=sys.stderr)
    if os.environ.get("GITHUB_ACTIONS"):
        for line in github_annotations(res):
            print(line)
    if getattr(args, "json", None):
        write_results_json(res, args.json)
    sys.stdout.flush()
    return res.exit_code


def main_files(argv: Sequence[str] | None = None) -> int:
    """``python -m windrower_verify.gate FILE...`` (the pre-commit hook): the gate on each
    file; the exit code is the worst of the files' codes (2 for a bad file)."""
    import argparse

    files = list(sys.argv[1:] if argv is None else argv)
    if not files:
        sys.stderr.write("usage: python -m windrower_verify.gate FILE.toml [FILE.toml ...]\n")
        return 2
    worst = 0
    for f in files:
        print(f"== windrower-verify gate {f}")
        try:
            code = cmd_gate(argparse.Namespace(file=f, set=[], baseline=None, junit=None, summary=None, json=None))
        except ConfigError as exc:
            sys.stderr.write(f"error: {exc}\n")
            code = 2
        worst = max(worst, code)
    return worst


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main_files())
