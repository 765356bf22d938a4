"""The search space of the falsifier, read from the ``[falsify.space]`` tables.

A point of the search is a vector ``u`` in the unit cube ``[0, 1]^D``; :func:`decode`
maps it to physical values, configuration overrides and the scenario inputs of one
experiment run.  Two kinds of quantity:

* a configuration key within its declared uncertainty (``key`` + ``relative_to``):
  ``value = nominal (1 + r (2u - 1))``; the velocity delay is a shift
  ``d = delay r (2u - 1)`` realised as whole CAN samples plus the speed sensor's lag,
  the rule of the Monte-Carlo campaign (``analysis.montecarlo``);
* a scenario input with absolute bounds (``low`` + ``high``), or a factor within
  ``1 -/+`` a declared fraction (``relative_to`` alone): ``low + u (high - low)``.

``u = 0.5`` in every configuration column reproduces the configured plant exactly.
The sensor-noise dimensions (:data:`NOISE_DIMS`) are scenario inputs: the standard deviation
of the noise on the speed and position readings, with ``falsify.noise_seed`` the seed of its
one realisation (:func:`windrower_verify.falsify.experiments.noise`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..config import ConfigError, Params
from .requirements import EXPERIMENTS

__all__ = ["Dim", "SearchSpace", "search_space", "decode", "MAX_CAN_SAMPLES", "NOISE_DIMS"]

MAX_CAN_SAMPLES = 16     # the cascade's CAN buffer holds 17 samples
#: Sensor-noise dimensions (scenario inputs: standard deviations of what the controllers read).
NOISE_DIMS = ("speed_noise", "position_noise")
_SOURCE = "falsify.toml"
_TERRAIN_LISTS = {"roughness_scale": "sim.terrain.segment_roughness",
                  "wavelength_scale": "sim.terrain.roughness_wavelengths",
                  "grade_scale": "sim.terrain.segment_grade"}
_STEP_DIMS = {"speed-step": "v", "cylinder-step": "y", "current-step": "i"}


@dataclass(frozen=True)
class Dim:
    """One searched quantity: its name, bounds, unit and (for a config key) key and nominal."""

    name: str
    low: float
    high: float
    unit: str
    key: str | None = None          # configuration key (None: a scenario input)
    nominal: float | None = None
    rel: float | None = None        # the declared +/- fraction (key dims)
    range_key: str | None = None


@dataclass(frozen=True)
class SearchSpace:
    experiment: str
    dims: tuple[Dim, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dims)

    def to_dict(self) -> dict:
        return {d.name: {"low": d.low, "high": d.high, "unit": d.unit, "key": d.key, "nominal": d.nominal,
                         "rel_uncertainty": d.rel, "range_key": d.range_key} for d in self.dims}


def _get(params: Params, key: str):
    try:
        return params.get_path(key)
    except (KeyError, AttributeError):
        raise ConfigError("missing from the configuration (the shipped falsify.toml defines it)",
                          file=_SOURCE, key=key) from None


def _num(params: Params, key: str) -> float:
    v = _get(params, key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ConfigError(f"expected a finite number, found {v!r}", file=_SOURCE, key=key)
    return float(v)


def search_space(params: Params, experiment: str) -> SearchSpace:
    """The dimensions acting in ``experiment``, sorted by name (the column order of ``u``)."""
    if experiment not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {experiment!r}", file=_SOURCE)
    table = _get(params, "falsify.space")
    dims = []
    for name in sorted(table):
        base = f"falsify.space.{name}"
        entry = table[name]
        if not isinstance(entry, Mapping):
            raise ConfigError("expected a table", file=_SOURCE, key=base)
        exps = str(entry.get("experiments", "")).split()
        for e in exps:
            if e not in EXPERIMENTS:
                raise ConfigError(f"unknown experiment {e!r}; expected some of {', '.join(EXPERIMENTS)}",
                                  file=_SOURCE, key=f"{base}.experiments")
        if experiment not in exps:
            continue
        unit = str(entry.get("unit", ""))
        if "key" in entry:
            key, rk = str(entry["key"]), str(entry.get("relative_to", ""))
            if not rk:
                raise ConfigError("a key dimension needs relative_to (the key of its +/- fraction)",
                                  file=_SOURCE, key=f"{base}.relative_to")
            nominal, rel = _num(params, key), _num(params, rk)
            if not 0.0 <= rel < 1.0:
                raise ConfigError(f"expected a fraction in [0, 1), found {rel!r}", file=_SOURCE, key=rk)
            if name == "delay":
                lo, hi = -nominal * rel, nominal * rel
            else:
                lo, hi = sorted((nominal * (1 - rel), nominal * (1 + rel)))
            dims.append(Dim(name, lo, hi, unit, key, nominal, rel, rk))
        elif "relative_to" in entry:
            rk = str(entry["relative_to"])
            rel = _num(params, rk)
            if not 0.0 <= rel < 1.0:
                raise ConfigError(f"expected a fraction in [0, 1), found {rel!r}", file=_SOURCE, key=rk)
            dims.append(Dim(name, 1.0 - rel, 1.0 + rel, unit, None, 1.0, rel, rk))
        else:
            lo, hi = _num(params, f"{base}.low"), _num(params, f"{base}.high")
            if not lo <= hi:
                raise ConfigError(f"expected low <= high, found {lo!r} > {hi!r}", file=_SOURCE, key=f"{base}.high")
            dims.append(Dim(name, lo, hi, unit))
    names = {d.name for d in dims}
    if experiment in _STEP_DIMS:
        p = _STEP_DIMS[experiment]
        for n in (f"{p}_from", f"{p}_size", f"{p}_direction", f"{p}_step_time"):
            if n not in names:
                raise ConfigError(f"the {experiment} experiment needs a dimension {n}", file=_SOURCE,
                                  key=f"falsify.space.{n}")
        size = next(d for d in dims if d.name == f"{p}_size")
        if not size.low > 0:
            raise ConfigError(f"expected a step size > 0, found {size.low!r}", file=_SOURCE,
                              key=f"falsify.space.{p}_size.low")
    if experiment == "field" and "terrain_scale" not in names:
        raise ConfigError("the field experiment needs a dimension terrain_scale", file=_SOURCE,
                          key="falsify.space.terrain_scale")
    _check_cracking(params, dims)
    return SearchSpace(experiment, tuple(dims))


def _check_cracking(params: Params, dims) -> None:
    """Every point keeps Fig. 7's order i_t_min < i_t < i_p < i_p_max on both sides."""
    by_key = {d.key: d for d in dims if d.key}
    valve = params.cylinder.valve
    for side in ("a", "b"):
        t_key, p_key = f"cylinder.valve.i_{side}t", f"cylinder.valve.i_{side}p"
        t_lo, t_hi = (by_key[t_key].low, by_key[t_key].high) if t_key in by_key else (float(valve[f"i_{side}t"]),) * 2
        p_lo, p_hi = (by_key[p_key].low, by_key[p_key].high) if p_key in by_key else (float(valve[f"i_{side}p"]),) * 2
        tmin, pmax = float(valve[f"i_{side}t_min"]), float(valve[f"i_{side}p_max"])
        if not (tmin < t_lo and t_hi < p_lo and p_hi < pmax):
            d = by_key.get(t_key) or by_key.get(p_key)
            raise ConfigError(f"a point could leave Fig. 7's order i_{side}t_min < i_{side}t < i_{side}p < i_{side}p_max "
                              f"({tmin:g} < [{t_lo:g}, {t_hi:g}] < [{p_lo:g}, {p_hi:g}] < {pmax:g} A)",
                              file=_SOURCE, key=d.range_key if d else t_key)


def _step(values: dict, p: str) -> tuple[float, float]:
    """(from, to) of a step: from +/- size by direction, reflected to stay in from's bounds."""
    return values[f"{p}_from"], values[f"{p}_size"] * (1.0 if values[f"{p}_direction"] >= 0.5 else -1.0)


def decode(params: Params, space: SearchSpace, u: np.ndarray, terrain_scale: float | None = None) -> dict:
    """One point: ``{"values", "overrides", "scenario"}`` (JSON-ready floats).

    ``terrain_scale``: the calibrated nominal scale (field experiment only).
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    if u.shape != (len(space.dims),):
        raise ValueError(f"expected {len(space.dims)} coordinates, found shape {u.shape}")
    values, overrides = {}, {}
    for d, x in zip(space.dims, u):
        x = float(x)
        if d.key is not None:
            s = 2.0 * x - 1.0
            values[d.name] = d.nominal * d.rel * s if d.name == "delay" else d.nominal * (1.0 + d.rel * s)
        else:
            values[d.name] = d.low + x * (d.high - d.low)
    tc = float(params.current.sample_time)
    for d in space.dims:
        v = values[d.name]
        if d.key is None or d.name == "delay":
            continue
        overrides[d.key] = v
    if "delay" in values:
        overrides.update(_delay_overrides(params, values["delay"]))
    if space.experiment == "current-step":
        overrides["sim.current.dither_amplitude"] = _num(params, "falsify.current_step.dither_amplitude")
    scenario: dict = {"experiment": space.experiment}
    if space.experiment in _STEP_DIMS:
        p = _STEP_DIMS[space.experiment]
        lo, hi = next((d.low, d.high) for d in space.dims if d.name == f"{p}_from")
        a, delta = _step(values, p)
        b = a + delta
        if not lo <= b <= hi:
            b = a - delta
        b = min(max(b, lo), hi)
        scenario.update({"from": a, "to": b,
                         "step_time": round(round(values[f"{p}_step_time"] / tc) * tc, 9)})
    if space.experiment == "field":
        if terrain_scale is None:
            raise ValueError("the field experiment needs the calibrated terrain scale")
        scenario["terrain_scale"] = float(terrain_scale) * values["terrain_scale"]
        terr = params.sim.terrain
        for name, key in _TERRAIN_LISTS.items():
            if name in values:
                leaf = key.rsplit(".", 1)[1]
                overrides[key] = [float(x) * values[name] for x in terr[leaf]]
    noise = [n for n in NOISE_DIMS if n in values]
    for n in noise:
        scenario[n] = float(values[n])
    if noise:
        scenario["noise_seed"] = int(_num(params, "falsify.noise_seed"))
    return {"values": {k: float(v) for k, v in values.items()}, "overrides": overrides, "scenario": scenario}


def _delay_overrides(params: Params, shift: float) -> dict:
    """The CAN delay (whole velocity samples) and sensor lag that shift the loop's delay by ``shift``."""
    tv = float(params.velocity.sample_time)
    can0, tau0 = float(params.sim.vehicle.can_delay), float(params.sim.vehicle.sensor_time_constant)
    if shift == 0.0:
        return {"sim.vehicle.can_delay": can0, "sim.vehicle.sensor_time_constant": tau0}
    can = min(max(int(round((can0 + shift) / tv)), 0), MAX_CAN_SAMPLES) * tv
    tau = max(tau0 + shift - (can - can0), 0.0)
    return {"sim.vehicle.can_delay": float(can), "sim.vehicle.sensor_time_constant": float(tau)}
