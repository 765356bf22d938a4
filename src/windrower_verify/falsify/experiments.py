"""The experiments a requirement is monitored on, run through the compiled cascade.

Each experiment is one run of :func:`windrower_verify.sim.cascade.run_batch`:

==============  ========  ==========================================================  ============
experiment      mode      reference (100 Hz)                                          monitored
==============  ========  ==========================================================  ============
speed-step      velocity  ``from`` (km/h) from t = 0, ``to`` from ``step_time``;      20 Hz, from
                          no terrain load (Fig. 15 is undisturbed)                    the step
cylinder-step   cylinder  ``from`` (mm) from t = 0, ``to`` from ``step_time``          20 Hz, from
                                                                                      the step
current-step    current   ``from`` (A, signed) from t = 0, ``to`` from ``step_time``   100 Hz, from
                                                                                      the step
field           velocity  ``sim.terrain.reference_speed`` for ``sim.terrain.duration``,  20 Hz, from
                          terrain at the point's scale                                ``settle_time``
==============  ========  ==========================================================  ============

All the points of one call are stepped together as one batch of the compiled cascade
(:func:`windrower_verify.sim.cascade.run_batch`): each run has its own parameter row,
reference, terrain table and sensor noise (:func:`noise`), bit for bit the run it would be
alone.
A monitored trace starts at the first instant of its controller's sample grid at or
after the step (time 0 of the formulas) and takes the samples the controller takes, so
that the sampling phase of the monitor does not depend on the step's timing.
Each run ends two monitor samples after the
last window of its requirements so that ``next`` and bounded operators see whole windows.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Sequence

import numpy as np

from ..config import ConfigError, Params
from ..specs import settling_limit, velocity_steady_state_limit

__all__ = ["windows", "run_points", "noise", "Run", "CSV_COLUMNS", "MODE", "NOISE_STREAMS"]

MODE = {"speed-step": "velocity", "cylinder-step": "cylinder", "current-step": "current", "field": "velocity"}
CSV_COLUMNS = {
    "speed-step": ("t", "v_ref", "v", "v_true", "u_vel", "y_ref", "y", "branch", "i_ref", "i"),
    "cylinder-step": ("t", "y_ref", "y", "y_meas", "branch", "uc", "i_ref", "i", "region"),
    "current-step": ("t", "i_ref", "i", "i_true", "spool"),
    "field": ("t", "v_ref", "v", "v_true", "u_vel", "y_ref", "y", "branch", "i_ref", "dist", "disturbance"),
}
_PAD = 2            # monitor samples after the last window
SS_WINDOW = 2.0     # s, the steady-state window at the end of the speed-step hold (as the Monte-Carlo campaign)
CHG = 1000.0        # magnitude of the branch-change flag signal


def _f(params: Params, key: str) -> float:
    try:
        return float(params.get_path(key))
    except (KeyError, AttributeError, TypeError, ValueError):
        raise ConfigError("missing or not a number (the shipped falsify.toml defines it)", file="falsify.toml",
                          key=key) from None


def _grid(x: float, period: float, up: bool = False) -> float:
    """``x`` on the monitor's sample grid (rtamt needs bounds that are multiples of the period)."""
    k = x / period
    k = np.ceil(k - 1e-9) if up else np.round(k)
    return round(float(k) * period, 9)


def windows(params: Params, experiment: str) -> dict:
    """The fixed windows (s, from the start of the monitored trace, on the monitor's sample
    grid: a start is rounded up, an end to the nearest sample) and the monitor period."""
    tc, tv, tcyl = float(params.current.sample_time), float(params.velocity.sample_time), float(params.cylinder.sample_time)
    if experiment == "speed-step":
        hold = _f(params, "falsify.speed_step.hold")
        if not hold > SS_WINDOW:
            raise ConfigError(f"expected a hold > {SS_WINDOW:g} s (the steady-state window)", file="falsify.toml",
                              key="falsify.speed_step.hold")
        return {"period": tv, "hold": _grid(hold, tv), "ss_from": _grid(hold - SS_WINDOW, tv)}
    if experiment == "cylinder-step":
        hold, settle, skip = (_f(params, f"falsify.cylinder_step.{k}") for k in ("hold", "settle", "skip"))
        if not 0 <= skip < hold or not 0 <= settle < hold:
            raise ConfigError("expected 0 <= settle < hold and 0 <= skip < hold", file="falsify.toml",
                              key="falsify.cylinder_step.settle")
        return {"period": tcyl, "hold": _grid(hold, tcyl), "settle": _grid(settle, tcyl, up=True),
                "skip": _grid(skip, tcyl, up=True)}
    if experiment == "current-step":
        hold = _f(params, "falsify.current_step.hold")
        settle = settling_limit(float(params.specs.current_settling_time), float(params.specs.settling_tolerance))
        if not hold > settle:
            raise ConfigError(f"expected a hold > the settling time {settle:g} s", file="falsify.toml",
                              key="falsify.current_step.hold")
        return {"period": tc, "hold": _grid(hold, tc), "settle": _grid(settle, tc, up=True)}
    if experiment == "field":
        tr = params.sim.terrain
        w = _f(params, "falsify.field_excursion")
        length = float(tr.duration) - float(tr.settle_time)
        if not 0 < w < length:
            raise ConfigError(f"expected 0 < excursion < {length:g} s (the monitored field run)", file="falsify.toml",
                              key="falsify.field_excursion")
        return {"period": tv, "span": _grid(length - w, tv), "excursion": _grid(w, tv, up=True),
                "length": _grid(length, tv)}
    raise ValueError(experiment)


class Run:
    """One point's run: the monitored trace (``trace``, sampled every ``period``) and the
    full 100 Hz columns of the experiment (``columns``)."""

    __slots__ = ("trace", "columns", "period")

    def __init__(self, trace, columns, period):
        self.trace, self.columns, self.period = trace, columns, period


def _reference(params: Params, experiment: str, sc: dict, win: dict) -> tuple[np.ndarray, int, int, int]:
    """(reference, first monitored 100 Hz step, decimation, monitored samples)."""
    tc = float(params.current.sample_time)
    period = win["period"]
    dec = int(round(period / tc))
    if experiment == "field":
        tr = params.sim.terrain
        k0 = int(round(float(tr.settle_time) / tc))
        m = int(round(win["length"] / period)) + 1
        n = k0 + (m - 1) * dec + 1
        return np.full(n, float(tr.reference_speed)), k0, dec, m
    # the first controller instant at or after the step: the monitor samples where the
    # controller samples (k a multiple of the decimation), whatever the step's phase
    k0 = -(-int(round(sc["step_time"] / tc)) // dec) * dec
    k_step = int(round(sc["step_time"] / tc))
    m = int(round(win["hold"] / period)) + 1 + _PAD
    n = k0 + (m - 1) * dec + 1
    ref = np.full(n, float(sc["from"]))
    ref[k_step:] = float(sc["to"])
    return ref, k0, dec, m


def _trace(params: Params, experiment: str, sc: dict, cols: dict, k0: int, dec: int, m: int) -> dict:
    idx = k0 + np.arange(m) * dec
    one = np.ones(m)
    if experiment in ("speed-step", "field"):
        v, vr = cols["v"][idx], cols["v_ref"][idx]
        tr = {"v": v, "v_ref": vr}
        if experiment == "speed-step":
            step = float(sc["to"]) - float(sc["from"])
            to = abs(float(sc["to"]))
            ss = velocity_steady_state_limit(params, to) * to
            tr.update(dir=one * (1.0 if step >= 0 else -1.0),
                      overshoot_allowed=one * float(params.specs.velocity_overshoot) * abs(step),
                      ss_allowed=one * ss)
        else:
            t_ = params.sim.terrain
            tr["field_band"] = one * (float(t_.closed_loop_error) + float(t_.error_tolerance)) * float(t_.reference_speed)
        return tr
    if experiment == "cylinder-step":
        y = cols["y"][idx]
        br = cols["branch"][idx]
        prev_br = cols["branch"][np.maximum(idx - dec, 0)]
        dy = np.zeros(m)
        dy[:-1] = np.diff(y)
        chg = np.where((br != prev_br) & (prev_br != 0) & (br != 0), CHG, -CHG)
        valve = params.cylinder.valve
        return {"y": y, "y_ref": cols["y_ref"][idx], "i_ref": cols["i_ref"][idx], "dy": dy, "chg": chg,
                "track_band": one * float(params.specs.cylinder_tracking_mm),
                "res": one * float(params.sim.cylinder.position_resolution),
                "i_on": one * min(float(valve.i_at), float(valve.i_bt))}
    if experiment == "current-step":
        step = float(sc["to"]) - float(sc["from"])
        return {"i": cols["i"][idx], "i_ref": cols["i_ref"][idx], "cur_band": one * 0.05 * abs(step)}
    raise ValueError(experiment)


#: Streams of the noise generator: ``default_rng([noise_seed, stream])``.
NOISE_STREAMS = {"speed_noise": 1, "position_noise": 2}


def noise(sc: dict, n: int) -> dict:
    """The sensor-noise sequences of a scenario (100 Hz, ``n`` steps): ``{"speed_noise": array,
    "position_noise": array}`` for the amplitudes that are > 0 (km/h, mm: the standard deviation
    times ``default_rng([noise_seed, stream]).standard_normal(n)``)."""
    out = {}
    for name, stream in NOISE_STREAMS.items():
        amp = float(sc.get(name, 0.0))
        if amp != 0.0:
            out[name] = amp * np.random.default_rng([int(sc["noise_seed"]), stream]).standard_normal(n)
    return out


def run_points(base: Params, experiment: str, points: Sequence[dict], *, full: bool = False) -> list[Run]:
    """Run decoded points (:func:`windrower_verify.falsify.space.decode`) of one experiment,
    all in one call of the compiled cascade (each run its own plant, reference, terrain and noise).

    ``full``: keep the 100 Hz columns of :data:`CSV_COLUMNS` (for the CSV and figures).
    """
    from ..sim import cascade
    win = windows(base, experiment)
    mode = MODE[experiment]
    prepared = []
    for pt in points:
        try:
            p = base.with_overrides(pt["overrides"]) if pt["overrides"] else base
        except ConfigError as exc:
            raise ConfigError(f"a point of the search leaves the configuration's domain: {exc.reason}",
                              file="falsify.toml", key=exc.key) from None
        sc = pt["scenario"]
        ref, k0, dec, m = _reference(p, experiment, sc, win)
        prepared.append((p, sc, ref, k0, dec, m))
    runs: list = []
    if not prepared:
        return runs
    # one batch: the references padded to the longest with their last value, the noise with
    # zeros (a run's samples do not depend on the steps after them)
    n = max(len(item[2]) for item in prepared)
    B = len(prepared)
    refs = np.empty((B, n))
    seqs = {name: None for name in NOISE_STREAMS}
    for j, (p, sc, ref, *_rest) in enumerate(prepared):
        refs[j, :len(ref)] = ref
        refs[j, len(ref):] = ref[-1]
        for name, x in noise(sc, len(ref)).items():
            if seqs[name] is None:
                seqs[name] = np.zeros((B, n))
            seqs[name][j, :len(x)] = x
    scale = [float(item[1].get("terrain_scale", 0.0)) for item in prepared]
    r = cascade.run_batch([item[0] for item in prepared], mode, refs, terrain_scale=scale,
                          speed_noise=seqs["speed_noise"], position_noise=seqs["position_noise"])
    keep = CSV_COLUMNS[experiment] if full else None
    for j, (p, sc, ref, k0, dec, m) in enumerate(prepared):
        cols = {name: r[name][j] for name in ("v", "v_ref", "y", "y_ref", "branch", "i_ref", "i")}
        trace = _trace(p, experiment, sc, cols, k0, dec, m)
        columns = None
        if keep:
            nj = len(ref)
            columns = {"t": r.t[:nj].copy(), **{c: np.array(r[c][j][:nj]) for c in keep if c != "t"}}
        runs.append(Run(MappingProxyType(trace), columns, win["period"]))
    return runs
