"""Baseline drift: every reported number against a baseline results document."""

from __future__ import annotations

import json
import math
from pathlib import Path
from collections.abc import Mapping   # (typing.Mapping's isinstance is several times slower)
from typing import TYPE_CHECKING

from ..config import ConfigError
from .records import FAIL, PASS, Check, fmt
from .checks import _num, short as _short

if TYPE_CHECKING:  # annotation only
    from .blame import Blame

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


def drift_checks(results: Mapping, baseline: Mapping, blame: Blame | None) -> list[Check]:
    """The drift checks of a results document against a baseline.

    Parameters
    ----------
    results : Mapping
        The new results document.
    baseline : Mapping
        The baseline results document (:func:`load_baseline`).
    blame : Blame or None
        The gate's blame of the changed inputs; the drift checks do not read it (``None`` is
        fine), the gate passes it for one signature across its check families.

    Returns
    -------
    list of Check
        One ``drift.PATH`` check per number the baseline reports (:func:`reported_numbers`),
        failing beyond the per-metric tolerance of ``DRIFT_TOLERANCES``, missing or no longer
        finite; then the checks of the other members (verdicts, strings) of both documents.
    """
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
    out.extend(_member_checks(results, baseline, set(old)))
    return out


#: The sections of a results document drift compares: every member the baseline holds in
#: them (numbers within their tolerance, lists of numbers element by element, text, flags
#: and nulls equal).  The others are inputs (``config``, ``assumptions``), the environment
#: (``versions``), drawing data (``figure_data``), the gate's own output (``checks``) or
#: files handed in (``falsification``, ``sensitivity``, compared by their own re-checks).
DRIFT_SECTIONS = ("loops", "regions", "lmi", "cascade", "validation", "robustness", "claims")

#: Members that are prose (their numbers are compared where they are numbers) or inputs.
_PROSE = frozenset({"note", "what", "source", "method", "title", "computed", "paper", "printed", "reason",
                    "replay", "analysis", "simulation", "reading", "joint_reason", "margin_definition",
                    "clarabel", "cvxpy", "scs", "solver", "problem", "conditions", "distribution", "detail",
                    "argument"})
_ABSENT = object()


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numbers(v) -> list | None:
    """The numbers of a (nested) list of numbers and nulls, flattened; None if it is not one."""
    if not isinstance(v, list):
        return None
    flat = []
    for x in v:
        if isinstance(x, list):
            sub = _numbers(x)
            if sub is None:
                return None
            flat.extend(sub)
        elif _is_number(x) or x is None:
            flat.append(x)
        else:
            return None
    return flat


def members(doc, prefix: str = "") -> dict:
    """{JSON path: leaf} of a section: a list of numbers is one leaf, prose is left out."""
    out: dict = {}
    if isinstance(doc, Mapping):
        for k in sorted(doc, key=str):
            if k in _PROSE or k in _NOT_DRIFT:
                continue
            out.update(members(doc[k], f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(doc, list) and _numbers(doc) is not None and doc:
        out[prefix] = doc
    elif isinstance(doc, list):
        for i, x in enumerate(doc):
            out.update(members(x, f"{prefix}[{i}]"))
    else:
        out[prefix] = doc
    return out


def _claim_members(claims) -> dict:
    """Claims keyed by id (their order may change): {claims.ID.member: leaf}."""
    out = {}
    for c in claims or []:
        if isinstance(c, Mapping) and isinstance(c.get("id"), str):
            out.update(members({k: v for k, v in c.items() if k != "id"}, f"claims.{c['id']}"))
    return out


def _same(path: str, old, new) -> tuple[bool, str]:
    """(equal within the path's tolerance, what differs)."""
    if new is _ABSENT:
        return False, "missing from the new results"
    name, (rel, ab) = _tolerance(path)
    ab = 0.0 if ab == "dt" else float(ab)
    if _is_number(old) and _is_number(new):
        d = abs(float(new) - float(old))
        ok = d <= ab + rel * abs(float(old))
        return ok, "" if ok else f"{fmt(old)} -> {fmt(new)} (tolerance {name})"
    on, nn = _numbers(old), _numbers(new)
    if on is not None and nn is not None:
        if len(on) != len(nn):
            return False, f"{len(on)} numbers -> {len(nn)}"
        worst = 0.0
        for a, b in zip(on, nn):
            if (a is None) != (b is None):
                return False, f"{fmt(a)} -> {fmt(b)}"
            if a is not None:
                if abs(b - a) > ab + rel * abs(a):
                    return False, f"an element {fmt(a)} -> {fmt(b)} (tolerance {name})"
                worst = max(worst, abs(b - a))
        return True, ""
    if type(old) is type(new) and old == new:
        return True, ""
    if isinstance(old, float) and isinstance(new, float) and math.isnan(old) and math.isnan(new):
        return True, ""
    return False, f"{_short(old, 40)} -> {_short(new, 40)}"


def _member_checks(results: Mapping, baseline: Mapping, numbered: set) -> list[Check]:
    """Every member of :data:`DRIFT_SECTIONS` the baseline holds, beyond the numbers checked
    one by one above; and a failing ``drift.coverage.SECTION`` where the baseline leaves out
    members (or a whole section) the new results have: their drift would not be seen."""
    covered = set(numbered)
    for p in numbered:                       # "loops.x.gain_interval.lower" covers "loops.x.gain_interval"
        parts = p.rsplit(".", 1)
        if len(parts) == 2 and parts[1] in ("lower", "upper"):
            covered.add(parts[0])
    out = []
    for section in DRIFT_SECTIONS:
        if section == "claims":
            old, new = _claim_members(baseline.get("claims")), _claim_members(results.get("claims"))
            old = {k: v for k, v in old.items() if not k.endswith(".verdict")}   # compared above
            new_all = {k for k in _claim_members(results.get("claims"))}
            old_all = {k for k in _claim_members(baseline.get("claims"))}
        else:
            old, new = members(baseline.get(section), section), members(results.get(section), section)
            new_all, old_all = set(new), set(old)
        old = {k: v for k, v in old.items() if k not in covered}
        same, bad = 0, []
        for path in sorted(old):
            ok, why = _same(path, old[path], new.get(path, _ABSENT))
            if ok:
                same += 1
            else:
                bad.append(Check(f"drift.{path}", FAIL, f"{path}: {why} against the baseline", None, None, None))
        out.extend(bad)
        if same:
            out.append(Check(f"drift.{section}.members", PASS, f"{same} further members of {section} as in the "
                             "baseline (numbers within their tolerance, text, flags and nulls equal)", same, None))
        if new_all:
            left = sorted(new_all - old_all)
            if left:
                whole = not old_all
                out.append(Check(f"drift.coverage.{section}", FAIL,
                                 (f"the baseline holds no {section}: " if whole else
                                  f"the baseline leaves out {len(left)} members of {section} the results have "
                                  f"(e.g. {', '.join(left[:3])}): ")
                                 + "their drift is not covered; regenerate the baseline with this version",
                                 len(left), None))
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



def load_baseline(path: str | Path) -> dict:
    """A baseline results document, validated against the results schema before use
    (:func:`windrower_verify.results_schema.load_baseline`): ConfigError (exit 2) naming the
    file and the first wrong member."""
    from ..results_schema import load_baseline as _load
    return _load(path)
