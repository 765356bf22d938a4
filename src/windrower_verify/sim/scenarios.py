"""Named scenarios of the reference implementation (Figs. 11-17), CSV and figures.

``SCENARIOS`` names them; :func:`run_scenario` runs one and returns a frozen
:class:`ScenarioResult` whose ``columns`` follow the outside contract (interface.md):
``t`` (s), ``i_ref``, ``i`` (A, signed: solenoid A positive), ``y_ref``, ``y`` (mm),
``branch`` (1-4), ``v_ref``, ``v`` (km/h) where they apply; :data:`COLUMN_UNITS` gives
the unit of every column written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from . import cascade, vehicle

from .names import COLUMN_UNITS, SCENARIOS  # noqa: E402,F401  (named once, cheap to import)

_INT_COLUMNS = ("branch", "region")


@dataclass(frozen=True)
class ScenarioResult:
    name: str
    description: str
    columns: MappingProxyType
    meta: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))


def _result(name, cols: dict, meta: dict | None = None) -> ScenarioResult:
    frozen = {}
    for k, v in cols.items():
        a = np.array(v, copy=True)
        a.setflags(write=False)
        frozen[k] = a
    return ScenarioResult(name, SCENARIOS[name], MappingProxyType(frozen), MappingProxyType(dict(meta or {})))


def _steps(n: int, dt: float, schedule) -> np.ndarray:
    """Piecewise-constant reference from [(t_from, value), ...]."""
    ref = np.zeros(n)
    t = np.arange(n) * dt
    for t0, value in schedule:
        ref[t >= t0 - 1e-12] = value
    return ref


def _n(params, duration: float) -> tuple[int, float]:
    tc = float(params.current.sample_time)
    return int(round(duration / tc)), tc


CURRENT_SCHEDULE = ((0.1, 0.8), (0.4, 0.6), (0.7, -0.7), (1.0, 0.0))
CYLINDER_SCHEDULE = ((1.0, 15.0), (7.0, 8.0), (14.0, -12.0), (21.0, -6.0), (28.0, 0.0))
VELOCITY_SCHEDULE = ((1.0, 11.3), (31.0, 8.0), (51.0, 11.3))


def current_step(params) -> ScenarioResult:
    n, tc = _n(params, 1.3)
    ref = _steps(n, tc, CURRENT_SCHEDULE)
    r = cascade.run_batch(params, "current", ref)
    cols = {k: r[k][0] for k in ("t", "i_ref", "i", "i_true", "spool")}
    return _result("current-step", cols)


def cylinder_steps(params) -> ScenarioResult:
    n, tc = _n(params, 36.0)
    ref = _steps(n, tc, CYLINDER_SCHEDULE)
    r = cascade.run_batch(params, "cylinder", ref)
    cols = {k: r[k][0] for k in ("t", "y_ref", "y", "y_meas", "branch", "uc", "i_ref", "i", "region")}
    return _result("cylinder-steps", cols)


def velocity_step(params) -> ScenarioResult:
    n, tc = _n(params, 70.0)
    ref = _steps(n, tc, VELOCITY_SCHEDULE)
    r = cascade.run_batch(params, "velocity", ref)
    cols = {k: r[k][0] for k in ("t", "v_ref", "v", "v_true", "u_vel", "y_ref", "y", "branch", "i_ref", "i")}
    return _result("velocity-step", cols)


# --------------------------------------------------------------------------- field path

BAND_QUANTILE = 0.95


def field_error(t: np.ndarray, v: np.ndarray, v_ref: float, settle: float) -> dict:
    """Relative speed error after the start-up.

    ``band`` is the metric of the '+/- X %' of Sec. 3.3 for both runs alike: the
    half-width of the band about the setpoint that holds 95 % of the samples
    ("approximately +/-", i.e. not the rare extreme); ``peak`` and ``rms`` are reported
    beside it.
    """
    w = t >= settle
    e = np.abs((np.asarray(v)[..., w] - v_ref) / v_ref)
    return {"band": np.quantile(e, BAND_QUANTILE, axis=-1), "peak": np.max(e, axis=-1),
            "rms": np.sqrt(np.mean(e ** 2, axis=-1))}


def _uncontrolled(params, scales: np.ndarray):
    """Uncontrolled runs (cylinder held at the level-ground position) for several terrain scales."""
    t_ = params.sim.terrain
    n, tc = _n(params, float(t_.duration))
    holds = np.array([vehicle.hold_position(params, s, float(t_.reference_speed)) for s in scales])
    # each scale has its own held position, i.e. its own reference: one run each
    results = []
    for s, y_hold in zip(scales, holds):
        ref = np.full(n, y_hold)
        results.append(cascade.run_batch(params, "cylinder", ref, terrain_scale=float(s)))
    return results, holds


def calibrate_terrain(params) -> dict:
    """The terrain scale whose uncontrolled error band equals sim.terrain.target_uncontrolled_error.

    The band grows monotonically with the scale; bisection on [0, 5] to 1e-4.
    """
    t_ = params.sim.terrain
    target, v0, settle = float(t_.target_uncontrolled_error), float(t_.reference_speed), float(t_.settle_time)

    def peak(scale):
        (r,), _ = _uncontrolled(params, np.array([scale]))
        return float(field_error(r.t, r["v"][0], v0, settle)["band"])

    lo, hi = 0.0, 5.0
    if peak(hi) < target:
        raise ValueError(f"the terrain cannot produce {target:.0%} uncontrolled error with scale <= {hi}")
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if peak(mid) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-4:
            break
    scale = 0.5 * (lo + hi)
    return {"scale": scale, "uncontrolled_band": peak(scale)}


def field_runs(params, scale: float | None = None) -> dict:
    """Closed-loop and uncontrolled field-path runs at the (calibrated) terrain scale."""
    t_ = params.sim.terrain
    if scale is None:
        scale = calibrate_terrain(params)["scale"]
    n, tc = _n(params, float(t_.duration))
    v0 = float(t_.reference_speed)
    closed = cascade.run_batch(params, "velocity", np.full(n, v0), terrain_scale=scale)
    (open_,), (hold,) = _uncontrolled(params, np.array([scale]))
    settle = float(t_.settle_time)
    ec = field_error(closed.t, closed["v"][0], v0, settle)
    eo = field_error(open_.t, open_["v"][0], v0, settle)
    out = {"scale": scale, "hold": float(hold), "closed": closed, "open": open_}
    for tag, e in (("closed", ec), ("open", eo)):
        for k in ("band", "peak", "rms"):
            out[f"{tag}_{k}"] = float(e[k])
    return out


def field_path(params, runs: dict | None = None) -> ScenarioResult:
    runs = field_runs(params) if runs is None else runs
    c, o = runs["closed"], runs["open"]
    cols = {k: c[k][0] for k in ("t", "v_ref", "v", "v_true", "u_vel", "y_ref", "y", "branch", "i_ref", "dist", "disturbance")}
    cols["v_open"] = o["v"][0]
    cols["y_open"] = o["y"][0]
    cols["dist_open"] = o["dist"][0]
    meta = {k: runs[k] for k in ("scale", "hold", "closed_band", "closed_peak", "closed_rms",
                                 "open_band", "open_peak", "open_rms")}
    meta["paper_band"] = float(params.sim.terrain.closed_loop_error)  # Sec. 3.3's +/-4 %, drawn
    meta["settle_time"] = float(params.sim.terrain.settle_time)
    return _result("field-path", cols, meta)


_RUNNERS = {"current-step": current_step, "cylinder-steps": cylinder_steps,
            "velocity-step": velocity_step, "field-path": field_path}


def run_scenario(params, name: str) -> ScenarioResult:
    if name not in _RUNNERS:
        raise ValueError(f"unknown scenario {name!r}; expected one of {', '.join(SCENARIOS)}")
    return _RUNNERS[name](params)


# --------------------------------------------------------------------------- output

def csv_text(result: ScenarioResult, *, int_columns: tuple[str, ...] = ()) -> str:
    """The CSV of a scenario: a header row, then one row per sample; fixed float format
    (%.6f), integers for codes (and for ``int_columns``); written by the caller
    (:func:`windrower_verify.outputs.atomic_write_text`)."""
    names = list(result.columns)
    cols = [result.columns[k] for k in names]
    lines = [",".join(names)]
    for row in zip(*cols):
        cells = []
        for name, x in zip(names, row):
            if name in _INT_COLUMNS or name in int_columns:
                cells.append(str(int(round(float(x)))))
            else:
                v = float(x)
                cells.append("%.6f" % (0.0 if v == 0.0 else v))
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"
