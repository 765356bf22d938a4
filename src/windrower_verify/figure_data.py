"""The data the report's figures are drawn from, computed once with the results document.

:func:`figure_data` returns a JSON-ready mapping (the results document's ``figure_data``):

``rlocus``     per catalogue loop: the root locus (gains, branches), open-loop poles and
               zeros, the closed-loop poles at the configured gain, the poles at each bound
``step``       per loop: the linear closed loop's step response at the configured gain
``sweep``      stability maps over the gain (and one second key for three loops)
``scenarios``  the reference implementation's scenarios (long runs at the 20 Hz controller
               rate, the current step at 100 Hz)

The report (:mod:`windrower_verify.report`) draws from these and the results only; the
Monte-Carlo figure reads the campaign's per-run arrays in ``robustness.per_run``.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from . import catalogue
from .config import Params

#: Loops whose step response the report draws.
STEP_LOOPS = ("current", "cylinder.branch1.A", "cylinder.branch2.A", "velocity", "velocity.with_delay")
#: 1-D stability maps over the gain.
SWEEP_1D = ("current", "current.with_filter", "cylinder.branch1.A", "cylinder.branch1.B", "velocity",
            "velocity.with_delay")
#: 2-D maps: (second key, lo, hi, n); hi None: the lag zero stays below its pole (Eq. 4).
SWEEP_2D = {"current": ("current.zero", -0.95, 0.95, 51),
            "cylinder.branch1.A": ("cylinder.branch1.zero", -0.95, None, 51),
            "velocity": ("velocity.tau_d", 0.0, 1.5, 51)}
#: Scenario columns the figures use; runs longer than this many samples are kept every
#: DECIMATE-th sample (the 20 Hz rate of the cylinder and velocity controllers).
SCENARIO_COLUMNS = ("t", "i_ref", "i", "y_ref", "y", "branch", "v_ref", "v", "v_open", "y_open", "disturbance",
                    "u_vel", "dist", "dist_open", "region")
DECIMATE, LONG_RUN = 5, 2000
#: Root-locus gain points.
LOCUS_POINTS = 600


#: Significant digits of figure data (drawing needs no more; the analyses' numbers are
#: elsewhere in the document at full precision).
DIGITS = 6


def rounded(obj):
    """Floats rounded to :data:`DIGITS` significant digits, recursively (non-finite as is)."""
    if isinstance(obj, float):
        return float(f"{obj:.{DIGITS}g}") if np.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {k: rounded(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v) for v in obj]
    return obj


def rlocus_names(params: Params) -> list[str]:
    """The loops the report draws root loci of: every catalogue model except readings."""
    return [e.name for e in catalogue.active(params) if e.model != "reading"]


def _pairs(z) -> list:
    return [[float(complex(x).real), float(complex(x).imag)] for x in np.ravel(z)]


def locus_data(params: Params, name: str) -> dict:
    from .analysis.rootlocus import locus
    lc = locus(params, name, n=LOCUS_POINTS)
    return lc.to_dict()


def step_data(params: Params, name: str, settling: float | None) -> dict:
    import control as ct
    model = catalogue.get(name).loop_model(params)
    horizon = 3.0 * settling if isinstance(settling, (int, float)) and settling and np.isfinite(settling) \
        else 200 * model.dt
    n = max(int(round(horizon / model.dt)), 20)
    t = np.arange(n + 1) * model.dt
    y = np.asarray(ct.step_response(model.closed_loop(), T=t).outputs).ravel()
    return {"t": t.tolist(), "y": y.tolist(), "dt": float(model.dt)}


def sweep_data(params: Params, name: str, grids) -> dict:
    from .analysis import sweep as sw
    res = sw.sweep(params, name, grids, progress=False)
    d = res.to_dict()
    d.update({"shipped_stable": bool(res.shipped_stable), "shipped_radius": float(res.shipped_radius),
              "gain_key": res.gain_key})
    return d


def scenario_data(params: Params, name: str) -> dict:
    from .sim.scenarios import run_scenario
    res = run_scenario(params, name)
    cols = {k: np.asarray(v) for k, v in res.columns.items() if k in SCENARIO_COLUMNS}
    n = len(cols["t"])
    step = DECIMATE if n > LONG_RUN else 1
    return {"name": res.name, "decimation": step,
            "columns": {k: v[::step].tolist() for k, v in sorted(cols.items())},
            "meta": {k: v for k, v in res.meta.items() if isinstance(v, (int, float, str, bool))}}


def figure_data(params: Params, loops: Mapping, *, progress=None) -> dict:
    """Every figure's data (see the module docstring); ``loops`` is the results document's
    ``loops`` section (the gain intervals set the ranges)."""
    from .sim.scenarios import SCENARIOS
    say = progress or (lambda _m: None)
    out: dict = {"rlocus": {}, "step": {}, "sweep": {}, "scenarios": {}}
    for name in rlocus_names(params):
        say(f"root locus {name}")
        out["rlocus"][name] = locus_data(params, name)
    for name in STEP_LOOPS:
        L = _loop(loops, name)
        if L:
            out["step"][name] = step_data(params, name, L.get("settling_time_5pct"))
    for name in SWEEP_1D:
        L = _loop(loops, name)
        itv = (L or {}).get("gain_interval")
        if not itv or itv[1] is None:
            continue
        say(f"stability map {name}")
        out["sweep"][name] = sweep_data(params, name, [(L["gain_key"], 0.0, 1.3 * float(itv[1]), 521)])
    for name, (key2, lo2, hi2, n2) in SWEEP_2D.items():
        L = _loop(loops, name)
        itv = (L or {}).get("gain_interval")
        if not itv or itv[1] is None:
            continue
        if hi2 is None:
            hi2 = float(params.get_path(key2.rsplit(".", 1)[0] + ".pole")) - 0.01
        say(f"stability map {name} x {key2}")
        out["sweep"][f"{name}.2d"] = sweep_data(params, name, [(L["gain_key"], 0.0, 1.6 * float(itv[1]), 61),
                                                               (key2, lo2, hi2, n2)])
    for name in SCENARIOS:
        say(f"simulation {name}")
        out["scenarios"][name] = scenario_data(params, name)
    return rounded(out)


def _loop(loops: Mapping, name: str) -> Mapping | None:
    return catalogue.get(name).find({"loops": loops})
