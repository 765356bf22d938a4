"""Monte-Carlo robustness of the reference implementation.

Many plants are drawn about the configured one and the reference cascade
(:mod:`windrower_verify.sim`) is run on each, all runs of a chunk stepped together
through :func:`windrower_verify.sim.cascade.run_rows` (one compiled loop over a
``(B, N_PARAMS)`` array, one run per thread), never one process per run.

What is drawn (uniform, independent, each within +/- its configured range about the
configured value):

===================  =============================================  ================================
quantity             configuration key(s) set per run               range key
===================  =============================================  ================================
region-1 gain A      cylinder.plant.ka1                             cylinder.plant.ka1_rel_uncertainty
region-1 gain B      cylinder.plant.kb1 (drawn on its own)          cylinder.plant.ka1_rel_uncertainty
spring return        cylinder.plant.ka3                             cylinder.plant.ka3_rel_uncertainty
cracking currents    cylinder.valve.i_ap, i_at, i_bp, i_bt          montecarlo.cracking_current_rel_uncertainty
areas                cylinder.plant.area_ratio                      montecarlo.area_ratio_rel_uncertainty
delay                sim.vehicle.can_delay, sensor_time_constant    velocity.delay_rel_uncertainty
disturbance          terrain scale (calibrated on the nominal run)  montecarlo.terrain_scale_rel_uncertainty
===================  =============================================  ================================

The delay of Gv (Eq. 12) is not one element of the implementation: it is the CAN
delay (whole 20 Hz samples), the speed sensor's filter and the lags of the cylinder
loop.  A drawn shift ``d`` of the delay is realised as whole velocity samples on the
CAN bus (``round((can_delay + d) / Tv)``) and the remainder on the sensor's time
constant (a first-order lag delays a slow signal by its time constant), so the
apparent delay moves by ``d`` continuously; the realised shift is recorded per run.
The cracking currents are shared by the controller's inversion (Eqs. 6-8) and the
valve in the implementation's parameter row, so a run is a valve *with its own
calibration*; a calibration error (controller and valve disagreeing) needs separate
plant-side fields in :mod:`windrower_verify.sim.layout`.

Metrics per run:

* velocity step of Fig. 15 (the first step of ``sim.scenarios.VELOCITY_SCHEDULE``,
  from rest to the field speed, no terrain): ``overshoot`` (fraction of the step),
  ``settling_time`` (s after the step, last exit from the +/-5 % band; ``inf`` if the
  run ends outside it) and ``steady_state_error`` (largest ``|v - v_ref| / v_ref`` over
  the last 2 s before the next step), as :mod:`windrower_verify.validation` does;
* field path (closed loop, terrain at the run's scale): ``field_band``, ``field_peak``,
  ``field_rms`` of :func:`windrower_verify.sim.scenarios.field_error`.

Specs (a run meets one when):

* ``overshoot``: ``overshoot < specs.velocity_overshoot`` (Sec. 3.3, as the VEL-SIM claim);
* ``settling_time``: ``settling_time <= T (1 + specs.settling_tolerance)`` with ``T`` the
  5 % step settling time of the design's own analysis of the velocity loop (Eq. 14 on
  ZOH(Gv) with the delay kept, :func:`windrower_verify.analysis.poles.analyze_poles`):
  the cascade settles as fast as the linear design predicts, within the gate's tolerance.
  The paper prints no velocity settling spec; this is the suite's reading;
* ``steady_state_error``: below the VEL-SIM tolerance, ``max(specs.velocity_steady_state_error, one
  position-resolution step of speed / v_ref)``;
* ``field_band``: ``field_band <= sim.terrain.closed_loop_error + error_tolerance``
  (Sec. 3.3's +/-4 %, as the VEL-FIELD claim).

Reproducibility: the draws are one ``(n_runs, len(DIMS))`` array of
``numpy.random.default_rng(seed).random``, row ``k`` for run ``k``; a chunk starting at
run ``a`` advances the bit generator by ``a * len(DIMS)`` draws and takes its rows, so
the draws do not depend on the chunking, and the first ``m`` runs of a campaign of
``n > m`` runs are the campaign of ``m`` runs.  Runs do not interact, so the
single-process run, any chunking and the Dask run (``scheduler=``) give the same bits on
one machine.  On a cluster of different machines ``exp``/``sqrt`` of another build may
differ in the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..progress import ChunkBar as _Bar, progress_enabled as _progress_enabled
from ..config import ConfigError, Params, config_hash
from ..specs import settling_limit, velocity_steady_state_limit

__all__ = ["CampaignResult", "campaign", "draw_uniforms", "campaign_from_dict", "check_ranges",
           "DIMS", "METRICS", "SPECS", "PERCENTILES", "CHUNK_RUNS",
           "PARAM_COLUMNS", "run_overrides", "spec_limits", "model_settling_time",
           "RUN_KEYS", "REPLAY_SCENARIO", "replay_overrides", "replay_set", "replay_command", "replay_run"]

#: Drawn quantities, in the column order of the uniform draws (never reorder: seeds would change).
DIMS = ("ka1", "kb1", "ka3", "i_ap", "i_at", "i_bp", "i_bt", "area_ratio", "delay", "terrain_scale")
#: Per-run metrics.
METRICS = ("settling_time", "overshoot", "steady_state_error", "field_band", "field_peak", "field_rms",
           "current_oscillation", "cylinder_oscillation", "velocity_oscillation",
           "current_oscillation_hz", "cylinder_oscillation_hz", "velocity_oscillation_hz")
#: Metrics with a spec (a run meets it or not).
SPECS = ("settling_time", "overshoot", "steady_state_error", "field_band",
         "current_oscillation", "cylinder_oscillation", "velocity_oscillation")
#: Sustained oscillation after settling (as the gate's limit-cycle checks): signal -> (the
#: measured and reference columns of the step run, the spec key of its amplitude, unit)
OSCILLATION = {"current": (("i", "i_ref"), "limit_cycle_current_a", "A"),
               "cylinder": (("y", "y_ref"), "limit_cycle_cylinder_mm", "mm"),
               "velocity": (("v", "v_ref"), "limit_cycle_velocity_kmh", "km/h")}
OSC_WINDOW = 10.0        # s before the end of the step window (as windrower_verify.validation.OSC_WINDOW)
DIVERGENCE_FACTOR = 10.0  # a response beyond this multiple of its setpoint diverges (as validation)
PERCENTILES = (5, 50, 95, 99)
#: Runs per chunk: >= 32 so that a chunk runs one member per thread (cascade.PARALLEL_MIN_BATCH).
CHUNK_RUNS = 64
#: Worst runs listed per spec.
N_WORST = 5
#: Per-run arrays go into the JSON only up to this many runs (``to_dict(per_run=None)``).
PER_RUN_JSON_MAX = 4096
SETTLING_BAND = 0.05
SS_WINDOW = 2.0          # s before the end of the step window (as windrower_verify.validation)

_CONFIG_KEYS = {          # drawn quantity -> the configuration key it sets (None: not a key)
    "ka1": "cylinder.plant.ka1", "kb1": "cylinder.plant.kb1", "ka3": "cylinder.plant.ka3",
    "i_ap": "cylinder.valve.i_ap", "i_at": "cylinder.valve.i_at",
    "i_bp": "cylinder.valve.i_bp", "i_bt": "cylinder.valve.i_bt",
    "area_ratio": "cylinder.plant.area_ratio", "delay": "velocity.delay", "terrain_scale": None,
}
_RANGE_KEYS = {
    "ka1": "cylinder.plant.ka1_rel_uncertainty", "kb1": "cylinder.plant.ka1_rel_uncertainty",
    "ka3": "cylinder.plant.ka3_rel_uncertainty",
    "i_ap": "montecarlo.cracking_current_rel_uncertainty", "i_at": "montecarlo.cracking_current_rel_uncertainty",
    "i_bp": "montecarlo.cracking_current_rel_uncertainty", "i_bt": "montecarlo.cracking_current_rel_uncertainty",
    "area_ratio": "montecarlo.area_ratio_rel_uncertainty", "delay": "velocity.delay_rel_uncertainty",
    "terrain_scale": "montecarlo.terrain_scale_rel_uncertainty",
}
#: Per-run parameter columns of the result (config keys where they are keys).
PARAM_COLUMNS = ("cylinder.plant.ka1", "cylinder.plant.kb1", "cylinder.plant.ka3",
                 "cylinder.valve.i_ap", "cylinder.valve.i_at", "cylinder.valve.i_bp", "cylinder.valve.i_bt",
                 "cylinder.plant.area_ratio", "sim.vehicle.can_delay", "sim.vehicle.sensor_time_constant",
                 "delay_shift", "terrain_scale")


# --------------------------------------------------------------------------- draws

def draw_uniforms(seed: int, start: int, count: int) -> np.ndarray:
    """Rows ``start .. start+count-1`` of the campaign's ``(n_runs, len(DIMS))`` uniform draws.

    ``default_rng(seed).random((n, D))`` fills row-major with one 64-bit output per
    double; advancing the generator by ``start * D`` outputs gives the same rows
    without drawing the ones before (``tests/test_montecarlo.py`` checks this).
    """
    rng = np.random.default_rng(seed)
    if start:
        rng.bit_generator.advance(int(start) * len(DIMS))
    return rng.random((int(count), len(DIMS)))


# --------------------------------------------------------------------------- the campaign's fixed inputs

def _number(params: Params, key: str) -> float:
    try:
        return float(params.get_path(key))
    except KeyError:
        raise ConfigError("missing from the configuration (the shipped montecarlo.toml defines it)",
                          file="montecarlo", key=key) from None


def check_ranges(params: Params) -> dict:
    """Nominal values and half-widths; ConfigError when a range lets a run leave its domain."""
    rel = {}
    for dim, key in _RANGE_KEYS.items():
        r = _number(params, key)
        if not 0.0 <= r < 1.0:
            raise ConfigError(f"expected a fraction in [0, 1), found {r!r}", file="montecarlo", key=key)
        rel[dim] = r
    valve = params.cylinder.valve
    r = rel["i_ap"]
    for side in ("a", "b"):
        tmin, t, p, pmax = (float(valve[f"i_{side}t_min"]), float(valve[f"i_{side}t"]),
                            float(valve[f"i_{side}p"]), float(valve[f"i_{side}p_max"]))
        if not (tmin < t * (1 - r) and t * (1 + r) < p * (1 - r) and p * (1 + r) < pmax):
            raise ConfigError(
                f"a run could leave Fig. 7's order i_{side}t_min < i_{side}t < i_{side}p < i_{side}p_max: "
                f"+/-{r:g} of i_{side}t = {t:g} A and i_{side}p = {p:g} A against {tmin:g} A and {pmax:g} A",
                file="montecarlo", key="montecarlo.cracking_current_rel_uncertainty")
    return rel


def campaign_spec(params: Params, terrain_scale: float, *, check: bool = True) -> dict:
    """Everything a chunk needs, as plain data (shipped to Dask workers); ``check=False``
    skips the range check (a replayed run is one plant, not a range about it)."""
    from ..sim import scenarios
    rel = check_ranges(params) if check else {d: _number(params, k) for d, k in _RANGE_KEYS.items()}
    nominal = {d: (_number(params, k) if k else terrain_scale) for d, k in _CONFIG_KEYS.items()}
    tc = float(params.current.sample_time)
    (t0, v_step), (t1, _) = scenarios.VELOCITY_SCHEDULE[0], scenarios.VELOCITY_SCHEDULE[1]
    tr = params.sim.terrain
    return {
        "config": params.to_dict(), "rel": rel, "nominal": nominal,
        "tc": tc, "tv": float(params.velocity.sample_time),
        "can_delay": float(params.sim.vehicle.can_delay),
        "sensor_tau": float(params.sim.vehicle.sensor_time_constant),
        "step": {"t0": float(t0), "t1": float(t1), "v": float(v_step)},
        "field": {"duration": float(tr.duration), "v": float(tr.reference_speed), "settle": float(tr.settle_time)},
    }


def _run_values(spec: dict, u: np.ndarray) -> dict[str, np.ndarray]:
    """Physical per-run values from the uniforms ``u`` (rows: runs, columns: DIMS)."""
    nom, rel = spec["nominal"], spec["rel"]
    out = {}
    for j, d in enumerate(DIMS):
        s = 2.0 * u[:, j] - 1.0            # in [-1, 1); exactly 0 at u = 0.5
        if d == "delay":
            out[d] = nom[d] * rel[d] * s   # a shift of the delay, s
        else:
            out[d] = nom[d] * (1.0 + rel[d] * s)
    return out


def _delay_parts(spec: dict, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CAN delay (whole velocity samples), sensor time constant and realised shift per run."""
    tv, can0, tau0 = spec["tv"], spec["can_delay"], spec["sensor_tau"]
    can = np.empty_like(shift)
    tau = np.empty_like(shift)
    real = np.empty_like(shift)
    for k, d in enumerate(shift):
        d = float(d)
        if d == 0.0:
            can[k], tau[k], real[k] = can0, tau0, 0.0
            continue
        n = int(round((can0 + d) / tv))
        c = min(max(n, 0), 16) * tv
        t_free = tau0 + d - (c - can0)
        t = max(t_free, 0.0)
        # the realised shift is the drawn one exactly unless a bound clips it (then what
        # the implementation gets); so the recorded shift replays the run bit for bit
        exact = 0 <= n <= 16 and t_free >= 0.0
        can[k], tau[k], real[k] = c, t, d if exact else (c - can0) + (t - tau0)
    return can, tau, real


def run_overrides(columns: Mapping[str, np.ndarray], k: int) -> dict:
    """The configuration overrides that reproduce run ``k`` (``Params.with_overrides``);
    the terrain scale is not a key (``run_batch(..., terrain_scale=...)``).  ``columns``:
    :attr:`CampaignResult.params`."""
    return {c: float(columns[c][k]) for c in PARAM_COLUMNS[:-2]}


#: The configuration keys of one run that ``simulate montecarlo-run`` reads besides the
#: plant's: the run's delay shift and terrain scale (PARAM_COLUMNS' last two).
RUN_KEYS = {"delay_shift": "montecarlo.run.delay_shift", "terrain_scale": "montecarlo.run.terrain_scale"}
#: The scenario that replays one run.
REPLAY_SCENARIO = "montecarlo-run"


def replay_overrides(columns: Mapping[str, np.ndarray], k: int) -> dict:
    """``{config key: value}`` that makes ``simulate montecarlo-run`` replay run ``k`` exactly:
    the drawn plant keys, the delay shift (realised from the configured CAN delay and sensor
    lag as the campaign does) and the terrain scale.  The realised CAN delay and sensor time
    constant are not listed: the shift gives them."""
    out = {c: float(columns[c][k]) for c in PARAM_COLUMNS[:-4]}
    out.update({key: float(columns[col][k]) for col, key in RUN_KEYS.items()})
    return out


def replay_set(columns: Mapping[str, np.ndarray], k: int) -> list[str]:
    """:func:`replay_overrides` as ``--set`` arguments (``repr``: every float round-trips)."""
    return [f"{key}={value!r}" for key, value in replay_overrides(columns, k).items()]


def replay_command(columns: Mapping[str, np.ndarray], k: int, prefix: str = "") -> str:
    """The command line that replays run ``k`` (``prefix``: the campaign's own --config/--set)."""
    sets = " ".join(f"--set {a}" for a in replay_set(columns, k))
    return " ".join(x for x in ("windrower-verify simulate", REPLAY_SCENARIO, prefix, sets,
                                "--out run.csv") if x)


def replay_run(params: Params) -> dict:
    """One run of a campaign on ``params``, as ``simulate montecarlo-run`` replays it: the
    configured plant, the delay shifted by ``montecarlo.run.delay_shift`` (whole CAN samples,
    the remainder on the sensor's time constant, as the campaign realises it) and the field
    path at ``montecarlo.run.terrain_scale`` (0: calibrated on this configuration, as the
    campaign's nominal run).  The same row builder and compiled runs as the campaign's chunks,
    so a run replayed from :func:`replay_overrides` gives the campaign's metrics (bit for bit
    but for the field RMS, a mean over samples that numpy sums in another order for one run
    than for a chunk: about 1e-15 relative).

    Returns ``{"metrics": {metric: float}, "params": {column: float}, "signals": ...}``."""
    from ..sim import scenarios
    run = params.montecarlo.run
    scale = float(run.terrain_scale)
    if scale == 0.0:
        scale = float(scenarios.calibrate_terrain(params)["scale"])
    spec = campaign_spec(params, scale, check=False)
    can, tau, shift = _delay_parts(spec, np.array([float(run.delay_shift)]))
    cols = {c: np.array([_number(params, c)]) for c in PARAM_COLUMNS[:-4]}
    cols.update({"sim.vehicle.can_delay": can, "sim.vehicle.sensor_time_constant": tau,
                 "delay_shift": shift, "terrain_scale": np.array([scale])})
    metrics, sig = _simulate_columns(spec, Params(spec["config"]), cols, signals=True)
    return {"metrics": {m: float(metrics[m][0]) for m in METRICS},
            "params": {c: float(cols[c][0]) for c in PARAM_COLUMNS}, "signals": sig}


def campaign_rows(spec: dict, base_row: np.ndarray, cols: Mapping[str, np.ndarray]) -> np.ndarray:
    """Parameter rows of the runs: the nominal row with the drawn fields re-derived.

    The same arithmetic, in the same order, as :func:`windrower_verify.sim.layout.param_row`
    for the fields the draws change (the electrical matrices, whose ``expm`` dominates
    ``param_row``'s cost, do not change); ``tests/test_montecarlo.py`` checks the rows
    equal ``param_row(params.with_overrides(run_overrides(...)))`` bit for bit.
    """
    from ..sim import layout as L
    c = spec["config"]
    valve, plant = c["cylinder"]["valve"], c["cylinder"]["plant"]
    n = len(cols["cylinder.plant.ka1"])
    rows = np.repeat(base_row[None, :], n, axis=0)
    ka1, kb1, ka3 = cols["cylinder.plant.ka1"], cols["cylinder.plant.kb1"], cols["cylinder.plant.ka3"]
    iap, iat, ibp, ibt = (cols[f"cylinder.valve.{k}"] for k in ("i_ap", "i_at", "i_bp", "i_bt"))
    ar = cols["cylinder.plant.area_ratio"]
    ucmax, ucmin = float(valve["uc_max"]), float(valve["uc_min"])
    rows[:, L.I_AP], rows[:, L.I_AT], rows[:, L.I_BP], rows[:, L.I_BT] = iap, iat, ibp, ibt
    rows[:, L.I_AX], rows[:, L.I_BX] = 0.5 * (iap + iat), 0.5 * (ibp + ibt)
    rows[:, L.G_A] = ka1 * ucmax / (float(valve["i_ap_max"]) - iap)
    rows[:, L.G_B] = kb1 * (-ucmin) / (float(valve["i_bp_max"]) - ibp)
    rows[:, L.R3A] = ka3 * (-ucmin)
    rows[:, L.R3B] = ka3 * (-ucmin) * ar
    h = float(base_row[L.H])
    tau = cols["sim.vehicle.sensor_time_constant"]
    rows[:, L.SENSOR_DECAY] = [np.exp(-h / float(t)) if t > 0 else 0.0 for t in tau]   # scalar exp, as param_row
    rows[:, L.CAN_N] = [round(float(x) / spec["tv"]) for x in cols["sim.vehicle.can_delay"]]
    return rows


def batch_step_metrics(t: np.ndarray, v: np.ndarray, step: dict) -> dict[str, np.ndarray]:
    """Overshoot, 5 % settling and steady-state error of ``v[b, :]`` for the step 0 -> step['v'] at t0."""
    t0, t1, val = step["t0"], step["t1"], step["v"]
    w = t >= t0 - 1e-12
    tw, vw = t[w] - t[w][0], v[:, w]
    over = np.maximum(np.max(vw / val, axis=1) - 1.0, 0.0)
    outside = np.abs((vw - val) / val) > SETTLING_BAND
    n = vw.shape[1]
    any_out = outside.any(axis=1)
    last = n - 1 - np.argmax(outside[:, ::-1], axis=1)          # last sample outside the band
    settle = np.where(any_out, tw[np.minimum(last + 1, n - 1)], 0.0)
    settle = np.where(any_out & (last + 1 >= n), np.inf, settle)
    tail = (t >= t1 - SS_WINDOW) & (t < t1)
    ss = np.max(np.abs(v[:, tail] - val), axis=1) / abs(val)
    # a diverged run (not finite, or beyond DIVERGENCE_FACTOR x the setpoint) fails every spec
    # and has no overshoot or settling figure
    bad = ~np.all(np.isfinite(vw), axis=1) | (np.max(np.abs(np.nan_to_num(vw, nan=np.inf)), axis=1)
                                              > DIVERGENCE_FACTOR * abs(val))
    return {"overshoot": np.where(bad, np.inf, over), "settling_time": np.where(bad, np.inf, settle),
            "steady_state_error": np.where(bad, np.inf, ss)}


def oscillation_metrics(t: np.ndarray, run, t_end: float, diverged: np.ndarray) -> dict[str, np.ndarray]:
    """Amplitude and frequency of the sustained oscillation of each run's current, cylinder
    position and speed tracking errors over the last :data:`OSC_WINDOW` s before ``t_end``
    (:func:`windrower_verify.sim.identify.oscillation`); a diverged run has amplitude inf and
    no frequency (NaN)."""
    from ..sim.identify import oscillation
    w = (t >= t_end - OSC_WINDOW - 1e-9) & (t < t_end - 1e-9)
    out = {}
    for name, ((col, ref), _spec, _unit) in OSCILLATION.items():
        amp, freq = oscillation(t[w], np.asarray(run[col])[:, w] - np.asarray(run[ref])[:, w])
        bad = diverged | ~np.isfinite(amp)
        out[f"{name}_oscillation"] = np.where(bad, np.inf, amp)
        out[f"{name}_oscillation_hz"] = np.where(bad, np.nan, freq)
    return out


def _run_chunk(spec: dict, seed: int, start: int, count: int, u: np.ndarray | None = None) -> dict:
    """Runs ``start .. start+count-1``: their parameters and metrics (arrays of length count)."""
    base = Params(spec["config"])
    if u is None:
        u = draw_uniforms(seed, start, count)
    vals = _run_values(spec, u)
    can, tau, shift = _delay_parts(spec, vals["delay"])
    cols = {_CONFIG_KEYS[d]: vals[d] for d in DIMS if d not in ("delay", "terrain_scale")}
    cols.update({"sim.vehicle.can_delay": can, "sim.vehicle.sensor_time_constant": tau,
                 "delay_shift": shift, "terrain_scale": vals["terrain_scale"]})
    cols = {c: np.asarray(cols[c], dtype=float) for c in PARAM_COLUMNS}
    metrics, _ = _simulate_columns(spec, base, cols)
    return {"params": cols, "metrics": metrics}


def _simulate_columns(spec: dict, base: Params, cols: Mapping[str, np.ndarray], *, signals: bool = False):
    """The step and field runs of the parameter columns ``cols`` (one run per element):
    ``(metrics, signals)``; ``signals`` (when asked) the step's and field run's ``t``, ``v``."""
    from ..sim import cascade, layout, scenarios, vehicle
    rows = campaign_rows(spec, layout.param_row(base), cols)
    tc = spec["tc"]
    # velocity step of Fig. 15: undisturbed, from rest
    st = spec["step"]
    n_step = int(round(st["t1"] / tc))
    ref = np.zeros(n_step)
    ref[np.arange(n_step) * tc >= st["t0"] - 1e-12] = st["v"]
    rows[:, layout.TERRAIN_SCALE] = 0.0
    rs = cascade.run_rows(rows, "velocity", ref, columns=("t", "v", "v_ref", "i", "i_ref", "y", "y_ref"))
    metrics = batch_step_metrics(rs.t, rs["v"], st)
    metrics.update(oscillation_metrics(rs.t, rs, st["t1"], np.isinf(metrics["overshoot"])))
    sig = {"step": (np.array(rs.t), np.array(rs["v"]), ref)} if signals else None
    del rs
    # field path, closed loop, each run at its own terrain scale
    fd = spec["field"]
    n_field = int(round(fd["duration"] / tc))
    table, ds = vehicle.terrain_table(base)
    rows[:, layout.TERRAIN_SCALE] = cols["terrain_scale"]
    rf = cascade.run_rows(rows, "velocity", np.full(n_field, fd["v"]), table=table, table_ds=ds,
                          columns=("t", "v"))
    vf = rf["v"]
    fe = scenarios.field_error(rf.t, vf, fd["v"], fd["settle"])
    bad = ~np.all(np.isfinite(vf), axis=1)
    for k in ("band", "peak", "rms"):
        metrics[f"field_{k}"] = np.where(bad, np.inf, np.asarray(fe[k], dtype=float))
    if signals:
        sig["field"] = (np.array(rf.t), np.array(vf), np.full(n_field, fd["v"]))
    return metrics, sig


# --------------------------------------------------------------------------- specs

def model_settling_time(params: Params) -> float:
    """5 % step settling of the velocity loop as the design analyses it (Eq. 14 on ZOH(Gv), delay kept).

    The value :func:`windrower_verify.analysis.poles.analyze_poles` reports as
    ``step.settling_time_5pct`` (same horizon), without its margin search.
    """
    from ..analysis.poles import dominant_pole, envelope_settling, step_metrics
    from ..models import loops
    model = loops.velocity_loop(params, delay="exact")
    T = model.dt
    ts = envelope_settling(dominant_pole(model.poles()), T)
    horizon = max(10 * ts, 50 * T) if np.isfinite(ts) else 200 * T
    return float(step_metrics(model.closed_loop(), min(horizon, 20000 * T)).settling_time_5pct)


def spec_limits(params: Params) -> dict:
    """Each spec: limit, sense (``<`` or ``<=``) and where the limit comes from."""
    sp = params.specs
    tol = float(sp.settling_tolerance)
    t_model = model_settling_time(params)
    v_step = _spec_step_speed()
    ss_tol = velocity_steady_state_limit(params, v_step)
    tr = params.sim.terrain
    return {
        "overshoot": {"limit": float(sp.velocity_overshoot), "sense": "<",
                      "source": "specs.velocity_overshoot (Sec. 3.3: less than 3 % overshoot)"},
        "settling_time": {"limit": settling_limit(t_model, tol), "sense": "<=",
                          "source": (f"5 % step settling of Eq. 14 on ZOH(Gv) with the delay kept ({t_model:g} s, "
                                     f"the design's analysis) x (1 + specs.settling_tolerance = {tol:g}); "
                                     "the paper prints no velocity settling spec")},
        "steady_state_error": {"limit": ss_tol, "sense": "<=",
                               "source": ("VEL-SIM's tolerance: max(specs.velocity_steady_state_error, "
                                          "sim.vehicle.speed_per_mm * sim.cylinder.position_resolution / v_ref)")},
        "field_band": {"limit": float(tr.closed_loop_error) + float(tr.error_tolerance), "sense": "<=",
                       "source": "sim.terrain.closed_loop_error + sim.terrain.error_tolerance (Sec. 3.3: +/-4 %)"},
        **{f"{name}_oscillation": {"limit": float(getattr(sp, key)), "sense": "<=",
                                   "source": f"specs.{key} ({unit}, amplitude of the sustained oscillation of the "
                                             f"{name} tracking error over the last {OSC_WINDOW:g} s of the step, as "
                                             "the gate's limit-cycle check)"}
           for name, (_cols, key, unit) in OSCILLATION.items()},
    }


def _spec_step_speed() -> float:
    from ..sim import scenarios
    return float(scenarios.VELOCITY_SCHEDULE[0][1])


def _meets(x: np.ndarray, limit: float, sense: str) -> np.ndarray:
    return (x < limit) if sense == "<" else (x <= limit)   # NaN / inf: never


# --------------------------------------------------------------------------- result

def _frozen(a) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _num(x: float):
    """JSON number, or null for a non-finite value (a run that never settled)."""
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class CampaignResult:
    """A Monte-Carlo campaign: per-run parameters and metrics, the specs and the nominal run.

    ``params[col][k]`` and ``metrics[name][k]`` belong to run ``k``; ``meets[spec][k]``
    says whether run ``k`` meets that spec.  Summaries (:meth:`percentiles`,
    :meth:`fraction_meeting`, :meth:`worst`) are computed from these arrays.
    """

    seed: int
    n_runs: int
    config_hash: str
    terrain_scale: float          # the calibrated (nominal) terrain scale
    ranges: MappingProxyType      # dim -> {"key", "range_key", "nominal", "low", "high"}
    specs: MappingProxyType       # spec -> {"limit", "sense", "source"}
    params: MappingProxyType      # column -> array (n_runs,)
    metrics: MappingProxyType     # metric -> array (n_runs,)
    nominal: MappingProxyType     # {"params": {...}, "metrics": {...}}: the configured plant itself
    simulated_seconds: float
    conditions: MappingProxyType  # the step and the field run every run is put through
    meets: MappingProxyType = field(init=False)

    def __post_init__(self):
        m = {s: _frozen(_meets(self.metrics[s], self.specs[s]["limit"], self.specs[s]["sense"])) for s in SPECS}
        object.__setattr__(self, "meets", MappingProxyType(m))

    # summaries
    def percentiles(self, metric: str) -> dict:
        """5/50/95/99 % (empirical: a sample value, ``inverted_cdf``, so a never-settled run is inf, not NaN)."""
        x = np.asarray(self.metrics[metric], dtype=float)
        x = np.where(np.isnan(x), np.inf, x)
        q = np.percentile(x, PERCENTILES, method="inverted_cdf")
        out = {f"p{p}": float(v) for p, v in zip(PERCENTILES, q)}
        out.update(min=float(np.min(x)), max=float(np.max(x)),
                   n_finite=int(np.count_nonzero(np.isfinite(x))))
        fin = x[np.isfinite(x)]
        out["mean"] = float(np.mean(fin)) if fin.size else math.nan
        return out

    def fraction_meeting(self) -> dict:
        out = {s: float(np.mean(self.meets[s])) for s in SPECS}
        out["all"] = float(np.mean(np.logical_and.reduce([self.meets[s] for s in SPECS])))
        return out

    def worst(self, metric: str, k: int = N_WORST) -> list[dict]:
        """The ``k`` runs with the largest ``metric`` (ties: lower run index first), with their parameters."""
        x = np.asarray(self.metrics[metric], dtype=float)
        x = np.where(np.isnan(x), np.inf, x)
        order = np.argsort(-x, kind="stable")[:k]
        return [{"run": int(i), "value": _num(x[i]),
                 "meets": bool(self.meets[metric][i]) if metric in self.meets else None,
                 "params": {c: float(self.params[c][i]) for c in PARAM_COLUMNS},
                 "metrics": {m: _num(self.metrics[m][i]) for m in METRICS},
                 "replay": replay_set(self.params, int(i))} for i in order]

    def sensitivity(self) -> dict:
        """Spearman rank correlation of every drawn parameter with every metric (null if undefined)."""
        from scipy.stats import spearmanr
        out = {}
        for m in METRICS:
            y = np.asarray(self.metrics[m], dtype=float)
            y = np.where(np.isnan(y), np.inf, y)          # ranks: a diverged run is the worst
            y_varies = self.n_runs >= 3 and np.unique(y).size > 1
            row = {}
            for c in PARAM_COLUMNS:
                x = np.asarray(self.params[c], dtype=float)
                if not y_varies or np.unique(x).size < 2:
                    row[c] = None
                    continue
                row[c] = _num(spearmanr(x, y).statistic)
            out[m] = row
        return out

    def to_dict(self, per_run: bool | None = None) -> dict:
        """JSON-ready and deterministic (non-finite numbers as null).

        ``per_run``: include the per-run arrays; None: when ``n_runs <= PER_RUN_JSON_MAX``.
        """
        if per_run is None:
            per_run = self.n_runs <= PER_RUN_JSON_MAX
        frac = self.fraction_meeting()
        d = {
            "schema": "windrower-verify/montecarlo/1",
            "seed": self.seed, "runs": self.n_runs, "config_hash": self.config_hash,
            "simulated_seconds": self.simulated_seconds,
            "terrain_scale_calibrated": self.terrain_scale,
            "ranges": {k: dict(v) for k, v in self.ranges.items()},
            "conditions": dict(self.conditions),
            "sensitivity_spearman": self.sensitivity(),
            "specs": {s: {**self.specs[s], "fraction_meeting": frac[s]} for s in SPECS},
            "fraction_meeting": frac,
            "summary": {m: {k: _num(v) if isinstance(v, float) else v for k, v in self.percentiles(m).items()}
                        for m in METRICS},
            "worst": {s: self.worst(s) for s in SPECS},
            "nominal": {"params": dict(self.nominal["params"]),
                        "metrics": {m: _num(v) for m, v in self.nominal["metrics"].items()},
                        "meets": dict(self.nominal["meets"])},
            "per_run": None,
        }
        if per_run:
            d["per_run"] = {"params": {c: [float(x) for x in self.params[c]] for c in PARAM_COLUMNS},
                            "metrics": {m: [_num(x) for x in self.metrics[m]] for m in METRICS},
                            "meets": {s: [bool(x) for x in self.meets[s]] for s in SPECS}}
        return d




# --------------------------------------------------------------------------- campaign

def check_int(name: str, value, lo: int) -> int:
    """``value`` as an int not below ``lo``; a ConfigError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)) or \
            (isinstance(value, float) and not value.is_integer()):
        raise ConfigError(f"expected a whole number, found {value!r}", file="montecarlo", key=name)
    v = int(value)
    if v < lo:
        raise ConfigError(f"expected a whole number >= {lo}, found {value!r}", file="montecarlo", key=name)
    return v


def campaign(params: Params, n_runs: int | None = None, *, seed: int = 0, scheduler=None,
             chunk: int = CHUNK_RUNS, progress: bool | None = None,
             terrain_scale: float | None = None) -> CampaignResult:
    """Monte-Carlo robustness campaign of the reference implementation.

    Parameters
    ----------
    params : Params
        The configuration: the nominal plant and the ranges (see the module docstring).
    n_runs : int or None
        Number of runs (>= 1); None: ``montecarlo.runs``.
    seed : int
        Seed of ``numpy.random.default_rng`` (>= 0).
    scheduler : None, "local", "tcp://host:port", or a ``distributed.Client``
        None runs in this process; otherwise the chunks run on Dask (``"local"``: a
        LocalCluster started and closed here).  The results are the same either way.
    chunk : int
        Runs per chunk (a chunk is one batch of the compiled loop).
    progress : bool or None
        A rich progress bar on stderr; None: only on a terminal, never when CI is set.
    terrain_scale : float or None
        The nominal terrain scale; None: calibrated on the nominal plant
        (:func:`windrower_verify.sim.scenarios.calibrate_terrain`).

    Returns
    -------
    CampaignResult
    """
    from ..sim import scenarios
    n_runs = check_int("runs", params.montecarlo.runs if n_runs is None else n_runs, 1)
    seed = check_int("seed", seed, 0)
    chunk = check_int("chunk", chunk, 1)
    from ..config.domains import check_work_arguments
    check_work_arguments(params.get_path, {"--runs": n_runs})   # bounded work before the calibration
    from ..progress import stage
    if terrain_scale is None:
        stage("Monte-Carlo: calibrating the terrain scale on the configured plant")
        terrain_scale = float(scenarios.calibrate_terrain(params)["scale"])
    spec = campaign_spec(params, float(terrain_scale))
    stage(f"Monte-Carlo: {n_runs} runs" + (f" on Dask ({scheduler})" if scheduler is not None else ""))
    chunks = [(a, min(n_runs, a + chunk)) for a in range(0, n_runs, chunk)]
    bar = _Bar(_progress_enabled(progress, len(chunks)), len(chunks), "montecarlo")
    try:
        if scheduler is None:
            parts = []
            for a, b in chunks:
                parts.append(_run_chunk(spec, seed, a, b - a))
                bar.advance()
        else:
            parts = _run_dask(scheduler, spec, seed, chunks, bar)
    finally:
        bar.close()
    cols = MappingProxyType({c: _frozen(np.concatenate([p["params"][c] for p in parts])) for c in PARAM_COLUMNS})
    mets = MappingProxyType({m: _frozen(np.concatenate([p["metrics"][m] for p in parts])) for m in METRICS})
    # the configured plant itself: u = 0.5 in every column gives every factor exactly 1
    nom = _run_chunk(spec, seed, 0, 1, u=np.full((1, len(DIMS)), 0.5))
    limits = spec_limits(params)
    nominal_metrics = {m: float(nom["metrics"][m][0]) for m in METRICS}
    nominal = MappingProxyType({
        "params": {c: float(nom["params"][c][0]) for c in PARAM_COLUMNS},
        "metrics": nominal_metrics,
        "meets": {s: bool(_meets(np.array([nominal_metrics[s]]), limits[s]["limit"], limits[s]["sense"])[0])
                  for s in SPECS},
    })
    ranges = {}
    for d in DIMS:
        nomv, r = spec["nominal"][d], spec["rel"][d]
        lo, hi = (-nomv * r, nomv * r) if d == "delay" else (nomv * (1 - r), nomv * (1 + r))
        ranges[d] = {"key": _CONFIG_KEYS[d] or "terrain scale (calibrated)", "range_key": _RANGE_KEYS[d],
                     "nominal": nomv, "rel_uncertainty": r, "low": lo, "high": hi,
                     "distribution": "uniform" + (" shift of the delay, s" if d == "delay" else "")}
    sim_s = n_runs * (spec["step"]["t1"] + spec["field"]["duration"])
    st, fd = spec["step"], spec["field"]
    conditions = {"step_from": 0.0, "step_to": st["v"], "step_at": st["t0"], "step_run_end": st["t1"],
                  "step_terrain": "none (Fig. 15, undisturbed)", "field_speed": fd["v"],
                  "field_duration": fd["duration"], "field_settle_time": fd["settle"],
                  "field_band_quantile": float(scenarios.BAND_QUANTILE), "settling_band": SETTLING_BAND,
                  "steady_state_window": SS_WINDOW}
    return CampaignResult(seed, n_runs, config_hash(params), float(terrain_scale), MappingProxyType(ranges),
                          MappingProxyType(limits), cols, mets, nominal, float(sim_s), MappingProxyType(conditions))


def _run_dask(scheduler, spec, seed, chunks, bar) -> list:
    from ..scaleout import run_chunks
    # the configuration is scattered once per worker, not sent with every task
    return run_chunks(scheduler, _run_chunk, [(seed, a, b - a) for a, b in chunks], broadcast=spec,
                      advance=bar.advance)


# --------------------------------------------------------------------------- figures

def campaign_from_dict(d: Mapping) -> CampaignResult:
    """The campaign of a ``to_dict(per_run=True)`` document (the results document's
    ``robustness``), for drawing it without rerunning it."""
    pr = d.get("per_run")
    if not isinstance(pr, Mapping):
        raise ValueError("the campaign document has no per-run arrays (per_run)")
    nominal = d["nominal"]
    return CampaignResult(
        int(d["seed"]), int(d["runs"]), str(d["config_hash"]), float(d["terrain_scale_calibrated"]),
        MappingProxyType({k: dict(v) for k, v in d["ranges"].items()}),
        MappingProxyType({s: {"limit": v["limit"], "sense": v["sense"], "source": v.get("source", "")}
                          for s, v in d["specs"].items()}),
        MappingProxyType({c: _frozen(np.asarray(v, dtype=float)) for c, v in pr["params"].items()}),
        MappingProxyType({m: _frozen(np.asarray([np.inf if x is None else x for x in v], dtype=float))
                          for m, v in pr["metrics"].items()}),
        MappingProxyType({"params": dict(nominal["params"]),
                          "metrics": {m: (np.inf if v is None else v) for m, v in nominal["metrics"].items()},
                          "meets": dict(nominal.get("meets") or {})}),
        float(d["simulated_seconds"]), MappingProxyType(dict(d["conditions"])))
