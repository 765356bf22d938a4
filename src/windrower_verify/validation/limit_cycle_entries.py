"""Limit-cycle predictions of the mismatched deadzone inversion and of the velocity PID's
anti-windup checked on the reference implementation (issue 23, part 3).

Two validation entries, one-sided as the other limit-cycle entries of
:mod:`windrower_verify.validation` (the analysis may not miss an oscillation the
implementation shows; predicting one the implementation does not show is conservative):

``LC-INVERSION-MISMATCH``
    :func:`windrower_verify.analysis.limit_cycles.inversion_mismatch` for an inversion whose
    cracking currents to P lie the declared valve-to-valve spread
    (``montecarlo.cracking_current_rel_uncertainty`` of ``cylinder.valve.i_ap``) above and
    below the valve's, against a 5 mm hold of the implementation with that calibration error
    (row fields ``INV_SHIFT_A/B``): branch 1, the current loop ideal, the valve linear
    (``kb1 = ka1``, no spring load), no position quantisation, dither off, so that the
    mismatch is the one nonlinearity left.
``LC-VELOCITY-AW``
    :func:`windrower_verify.analysis.limit_cycles.velocity_antiwindup` against a speed hold
    of the whole implementation (the real current loop; switching off, dither, quantisation
    and spring load off, ``kb1 = ka1``) at the speed that puts the velocity module's output at
    :data:`AW_HOLD_FRACTION` of ``velocity.u_max``: near that limit its saturation, not the
    valve's flow limit, is the first nonlinearity a growing oscillation meets.

The measurement of a hold: amplitude = half the peak-to-peak of the last quarter,
'sustained' = above the entry's threshold and not decaying (the last quarter at least
``LC_SUSTAINED`` of the one before); the fundamental (FFT peak, its leakage bins summed)
is what a describing function predicts and what the tests compare.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..config import Params
from ..sim import cascade
from . import AGREES, CONSERVATIVE, OPTIMISTIC, LC_MIN_AMPLITUDE_MM, LC_SUSTAINED, Runs, _entry

#: s: the 5 mm hold of the mismatched inversion (its period-two cycle is set up within 2 s).
MISMATCH_HOLD_S = 10.0
#: The velocity hold's operating point as a fraction of velocity.u_max.
AW_HOLD_FRACTION = 0.9
#: s: the speed hold (the cycle at 1.4 Hz is set up within 10 s from the held state).
AW_HOLD_S = 20.0
#: km/h: a sustained speed oscillation: half the 0.1 km/h of specs.limit_cycle_velocity_kmh's
#: default; the real current loop's circuit-switch ripple (about 0.025 km/h at the hold, present
#: at every gain, a nonlinearity these entries do not analyse) lies below it.
LC_MIN_AMPLITUDE_KMH = 0.05


def _hold_measure(x: np.ndarray, dt: float, threshold: float) -> dict:
    n = len(x)
    q = n // 4
    if not np.all(np.isfinite(x)):
        return {"amplitude": math.inf, "fundamental": math.inf, "frequency_hz": None, "sustained": True}
    amp, amp_prev = 0.5 * float(np.ptp(x[-q:])), 0.5 * float(np.ptp(x[-2 * q:-q]))
    y = x[n // 2:] - np.mean(x[n // 2:])
    spec = np.abs(np.fft.rfft(y))
    f = np.fft.rfftfreq(len(y), dt)
    k = 1 + int(np.argmax(spec[1:]))
    fund = 2.0 * float(np.sqrt(np.sum(spec[max(1, k - 2):k + 3] ** 2))) / len(y)
    return {"amplitude": amp, "fundamental": fund, "frequency_hz": float(f[k]),
            "sustained": bool(amp > threshold and amp >= LC_SUSTAINED * amp_prev)}


def mismatch_params(params: Params) -> Params:
    """The configuration of the mismatch hold (module docstring)."""
    return params.with_overrides({"sim.switching": False, "sim.current.dither_amplitude": 0.0,
                                  "sim.cylinder.position_resolution": 0.0, "sim.valve.spring_pressure": 0.0,
                                  "cylinder.plant.kb1": float(params.cylinder.plant.ka1)})


def mismatch_shifts(params: Params) -> tuple[float, float]:
    """(+spread, -spread): the declared valve-to-valve spread of the A-side cracking current."""
    s = float(params.montecarlo.cracking_current_rel_uncertainty) * float(params.cylinder.valve.i_ap)
    return s, -s


def measured_mismatch_oscillation(params: Params, shift: float) -> dict:
    """The implementation's position oscillation in a 5 mm hold with the inversion's cracking
    currents ``shift`` A above the valve's (both sides)."""
    p = mismatch_params(params)
    tc = float(p.current.sample_time)
    n = int(round(MISMATCH_HOLD_S / tc))
    r = cascade.run_batch(p, "cylinder", np.full(n, 5.0),
                          overrides_rows={"IDEAL_CURRENT": 1.0, "INV_SHIFT_A": shift, "INV_SHIFT_B": shift})
    return _hold_measure(r["y"][0], tc, LC_MIN_AMPLITUDE_MM)


def _finding(predicted: bool, measured: bool) -> str:
    if measured and not predicted:
        return OPTIMISTIC
    return CONSERVATIVE if predicted and not measured else AGREES


def _worst(findings) -> str:
    return OPTIMISTIC if OPTIMISTIC in findings else CONSERVATIVE if CONSERVATIVE in findings else AGREES


def _sim_text(m: dict, unit: str, digits: int) -> str:
    if not m["sustained"]:
        return f"no sustained oscillation (amplitude {m['amplitude']:.2g} {unit})"
    if not math.isfinite(m["amplitude"]):
        return "diverges"
    return (f"sustained oscillation of {m['amplitude']:.{digits}f} {unit} (half peak to peak; fundamental "
            f"{m['fundamental']:.{digits}f}) at {m['frequency_hz']:.2f} Hz")


def inversion_mismatch_entry(runs: Runs):
    """LC-INVERSION-MISMATCH (module docstring)."""
    from ..analysis.limit_cycles import inversion_mismatch
    params = runs.params
    p = mismatch_params(params)
    ana, sim, found = [], [], []
    for shift in mismatch_shifts(params):
        lc = inversion_mismatch(p, shift)
        m = runs.get(("lc-mismatch", shift), lambda s=shift: measured_mismatch_oscillation(params, s))
        tag = f"crack {'over' if shift > 0 else 'under'}estimated by {abs(shift):.3g} A"
        ana.append(f"{tag}: " + (f"a limit cycle of {lc.amplitude:.4f} mm at {lc.frequency_hz:.2f} Hz"
                                 if lc.exists else "no limit cycle"))
        sim.append(f"{tag}: {_sim_text(m, 'mm', 4)}")
        found.append(_finding(lc.exists, m["sustained"]))
    e = _entry("LC-INVERSION-MISMATCH", "describing function: " + "; ".join(ana), "; ".join(sim), _worst(found),
               "one-sided: the analysis may not miss an oscillation the implementation shows; the inversion's cracking "
               "currents to P set the declared spread (montecarlo.cracking_current_rel_uncertainty of "
               "cylinder.valve.i_ap) above and below the valve's; 5 mm hold, branch 1 only, current loop ideal, valve "
               f"linear, no quantisation, dither off, {MISMATCH_HOLD_S:g} s; 'sustained' = above {LC_MIN_AMPLITUDE_MM:g} "
               f"mm and not decaying. {inversion_mismatch(p, mismatch_shifts(params)[0]).method}.")
    return replace(e, keys=("cylinder.branch1.kcp", "cylinder.branch1.zero", "cylinder.branch1.pole",
                            "cylinder.plant.ka1", "cylinder.sample_time", "cylinder.valve.i_ap",
                            "cylinder.valve.i_ap_max", "cylinder.valve.uc_max",
                            "montecarlo.cracking_current_rel_uncertainty"))


def aw_speed(params: Params) -> float:
    """km/h: the hold speed of LC-VELOCITY-AW (the output at AW_HOLD_FRACTION of velocity.u_max)."""
    return AW_HOLD_FRACTION * float(params.velocity.u_max) * float(params.sim.vehicle.speed_per_mm) * \
        float(params.velocity.input_unit_mm)


def aw_params(params: Params) -> Params:
    return params.with_overrides({"sim.switching": False, "sim.current.dither_amplitude": 0.0,
                                  "sim.cylinder.position_resolution": 0.0, "sim.valve.spring_pressure": 0.0,
                                  "cylinder.plant.kb1": float(params.cylinder.plant.ka1)})


def measured_velocity_oscillation(params: Params) -> dict:
    """The implementation's speed oscillation in a hold at :func:`aw_speed`, from the held state."""
    p = aw_params(params)
    tc = float(p.current.sample_time)
    n = int(round(AW_HOLD_S / tc))
    v0 = aw_speed(params)
    y0 = v0 / float(p.sim.vehicle.speed_per_mm)
    r = cascade.run_batch(p, "velocity", np.full(n, v0), init=np.array([[y0, v0]]))
    return _hold_measure(r["v"][0], tc, LC_MIN_AMPLITUDE_KMH)


def velocity_antiwindup_entry(runs: Runs):
    """LC-VELOCITY-AW (module docstring)."""
    from ..analysis.limit_cycles import velocity_antiwindup
    params = runs.params
    speed = aw_speed(params)
    lc = velocity_antiwindup(aw_params(params), speed)
    m = runs.get("lc-velocity-aw", lambda: measured_velocity_oscillation(params))
    if lc.exists:
        ana = (f"describing function: a limit cycle of {lc.amplitude:.3f} km/h (filtered speed, fundamental) at "
               f"{lc.frequency_hz:.2f} Hz (velocity.kp = {lc.gain:g} above the cascade's bound {lc.critical_gain:.4g})")
    else:
        ana = (f"describing function: no limit cycle (velocity.kp = {lc.gain:g}, the cascade's bound "
               f"{lc.critical_gain:.4g})" if lc.critical_gain is not None else
               f"describing function: no limit cycle ({lc.method.split(': ')[-1]})")
    sim = _sim_text(m, "km/h", 3)
    if lc.exists and m["sustained"] and math.isfinite(m["fundamental"]):
        sim += (f"; prediction off by {abs(lc.amplitude - m['fundamental']) / m['fundamental']:.1%} in the "
                f"fundamental, {abs(lc.frequency_hz - m['frequency_hz']):.2f} Hz in frequency")
    e = _entry("LC-VELOCITY-AW", ana, sim, _finding(lc.exists, m["sustained"]),
               f"one-sided: the analysis may not miss an oscillation the implementation shows; hold at {speed:.4g} km/h "
               f"(the velocity output at {AW_HOLD_FRACTION:g} of velocity.u_max), the whole implementation with the "
               f"real current loop, switching, dither, quantisation and spring load off, kb1 = ka1, {AW_HOLD_S:g} s; "
               f"'sustained' = above {LC_MIN_AMPLITUDE_KMH:g} km/h and not decaying. {lc.method}.")
    return replace(e, keys=("velocity.kp", "velocity.tau_i", "velocity.tau_d", "velocity.u_min", "velocity.u_max",
                            "velocity.sample_time", "velocity.input_unit_mm", "sim.vehicle.can_delay",
                            "sim.vehicle.speed_per_mm", "sim.vehicle.drive_time_constant"))


def limit_cycle_entries(runs: Runs) -> list:
    """The two entries of this module."""
    return [inversion_mismatch_entry(runs), velocity_antiwindup_entry(runs)]
