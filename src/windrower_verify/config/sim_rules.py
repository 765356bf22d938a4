"""Domain rules of the reference implementation's keys (``plant.toml``, table ``[sim]``).

The loader calls :func:`domain_errors` after its own rules; each yielded pair is
(dotted key, message) for a value outside its domain.
"""

from __future__ import annotations

from typing import Iterator

_POSITIVE = ("sim.fine_step", "sim.current.u_max", "sim.current.dither_frequency",
             "sim.valve.supply_pressure", "sim.cylinder.bore_area", "sim.vehicle.speed_per_mm",
             "sim.vehicle.drive_time_constant", "sim.vehicle.wheelbase",
             "sim.terrain.reference_speed", "sim.terrain.duration",
             "sim.terrain.target_uncontrolled_error", "sim.terrain.closed_loop_error",
             "sim.terrain.error_tolerance", "sim.terrain.transition_length")
_NON_NEGATIVE = ("sim.current.dither_amplitude", "sim.valve.spool_time_constant",
                 "sim.valve.spring_pressure", "sim.cylinder.position_resolution",
                 "sim.vehicle.sensor_time_constant", "sim.vehicle.can_delay",
                 "sim.terrain.settle_time")


def _get(data: dict, dotted: str):
    node = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _multiple(a: float, b: float) -> bool:
    """b is a whole multiple of a (to 1e-9 relative)."""
    n = round(b / a)
    return n >= 1 and abs(n * a - b) <= 1e-9 * max(abs(b), 1.0)


def domain_errors(data: dict) -> Iterator[tuple[str, str]]:
    if "sim" not in data:
        return
    for key in _POSITIVE:
        v = _get(data, key)
        if v is not None and not v > 0:
            yield key, f"expected a value > 0, found {v!r}"
    for key in _NON_NEGATIVE:
        v = _get(data, key)
        if v is not None and not v >= 0:
            yield key, f"expected a value >= 0, found {v!r}"
    h = _get(data, "sim.fine_step")
    if h is not None and h > 0:
        tc = data["current"]["sample_time"]
        if tc > 0 and not _multiple(h, tc):
            yield "sim.fine_step", f"expected a step dividing current.sample_time = {tc!r} s, found {h!r}"
        for key in ("cylinder.sample_time", "velocity.sample_time"):
            t = _get(data, key)
            if tc > 0 and t is not None and t > 0 and not _multiple(tc, t):
                yield key, f"expected a whole multiple of current.sample_time = {tc!r} s for the simulation, found {t!r}"
    cd = _get(data, "sim.vehicle.can_delay")
    tv = _get(data, "velocity.sample_time")
    if cd is not None and tv and cd > 0 and not _multiple(tv, cd):
        yield "sim.vehicle.can_delay", f"expected a whole number of velocity samples ({tv!r} s), found {cd!r}"
    if cd is not None and tv and tv > 0 and cd / tv > 16:
        yield "sim.vehicle.can_delay", f"expected at most 16 velocity samples, found {cd!r} s"
    ps, pspr = _get(data, "sim.valve.supply_pressure"), _get(data, "sim.valve.spring_pressure")
    if ps is not None and pspr is not None and ps > 0 and not pspr < ps:
        yield "sim.valve.spring_pressure", f"expected below sim.valve.supply_pressure = {ps!r} bar, found {pspr!r}"
    terr = _get(data, "sim.terrain") or {}
    lists = ("segment_length", "segment_grade", "segment_resistance", "segment_roughness")
    lens = {k: len(terr[k]) for k in lists if k in terr}
    if len(set(lens.values())) > 1:
        yield "sim.terrain.segment_grade", f"expected the segment lists to have one length, found {lens}"
    for x in terr.get("segment_length", ()):
        if not x > 0:
            yield "sim.terrain.segment_length", f"expected lengths > 0 m, found {x!r}"
            break
    for x in terr.get("segment_grade", ()):
        if not -0.5 < x < 0.5:
            yield "sim.terrain.segment_grade", f"expected grades in (-0.5, 0.5), found {x!r}"
            break
    for key in ("segment_resistance", "segment_roughness"):
        for x in terr.get(key, ()):
            if not 0 <= x < 0.5:
                yield f"sim.terrain.{key}", f"expected values in [0, 0.5), found {x!r}"
                break
    for x in terr.get("roughness_wavelengths", ()):
        if not x > 0:
            yield "sim.terrain.roughness_wavelengths", f"expected wavelengths > 0 m, found {x!r}"
            break
    st, du = _get(data, "sim.terrain.settle_time"), _get(data, "sim.terrain.duration")
    if st is not None and du is not None and not st < du:
        yield "sim.terrain.settle_time", f"expected below sim.terrain.duration = {du!r} s, found {st!r}"
