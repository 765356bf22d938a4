"""Baseline drift: every reported number against a baseline results document."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Mapping

from ..config import ConfigError
from .records import FAIL, PASS, Check, fmt
from .checks import _num, short as _short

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



def load_baseline(path: str | Path) -> dict:
    """A baseline results document, validated against the results schema before use
    (:func:`windrower_verify.results_schema.load_baseline`): ConfigError (exit 2) naming the
    file and the first wrong member."""
    from ..results_schema import load_baseline as _load
    return _load(path)
