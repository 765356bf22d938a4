"""One catalogue loop analysed: its exact stable interval, poles, damping, settling, step
and margins as a frozen record; and the worst case of a branch over the regions it drives.

:func:`analyze_loop` is the only place that puts a loop's analyses together;
:func:`worst_region` is the aggregation the results document reports per branch (an
analysis step, not serialisation).  The records serialise to the contract's loop object
with :meth:`LoopResult.to_dict`.

A loop that is unstable at its configured gain has no step figures: its response
diverges, so ``step`` carries ``diverges: true`` and no overshoot or settling time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

from .. import catalogue
from ..config import Params
from . import exact_range
from . import poles as pa

GAIN_SCALING = {
    "current": "Kpi of Ci(z) = Kpi (z - zero)/(z - 1), zero fixed",
    "cylinder": "Kcp of Ccp(z) = Kcp (z - zero)/(z - pole), zero and pole fixed",
    "velocity": ("Kp of Eq. 14 with tau_i and tau_d fixed: the P gain Kp, the I gain Kp Ts/(2 tau_i) and the "
                 "tachometric D gain Kp tau_d/Ts are scaled together"),
}


@dataclass(frozen=True)
class LoopResult:
    """The analyses of one loop model (floats are plain; ``None`` where not defined)."""

    name: str
    title: str
    gain_key: str
    gain: float
    dt: float
    interval: exact_range.GainInterval
    poles: tuple
    spectral_radius: float
    dominant_pole: complex
    damping_ratio: float
    natural_frequency: float
    settling_time_5pct: float
    step: pa.StepMetrics | None        # None when the loop diverges
    margins: pa.Margins
    stable: bool
    model: str = "paper"
    contents: str = ""
    robust: Any = None                 # analysis.robust.RobustInterval, when computed
    certificate: Any = None            # the stability interval's certificate (certcheck), when proved
    margins_certified: Any = None      # exact_range.certified_margins (gain margin from the interval, PM by isolation)
    variants: Mapping[str, "LoopResult"] = field(default_factory=dict)
    regions: Mapping[str, "LoopResult"] = field(default_factory=dict)
    worst_region: str | None = None

    @property
    def gain_in_interval(self) -> bool:
        return self.interval.contains(self.gain)

    def to_dict(self) -> dict:
        gi = self.interval
        lo = None if gi.lower is None else gi.lower
        hi = None if gi.upper is None else gi.upper
        m = self.margins
        out = {
            "name": self.name,
            "title": self.title,
            "gain_key": self.gain_key,
            "gain": self.gain,
            "dt": self.dt,
            # an empty stable set is written as an explicitly empty interval, never [null, null]
            # (which means unbounded on both sides)
            "gain_interval": [] if gi.empty else [lo, hi],
            "gain_interval_exact": [] if gi.empty else [gi.lower_exact, gi.upper_exact],
            "gain_interval_methods": [] if gi.empty else list(gi.methods),
            "gain_interval_boundaries": list(gi.boundary_kinds),
            "unstable_at_every_gain": bool(gi.unstable_at_every_gain or gi.empty),
            "exact_budget_exceeded": bool(gi.budget_exceeded),
            "gain_scaling": GAIN_SCALING[self.name.split(".")[0]],
            "stable_intervals": [[a, b] for a, b in gi.stable_intervals],
            "characteristic_polynomial": gi.char_poly,
            # an unstable loop's poles lead with the one outside the unit circle (largest magnitude first)
            "poles": [complex(p) for p in (self.poles if self.stable else
                                           sorted(self.poles, key=lambda z: (-abs(z), -complex(z).imag)))],
            "spectral_radius": self.spectral_radius,
            "dominant_pole": complex(self.dominant_pole),
            "damping_ratio": self.damping_ratio,
            "natural_frequency": self.natural_frequency,
            "settling_time_5pct": self.settling_time_5pct,
            "step": (_step_dict(self.step) if self.step is not None else
                     {"diverges": True, "overshoot": None, "settling_time_5pct": None, "steady_state_error": None}),
            "margins": {"gain_margin": m.gain_margin, "gain_margin_db": m.gain_margin_db,
                        "phase_margin_deg": m.phase_margin_deg, "wpc": m.wpc, "wgc": m.wgc},
            "stable": bool(self.stable),
            "gain_in_interval": bool(self.gain_in_interval),
            "variants": {k: v.to_dict() for k, v in self.variants.items()},
        }
        if self.robust is not None:
            out["robust"] = self.robust.to_dict()
        if self.certificate is not None:
            out["certificate"] = dict(self.certificate, gain=repr(float(self.gain)),
                                      contains=bool(self.gain_in_interval))
        if self.margins_certified is not None:
            out["margins_certified"] = dict(self.margins_certified)
        if self.regions:
            out["regions"] = {k: v.to_dict() for k, v in self.regions.items()}
            out["worst_region"] = self.worst_region
        return out


def _step_dict(s: pa.StepMetrics) -> dict:
    return {"settling_time_5pct": s.settling_time_5pct, "overshoot": s.overshoot,
            "steady_state_error": s.steady_state_error}


def analyze_loop(params: Params, entry: catalogue.LoopEntry, *, robust: bool | None = None) -> LoopResult:
    """Every linear analysis of one catalogue entry at the configured parameters; the robust
    interval over the declared uncertainty (:mod:`.robust`) for gated entries (or when
    ``robust`` is True)."""
    model = entry.loop_model(params)
    gi = exact_range.gain_interval(entry.params_for(params), entry.model_name)
    a = pa.analyze_poles(model)
    rob = None
    if entry.gated if robust is None else robust:
        from .robust import robust_interval
        rob = robust_interval(params, entry, gi)
    return LoopResult(
        name=entry.model_name, title=model.title, gain_key=model.gain_key, gain=float(model.gain),
        dt=float(model.dt), interval=gi, poles=a.poles, spectral_radius=a.spectral_radius,
        dominant_pole=a.dominant, damping_ratio=a.damping_ratio, natural_frequency=a.natural_frequency,
        settling_time_5pct=a.settling_time_5pct, step=a.step if a.stable else None, margins=a.margins,
        stable=a.stable, model=entry.model, contents=entry.contents, robust=rob,
        certificate=exact_range.interval_certificate(exact_range.entry_char(entry, params), gi, f"stability.{entry.check_id}"),
        margins_certified=exact_range.certified_margins(exact_range.entry_char(entry, params), gi, float(model.gain)))


def worst_region(branch: int, regions: Mapping[str, LoopResult]) -> LoopResult:
    """A branch's loop object: the worst case over the regions it drives -- the region of the
    largest spectral radius, the intersection of the stable intervals, the smallest damping
    and margins, the longest settling time."""
    objs = list(regions.values())
    worst = max(objs, key=lambda o: (not math.isfinite(o.spectral_radius), o.spectral_radius))
    nonempty = [o for o in objs if not o.interval.empty] or objs
    los = [o.interval.lower for o in nonempty]
    his = [o.interval.upper for o in nonempty]
    lo = max(los) if all(x is not None for x in los) else None
    hi_vals = [x for x in his if x is not None]
    hi = min(hi_vals) if hi_vals else None
    lo_exact = next((o.interval.lower_exact for o in objs if o.interval.lower == lo), None)
    hi_exact = next((o.interval.upper_exact for o in objs if o.interval.upper == hi), None)
    empty = any(o.interval.empty for o in objs) or (lo is not None and hi is not None and lo >= hi)
    gi = replace(worst.interval, lower=lo, upper=hi, lower_exact=lo_exact, upper_exact=hi_exact, empty=empty,
                 unstable_at_every_gain=empty,
                 methods=(next((o.interval.methods[0] for o in objs if o.interval.lower == lo), None),
                          next((o.interval.methods[1] for o in objs if o.interval.upper == hi), None)))
    damping = [o.damping_ratio for o in objs if _finite(o.damping_ratio)]
    settling = [o.settling_time_5pct for o in objs if _finite(o.settling_time_5pct) or o.settling_time_5pct == math.inf]
    gms = [o.margins.gain_margin for o in objs if _finite(o.margins.gain_margin)]
    pms = [o.margins.phase_margin_deg for o in objs if _finite(o.margins.phase_margin_deg)]
    m = worst.margins
    if gms:
        m = replace(m, gain_margin=min(gms), gain_margin_db=20 * math.log10(min(gms)))
    if pms:
        m = replace(m, phase_margin_deg=min(pms))
    return replace(
        worst, name=f"cylinder.branch{branch}", interval=gi,
        damping_ratio=min(damping) if damping else None,
        settling_time_5pct=max(settling) if settling else None,
        margins=m, stable=all(o.stable for o in objs), regions=dict(regions),
        worst_region=worst.name.rsplit(".", 1)[-1] if "." in worst.name else None,
        variants={}, robust=_worst_robust(objs))


def _worst_robust(objs):
    rob = [o.robust for o in objs if o.robust is not None]
    if not rob:
        return None
    from .robust import intersect
    return intersect(rob)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)
