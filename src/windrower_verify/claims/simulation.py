"""Verdicts of the claims a simulation decides: CUR-SIM-VS-EXP, CYL-SWITCHING,
CYL-TRACKING, VEL-SIM, VEL-FIELD, VEL-MODEL (the reference implementation's runs, through
the validation metrics), and the deadzone equations (:mod:`.deadzone`)."""

from __future__ import annotations

from ..config import Params
from ..specs import velocity_steady_state_limit
from ..models import loops
from ..validation import (ID_DELAY_SAMPLES, ID_GAIN_TOL, ID_TAU_TOL, OSC_MIN_PTP_MM, SS_TOL_CURRENT,
                          Runs, current_step_runs, step_overshoot, quiet_params, runs_for, model_step, field,
                          field_sensitivity, identification, switching_metrics, tracking_metrics,
                          velocity_step_metrics)
from .deadzone import deadzone_claims


def _verdict(ok: bool, interpreted: bool) -> str:
    if not ok:
        return "discrepancy"
    return "reproduced-with-interpretation" if interpreted else "reproduced"


def _gv_cascade_note(params: Params, runs: Runs) -> str:
    """Eq. 12 against the linearised cascade (validation VEL-GV-CASCADE), with its numbers."""
    from ..validation import gv_cascade, gv_cascade_agrees
    red = gv_cascade(runs)
    ok = gv_cascade_agrees(params, red)
    v = params.velocity
    word = ("consistent with" if all(ok) else "not consistent with")
    return (f"Against the cascade's own linearisation (the lifted model of the inner loops, branch 1 region 1A, CAN "
            f"delay {red.can_delay:g} s; VEL-GV-CASCADE): gain {red.gain:.3f} (Eq. 12: {v.plant_gain:g}), time "
            f"constant {red.time_constant:.3f} s ({v.time_constant:g} s), delay {red.delay:.3f} s ({v.delay:g} s), "
            f"total lag {red.delay + red.time_constant:.3f} s ({v.delay + v.time_constant:.3f} s); kappa of Eq. 12 on "
            f"its step {red.kappa_eq12:.1f}: Eq. 12 is {word} its own inner loops within the identification's "
            f"tolerances ({ID_GAIN_TOL:.0%} gain, {ID_TAU_TOL:.0%} time constant, {ID_DELAY_SAMPLES} sample delay)"
            + ("" if all(ok) else ", outside on the " + ", ".join(n for n, o in zip(("gain", "time constant", "delay"), ok)
                                                                   if not o)) + ".")


def sim_claims(params: Params) -> dict:
    """Computed verdicts of CUR-SIM-VS-EXP, CYL-SWITCHING, CYL-TRACKING, VEL-SIM, VEL-FIELD,
    VEL-MODEL, and of the deadzone equations DZ-EQ6/7/8 (:func:`.deadzone.deadzone_claims`)."""
    runs = runs_for(params)
    out = dict(deadzone_claims(params))
    # CUR-SIM-VS-EXP
    n = 60
    res = {}
    for filt in (False, True):
        i_sim, t = current_step_runs(params, [params.current.kpi], filt, n, lifted=False, i1=0.5)
        res[filt] = (step_overshoot(i_sim[0], 0, 0.5), float(abs(i_sim[0][-10:] - 0.5).max()))
    ss_ok = res[False][1] <= SS_TOL_CURRENT and res[True][1] <= SS_TOL_CURRENT
    more = res[True][0] > res[False][0]
    out["CUR-SIM-VS-EXP"] = {
        "verdict": "reproduced-with-interpretation" if ss_ok and more else "discrepancy",
        "paper": "Simulated current tracking agrees with the experiment; feedback eliminates steady-state error; the experiment overshoots more than the simulation.",
        "computed": (f"steady-state error {res[False][1]:.1e} A (model as analysed), {res[True][1]:.1e} A (filter kept); "
                     f"overshoot {res[False][0]:.1%} without the filter, {res[True][0]:.1%} with it"),
        "note": ("no experimental trace is given, so agreement with Fig. 12 is not checkable; what a simulation decides: "
                 "zero steady-state error, and the hardware's anti-aliasing filter (left out of Fig. 5) raises the "
                 "overshoot, which accounts for the experiment's larger overshoot better than the paper's fast-tuning remark")
        if ss_ok and more else "the filter does not raise the overshoot, or a steady-state error remains",
    }
    sw = switching_metrics(runs)
    osc_b1, osc_sw = sw["branch1"]["oscillates"], sw["switched"]["oscillates"]
    out["CYL-SWITCHING"] = {
        "verdict": _verdict(osc_b1 and not osc_sw, True),
        "paper": "Switching from branch 1 to branch 2 or 3 near the setpoint removes the oscillation about the setpoint that branch 1 alone shows.",
        "computed": (f"branch 1 alone: circuit changes {[w['circuit_changes'] for w in sw['branch1']['windows']]}, "
                     f"p-p {[round(w['ptp'], 3) for w in sw['branch1']['windows']]} mm; switched: "
                     f"{[w['circuit_changes'] for w in sw['switched']['windows']]}, "
                     f"p-p {[round(w['ptp'], 3) for w in sw['switched']['windows']]} mm"),
        "note": ("with the assumed valve (15 ms spool lag, currents of paper.toml) and the consistent inversions; "
                 "'oscillation' read as repeated changes of solenoid while holding a setpoint, with a "
                 f"peak-to-peak position above {OSC_MIN_PTP_MM} mm"),
    }
    tm = tracking_metrics(runs)
    # 'jumps sharply across the deadzones': at least the width of the blocked band 2A
    jump_min = float(params.cylinder.valve.i_ap - params.cylinder.valve.i_at)
    ok = (tm["max_ss"] <= 1.0 and tm["discontinuities"] == 0 and tm["branches"] == [1, 2, 3, 4]
          and tm["jump"] >= jump_min)
    out["CYL-TRACKING"] = {
        "verdict": _verdict(ok, True),
        "paper": "The cylinder tracks its reference with +/-1 mm steady-state error, smoothly, with no visible discontinuity when the branch changes; the valve current setpoint jumps sharply across the deadzones.",
        "computed": (f"steady-state error before each setpoint change {[round(x, 3) for x in tm['steady_state']]} mm "
                     f"(max {tm['max_ss']:.3f}); branches used {tm['branches']}; {tm['discontinuities']} of {tm['n_changes']} "
                     f"branch changes with a jump or reversal of the position; the current setpoint jumps up to {tm['jump']:.2f} A"),
        "note": (f"a simulation with assumed valve and branch 2/3 gains, not the experiment; a discontinuity = the "
                 f"position moves more across the 20 Hz sample of the change than on either side (+ resolution) or "
                 f"reverses there; the speed does change at 1 -> 2/3 (per-sample motion changes by up to "
                 f"{tm['kink']:.2f} mm: the end of the fast approach); the current jump must exceed "
                 f"{jump_min:g} A (the blocked band iAp - iAt); steady state = max |e| over the last 1 s before each change"),
    }
    vm = velocity_step_metrics(runs)
    s0 = vm["steps"][0]
    # 'zero' steady-state error: within specs.velocity_steady_state_error or the speed step of one position-resolution step
    ss_tol = velocity_steady_state_limit(params, s0["to"])
    ok = s0["settles"] and s0["overshoot"] < float(params.specs.velocity_overshoot) and s0["ss"] <= ss_tol
    model = loops.velocity_loop(params, delay="exact")
    os_model = step_overshoot(model_step(model, 600), 0.0, 1.0)
    os_quiet = velocity_step_metrics(Runs(quiet_params(params)))["steps"][0]["overshoot"]
    os_quiet_txt = f"{os_quiet:.2%}" if os_quiet is not None else "no settled response"

    def _os(x: dict, digits: int) -> str:
        return f"overshoot {x['overshoot']:.{digits}%}" if x["settles"] else "does not settle"
    out["VEL-SIM"] = {
        "verdict": _verdict(ok, True),
        "paper": "Undisturbed simulation without sensor noise: tracks with less than 3% overshoot, zero steady-state error, smooth response.",
        "computed": (f"0 -> {s0['to']:g} km/h: {_os(s0, 2)}, steady-state error {s0['ss']:.2e} of the setpoint (tolerance {ss_tol:.1e}); "
                     + "; ".join(f"{s['from']:g} -> {s['to']:g}: {_os(s, 1)}" for s in vm["steps"][1:])),
        "note": (f"the step from rest to the field speed (the experiment's reference) in the reference cascade "
                 f"decides; the paper's own simulation model (Eq. 14 on Gv with the delay, linear) overshoots "
                 f"{os_model:.2%}, so the printed < 3 % holds for the model; the cascade sits near the threshold "
                 f"({os_quiet_txt} with the PWM dither off), so this verdict is sensitive to the assumed hardware"),
    }
    f = field(runs)
    sens = field_sensitivity(runs)
    ok = abs(f["closed_band"] - float(params.sim.terrain.closed_loop_error)) <= float(params.sim.terrain.error_tolerance)
    out["VEL-FIELD"] = {
        "verdict": "reproduced-with-interpretation" if ok else "discrepancy",
        "paper": "On the asphalt / gravel-grass / gully / hill path the vehicle tracks 11.3 km/h within about +/-0.5 km/h (+/-4%); with the cylinder held constant the error is about +/-2.4 km/h (+/-21%).",
        "computed": (f"terrain calibrated on the uncontrolled run to {f['open_band']:.1%} (scale {f['scale']:.4f}); "
                     f"closed loop predicted {f['closed_band']:.1%} (peak {f['closed_peak']:.1%}, rms {f['closed_rms']:.1%}) "
                     f"against {params.sim.terrain.closed_loop_error:.0%} +/- {params.sim.terrain.error_tolerance:.0%}"),
        "note": ("calibrate one, predict the other; the terrain's shape is assumed (Fig. 17 is not to scale): with grade "
                 "changes rounded over " + ", ".join(f"{l:g} m the prediction is {b:.1%}" for l, b in sens)
                 + f" (configured {params.sim.terrain.transition_length:g} m)"),
    }
    idr = identification(runs)
    tv = params.velocity.sample_time
    g_ok = abs(idr["gain"] - params.velocity.plant_gain) <= ID_GAIN_TOL * params.velocity.plant_gain
    tau_ok = abs(idr["tau"] - params.velocity.time_constant) <= ID_TAU_TOL * params.velocity.time_constant
    d_ok = abs(idr["delay_samples"] - int(round(params.velocity.delay / tv))) <= ID_DELAY_SAMPLES
    out["VEL-MODEL"] = {
        "verdict": _verdict(g_ok and tau_ok and d_ok, True),
        "paper": "First-order-plus-delay model Gv(s) = 6 e^(-0.15 s)/(0.85 s + 1) from cylinder reference to filtered velocity; fit index kappa = 78.9 (Eq. 13).",
        "computed": (f"re-identified from the simulated cascade: gain {idr['gain']:.2f}, time constant {idr['tau']:.3f} s, "
                     f"delay {idr['delay']:.3f} s ({idr['delay_samples']} samples); kappa {idr['kappa_id']:.1f} (identified), "
                     f"{idr['kappa_paper']:.1f} (paper's Gv)"),
        "note": ("the first-order-plus-delay structure fits the cascade (kappa of the paper's Gv on simulated data); the "
                 "drivetrain is an assumption chosen for this, so the printed kappa 78.9 (noisy vehicle data) is not "
                 "checkable by a noise-free simulation. " + _gv_cascade_note(params, runs)),
    }
    return out
