"""Named scenarios of the reference implementation (Figs. 11-17), CSV and figures.

``SCENARIOS`` names them; :func:`run_scenario` runs one and returns a frozen
:class:`ScenarioResult` whose ``columns`` follow the outside contract (interface.md):
``t`` (s), ``i_ref``, ``i`` (A, signed: solenoid A positive), ``y_ref``, ``y`` (mm),
``branch`` (1-4), ``v_ref``, ``v`` (km/h) where they apply; :data:`COLUMN_UNITS` gives
the unit of every column written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from . import cascade, vehicle

from .names import SCENARIOS  # noqa: E402 - the names, importable without numba (the parser reads them)

COLUMN_UNITS = {
    "t": "s", "i_ref": "A", "i": "A", "i_true": "A", "spool": "A", "y_ref": "mm", "y": "mm",
    "y_meas": "mm", "branch": "1-4", "uc": "controller units (mm-equivalent)", "region": "Fig. 7 region code (1=1A,2=2A,3=3A,-3=3B,-2=2B,-1=1B)",
    "v_ref": "km/h", "v": "km/h", "v_true": "km/h", "u_vel": "cm (Gv input unit)", "dist": "m",
    "disturbance": "fraction of speed", "v_open": "km/h", "y_open": "mm", "dist_open": "m",
}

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

def write_csv(result: ScenarioResult, path, *, int_columns: tuple[str, ...] = (), what: str = "--out") -> None:
    """Header row, then one row per sample; fixed float format (%.6f), integers for codes
    (and for ``int_columns``); written atomically."""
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
    from ..outputs import atomic_write_bytes
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("ascii"), what=what)


def plot_scenario(result: ScenarioResult, path) -> None:
    """The paper-style figure of a scenario (PNG or SVG by suffix), deterministic bytes; the
    field path with Sec. 3.3's +/-4 % band about the setpoint (``meta["paper_band"]``)."""
    from .. import plotstyle as ps

    c = result.columns
    suffix = Path(path).suffix.lower()
    if suffix not in (".svg", ".png"):
        raise ValueError(f"plot file must end in .png or .svg, not {suffix!r}")
    K, G = ps.COLORS["data"], ps.COLORS["data2"]
    with ps.context():
        if result.name == "current-step":
            fig = ps.figure("wide")
            ax = fig.add_subplot(1, 1, 1)
            ax.plot(c["t"], c["i_ref"], "--", color=K, lw=1.1, label="current setpoint")
            ax.plot(c["t"], c["i"], "-", color=K, lw=1.0, label="current measured (filtered, signed: A +, B -)")
            ax.set_xlabel("Time (s)")
            ax.set_ylabel("Current (A)")
            ax.set_title("Simulation of the current control loop (cf. Fig. 11)")
            ps.legend_below(ax, ncol=2, bbox_to_anchor=(0.5, -0.2))
        elif result.name == "cylinder-steps":
            fig = ps.figure("three")
            ax1, ax2, ax3 = (fig.add_subplot(3, 1, k) for k in (1, 2, 3))
            ax1.plot(c["t"], c["y_ref"], "--", color=K, lw=1.1, label="cylinder position setpoint")
            ax1.plot(c["t"], c["y"], "-", color=K, lw=1.0, label="cylinder position")
            ax1.set_ylabel("Position (mm)")
            ax1.set_title("Cylinder position control (cf. Figs. 13-14)")
            ax1.legend(loc="lower left")
            ax2.plot(c["t"], c["i_ref"], "-", color=K, lw=0.9)
            ax2.set_ylabel("Valve current\nsetpoint (A)")
            ax3.step(c["t"], c["branch"], "-", color=K, lw=0.9, where="post")
            ax3.set_yticks([1, 2, 3, 4])
            ax3.set_ylabel("Branch")
            ax3.set_xlabel("Time (s)")
        elif result.name == "velocity-step":
            fig = ps.figure("wide")
            ax = fig.add_subplot(1, 1, 1)
            ax.plot(c["t"], c["v_ref"], "--", color=K, lw=1.1, label="velocity setpoint")
            ax.plot(c["t"], c["v"], "-", color=K, lw=1.0, label="velocity measured (filtered)")
            ax.set_xlabel("Time (s)")
            ax.set_ylabel("Velocity (km/h)")
            ax.set_title("Undisturbed PID velocity control, simulation (cf. Fig. 15)")
            ps.legend_below(ax, ncol=2, bbox_to_anchor=(0.5, -0.2))
        elif result.name == "field-path":
            fig = ps.figure("two")
            ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
            m = result.meta
            t = np.asarray(c["t"])
            v_ref = np.asarray(c["v_ref"])
            band = m.get("paper_band")
            if isinstance(band, (int, float)):
                ax1.fill_between(t, v_ref * (1 - band), v_ref * (1 + band), color=ps.COLORS["band"], lw=0,
                                 zorder=0, label=f"±{band:.0%} of the setpoint (Sec. 3.3)")
            ax1.plot(t, v_ref, "--", color=K, lw=1.1, label="velocity setpoint")
            ax1.plot(t, c["v_open"], "-", color=G, lw=0.9,
                     label=f"cylinder held (error band {m['open_band']:.1%}, calibrated)")
            ax1.plot(t, c["v"], "-", color=K, lw=1.0, label=f"closed loop (error band {m['closed_band']:.1%})")
            ax1.set_ylabel("Velocity (km/h)")
            ax1.set_title("Velocity control on the field path (cf. Figs. 16-17), simulation")
            ax1.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
            ax2.plot(t, c["disturbance"], "-", color=K, lw=0.9)
            ax2.set_ylabel("Terrain load, closed-loop\nrun (fraction of speed)")
            ax2.set_xlabel("Time (s)")
        else:  # pragma: no cover
            raise ValueError(result.name)
        for ax in fig.axes:
            ax.grid(True)
        if result.name == "field-path":
            fig.tight_layout(h_pad=0.8)
        else:
            fig.tight_layout()
        ps.save(fig, path)
