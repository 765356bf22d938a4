"""The one declaration of every configuration key's domain, the rules between keys, and the size limits.

Every key of the shipped configuration (``paper.toml``, ``plant.toml``,
``montecarlo.toml``) has a :class:`Domain` here: its type (real, integer, boolean,
string choice, list of reals), its unit and its closed or open bounds.  Relations
between keys are :class:`Rule` objects.  The loader checks a value against its domain
before anything else runs, and the rules on the merged configuration; a value outside
gives a :class:`~windrower_verify.config.errors.ConfigError` (exit code 2) naming the
file, the line and the key.

The bounds are physical (a sample time of a digital controller, a time constant of a
hydraulic part) and wide: they exist so that a meaningless value (``1e300``, ``1e-300``)
is refused before work instead of producing a NaN, an overflow, a hang or a memory
blow-up.  They are not design limits: a value inside a domain may still be an unstable
design, which the analyses then report.

The size limits (:data:`MAX_GRID_POINTS`, :data:`MAX_DELAY_SAMPLES`,
:data:`MAX_SIM_STEPS`, ...) bound the work one command may ask for; :func:`check_size`
raises the error that says the limit.

``python -m windrower_verify.config.domains --markdown`` prints the domains as one Markdown
table (:func:`domain_table_markdown`); the documentation's configuration reference
(docs/reference/config.rst, :mod:`windrower_verify.reference`) is generated from the same
declaration when the docs are built.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Mapping

from .errors import ConfigError



def _is_bool(v: Any) -> bool:
    """A Python or numpy boolean (numpy's recognised without importing numpy: the command
    line parses and checks its configuration before any heavy import)."""
    t = type(v)
    return isinstance(v, bool) or (t.__name__ == "bool_" and t.__module__ == "numpy")


def __getattr__(name: str):
    if name == "np_bool":  # numpy's boolean, for modules that import numpy anyway
        from numpy import bool_
        return bool_
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

# --------------------------------------------------------------------------- limits

#: Most points of one stability map (``sweep --grid``, all axes together; the benchmark's
#: map has 2000 x 2000).
MAX_GRID_POINTS = 10_000_000
#: Most samples of transport delay in a discrete loop model: ``velocity.delay *
#: (1 + velocity.delay_rel_uncertainty) / velocity.sample_time`` (the loop's order grows
#: by one per sample; 100 samples is 5 s at the design's 20 Hz).
MAX_DELAY_SAMPLES = 100
# The work model of the reference implementation (issue 26: a configuration at the old
# 4,000,000-step limit took 562 s and 1.1 GB, a fine step at that limit ran past 240 s; measured
# here, a current sample time of 1e-4 s took 1.6 GB).  A run costs one unit per fine step (``sim.fine_step``)
# and holds 17 logged columns of 8 bytes per current-loop sample (``current.sample_time``);
# the analyses' own runs have fixed lengths in seconds (at most 300 s) or in current-loop
# samples (at most 20,000 per run, 84,000 in one bisection).  The bounds below make every
# valid configuration's work a fixed multiple of the shipped design's:
#   fine steps of a run of T seconds  <= T / FINE_STEP_MIN             (50 x the shipped 0.5 ms)
#   fine steps per current sample     <= MAX_FINE_PER_SAMPLE           (5 x the shipped 20)
#   logged samples of a run of T s    <= T / CURRENT_SAMPLE_MIN        (10 x the shipped 10 ms)
#   a configured run (field, falsify) <= MAX_SIM_STEPS fine steps      (4.2 x the shipped 240,000)
#   a campaign (Monte-Carlo, one falsification search) <= MAX_CAMPAIGN_STEPS fine steps
# Measured (user CPU of a whole ``gate --no-cache`` process, peak resident memory; 2 cores
# shared): one run steps 6.5 million fine steps per CPU-second, a Monte-Carlo batch about 13
# million.  The shipped design 28 CPU-s and 428 MB (numba's cache cold); cylinder.sample_time
# = 10: 27 CPU-s, 322 MB; velocity.sample_time = 10: 26 CPU-s, 336 MB; current.sample_time = 1:
# 32 CPU-s, 327 MB; current.sample_time = CURRENT_SAMPLE_MIN with sim.fine_step = 5e-5 and a
# field run of MAX_SIM_STEPS: 24 CPU-s, 449 MB (with 2e-5, before the shipped falsification
# runs of up to 31 s bounded the step to >= 3.1e-5: 23 CPU-s, 448 MB); sim.fine_step = 1e-4
# with a field run of MAX_SIM_STEPS: 15 CPU-s, 336 MB; ``analyze`` (the 256-run campaign included) with a field run
# of MAX_SIM_STEPS at the shipped step: 56 CPU-s, 473 MB (before these bounds: current.sample_time
# = 1e-4 took 1.6 GB, a field run of 4,000,000 steps 562 s and 1.1 GB).
# ``worst_case_work()`` states the bounds; benchmarks/bench_extremes.py times the worst cases.

#: Smallest ``sim.fine_step``, s (the shipped step is 0.5 ms): the key's domain, and what the
#: rules leave of it, CURRENT_SAMPLE_MIN / MAX_FINE_PER_SAMPLE.
FINE_STEP_MIN = 1e-5
#: Smallest ``current.sample_time`` the simulation takes, s (a rule on configurations with a
#: ``sim`` table; the linear analyses take the key's domain; the shipped loop runs at 100 Hz).
CURRENT_SAMPLE_MIN = 1e-3
#: Most fine steps per current-loop sample, ``current.sample_time / sim.fine_step`` (shipped: 20).
MAX_FINE_PER_SAMPLE = 100
#: Most fine integration steps of one configured simulation run (``sim.terrain.duration /
#: sim.fine_step``, a falsification run's step time and hold; the shipped field run is 240,000).
MAX_SIM_STEPS = 1_000_000
#: Most fine integration steps of one campaign: a Monte-Carlo campaign (``montecarlo.runs`` or
#: ``--runs`` times a step test of MC_STEP_TEST_S and a field run) or the search of one
#: requirement (``falsify.budget`` or ``--budget`` times the longest run of the search).
#: The shipped campaign is 256 x 302,000 = 77 million; the limit is about 150 CPU-s.
MAX_CAMPAIGN_STEPS = 2_000_000_000
#: s, the length of a Monte-Carlo run's velocity step test (sim.scenarios.VELOCITY_SCHEDULE[1][0]).
MC_STEP_TEST_S = 31.0
#: Logged columns of the reference implementation (sim.cascade.N_COLUMNS) and bytes each.
LOG_BYTES_PER_SAMPLE = 17 * 8
#: s, the longest run of the validation (its fixed-length runs, validation.CYL-BOUND's cap).
LONGEST_FIXED_RUN_S = 300.0
#: Most elements of a configuration list (terrain segments, filter coefficients).
MAX_LIST_LENGTH = 1000
#: Longest field path, ``sum(sim.terrain.segment_length)`` in m (the simulation tabulates
#: the terrain every 5 cm over the path out and back; the shipped path is 180 m).
MAX_PATH_LENGTH = 20_000
#: Largest configuration or policy file read, in bytes.
MAX_CONFIG_BYTES = 1 << 20
#: Largest baseline results document read, in bytes.
MAX_BASELINE_BYTES = 64 << 20
#: Longest ``--set KEY=VALUE`` argument, in characters.
MAX_OVERRIDE_CHARS = 4096

LIMITS = {"MAX_GRID_POINTS": MAX_GRID_POINTS, "MAX_DELAY_SAMPLES": MAX_DELAY_SAMPLES,
          "MAX_SIM_STEPS": MAX_SIM_STEPS, "MAX_CAMPAIGN_STEPS": MAX_CAMPAIGN_STEPS,
          "MAX_LIST_LENGTH": MAX_LIST_LENGTH, "MAX_PATH_LENGTH": MAX_PATH_LENGTH,
          "MAX_CONFIG_BYTES": MAX_CONFIG_BYTES, "MAX_BASELINE_BYTES": MAX_BASELINE_BYTES,
          "MAX_OVERRIDE_CHARS": MAX_OVERRIDE_CHARS}


def check_size(what: str, n: float, limit: int, *, file: str | None = None, key: str | None = None,
               line: int | None = None, hint: str = "") -> None:
    """Raise :class:`ConfigError` when a derived size ``n`` exceeds ``limit``.

    Parameters
    ----------
    what : str
        What is counted, e.g. ``"grid points"``, ``"delay samples"``, ``"simulation steps"``.
    n : float
        The size the input asks for (a float is accepted so that a product of large
        axes can be checked before it is materialised).
    limit : int
        One of the module's ``MAX_*`` constants.
    file, key, line
        Where the size comes from (e.g. ``file="--grid"``, ``key="current.kpi"``).
    hint : str
        How to stay inside, appended to the message.

    Examples
    --------
    >>> check_size("grid points", 5e8, MAX_GRID_POINTS, file="--grid", key="current.kpi")
    Traceback (most recent call last):
    ...
    windrower_verify.config.errors.ConfigError: --grid: key 'current.kpi': expected at most 10,000,000 grid points, found 500,000,000 (the limit is MAX_GRID_POINTS)
    """
    if not isinstance(n, (int, float)) or isinstance(n, bool) or not math.isfinite(n) or n > limit:
        name = next((k for k, v in LIMITS.items() if v == limit), None)
        found = f"{int(n):,}" if isinstance(n, (int, float)) and math.isfinite(n) and abs(n) < 1e18 else f"{n!r}"
        raise ConfigError(f"expected at most {limit:,} {what}, found {found}"
                          + (f" (the limit is {name})" if name else "") + (f"; {hint}" if hint else ""),
                          file=file, key=key, line=line)


# --------------------------------------------------------------------------- domains

REAL, INTEGER, BOOLEAN, CHOICE, REAL_LIST = "real", "integer", "boolean", "choice", "list of reals"
STRING, WORDS, KEY = "string", "words", "config key"


@dataclass(frozen=True)
class Domain:
    """The domain of one key.

    ``lo`` / ``hi`` bound a real or integer (or every element of a list); ``lo_open`` /
    ``hi_open`` make the bound strict.  ``note`` is added to an error message (e.g. the
    equation the bound comes from).
    """

    kind: str
    unit: str = "-"
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    min_len: int = 1
    max_len: int = MAX_LIST_LENGTH
    note: str = ""
    noun: str = ""               # what the value is, in messages (default from the bounds)
    suffix: str = ""             # KEY: the named key must end so (e.g. "_rel_uncertainty")

    def interval(self) -> str:
        """The bounds as text, e.g. ``"(0, 1000]"``; ``""`` for kinds without bounds."""
        if self.kind in (BOOLEAN, CHOICE, STRING, WORDS, KEY):
            return ""
        lo = "-inf" if self.lo is None else _g(self.lo)
        hi = "inf" if self.hi is None else _g(self.hi)
        return f"{'(' if self.lo_open or self.lo is None else '['}{lo}, {hi}{')' if self.hi_open or self.hi is None else ']'}"

    def describe(self) -> str:
        """The domain in words for the README (type and bounds)."""
        if self.kind == BOOLEAN:
            return "boolean"
        if self.kind == CHOICE:
            return "one of " + ", ".join(f'`"{c}"`' for c in self.choices)
        if self.kind == STRING:
            return f"text of at most {self.max_len} characters"
        if self.kind == WORDS:
            return "space-separated, some of " + ", ".join(f"`{c}`" for c in self.choices)
        if self.kind == KEY:
            return "a configuration key" + (f" ending in `{self.suffix}`" if self.suffix else "")
        if self.kind == REAL_LIST:
            return f"{self.min_len} to {self.max_len} elements, each in {self.interval()}"
        return self.interval()

    def contains(self, x: float) -> bool:
        lo_ok = self.lo is None or (x > self.lo if self.lo_open else x >= self.lo)
        hi_ok = self.hi is None or (x < self.hi if self.hi_open else x <= self.hi)
        return lo_ok and hi_ok


def _g(x: float) -> str:
    if isinstance(x, int) or float(x).is_integer() and abs(x) < 1e6:
        return str(int(x))
    return f"{x:g}"


def real(unit: str, lo: float | None, hi: float | None, *, lo_open: bool = False, hi_open: bool = False,
         note: str = "", noun: str = "") -> Domain:
    return Domain(REAL, unit, lo, hi, lo_open, hi_open, note=note, noun=noun)


def sample_time(hi: float) -> Domain:
    return real("s", 1e-4, hi, noun="a sample time > 0 s")


def integer(unit: str, lo: int, hi: int, note: str = "") -> Domain:
    return Domain(INTEGER, unit, lo, hi, note=note)


def boolean(note: str = "") -> Domain:
    return Domain(BOOLEAN, note=note)


def choice(*options: str, note: str = "") -> Domain:
    return Domain(CHOICE, choices=tuple(options), note=note)


def text(max_len: int = 80) -> Domain:
    return Domain(STRING, max_len=max_len)


def words(*options: str) -> Domain:
    return Domain(WORDS, choices=tuple(options))


def key_name(suffix: str = "") -> Domain:
    return Domain(KEY, suffix=suffix)


def reals(unit: str, lo: float | None, hi: float | None, *, lo_open: bool = False, hi_open: bool = False,
          min_len: int = 1, max_len: int = MAX_LIST_LENGTH, note: str = "") -> Domain:
    return Domain(REAL_LIST, unit, lo, hi, lo_open, hi_open, min_len=min_len, max_len=max_len, note=note)


_FRACTION = real("-", 0.0, 1.0, hi_open=True)
_EQ4 = "Eq. 4: Ccp(z) = Kcp (z + bcp)/(z + acp) with -1 <= acp < bcp <= 1, i.e. -1 <= zero < pole <= 1"

_EXPERIMENTS = ("speed-step", "cylinder-step", "current-step", "field")
_FALSIFY_KEYED = ("ka1", "kb1", "ka3", "area_ratio", "i_ap", "i_at", "i_bp", "i_bt", "delay", "current_plant_gain",
                  "solenoid_pole")
_FALSIFY_DIMS = ("v_from", "v_size", "v_direction", "v_step_time", "y_from", "y_size", "y_direction",
                 "y_step_time", "i_from", "i_size", "i_direction", "i_step_time", "roughness_scale",
                 "wavelength_scale", "grade_scale", "terrain_scale", "speed_noise",
                 "position_noise") + _FALSIFY_KEYED

_DECLARED: dict[str, Domain] = {
    # current loop (paper.toml)
    "current.kpi": real("controller units / A", -1e4, 1e4),
    "current.zero": real("-", -1.0, 1.0, hi_open=True, note="a PI zero inside the unit circle"),
    "current.sample_time": sample_time(1.0),
    "current.plant_gain": real("A / controller unit", 0.0, 1e3, lo_open=True),
    "current.solenoid_pole": real("rad/s", 1e-3, 1e6),
    "current.filter_num": reals("-", -1e12, 1e12, max_len=8),
    "current.filter_den": reals("-", -1e12, 1e12, max_len=8),
    "current.plant_gain_rel_uncertainty": _FRACTION,
    "current.solenoid_pole_rel_uncertainty": _FRACTION,
    # cylinder loop
    "cylinder.sample_time": sample_time(10.0),
    "cylinder.delta1": real("mm", 0.0, 1000.0, lo_open=True),
    "cylinder.delta2": real("uc units", 0.0, 1e6, lo_open=True),
    "cylinder.delta3": real("uc units", 0.0, 1e6, lo_open=True),
    **{f"cylinder.branch{n}.{leaf}": d
       for n in range(1, 5)
       for leaf, d in (("kcp", real("uc units / mm", -1e5, 1e5)),
                       ("zero", real("-", -1.0, 1.0, note=_EQ4)),
                       ("pole", real("-", -1.0, 1.0, note=_EQ4)))},
    "cylinder.plant.ka1": real("1/s", 1e-6, 100.0),
    "cylinder.plant.kb1": real("1/s", 1e-6, 100.0),
    "cylinder.plant.area_ratio": real("-", 1.0, 10.0, note="piston area / annulus area of a single-rod cylinder"),
    "cylinder.plant.ka3": real("1/(mm s)", 1e-9, 1.0),
    "cylinder.plant.stroke": real("mm", 0.1, 1000.0),
    "cylinder.plant.ka1_rel_uncertainty": _FRACTION,
    "cylinder.plant.ka3_rel_uncertainty": _FRACTION,
    **{f"cylinder.valve.i_{s}{k}": real("A", 0.0, 10.0) for s in "ab" for k in ("p", "t", "p_max", "t_min")},
    "cylinder.valve.uc_max": real("uc units", 0.0, 1e6, lo_open=True),
    "cylinder.valve.uc_min": real("uc units", -1e6, 0.0, hi_open=True),
    # velocity loop
    "velocity.kp": real("cylinder-reference units / (km/h)", -1e3, 1e3),
    "velocity.tau_i": real("s", 1e-3, 1e4),
    "velocity.tau_d": real("s", 0.0, 1e3),
    "velocity.sample_time": sample_time(10.0),
    "velocity.plant_gain": real("km/h / input unit", 1e-6, 1e3),
    "velocity.input_unit_mm": real("mm", 1e-3, 1e3),
    "velocity.time_constant": real("s", 1e-3, 1e4),
    "velocity.delay": real("s", 0.0, 60.0),
    "velocity.u_min": real("input units", -1e4, 1e4),
    "velocity.u_max": real("input units", -1e4, 1e4),
    "velocity.ui_min": real("input units", -1e4, 1e4),
    "velocity.ui_max": real("input units", -1e4, 1e4),
    "velocity.delay_rel_uncertainty": _FRACTION,
    "velocity.plant_gain_rel_uncertainty": _FRACTION,
    "velocity.time_constant_rel_uncertainty": _FRACTION,
    # the gate's thresholds
    "specs.current_settling_time": real("s", 1e-4, 10.0),
    "specs.current_damping": real("-", 0.0, 1.0),
    "specs.cylinder_settling_time": real("s", 1e-3, 1e3),
    "specs.cylinder_damping": real("-", 0.0, 1.0),
    "specs.velocity_overshoot": real("-", 0.0, 1.0, note="a fraction (0.03 is 3 %)"),
    "specs.min_gain_margin_db": real("dB", 0.0, 60.0),
    "specs.min_phase_margin_deg": real("deg", 0.0, 90.0),
    "specs.damping_tolerance": real("-", 0.0, 0.5),
    "specs.settling_tolerance": real("-", 0.0, 1.0, note="a fraction of the settling-time spec"),
    "specs.cylinder_tracking_mm": real("mm", 0.0, 100.0, lo_open=True),
    "specs.velocity_steady_state_error": real("-", 0.0, 1.0, note="a fraction of the setpoint"),
    "specs.model": choice("paper", "hardware"),
    "specs.limit_cycle_current_a": real("A", 0.0, 10.0, lo_open=True, note="amplitude of i - i_ref after settling"),
    "specs.limit_cycle_cylinder_mm": real("mm", 0.0, 100.0, lo_open=True, note="amplitude of y - y_ref after settling"),
    "specs.limit_cycle_velocity_kmh": real("km/h", 0.0, 50.0, lo_open=True,
                                           note="amplitude of v - v_ref after settling"),
    # the reference implementation (plant.toml)
    "sim.fine_step": real("s", FINE_STEP_MIN, 1e-2),
    "sim.switching": boolean(),
    "sim.current.u_max": real("controller units", 1e-3, 1e4),
    "sim.current.measurement_filter": boolean(),
    "sim.current.dither_amplitude": real("A", 0.0, 10.0),
    "sim.current.dither_frequency": real("Hz", 1e-3, 1e6),
    "sim.valve.spool_time_constant": real("s", 0.0, 10.0),
    "sim.valve.supply_pressure": real("bar", 1.0, 1000.0),
    "sim.valve.spring_pressure": real("bar", 0.0, 1000.0),
    "sim.cylinder.bore_area": real("mm^2", 1.0, 1e6),
    "sim.cylinder.position_resolution": real("mm", 0.0, 10.0),
    "sim.vehicle.speed_per_mm": real("km/h / mm", 1e-3, 100.0),
    "sim.vehicle.drive_time_constant": real("s", 1e-3, 1e3),
    "sim.vehicle.sensor_time_constant": real("s", 0.0, 100.0),
    "sim.vehicle.can_delay": real("s", 0.0, 10.0),
    "sim.vehicle.wheelbase": real("m", 0.1, 100.0),
    "sim.terrain.segment_length": reals("m", 0.0, MAX_PATH_LENGTH, lo_open=True),
    "sim.terrain.segment_grade": reals("-", -0.5, 0.5, lo_open=True, hi_open=True),
    "sim.terrain.segment_resistance": reals("-", 0.0, 0.5, hi_open=True),
    "sim.terrain.segment_roughness": reals("-", 0.0, 0.5, hi_open=True),
    "sim.terrain.roughness_wavelengths": reals("m", 0.0, 1e4, lo_open=True, max_len=16),
    "sim.terrain.transition_length": real("m", 0.0, 100.0, lo_open=True,
                                          note="grade changes are rounded over at most 100 m"),
    "sim.terrain.target_uncontrolled_error": real("-", 0.0, 1.0, lo_open=True),
    "sim.terrain.reference_speed": real("km/h", 0.1, 60.0),
    "sim.terrain.settle_time": real("s", 0.0, 3600.0),
    "sim.terrain.duration": real("s", 0.0, 3600.0, lo_open=True),
    "sim.terrain.closed_loop_error": real("-", 0.0, 1.0, lo_open=True),
    "sim.terrain.error_tolerance": real("-", 0.0, 1.0, lo_open=True),
    # the Monte-Carlo campaign (montecarlo.toml)
    "montecarlo.runs": integer("runs", 1, 100_000),
    "montecarlo.cracking_current_rel_uncertainty": _FRACTION,
    "montecarlo.area_ratio_rel_uncertainty": _FRACTION,
    "montecarlo.terrain_scale_rel_uncertainty": _FRACTION,
    "montecarlo.run.delay_shift": real("s", -10.0, 10.0, note="realised as whole CAN samples (0 to 16) plus the "
                                                                   "remainder on sim.vehicle.sensor_time_constant"),
    "montecarlo.run.terrain_scale": real("-", 0.0, 100.0, note="0: calibrated on the configured plant"),
    # the falsification search (falsify.toml)
    "falsify.budget": integer("simulations", 1, 100_000),
    "falsify.warmup": integer("simulations", 0, 100_000),
    "falsify.sigma0": real("-", 0.0, 1.0, lo_open=True, note="a fraction of each bound's width"),
    "falsify.popsize": integer("-", 0, 10_000, note="0: CMA-ES's default"),
    "falsify.field_excursion": real("s", 0.0, 600.0),
    "falsify.speed_step.hold": real("s", 0.0, 600.0, lo_open=True),
    "falsify.cylinder_step.hold": real("s", 0.0, 600.0, lo_open=True),
    "falsify.cylinder_step.settle": real("s", 0.0, 600.0),
    "falsify.cylinder_step.skip": real("s", 0.0, 600.0),
    "falsify.current_step.hold": real("s", 0.0, 60.0, lo_open=True),
    "falsify.current_step.dither_amplitude": real("A", 0.0, 10.0),
    "falsify.noise_seed": integer("-", 0, 2**63 - 1, note="seed of the sensor-noise sequences"),
    **{f"falsify.space.{name}.{end}": real(unit, lo, hi)
       for name, unit, lo, hi in (("v_from", "km/h", 0.0, 60.0), ("v_size", "km/h", 0.0, 60.0),
                                  ("v_direction", "-", 0.0, 1.0), ("v_step_time", "s", 0.0, 600.0),
                                  ("y_from", "mm", -1000.0, 1000.0), ("y_size", "mm", 0.0, 1000.0),
                                  ("y_direction", "-", 0.0, 1.0), ("y_step_time", "s", 0.0, 600.0),
                                  ("i_from", "A", -10.0, 10.0), ("i_size", "A", 0.0, 10.0),
                                  ("i_direction", "-", 0.0, 1.0), ("i_step_time", "s", 0.0, 60.0),
                                  ("roughness_scale", "-", 0.0, 10.0), ("wavelength_scale", "-", 0.01, 100.0),
                                  ("grade_scale", "-", 0.0, 4.0),
                                  ("speed_noise", "km/h", 0.0, 10.0), ("position_noise", "mm", 0.0, 10.0))
       for end in ("low", "high")},
    **{f"falsify.space.{name}.unit": text() for name in _FALSIFY_DIMS},
    **{f"falsify.space.{name}.experiments": words(*_EXPERIMENTS) for name in _FALSIFY_DIMS},
    **{f"falsify.space.{name}.key": key_name() for name in _FALSIFY_KEYED},
    **{f"falsify.space.{name}.relative_to": key_name("_rel_uncertainty")
       for name in _FALSIFY_KEYED + ("terrain_scale",)},
}

#: Keys outside ``specs.*`` that enter a limit a gate check compares with: {key: the
#: checks whose limit it moves}.  The gate takes them, like ``specs.*``, from the shipped
#: design or from ``--policy`` only; a gain file or ``--set`` that sets one is refused
#: (issue 26: ``[falsify] field_excursion = 99`` with ``[sim.terrain] error_tolerance = 1``
#: flipped ``falsify.VEL-FIELD-BAND``; ``sim.cylinder.position_resolution`` and
#: ``sim.vehicle.speed_per_mm`` widened the steady-state limit from 0.265 % to 8,850 %).
THRESHOLD_INPUTS: Mapping[str, str] = {
    "sim.cylinder.position_resolution": "spec.cascade.velocity.steady_state_error, falsify.VEL-SSE, "
                                        "falsify.CYL-CHATTER (one position-resolution step)",
    "sim.vehicle.speed_per_mm": "spec.cascade.velocity.steady_state_error, falsify.VEL-SSE (one resolution step "
                                "in km/h)",
    "sim.terrain.closed_loop_error": "validation of the field run, falsify.VEL-FIELD-BAND (the band)",
    "sim.terrain.error_tolerance": "validation of the field run, falsify.VEL-FIELD-BAND (the band)",
    "falsify.field_excursion": "falsify.VEL-FIELD-BAND (the excursion allowed outside the band)",
    "falsify.speed_step.hold": "falsify.VEL-OVERSHOOT, falsify.VEL-SSE (the monitored window)",
    "falsify.cylinder_step.hold": "falsify.CYL-* (the monitored window)",
    "falsify.cylinder_step.settle": "falsify.CYL-TRACK (the settling allowed)",
    "falsify.cylinder_step.skip": "falsify.CYL-* (the samples not monitored)",
    "falsify.current_step.hold": "falsify.CUR-SETTLE (the monitored window)",
}


#: The domains of the commands' numeric options, declared like the configuration keys
#: (the parser checks each value before any work; a value outside is exit 2).
ARGUMENTS: Mapping[str, Domain] = {
    "--seed": integer("-", 0, 2**32 - 1, note="numpy's and CMA-ES's seed range"),
    "--budget": integer("simulations", 1, 100_000, note="per requirement, as falsify.budget; with the run "
                        "lengths at most MAX_CAMPAIGN_STEPS fine steps"),
    "--falsify-budget": integer("simulations", 1, 100_000, note="per requirement, as falsify.budget; with the run "
                                "lengths at most MAX_CAMPAIGN_STEPS fine steps"),
    "--runs": integer("runs", 1, 100_000, note="as montecarlo.runs; with the run lengths at most "
                      "MAX_CAMPAIGN_STEPS fine steps"),
}

#: Optional dependencies an option needs: option -> (importable module, the install hint).
OPTIONAL = {"--scheduler": ("distributed", "pip install 'windrower-verify[dask]' (or: pip install 'dask[distributed]')")}


def check_argument(option: str, text: str) -> Any:
    """The command-line value ``text`` of ``option`` parsed and checked against
    :data:`ARGUMENTS`, or ``ValueError(message)``."""
    d = ARGUMENTS[option]
    if d.kind != INTEGER:  # pragma: no cover - only integers are declared
        raise ValueError(f"undeclared argument kind {d.kind}")
    t = text.strip()
    if len(t) > 40 or not t.lstrip("+-").isdigit():
        shown = t if len(t) <= 40 else t[:37] + "..."
        raise ValueError(f"expected an integer in {_bound_text(d)}, found {shown!r}")
    return check_value(option, int(t), d)


#: Keys declared ahead of the shipped files (names fixed by the interface's additions).
ANNOUNCED: frozenset[str] = frozenset()

DOMAINS: Mapping[str, Domain] = dict(sorted(_DECLARED.items()))


# --------------------------------------------------------------------------- one value

def _is_number(v: Any) -> bool:
    """A real number (Python's or numpy's), not a boolean."""
    return isinstance(v, numbers.Real) and not _is_bool(v)


def _found(v: Any) -> str:
    if isinstance(v, bool):
        return f"the boolean {str(v).lower()}"
    if isinstance(v, int):
        if abs(v) < 10 ** 30:
            return f"the integer {v}"
        return f"an integer of about {int(abs(v).bit_length() * 0.30103) + 1} digits"
    if isinstance(v, float):
        return f"the real number {v!r}"
    if isinstance(v, str):
        return f"the string {v[:40]!r}" + ("..." if len(v) > 40 else "")
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)} elements"
    if isinstance(v, Mapping):
        return "a table"
    return f"a {type(v).__name__}"


def type_name(d: Domain) -> str:
    return {REAL: "a number", INTEGER: "an integer", BOOLEAN: "a boolean (true or false)",
            CHOICE: "a string", REAL_LIST: "a list of real numbers", STRING: "a string", WORDS: "a string",
            KEY: "a configuration key (a string)"}[d.kind]


def _bound_text(d: Domain) -> str:
    unit = "" if d.unit == "-" else f" {d.unit}"
    return f"{d.interval()}{unit}"


def check_value(key: str, value: Any, d: Domain | None = None) -> Any:
    """The value normalised to its domain's type, or ``ValueError(message)``.

    Reals are returned as ``float`` (a TOML integer is accepted for a real), integers as
    ``int`` (a real number is refused, even ``2.0``: integers are declared integers),
    lists as lists of ``float``.  The message says what was expected and found; the
    loader adds the file, line and key.
    """
    d = d or DOMAINS[key]
    if d.kind == BOOLEAN:
        if not _is_bool(value):
            raise ValueError(f"expected a boolean (true or false), found {_found(value)}")
        return bool(value)
    if d.kind == CHOICE:
        if not isinstance(value, str) or value not in d.choices:
            raise ValueError(f"expected one of {', '.join(repr(c) for c in d.choices)}, found {_found(value)}")
        return value
    if d.kind == STRING:
        if not isinstance(value, str) or len(value) > d.max_len:
            raise ValueError(f"expected text of at most {d.max_len} characters, found {_found(value)}")
        return value
    if d.kind == WORDS:
        parts = value.split() if isinstance(value, str) else None
        if not parts or any(w not in d.choices for w in parts):
            raise ValueError(f"expected space-separated names among {', '.join(d.choices)}, found {_found(value)}")
        return value
    if d.kind == KEY:
        from .shipped import shipped_flat
        if not isinstance(value, str) or value not in shipped_flat() or not value.endswith(d.suffix):
            what = "a configuration key" + (f" ending in {d.suffix!r}" if d.suffix else "")
            raise ValueError(f"expected {what}, found {_found(value)}")
        return value
    if d.kind == REAL_LIST:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"expected a list of real numbers, found {_found(value)}")
        if not d.min_len <= len(value) <= d.max_len:
            raise ValueError(f"expected a list of {d.min_len} to {d.max_len} real numbers, found {len(value)} elements")
        out = []
        for i, item in enumerate(value):
            x = _real(item, d, where=f"element {i} ")
            out.append(x)
        return out
    if d.kind == INTEGER:
        if _is_bool(value) or not isinstance(value, numbers.Integral):
            raise ValueError(f"expected an integer in {_bound_text(d)} (integers are written without a "
                             f"decimal point), found {_found(value)}")
        if not d.contains(value):
            raise ValueError(f"expected an integer in {_bound_text(d)}, found {_found(value)}")
        return int(value)
    return _real(value, d)


def _noun(d: Domain) -> str:
    if d.noun:
        return d.noun
    if d.lo is not None and (d.lo > 0 or d.lo == 0 and d.lo_open):
        return "a value > 0"
    if d.lo == 0:
        return "a value >= 0"
    return "a value"


def _real(value: Any, d: Domain, where: str = "") -> float:
    if not _is_number(value):
        raise ValueError(f"expected {where}a number in {_bound_text(d)}, found {_found(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise ValueError(f"expected {where}a number in {_bound_text(d)}, found {_found(value)}") from None
    if not math.isfinite(x):
        raise ValueError(f"expected {where}a finite number in {_bound_text(d)}, found {_found(value)}")
    if not d.contains(x):
        note = f" ({d.note})" if d.note else ""
        raise ValueError(f"expected {where}{_noun(d)} in {_bound_text(d)}{note}, found {_found(value)}")
    return x


# --------------------------------------------------------------------------- rules between keys

@dataclass(frozen=True)
class Rule:
    """A relation between keys.

    ``check(values)`` receives ``{key: value}`` for every key in ``keys`` and returns
    ``None`` when the relation holds or the reason it does not.  A rule whose keys are
    not all present (e.g. a linear-loop sweep without the ``sim`` table) is skipped.
    ``keys`` is in the order of blame: the loader names the first of them the user set.
    """

    keys: tuple[str, ...]
    text: str
    check: Callable[[Mapping[str, Any]], str | None] = field(compare=False)
    requires: str = ""           # a table that must be present, e.g. "sim"


def _multiple(a: float, b: float) -> bool:
    """b is a whole multiple of a (to 1e-9 relative)."""
    n = round(b / a)
    return n >= 1 and abs(n * a - b) <= 1e-9 * max(abs(b), 1.0)


def _rule_eq4(n: int) -> Rule:
    z, p = f"cylinder.branch{n}.zero", f"cylinder.branch{n}.pole"

    def check(v):
        if not v[z] < v[p]:
            return f"expected zero < pole ({_EQ4}), found zero = {v[z]!r}, pole = {v[p]!r}"
        return None
    return Rule((z, p), f"`{z} < {p}` (Eq. 4: -1 <= acp < bcp <= 1)", check)


def _rule_less(a: str, b: str, why: str = "") -> Rule:
    def check(v):
        if not v[a] < v[b]:
            return f"expected {a} < {b}{why}, found {v[a]!r} >= {v[b]!r}"
        return None
    return Rule((a, b), f"`{a} < {b}`{why}", check)


def _rule_less_equal(a: str, b: str, why: str = "") -> Rule:
    def check(v):
        if not v[a] <= v[b]:
            return f"expected {a} <= {b}{why}, found {v[a]!r} > {v[b]!r}"
        return None
    return Rule((a, b), f"`{a} <= {b}`{why}", check)


def _rule_valve(side: str) -> Rule:
    ks = tuple(f"cylinder.valve.i_{side}{k}" for k in ("t_min", "t", "p", "p_max"))

    def check(v):
        a, b, c, e = (v[k] for k in ks)
        if not a < b < c < e:
            return (f"expected i_{side}t_min < i_{side}t < i_{side}p < i_{side}p_max (Fig. 7), "
                    f"found {a!r}, {b!r}, {c!r}, {e!r}")
        return None
    return Rule((ks[2], ks[1], ks[3], ks[0]), f"`{' < '.join(ks)}` (Fig. 7)", check)


#: (key, relative uncertainty key): the declared uncertainty box ``key * (1 +/- rel)``, which
#: the robust analyses and the Monte-Carlo campaign evaluate, must lie in the key's domain.
UNCERTAIN = (("current.plant_gain", "current.plant_gain_rel_uncertainty"),
             ("current.solenoid_pole", "current.solenoid_pole_rel_uncertainty"),
             ("cylinder.plant.ka1", "cylinder.plant.ka1_rel_uncertainty"),
             ("cylinder.plant.kb1", "cylinder.plant.ka1_rel_uncertainty"),
             ("cylinder.plant.ka3", "cylinder.plant.ka3_rel_uncertainty"),
             ("velocity.delay", "velocity.delay_rel_uncertainty"),
             ("velocity.plant_gain", "velocity.plant_gain_rel_uncertainty"),
             ("velocity.time_constant", "velocity.time_constant_rel_uncertainty"))


def _rule_box(key: str, rel_key: str) -> Rule:
    def check(v):
        d = _DECLARED[key]
        x, r = v[key], v[rel_key]
        lo, hi = x * (1 - r), x * (1 + r)
        if not (d.contains(lo) and d.contains(hi)):
            return (f"expected the uncertainty box {key} * (1 +/- {rel_key}) inside {_bound_text(d)}, "
                    f"found [{lo:.6g}, {hi:.6g}] from {key} = {x!r}")
        return None
    return Rule((key, rel_key), f"`{key} * (1 +/- {rel_key})` lies in `{key}`'s domain", check)


def _rule_steps(key: str, step_key: str) -> Rule:
    """A falsification run, the latest step time of its search space and the hold after it,
    in at most MAX_SIM_STEPS fine steps."""
    def check(v):
        n = (v[step_key] + v[key]) / v["sim.fine_step"]
        if n > MAX_SIM_STEPS:
            return (f"expected ({step_key} + {key}) / sim.fine_step <= {MAX_SIM_STEPS:,} steps (MAX_SIM_STEPS), "
                    f"found ({v[step_key]!r} + {v[key]!r}) / {v['sim.fine_step']!r} = {n:.6g}")
        return None
    return Rule((key, "sim.fine_step", step_key),
                f"`({step_key} + {key}) / sim.fine_step <= {MAX_SIM_STEPS:,}` (MAX_SIM_STEPS)", check)


def _check_filter(v):
    num, den = v["current.filter_num"], v["current.filter_den"]
    if len(den) < len(num) or den[0] == 0:
        return ("expected a proper filter (denominator degree >= numerator degree, leading coefficient "
                f"non-zero), found {len(num)} numerator and {len(den)} denominator coefficients, leading {den[0]!r}")
    return None


def _check_delay_samples(v):
    d, rel, t = v["velocity.delay"], v["velocity.delay_rel_uncertainty"], v["velocity.sample_time"]
    n = d * (1 + rel) / t
    if n > MAX_DELAY_SAMPLES:
        return (f"expected velocity.delay * (1 + velocity.delay_rel_uncertainty) / velocity.sample_time <= "
                f"{MAX_DELAY_SAMPLES} samples (MAX_DELAY_SAMPLES), found {d!r} * {1 + rel!r} / {t!r} = {n:.6g}")
    return None


def _check_fine_step(v):
    h, tc = v["sim.fine_step"], v["current.sample_time"]
    if not _multiple(h, tc):
        return f"expected sim.fine_step to divide current.sample_time = {tc!r} s, found {h!r}"
    return None


def _rule_multiple_of_current(key: str) -> Rule:
    def check(v):
        t, tc = v[key], v["current.sample_time"]
        if not _multiple(tc, t):
            return f"expected a whole multiple of current.sample_time = {tc!r} s for the simulation, found {t!r}"
        return None
    return Rule((key, "current.sample_time"),
                f"`{key}` is a whole multiple of `current.sample_time` (for the simulation)", check, requires="sim")


def _check_can(v):
    cd, tv = v["sim.vehicle.can_delay"], v["velocity.sample_time"]
    if cd > 0 and not _multiple(tv, cd):
        return f"expected a whole number of velocity samples ({tv!r} s), found {cd!r} s"
    if cd / tv > 16:
        return f"expected at most 16 velocity samples ({tv!r} s each), found {cd!r} s"
    return None


def _check_steps(v):
    du, h = v["sim.terrain.duration"], v["sim.fine_step"]
    n = du / h
    if n > MAX_SIM_STEPS:
        return (f"expected sim.terrain.duration / sim.fine_step <= {MAX_SIM_STEPS:,} steps (MAX_SIM_STEPS), "
                f"found {du!r} / {h!r} = {n:.6g}")
    return None


def _check_current_sample(v):
    tc = v["current.sample_time"]
    if tc < CURRENT_SAMPLE_MIN:
        return (f"expected current.sample_time >= {CURRENT_SAMPLE_MIN:g} s (CURRENT_SAMPLE_MIN: the simulation logs "
                f"every current-loop sample, {LOG_BYTES_PER_SAMPLE} bytes each), found {tc!r}")
    return None


def _check_fine_per_sample(v):
    tc, h = v["current.sample_time"], v["sim.fine_step"]
    n = tc / h
    if n > MAX_FINE_PER_SAMPLE * (1 + 1e-9):
        return (f"expected current.sample_time / sim.fine_step <= {MAX_FINE_PER_SAMPLE} fine steps per current "
                f"sample (MAX_FINE_PER_SAMPLE), found {tc!r} / {h!r} = {n:.6g}")
    return None


def montecarlo_run_steps(duration: float, fine_step: float) -> float:
    """Fine steps of one Monte-Carlo run: its velocity step test (MC_STEP_TEST_S) and its
    field run (``sim.terrain.duration``)."""
    return (MC_STEP_TEST_S + duration) / fine_step


def falsify_run_steps(v: Mapping[str, Any]) -> float:
    """Fine steps of the longest run of a falsification search: the latest step time of an
    experiment's search space plus its hold, or the field run (``sim.terrain.duration``)."""
    h = v["sim.fine_step"]
    runs = [v["sim.terrain.duration"]]
    for exp, dim in (("speed_step", "v_step_time"), ("cylinder_step", "y_step_time"), ("current_step", "i_step_time")):
        runs.append(v[f"falsify.space.{dim}.high"] + v[f"falsify.{exp}.hold"])
    return max(runs) / h


def check_campaign(what: str, n: int, per_run: float, *, file: str | None = None, key: str | None = None,
                   line: int | None = None) -> None:
    """Raise :class:`ConfigError` when ``n`` runs of ``per_run`` fine steps exceed
    :data:`MAX_CAMPAIGN_STEPS` (``what``: e.g. ``"Monte-Carlo runs"``); the message gives the
    most runs the limit allows."""
    total = n * per_run
    if not total <= MAX_CAMPAIGN_STEPS:
        most = int(MAX_CAMPAIGN_STEPS // per_run) if per_run > 0 else 0
        raise ConfigError(f"expected at most {MAX_CAMPAIGN_STEPS:,} fine simulation steps in one campaign "
                          f"(MAX_CAMPAIGN_STEPS), found {n:,} {what} x {per_run:,.0f} steps = {total:.4g}; "
                          f"at most {most:,} {what} at this sim.fine_step and run length", file=file, key=key, line=line)


def _check_montecarlo_work(v):
    try:
        check_campaign("Monte-Carlo runs", v["montecarlo.runs"],
                       montecarlo_run_steps(v["sim.terrain.duration"], v["sim.fine_step"]))
    except ConfigError as exc:
        return exc.reason
    return None


_FALSIFY_WORK_KEYS = ("falsify.budget", "sim.fine_step", "sim.terrain.duration", "falsify.speed_step.hold",
                      "falsify.cylinder_step.hold", "falsify.current_step.hold",
                      *(f"falsify.space.{d}.high" for d in ("v_step_time", "y_step_time", "i_step_time")))


def _check_falsify_work(v):
    try:
        check_campaign("simulations", v["falsify.budget"], falsify_run_steps(v))
    except ConfigError as exc:
        return exc.reason
    return None


def check_work_arguments(get: Callable[[str], Any], options: Mapping[str, Any]) -> None:
    """The campaign options (``--runs``, ``--budget``, ``--falsify-budget``: ``{option: value
    or None}``) against :data:`MAX_CAMPAIGN_STEPS` with the configuration's run lengths
    (``get``: dotted key -> value); a ConfigError naming the option, before any work."""
    for option, n in options.items():
        if n is None:
            continue
        try:   # a configuration without the run lengths (no sim table) runs no campaign: as the rules, skip
            per = (montecarlo_run_steps(float(get("sim.terrain.duration")), float(get("sim.fine_step")))
                   if option == "--runs" else falsify_run_steps({k: float(get(k)) for k in _FALSIFY_WORK_KEYS}))
        except (KeyError, TypeError):
            continue
        check_campaign("Monte-Carlo runs" if option == "--runs" else "simulations", n, per, file=option)


def worst_case_work() -> dict:
    """The work bounds the domains and rules give every valid configuration (issue 26):
    fine steps and logged bytes of the longest fixed-length run of the analyses, fine steps
    of a run counted in current samples, of a configured run and of a campaign."""
    return {
        "fixed_run_fine_steps": LONGEST_FIXED_RUN_S / FINE_STEP_MIN,
        "fixed_run_logged_bytes": LONGEST_FIXED_RUN_S / CURRENT_SAMPLE_MIN * LOG_BYTES_PER_SAMPLE,
        "fine_steps_per_current_sample": MAX_FINE_PER_SAMPLE,
        "configured_run_fine_steps": MAX_SIM_STEPS,
        "configured_run_logged_bytes": MAX_SIM_STEPS * LOG_BYTES_PER_SAMPLE,   # samples <= fine steps
        "campaign_fine_steps": MAX_CAMPAIGN_STEPS,
    }


def _check_dither(v):
    f, h = v["sim.current.dither_frequency"], v["sim.fine_step"]
    if not f <= 0.5 / h:
        return (f"expected a dither frequency at most the fine step's Nyquist frequency 1/(2 sim.fine_step) = "
                f"{0.5 / h:g} Hz, found {f!r}")
    return None


_SEGMENTS = tuple(f"sim.terrain.{k}" for k in ("segment_grade", "segment_length", "segment_resistance",
                                                "segment_roughness"))


def _check_path(v):
    total = sum(v["sim.terrain.segment_length"])
    if total > MAX_PATH_LENGTH:
        return (f"expected a field path of at most {MAX_PATH_LENGTH:,} m (MAX_PATH_LENGTH) in all, "
                f"found {total:.6g} m")
    return None


def _check_segments(v):
    lens = {k.rsplit(".", 1)[1]: len(v[k]) for k in _SEGMENTS}
    if len(set(lens.values())) > 1:
        return f"expected the segment lists to have one length, found {lens}"
    return None


RULES: tuple[Rule, ...] = (
    *(_rule_eq4(n) for n in range(1, 5)),
    Rule(("current.filter_den", "current.filter_num"),
         "`current.filter_num` / `current.filter_den` is proper (len(den) >= len(num), den[0] != 0)", _check_filter),
    _rule_less("velocity.u_min", "velocity.u_max"),
    _rule_less("velocity.ui_min", "velocity.ui_max"),
    _rule_valve("a"),
    _rule_valve("b"),
    _rule_less("cylinder.delta2", "cylinder.valve.uc_max", " (a control deadband below the output limit)"),
    _rule_less("cylinder.delta3", "cylinder.valve.uc_max", " (a control deadband below the output limit)"),
    *(_rule_box(k, r) for k, r in UNCERTAIN),
    Rule(("velocity.delay", "velocity.sample_time", "velocity.delay_rel_uncertainty"),
         f"`velocity.delay * (1 + velocity.delay_rel_uncertainty) / velocity.sample_time <= {MAX_DELAY_SAMPLES}` "
         "(MAX_DELAY_SAMPLES)", _check_delay_samples),
    Rule(("sim.fine_step", "current.sample_time"), "`sim.fine_step` divides `current.sample_time`", _check_fine_step),
    _rule_multiple_of_current("cylinder.sample_time"),
    _rule_multiple_of_current("velocity.sample_time"),
    Rule(("sim.vehicle.can_delay", "velocity.sample_time"),
         "`sim.vehicle.can_delay` is a whole number (at most 16) of `velocity.sample_time`", _check_can),
    _rule_less("sim.valve.spring_pressure", "sim.valve.supply_pressure"),
    Rule(_SEGMENTS, "the four `sim.terrain.segment_*` lists have one length", _check_segments),
    Rule(("sim.terrain.segment_length",), f"`sum(sim.terrain.segment_length) <= {MAX_PATH_LENGTH:,}` m "
         "(MAX_PATH_LENGTH)", _check_path),
    _rule_less("sim.terrain.settle_time", "sim.terrain.duration"),
    Rule(("sim.terrain.duration", "sim.fine_step"),
         f"`sim.terrain.duration / sim.fine_step <= {MAX_SIM_STEPS:,}` (MAX_SIM_STEPS)", _check_steps),
    Rule(("current.sample_time",), f"`current.sample_time >= {CURRENT_SAMPLE_MIN:g}` s (CURRENT_SAMPLE_MIN, for "
         "the simulation)", _check_current_sample, requires="sim"),
    Rule(("sim.fine_step", "current.sample_time"),
         f"`current.sample_time / sim.fine_step <= {MAX_FINE_PER_SAMPLE}` (MAX_FINE_PER_SAMPLE)", _check_fine_per_sample),
    Rule(("montecarlo.runs", "sim.terrain.duration", "sim.fine_step"),
         f"`montecarlo.runs * ({MC_STEP_TEST_S:g} + sim.terrain.duration) / sim.fine_step <= {MAX_CAMPAIGN_STEPS:,}` "
         "(MAX_CAMPAIGN_STEPS)", _check_montecarlo_work),
    Rule(_FALSIFY_WORK_KEYS,
         f"`falsify.budget` times the longest falsification run (step time and hold, or the field run) in fine steps "
         f"`<= {MAX_CAMPAIGN_STEPS:,}` (MAX_CAMPAIGN_STEPS)", _check_falsify_work),
    Rule(("sim.current.dither_frequency", "sim.fine_step"),
         "`sim.current.dither_frequency <= 1 / (2 sim.fine_step)`", _check_dither),
    _rule_less_equal("falsify.warmup", "falsify.budget", " (the warm-up is part of the budget)"),
    _rule_less("falsify.cylinder_step.settle", "falsify.cylinder_step.hold"),
    _rule_less("falsify.cylinder_step.skip", "falsify.cylinder_step.hold"),
    *(_rule_steps(f"falsify.{k}.hold", f"falsify.space.{d}.high")
      for k, d in (("speed_step", "v_step_time"), ("cylinder_step", "y_step_time"), ("current_step", "i_step_time"))),
    *(_rule_less_equal(f"falsify.space.{name}.low", f"falsify.space.{name}.high")
      for name in ("v_from", "v_size", "v_direction", "v_step_time", "y_from", "y_size", "y_direction",
                   "y_step_time", "i_from", "i_size", "i_direction", "i_step_time", "roughness_scale",
                   "wavelength_scale", "grade_scale", "speed_noise", "position_noise")),
)


def rule_errors(flat: Mapping[str, Any]) -> Iterator[tuple[Rule, str]]:
    """(rule, message) for every rule the flat configuration ``{dotted key: value}`` breaks.

    Rules whose keys are not all present are skipped, and so are rules over a key whose
    own domain is broken (the per-key error is the one to report).
    """
    tables = {k.split(".", 1)[0] for k in flat}
    for rule in RULES:
        if rule.requires and rule.requires not in tables:
            continue
        if not all(k in flat for k in rule.keys):
            continue
        values = {k: flat[k] for k in rule.keys}
        try:
            msg = rule.check(values)
        except (TypeError, ValueError, ZeroDivisionError, OverflowError, IndexError):
            continue
        if msg:
            yield rule, msg


# --------------------------------------------------------------------------- README table

def _default_text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_default_text(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}" if abs(v) < 1e6 else repr(v)
    return str(v)


def domain_table_markdown() -> str:
    """A Markdown table of every shipped key's domain and the rules between keys.

    Generated from :data:`DOMAINS` and :data:`RULES` with the shipped values, for pasting
    between ``<!-- domains:begin -->`` and ``<!-- domains:end -->`` (the README no longer
    holds a copy: the docs' configuration reference is generated instead).
    """
    from .shipped import shipped_flat

    flat = shipped_flat()
    lines = ["| key | type | unit | domain | shipped |", "|---|---|---|---|---|"]
    for key in sorted(flat):
        d = DOMAINS.get(key)
        if d is None:
            lines.append(f"| `{key}` | ? | ? | NOT DECLARED | {_default_text(flat[key])} |")
            continue
        dom = d.describe() + (f" ({d.note})" if d.note and d.note != _EQ4 else "")
        lines.append(f"| `{key}` | {d.kind} | {d.unit} | {dom} | `{_default_text(flat[key])}` |")
    lines += ["", "Rules between keys (checked on the merged configuration; the error names the key "
              "you set, with its line):", ""]
    for rule in RULES:
        lines.append(f"- {rule.text}")
    lines += ["", "Size limits: " + ", ".join(f"`{k}` = {v:,}" for k, v in LIMITS.items()) + "."]
    return "\n".join(lines) + "\n"


MARKER_BEGIN, MARKER_END = "<!-- domains:begin -->", "<!-- domains:end -->"


def main(argv: list[str] | None = None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m windrower_verify.config.domains",
                                 description="Print the configuration's domains.")
    ap.add_argument("--markdown", action="store_true", help="the domains as a Markdown table, between its markers")
    args = ap.parse_args(argv)
    if args.markdown:
        print(MARKER_BEGIN + "\n" + domain_table_markdown() + MARKER_END)
    else:
        for key, d in DOMAINS.items():
            print(f"{key}\t{d.kind}\t{d.unit}\t{d.describe()}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
