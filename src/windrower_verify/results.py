"""The results document (schema_version 1): every analysis, as deterministic JSON.

``build_results(params)`` runs the analyses and returns a plain dict; ``dumps`` /
``write_json`` serialise it with sorted keys, floats rounded to 12 significant digits
and non-finite numbers as ``null``, so the same inputs give the same bytes.
"""

from __future__ import annotations

import json
import math
import platform
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__
from .config import Params, assumptions, config_hash
from .analysis import exact_range, poles as pa
from .analysis.rootlocus import model_for
from .models import loops

SCHEMA_VERSION = 1
SIG_DIGITS = 12


def _num(x: float) -> float | None:
    x = float(x)
    if not math.isfinite(x):
        return None
    if x == 0:
        return 0.0
    return float(f"{x:.{SIG_DIGITS}g}")


def _pair(z: complex) -> list:
    z = complex(z)
    return [_num(z.real), _num(z.imag if abs(z.imag) > 1e-14 else 0.0)]


GAIN_SCALING = {
    "current": "Kpi of Ci(z) = Kpi (z - zero)/(z - 1), zero fixed",
    "cylinder": "Kcp of Ccp(z) = Kcp (z - zero)/(z - pole), zero and pole fixed",
    "velocity": ("Kp of Eq. 14 with tau_i and tau_d fixed: the P gain Kp, the I gain Kp Ts/(2 tau_i) and the "
                 "tachometric D gain Kp tau_d/Ts are scaled together"),
}


def loop_result(params: Params, name: str) -> dict:
    """One loop object of the contract (gain interval, poles, damping, settling, margins)."""
    model = model_for(params, name)
    gi = exact_range.gain_interval(params, name)
    a = pa.analyze_poles(model)
    inside = gi.contains(model.gain)
    return {
        "name": name,
        "title": model.title,
        "gain_key": model.gain_key,
        "gain": _num(model.gain),
        "dt": _num(model.dt),
        "gain_interval": [None if gi.lower is None else _num(gi.lower), None if gi.upper is None else _num(gi.upper)],
        "gain_interval_exact": [gi.lower_exact, gi.upper_exact],
        "gain_interval_boundaries": list(gi.boundary_kinds),
        "gain_scaling": GAIN_SCALING[name.split(".")[0]],
        "stable_intervals": [[None if lo is None else _num(lo), None if hi is None else _num(hi)]
                             for lo, hi in gi.stable_intervals],
        "characteristic_polynomial": gi.char_poly,
        "poles": [_pair(p) for p in a.poles],
        "spectral_radius": _num(a.spectral_radius),
        "dominant_pole": _pair(a.dominant),
        "damping_ratio": _num(a.damping_ratio),
        "natural_frequency": _num(a.natural_frequency),
        "settling_time_5pct": _num(a.settling_time_5pct),
        "step": {"settling_time_5pct": _num(a.step.settling_time_5pct), "overshoot": _num(a.step.overshoot),
                 "steady_state_error": _num(a.step.steady_state_error)},
        "margins": {"gain_margin": _num(a.margins.gain_margin), "gain_margin_db": _num(a.margins.gain_margin_db),
                    "phase_margin_deg": _num(a.margins.phase_margin_deg), "wpc": _num(a.margins.wpc),
                    "wgc": _num(a.margins.wgc)},
        "stable": bool(a.stable),
        "gain_in_interval": bool(inside),
        "variants": {},
    }


def _worst(regions: dict) -> dict:
    """A branch's loop object: the worst case over the regions it drives."""
    objs = list(regions.values())
    worst = max(objs, key=lambda o: (o["spectral_radius"] is None, o["spectral_radius"] or 0.0))
    out = dict(worst)
    los = [o["gain_interval"][0] for o in objs]
    his = [o["gain_interval"][1] for o in objs]
    lo = max(x for x in los) if all(x is not None for x in los) else None
    hi_vals = [x for x in his if x is not None]
    hi = min(hi_vals) if hi_vals else None
    out["gain_interval"] = [lo, hi]
    his_exact = {o["gain_interval"][1]: o["gain_interval_exact"][1] for o in objs}
    los_exact = {o["gain_interval"][0]: o["gain_interval_exact"][0] for o in objs}
    out["gain_interval_exact"] = [los_exact.get(lo), his_exact.get(hi)]
    out["damping_ratio"] = min((o["damping_ratio"] for o in objs if o["damping_ratio"] is not None), default=None)
    out["settling_time_5pct"] = max((o["settling_time_5pct"] for o in objs if o["settling_time_5pct"] is not None),
                                    default=None)
    out["stable"] = all(o["stable"] for o in objs)
    out["gain_in_interval"] = all(o["gain_in_interval"] for o in objs)
    gms = [o["margins"]["gain_margin"] for o in objs if o["margins"]["gain_margin"] is not None]
    pms = [o["margins"]["phase_margin_deg"] for o in objs if o["margins"]["phase_margin_deg"] is not None]
    out["margins"] = dict(worst["margins"])
    if gms:
        out["margins"]["gain_margin"] = min(gms)
        out["margins"]["gain_margin_db"] = _num(20 * math.log10(min(gms)))
    if pms:
        out["margins"]["phase_margin_deg"] = min(pms)
    out["worst_region"] = worst["name"].rsplit(".", 1)[-1]
    out["name"] = worst["name"].rsplit(".", 1)[0]
    out["variants"] = {}
    return out


def loops_result(params: Params, progress: Callable[[str], None] | None = None, *, variants: bool = True) -> dict:
    """The contract's loops; ``variants=False`` leaves out the other readings and fuller
    models (the gate checks the loops as analysed, not their variants)."""
    say = progress or (lambda _msg: None)
    say("current loop")
    cur = loop_result(params, "current")
    if variants:
        cur["variants"]["with_filter"] = loop_result(params, "current.with_filter")
    branches = {}
    for n in range(1, 5):
        say(f"cylinder branch {n}")
        regions = {f"1{side}": loop_result(params, f"cylinder.branch{n}.{side}") for side in loops.BRANCH_REGION1[n]}
        br = _worst(regions)
        br["regions"] = regions
        branches[str(n)] = br
    printed_zero = -abs(params.cylinder.branch1.zero)
    if variants and printed_zero != params.cylinder.branch1.zero:
        pv = params.with_overrides({"cylinder.branch1.zero": printed_zero})
        branches["1"]["variants"]["eq5_as_printed"] = loop_result(pv, "cylinder.branch1.A")
    say("velocity loop")
    vel = loop_result(params, "velocity")
    vel["with_delay"] = loop_result(params, "velocity.with_delay")
    d, frac = loops.plants.delay_samples(params.velocity.delay, params.velocity.sample_time)
    if variants and frac:
        vel["with_delay"]["variants"]["whole_samples"] = loop_result(params, "velocity.with_delay.samples")
    return {"current": cur, "cylinder": {"branches": branches}, "velocity": vel}


def versions() -> dict:
    out = {"python": platform.python_version(), "windrower_verify": __version__}
    for pkg in ("control", "sympy", "cvxpy", "clarabel", "numpy", "scipy", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def stability_sections(params: Params, *, scope: str = "full") -> tuple[dict, dict, dict]:
    """(regions, lmi, velocity saturation) of issue 4's analyses; scope "gate" computes the
    switched-system certificate only (no per-region arguments, simulations or variants)."""
    from .analysis import lmi, regions, saturation
    if scope == "gate":
        return {}, lmi.analyze_lmi(params, simulate=False, variants=False), {}
    return (regions.analyze_regions(params), lmi.analyze_lmi(params),
            saturation.analyze_velocity_saturation(params))


def external_claims(params: Params, *, regions=None, lmi=None, sim=None) -> dict:
    """Claim verdicts decided outside the linear ledger: the per-region analysis and the
    LMI (CYL-REGION-2/3, CYL-OTHER-BRANCHES) and the reference implementation."""
    from .analysis import regions as regions_mod
    if regions is None or lmi is None:
        regions, lmi, _ = stability_sections(params)
    out = dict(regions_mod.stability_claims(params, regions, lmi))
    out.update(sim if sim is not None else sim_claims(params))
    return out


def sim_claims(params: Params) -> dict:
    """Verdicts of the simulation claims and the deadzone equations (reference implementation)."""
    from . import sim
    return sim.sim_claims(params)


def robustness(params: Params) -> dict:
    """The seeded Monte-Carlo campaign (montecarlo.runs runs, seed 0) as a summary."""
    from .analysis import montecarlo
    return montecarlo.campaign(params, seed=ROBUSTNESS_SEED).to_dict(per_run=False)


ROBUSTNESS_SEED = 0


def validation(params: Params) -> list:
    """Analysis predictions checked by running the reference implementation."""
    from . import sim
    return sim.validate(params)


SCOPES = ("full", "gate")


def build_results(params: Params, *, progress: Callable[[str], None] | None = None, scope: str = "full") -> dict:
    """Every analysis of the suite on one parameter tree.

    ``scope="gate"`` leaves out what the gate does not check (the claims ledger, the
    per-region arguments, the velocity saturation study, the LMI's side studies); the
    document then says so in ``scope``.
    """
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {SCOPES}, not {scope!r}")
    from . import claims as claims_mod

    say = progress or (lambda _msg: None)
    doc: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "config": params.to_dict(),
        "config_hash": config_hash(params),
        "assumptions": assumptions(),
        "versions": versions(),
        "scope": scope,
    }
    doc["loops"] = loops_result(params, say, variants=scope == "full")
    say("valve regions and switched-system LMI")
    doc["regions"], doc["lmi"], sat = stability_sections(params, scope=scope)
    if sat:
        doc["loops"]["velocity"]["saturation"] = sat
    say("reference implementation: validation runs")
    doc["validation"] = validation(params)
    if scope == "full":
        say("Monte-Carlo robustness of the reference implementation")
        doc["robustness"] = robustness(params)
        external = external_claims(params, regions=doc["regions"], lmi=doc["lmi"], sim=sim_claims(params))
        say("claims ledger")
        doc["claims"] = claims_mod.ledger(params, external)
    else:
        doc["claims"] = []
    doc["checks"] = []
    return doc


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    if isinstance(obj, complex):
        return _pair(obj)
    return obj


def dumps(doc: dict) -> str:
    return json.dumps(_clean(doc), sort_keys=True, indent=2, allow_nan=False, ensure_ascii=False) + "\n"


def write_json(doc: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dumps(doc), encoding="utf-8")
    return path
