"""The analyses' predictions checked by running the reference implementation.

Validation compares the implementation (:mod:`windrower_verify.sim`) with the analyses
(:mod:`windrower_verify.models`, :mod:`windrower_verify.analysis`), so it sits above both.
:func:`validate` returns the ``validation`` list of the results document (id, analysis,
simulation, agrees, note); the metrics it computes also decide the simulation claims
(:mod:`windrower_verify.claims.simulation`).  Every number comes from a run or from :mod:`..models.loops`;
tolerances are the module constants below, each with its reason.  Every entry with a run
also carries that run's sustained oscillation after settling (:func:`run_oscillation`:
amplitude and frequency of the current, cylinder position and speed tracking errors it has),
printed in its note.

Runs shared by several entries are computed once per call (and for the last two
configurations, so that ``validate`` followed by ``sim_claims`` on the same parameters
runs them once).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace

import control as ct
import numpy as np

from ..config import Params, config_hash
from ..specs import velocity_steady_state_limit
from ..models import loops, plants
from ..sim import cascade, identify, scenarios

# ---- tolerances (fractions of the step unless stated)
LINEAR_MATCH_TOL = 0.01     # exact discretisation on both sides: only rounding separates them
BOUND_MARGIN = 0.02         # 'just below / just above' the bound: +/-2 % of the gain
HARDWARE_MATCH_TOL = 0.10   # loops whose hardware (current loop, spool, valve) the analysis drops
ID_GAIN_TOL = 0.10          # identified Gv gain within 10 % of 6
ID_TAU_TOL = 0.25           # identified time constant within 25 % of 0.85 s
ID_DELAY_SAMPLES = 1        # identified delay within one velocity sample of 0.15 s (velocity.delay_rel_uncertainty)
SS_TOL_CURRENT = 0.005      # A: 'feedback eliminates steady-state errors'
OSC_MIN_SWITCHES = 2        # circuit changes in a hold window that make 'oscillation' ...
OSC_MIN_PTP_MM = 0.1        # ... with a visible amplitude: peak-to-peak above two 0.05 mm resolution steps
LC_MIN_AMPLITUDE_A = 0.02   # A: a sustained coil-current oscillation (dither off) above 4 % of the 0.55 A operating point
LC_SUSTAINED = 0.8          # ... 'sustained': the last quarter's amplitude at least 0.8 of the quarter before
LC_HOLD_S = 5.0             # s: the hold the oscillation is measured on (the last half)
LC_MIN_AMPLITUDE_MM = 0.01  # mm: a sustained position oscillation, a fifth of the 0.05 mm resolution step
LC_POSITION_HOLD_S = 30.0   # s: the cylinder hold at 5 mm the quantisation cycle is measured on
OSC_ROUNDING = 1e-9         # an amplitude below this fraction of the reference (or of 1) is rounding: 0
STEP_OSC_S = 3.0            # s: the current steps run on this long, their sustained oscillation measured on the last half


# --------------------------------------------------------------------------- helpers

def _spectral_radius(loop: loops.LoopModel, k: float) -> float:
    return float(np.max(np.abs(loop.poles(k))))


def linear_bound(loop: loops.LoopModel, k_start: float | None = None, rel: float = 1e-6) -> float:
    """Smallest gain above ``k_start`` (default the configured gain) where a pole leaves |z| < 1."""
    lo = loop.gain if k_start is None else k_start
    if not (math.isfinite(lo) and lo > 0):
        lo = 1e-6  # a zero, negative or non-finite start: search up from a small positive gain
    tries = 0
    while _spectral_radius(loop, lo) >= 1.0:  # an unstable design: search from below
        lo *= 0.5
        tries += 1
        if tries > 60:
            return math.nan
    hi = lo * 1.25
    while _spectral_radius(loop, hi) < 1.0:
        lo, hi = hi, hi * 1.25
        if hi > 1e9:
            return math.inf
    while hi - lo > rel * hi:
        mid = 0.5 * (lo + hi)
        if _spectral_radius(loop, mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def model_step(loop: loops.LoopModel, n: int, k: float | None = None) -> np.ndarray:
    """The closed loop's unit step response at its first ``n`` samples (``n >= 1``).

    python-control reads a time vector of one element as a final time (and then fails on
    it), so a window holding a single sample of a slow loop (``cylinder.sample_time = 10``
    in an 8 s run) is computed on two samples and cut to one.  ``n < 1`` (a window shorter
    than any sample) is a ValueError, which :func:`_guarded` reports as not decided."""
    n = int(n)
    if n < 1:
        raise ValueError(f"the comparison window holds no sample of the loop (sample time {loop.dt:g} s)")
    cl = loop.closed_loop(k)
    t = np.arange(max(n, 2)) * loop.dt
    return np.asarray(ct.step_response(cl, T=t).outputs).reshape(-1)[:n]


def step_overshoot(y: np.ndarray, y0: float, y1: float) -> float:
    step = y1 - y0
    return float(max(np.max((y - y0) / step) - 1.0, 0.0))


def band_settling_time(t: np.ndarray, y: np.ndarray, y0: float, y1: float, band: float = 0.05) -> float:
    err = np.abs((y - y1) / (y1 - y0))
    out = np.nonzero(err > band)[0]
    if len(out) == 0:
        return 0.0
    if out[-1] + 1 >= len(t):
        return math.inf
    return float(t[out[-1] + 1] - t[0])


def _pole_settling(poles: np.ndarray, dt: float, band: float = 0.05) -> float:
    """Envelope settling time of the slowest pole (the same rule as analysis.poles)."""
    from ..analysis.poles import dominant_pole, envelope_settling
    return envelope_settling(dominant_pole(np.asarray(poles)), dt, band)


class Runs:
    """Memo of the runs one configuration shares (``memo``: shared by every :func:`runs_for`
    of the same configuration; under a step's tracing a run taken from it charges the step
    with the keys the run read, :func:`windrower_verify.cache.memo`)."""

    def __init__(self, params: Params, memo: dict | None = None):
        self.params = params
        self.memo: dict = {} if memo is None else memo

    def get(self, key, fn):
        from ..cache import memo
        return memo(self.memo, key, self.params, fn, size=1 << 30)


_CACHE: "OrderedDict[str, dict]" = OrderedDict()


def runs_for(params: Params) -> Runs:
    """The runs of ``params``' configuration (the last two configurations' runs kept)."""
    from ..cache import untraced
    key = config_hash(untraced(params))
    if key not in _CACHE:
        _CACHE[key] = {}
        while len(_CACHE) > 2:
            _CACHE.popitem(last=False)
    return Runs(params, _CACHE[key])


#: Entries whose 'analysis' side is the paper's identified model or printed experiment
#: (Gv of Eq. 12, the field test) rather than the suite's own analysis of the configured
#: loops: their disagreement is a finding about the paper (the claims ledger reports it),
#: so the gate reports them without gating on them ("gating": false).
PAPER_COMPARISONS = frozenset({"VEL-STEP-POLES", "VEL-GV-ID", "VEL-GV-CASCADE", "VEL-FIELD-SIM"})


#: What a gating entry found, one-sided (issue 21): the implementation is as predicted
#: within the stated tolerance ("agrees"), more stable, faster or with less overshoot than
#: predicted ("conservative": the analysis errs on the safe side, reported, not gated), or
#: less stable, slower or overshooting more ("optimistic": a risk on the machine, the gate
#: fails).  A paper comparison (:data:`PAPER_COMPARISONS`) "agrees" or "differs".
AGREES, CONSERVATIVE, OPTIMISTIC, DIFFERS = "agrees", "conservative", "optimistic", "differs"
FINDINGS = (AGREES, CONSERVATIVE, OPTIMISTIC, DIFFERS)


@dataclass(frozen=True)
class ValidationEntry:
    """One prediction of the analyses checked on the reference implementation.

    ``gating`` is False for the entries whose other side is the paper's identified model or
    experiment (:data:`PAPER_COMPARISONS`): findings about the paper, reported, not gated.
    ``finding`` is one of :data:`FINDINGS`; ``agrees`` is False exactly when the finding is
    "optimistic" (or "differs" for a paper comparison).  ``keys`` are the configuration keys
    the entry depends on (the gate blames the first one a configuration changes).  ``value``
    and ``sense`` give the entry's figure for a waiver: ``sense`` "min" (the figure may not
    fall below a waiver's limit) or "max" (may not rise above it); None where there is none."""

    id: str
    analysis: str
    simulation: str
    agrees: bool
    note: str
    gating: bool
    error: str | None = None   # the runs or the analysis failed numerically: not decided
    finding: str = AGREES
    keys: tuple = ()
    value: float | None = None
    sense: str | None = None
    oscillation: dict | None = None   # the sustained oscillation after settling of the entry's run (run_oscillation)

    def __getitem__(self, name: str):
        return self.to_dict()[name]

    def to_dict(self) -> dict:
        d = {"id": self.id, "analysis": self.analysis, "simulation": self.simulation, "agrees": self.agrees,
             "note": self.note, "gating": self.gating, "finding": self.finding, "keys": list(self.keys),
             "value": self.value, "sense": self.sense}
        if self.error is not None:
            d["error"] = self.error
        if self.oscillation is not None:
            d["oscillation"] = self.oscillation
        return d


#: Numerical failures of a valid but extreme configuration (a gain of 0, a loop unstable at
#: every gain): the entries they touch are reported as not decided, never as a traceback.
NUMERIC_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError, FloatingPointError)


def _guarded(group: str, fn) -> list:
    try:
        return list(fn())
    except NUMERIC_ERRORS as exc:
        return [ValidationEntry(group, "not computed", "not computed", False,
                                "the analysis or the reference implementation failed numerically on this "
                                "configuration, so these predictions were not checked", group not in PAPER_COMPARISONS,
                                f"{type(exc).__name__}: {exc}", OPTIMISTIC, _keys_of(group))]


def _keys_of(id_: str) -> tuple:
    """The configuration keys an entry depends on (blame order), from the catalogue: the
    loop it checks first, then the hardware the implementation adds."""
    from .. import catalogue
    cur = catalogue.get("current.with_filter").keys + ("sim.current.measurement_filter",)
    b1 = catalogue.get("cylinder.branch1.A").keys + ("cylinder.plant.kb1",)
    vel = catalogue.get("velocity.with_delay").keys
    fam = id_.split("-")[0]
    if id_ == "CYL-SWITCHING-SIM":
        return tuple(catalogue.cylinder_keys())
    if id_ == "LC-CURRENT-PWM":   # the current loop under PWM saturation
        return cur + ("sim.current.u_max",)
    if id_ == "LC-POSITION-QUANT":   # branch 1 with the position quantiser
        return b1 + ("sim.cylinder.position_resolution",)
    if fam == "CUR":
        return cur
    if fam == "CYL":
        return b1 + tuple(k for k in cur if k not in b1)
    if fam == "VEL":
        return vel
    return ()


def _entry(id_, analysis, simulation, finding, note, *, value=None, sense=None, oscillation=None) -> ValidationEntry:
    if isinstance(finding, (bool, np.bool_)):  # a paper comparison: agrees or differs
        finding = bool(finding)
        finding = AGREES if finding else DIFFERS
    if finding not in FINDINGS:
        raise ValueError(f"finding must be one of {FINDINGS}, not {finding!r}")
    gating = id_ not in PAPER_COMPARISONS
    agrees = finding in (AGREES, CONSERVATIVE)
    if oscillation is not None:
        note = f"{note}{' ' if str(note).endswith('.') else '. '}{oscillation_text(oscillation)}."
    return ValidationEntry(str(id_), str(analysis), str(simulation), agrees, str(note), gating, None, finding,
                           _keys_of(str(id_)), None if value is None or not math.isfinite(value) else float(value),
                           sense, oscillation)


# --------------------------------------------------------------------------- sustained oscillation per run

#: signal -> (unit, the spec key of its amplitude): the signals whose sustained oscillation
#: after settling each validation run measures (the same specs as the gate's limit-cycle
#: checks of the cascade, spec.cascade.limit_cycle.*).
RUN_OSC_SIGNALS = {"current": ("A", "limit_cycle_current_a"), "cylinder": ("mm", "limit_cycle_cylinder_mm"),
                   "velocity": ("km/h", "limit_cycle_velocity_kmh")}


def run_oscillation(run: str, t, signals: dict, window, *, gated: bool) -> dict:
    """The sustained oscillation of one validation run after settling: for each signal
    (``name -> (measured, reference)``, names of :data:`RUN_OSC_SIGNALS`) the amplitude and
    frequency (:func:`windrower_verify.sim.identify.oscillation`) of its tracking error over
    ``window`` = (t0, t1) s, or ``diverges`` (the run leaves :data:`DIVERGENCE_FACTOR` times
    its reference, or is not finite) with no figure.  ``gated``: the run has the configured
    gains and hardware (dither off), so an oscillation above the spec is one the machine shows."""
    t = np.asarray(t, float)
    t0, t1 = float(window[0]), float(window[1])
    w = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    out = {"run": str(run), "window": [t0, t1], "gated": bool(gated), "signals": {}}
    for name, (x, ref) in signals.items():
        unit, spec = RUN_OSC_SIGNALS[name]
        x = np.asarray(x, float)
        r = np.broadcast_to(np.asarray(ref, float), x.shape)
        div = _diverges(x, max(float(np.max(np.abs(r))) if r.size else 0.0, 1e-9))
        amp, freq = identify.oscillation(t[w], (x - r)[w])
        a, f = float(amp[0]), float(freq[0])
        if math.isfinite(a) and a <= OSC_ROUNDING * max(float(np.max(np.abs(r))) if r.size else 0.0, 1.0):
            a, f = 0.0, 0.0      # rounding about the setpoint, not an oscillation
        bad = bool(div or not math.isfinite(a))
        out["signals"][name] = {"unit": unit, "spec": f"specs.{spec}", "diverges": bad,
                                "amplitude": None if bad else a,
                                "frequency_hz": None if bad or not math.isfinite(f) else f}
    return out


def oscillation_text(rec: dict) -> str:
    """'sustained oscillation after settling (RUN, t = a .. b s): current 0.001 A at 20 Hz, ...'."""
    parts = []
    for name, m in rec["signals"].items():
        if m["diverges"]:
            parts.append(f"{name} diverges (no amplitude)")
        else:
            f = m["frequency_hz"]
            parts.append(f"{name} {m['amplitude']:.3g} {m['unit']}" + (f" at {f:.3g} Hz" if f and m["amplitude"] > 0
                                                                       else ""))
    t0, t1 = rec["window"]
    return (f"Sustained oscillation after settling ({rec['run']}, t = {t0:g} .. {t1:g} s; amplitude of the tracking "
            f"error): " + ", ".join(parts))


def oscillation_over_spec(rec: dict, specs) -> list[str]:
    """The signals of a run record whose oscillation exceeds its ``specs.limit_cycle_*``
    amplitude (or that diverge), as 'current 0.19 A above 0.05 A (specs.limit_cycle_current_a)'."""
    out = []
    for name, m in rec["signals"].items():
        lim = float(getattr(specs, m["spec"].removeprefix("specs.")))
        if m["diverges"]:
            out.append(f"{name} diverges")
        elif m["amplitude"] > lim:
            out.append(f"{name} {m['amplitude']:.3g} {m['unit']} above {lim:g} {m['unit']} ({m['spec']})")
    return out


def one_sided(worse_by: float, better_by: float, tol: float) -> str:
    """The finding of a comparison: "optimistic" when the implementation is worse than the
    prediction by more than ``tol`` (``worse_by`` > tol), else "conservative" when it is
    better by more than ``tol``, else "agrees"."""
    if not (worse_by <= tol):          # NaN counts as worse: not shown to be safe
        return OPTIMISTIC
    if better_by > tol:
        return CONSERVATIVE
    return AGREES


def bound_finding(b_impl: float, b_model: float, tol: float) -> str:
    """An implementation's stability bound against the analysis' (relative tolerance ``tol``):
    lower is optimistic (the analysis promises gains the machine does not tolerate), higher
    conservative."""
    if not (math.isfinite(b_impl) and math.isfinite(b_model) and b_model > 0):
        return OPTIMISTIC
    r = b_impl / b_model
    return one_sided(1.0 - r, r - 1.0, tol)


def bracket_finding(conv_lo: bool, conv_hi: bool) -> str:
    """Runs just below and just above an analysis' bound: diverging below it is optimistic,
    converging above it conservative."""
    if not conv_lo:
        return OPTIMISTIC
    return CONSERVATIVE if conv_hi else AGREES


def _poles_text(poles) -> str:
    """Poles, one of each conjugate pair, the one of largest magnitude first (for an
    unstable loop: the one outside the unit circle leads)."""
    p = np.asarray(poles, dtype=complex)
    p = sorted(p[np.imag(p) >= -1e-12], key=lambda z: (-abs(z), -z.imag))
    return ", ".join(f"{z.real:.3f}+/-{abs(z.imag):.3f}j" if abs(z.imag) > 1e-12 else f"{z.real:.3f}" for z in p)


def _outside(poles) -> str:
    p = np.asarray(poles, dtype=complex)
    return f"unstable: a pole of magnitude {float(np.max(np.abs(p))):.3f} lies outside the unit circle"


def _step_text(y: np.ndarray, t: np.ndarray, y0: float, y1: float, unit: str) -> tuple[str, bool]:
    """(overshoot and 5 % settling of a response, or what it does instead; whether it
    settles).  A diverging or non-settling response gets no overshoot or settling figure."""
    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)) or np.max(np.abs(y - y0)) > DIVERGENCE_FACTOR * abs(y1 - y0):
        return "does not settle: the response diverges", False
    ts = band_settling_time(t, y, y0, y1)
    if not math.isfinite(ts):
        tail = y[int(0.8 * len(y)):]
        return (f"does not settle: it stays outside the 5 % band, {float(np.ptp(tail)):.3g} {unit} peak to peak "
                f"over the last 20 % of the run"), False
    return f"overshoot {step_overshoot(y, y0, y1):.1%}, 5% settling {ts:.3f} s", True


# --------------------------------------------------------------------------- current loop

def quiet_params(params: Params, **extra) -> Params:
    over = {"sim.current.dither_amplitude": 0.0}
    over.update(extra)
    return params.with_overrides(over)


_LIFT = {"UMAX_I": 1e9, "UMIN_I": -1e9}


def current_step_runs(params: Params, kpis, filt: bool, n: int, i0=0.5, i1=0.55, lifted=True):
    ref = np.full(n, i1)
    ref[:1] = i1
    base = quiet_params(params, **{"sim.current.measurement_filter": filt})
    batch = [base.with_overrides({"current.kpi": float(k)}) for k in kpis]
    r = cascade.run_batch(batch, "current", ref, overrides_rows=_LIFT if lifted else None)
    return r["i"], r.t


def measured_current_oscillation(params: Params) -> dict:
    """The implementation's coil-current oscillation about the A-side cracking current (the
    operating point of region 1A at rest): a hold of LC_HOLD_S s with the dither off; the
    amplitude (half peak to peak) and the FFT peak frequency over the last half."""
    tc = float(params.current.sample_time)
    n = int(round(LC_HOLD_S / tc))
    i_ap = float(params.cylinder.valve.i_ap)
    r = cascade.run_batch(quiet_params(params), "current", np.full(n, i_ap))
    i = r["i_true"][0]
    q = n // 4
    last, prev = i[-q:], i[-2 * q:-q]
    rec = run_oscillation(f"current hold at {i_ap:g} A, dither off", r.t, {"current": (r["i"][0], i_ap)},
                          (float(r.t[n // 2]), float(r.t[-1])), gated=False)
    if not np.all(np.isfinite(i)):
        return {"amplitude": math.inf, "frequency_hz": None, "sustained": True, "record": rec}
    amp, amp_prev = 0.5 * float(np.ptp(last)), 0.5 * float(np.ptp(prev))
    x = i[n // 2:] - np.mean(i[n // 2:])
    spec = np.abs(np.fft.rfft(x))
    f = np.fft.rfftfreq(len(x), tc)
    sustained = amp > LC_MIN_AMPLITUDE_A and amp >= LC_SUSTAINED * amp_prev
    return {"amplitude": amp, "frequency_hz": float(f[1 + int(np.argmax(spec[1:]))]), "sustained": bool(sustained),
            "record": rec}


def current_limit_cycle_entry(runs: Runs) -> ValidationEntry:
    """LC-CURRENT-PWM: the describing function's prediction of the current loop's limit cycle
    under PWM saturation (:func:`windrower_verify.analysis.limit_cycles.current_saturation`)
    against the implementation's measured oscillation; one-sided: it may not miss one."""
    from ..analysis.limit_cycles import current_saturation
    params = runs.params
    lc = current_saturation(params)
    m = runs.get("lc-current", lambda: measured_current_oscillation(params))
    if lc.exists:
        ana = (f"describing function: a limit cycle of {lc.amplitude:.3f} A (coil current, fundamental) at "
               f"{lc.frequency_hz:.2f} Hz ({lc.gain_key} = {lc.gain:g} above the bound {lc.critical_gain:.4g}; duty "
               f"amplitude {lc.input_amplitude:.3g} against the saturation level {lc.level:.3g})")
    else:
        ana = (f"describing function: no limit cycle ({lc.gain_key} = {lc.gain:g} below the bound "
               f"{lc.critical_gain:.4g}: N(A) <= 1 cannot balance)" if lc.critical_gain is not None else
               "describing function: no limit cycle (no complex-pair crossing)")
    if m["sustained"]:
        sim = f"sustained oscillation of {m['amplitude']:.3f} A (half peak to peak) at {m['frequency_hz']:.2f} Hz"
        if lc.exists and math.isfinite(m["amplitude"]):
            sim += (f"; prediction off by {abs(lc.amplitude - m['amplitude']) / m['amplitude']:.1%} in amplitude, "
                    f"{abs(lc.frequency_hz - m['frequency_hz']):.2f} Hz in frequency")
    else:
        sim = f"no sustained oscillation (amplitude {m['amplitude']:.2g} A over the last {LC_HOLD_S / 4:g} s)"
    agrees = lc.exists or not m["sustained"]
    return _entry("LC-CURRENT-PWM", ana, sim, agrees,
                  f"one-sided: the analysis may not miss an oscillation the implementation shows; hold at "
                  f"cylinder.valve.i_ap = {float(params.cylinder.valve.i_ap):g} A on solenoid A, dither off, "
                  f"{LC_HOLD_S:g} s; 'sustained' = above {LC_MIN_AMPLITUDE_A:g} A and not decaying (last quarter at "
                  f"least {LC_SUSTAINED:g} of the one before). {lc.method}.", oscillation=m["record"])


def converges(e: np.ndarray, tol: float) -> bool:
    n = len(e)
    tail = np.abs(e[int(0.8 * n):])
    return bool(np.all(np.isfinite(tail)) and np.max(tail) < tol)


def current_entries(runs: Runs) -> list[ValidationEntry]:
    params = runs.params
    out = current_step_entries(runs)
    lin = loops.current_loop(params, with_filter=False)
    out.append(current_limit_cycle_entry(runs))
    return out + current_bound_entries(runs, lin)


def current_step_entries(runs: Runs) -> list[ValidationEntry]:
    """CUR-STEP-POLES and CUR-STEP-FILTER: a 0.5 A step of the current loop at its gain
    against Eq. 3 (filter left out, then kept).  One-sided; the hardware loop (filter on)
    also fails where the analysis predicts a settling response and the run keeps a sustained
    oscillation above ``specs.limit_cycle_current_a`` after settling that the model's own
    response does not show over the same window."""
    params = runs.params
    out = []
    lin = loops.current_loop(params, with_filter=False)
    n = 60
    n_long = max(n, int(round(STEP_OSC_S / float(params.current.sample_time))))
    for filt, model, tag in ((False, lin, "CUR-STEP-POLES"), (True, loops.current_loop(params, with_filter=True), "CUR-STEP-FILTER")):
        i_long, t_long = current_step_runs(params, [params.current.kpi], filt, n_long, lifted=False, i1=0.5)
        # the step figures on the first n samples; the sustained oscillation on the last half of the long run
        i_sim, t = i_long[0][:n], t_long[:n]
        osc = run_oscillation(f"0.5 A step, filter {'on' if filt else 'off'}, dither off, {t_long[-1]:.3g} s",
                              t_long, {"current": (i_long[0], 0.5)}, (float(t_long[n_long // 2]), float(t_long[-1])),
                              gated=filt)
        i_mod = 0.5 * model_step(model, n)
        dev = float(np.max(np.abs(i_sim - i_mod)) / 0.5)
        os_sim, os_mod = step_overshoot(i_sim, 0.0, 0.5), step_overshoot(i_mod, 0.0, 0.5)
        ts_sim = band_settling_time(t, i_sim, 0.0, 0.5)
        poles = model.poles()
        pole_txt = _poles_text(poles)
        what = ("Eq. 3 on ZOH(Gs), filter left out as in Fig. 5" if not filt
                else "Eq. 3 on the exact ZOH of Gf(s)Gs(s) (the hardware keeps the filter)")
        sim_txt, sim_settles = _step_text(i_sim, t, 0.0, 0.5, "A")
        rho = float(np.max(np.abs(poles)))
        if rho >= 1.0:
            # an unstable loop has no overshoot or settling time: say what the response does
            finding = AGREES if not sim_settles else CONSERVATIVE
            out.append(_entry(
                tag, f"{what}: poles {pole_txt}: {_outside(poles)}, the response diverges",
                sim_txt, finding,
                ("the implementation does not settle either" if finding == AGREES else
                 "the implementation settles where the analysis predicts divergence: the analysis is conservative "
                 "here") + f"; 0.5 A step on solenoid A, dither off, {n} samples.", oscillation=osc))
            continue
        ts_mod = band_settling_time(t, i_mod, 0.0, 0.5)
        if not sim_settles:
            finding, why = OPTIMISTIC, "the analysis predicts a settling response, the implementation does not settle"
        else:
            # one-sided: more overshoot or slower settling than predicted is the risk
            worse = max(os_sim - os_mod, (ts_sim - ts_mod - model.dt) / max(ts_mod, model.dt))
            better = max(os_mod - os_sim, (ts_mod - ts_sim - model.dt) / max(ts_mod, model.dt))
            finding = one_sided(worse, better, LINEAR_MATCH_TOL)
            why = {AGREES: "the implementation overshoots and settles as predicted",
                   CONSERVATIVE: "the implementation overshoots less or settles faster than predicted (the analysis "
                                 "is conservative here)",
                   OPTIMISTIC: "the implementation overshoots more or settles slower than predicted"}[finding]
        over = oscillation_over_spec(osc, params.specs) if osc["gated"] else []
        if over:
            # one-sided: only an oscillation the model's own response does not show in the window
            m_osc = run_oscillation("the model's step", t_long, {"current": (0.5 * model_step(model, n_long), 0.5)},
                                    osc["window"], gated=False)
            if oscillation_over_spec(m_osc, params.specs):
                over = []
        if over:
            # the analysis predicts a settling response; the hardware loop keeps oscillating after it
            why = ((why + "; and it keeps" if finding == OPTIMISTIC else
                    "the analysis predicts a settling response, the implementation keeps")
                   + " a sustained oscillation after settling: " + ", ".join(over))
            finding = OPTIMISTIC
        out.append(_entry(
            tag,
            f"{what}: poles {pole_txt}, overshoot {os_mod:.1%}, 5% settling {ts_mod:.3f} s of the model's step "
            f"({_pole_settling(poles, model.dt):.3f} s from the pole radius)",
            sim_txt, finding,
            f"{why}; 0.5 A step on solenoid A, dither off"
            + (f"; max deviation of the sampled measured current from the model's step response {dev:.2e} of the "
               f"step; tolerance {LINEAR_MATCH_TOL:g} (of the step on the overshoot, relative on the settling time, "
               "plus one sample)" if sim_settles else ""),
            value=os_sim - os_mod if sim_settles else None, sense="max", oscillation=osc))
    return out


def current_bound_entries(runs: Runs, lin) -> list[ValidationEntry]:
    """CUR-BOUND and CUR-BOUND-FILTER: the current loop's stability bounds on the implementation."""
    params = runs.params
    out = []
    # stability bound without the filter (the paper's analysis) and the implementation's own
    b_lin = linear_bound(lin)
    rad_lo = _spectral_radius(lin, (1 - BOUND_MARGIN) * b_lin)
    nb = int(min(max(3.0 * math.log(1e-4) / math.log(rad_lo), 100), 20000))
    i_b, _ = current_step_runs(params, [(1 - BOUND_MARGIN) * b_lin, (1 + BOUND_MARGIN) * b_lin], False, nb)
    conv_lo = converges(i_b[0] - 0.55, 1e-3 * 0.55)
    conv_hi = converges(i_b[1] - 0.55, 1e-3 * 0.55)
    t_b = np.arange(nb) * float(params.current.sample_time)
    osc_b = run_oscillation(f"Kpi = {(1 - BOUND_MARGIN) * b_lin:.2f} (below the bound), filter off, PWM limits lifted",
                            t_b, {"current": (i_b[0], 0.55)}, (float(t_b[nb // 2]), float(t_b[-1])), gated=False)
    out.append(_entry(
        "CUR-BOUND",
        f"Eq. 3 on ZOH(Gs) is stable for Kpi < {b_lin:.3f} (bisection on the poles of models.loops.current_loop)",
        f"Kpi = {(1 - BOUND_MARGIN) * b_lin:.2f}: {'converges' if conv_lo else 'does not converge'}; "
        f"Kpi = {(1 + BOUND_MARGIN) * b_lin:.2f}: {'converges' if conv_hi else 'diverges'} ({nb} steps, filter off, PWM limits lifted)",
        bracket_finding(conv_lo, conv_hi),
        {AGREES: "the implementation changes from converging to diverging at the analysis' bound",
         CONSERVATIVE: "the implementation still converges above the analysis' bound (the analysis is "
                       "conservative here)",
         OPTIMISTIC: "the implementation does not converge below the analysis' bound"}[bracket_finding(conv_lo, conv_hi)]
        + "; converged = error below 0.1 % of the reference over the last 20 % of the run.", oscillation=osc_b))
    exact = loops.current_loop(params, with_filter=True)
    b_exact = linear_bound(exact)
    kept: list = []
    b_impl = implementation_current_bound(params, b_exact, keep=kept)
    osc_f = kept[-1] if kept else None
    out.append(_entry(
        "CUR-BOUND-FILTER",
        f"with the anti-aliasing filter kept: Kpi < {b_exact:.3f} (models.loops.current_loop(with_filter=True), "
        f"the exact ZOH of Gs Gf)",
        f"the implementation (filter on the measurement) converges up to Kpi = {b_impl:.3f} (bisection on runs)",
        bound_finding(b_impl, b_exact, BOUND_MARGIN),
        _bound_note(b_impl, b_exact, "Kpi") + "; "
        f"the hardware's bound is {b_exact / b_lin:.0%} of the paper's 0 < Kpi < 56 reading ({b_lin:.2f}); "
        f"at Kpi = {params.current.kpi:g} the filtered loop has pole radius {_spectral_radius(exact, params.current.kpi):.3f} "
        f"against {_spectral_radius(lin, params.current.kpi):.3f} without the filter.",
        value=b_impl / b_exact, sense="min", oscillation=osc_f))
    return out


def _bound_note(b_impl: float, b_model: float, sym: str) -> str:
    """The sentence of a bound comparison, from the case at hand."""
    f = bound_finding(b_impl, b_model, BOUND_MARGIN)
    r = b_impl / b_model if b_model else math.nan
    if f == OPTIMISTIC:
        return (f"the implementation's bound is {r:.0%} of the analysis' ({sym} {b_impl:.1f} against {b_model:.1f}), "
                f"below it by more than {BOUND_MARGIN:.0%}: the analysis promises gains the machine does not tolerate")
    if f == CONSERVATIVE:
        return (f"the implementation tolerates more gain than the analysis ({sym} {b_impl:.1f} against "
                f"{b_model:.1f}, {r:.0%}): the analysis is conservative here, no risk")
    return f"the implementation's bound is within {BOUND_MARGIN:.0%} of the analysis' ({r:.1%})"


def implementation_current_bound(params: Params, guess: float, keep: list | None = None) -> float:
    """Bisection on runs (filter on, PWM limits lifted): 6000-step runs, converged = error
    below 1 % of the reference over the last 20 %.  ``keep`` (a list) gets the sustained
    oscillation (:func:`run_oscillation`) of each converging run, the largest gain last."""
    lo, hi = 0.5 * guess, 1.5 * guess
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        i_b, t_b = current_step_runs(params, [mid], True, 6000)
        if converges(i_b[0] - 0.55, 1e-2 * 0.55):
            lo = mid
            if keep is not None:
                keep.append(run_oscillation(f"Kpi = {mid:.3f} (the largest converging gain of the bisection), filter "
                                            "on, PWM limits lifted", t_b, {"current": (i_b[0], 0.55)},
                                            (float(t_b[3000]), float(t_b[-1])), gated=False))
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------- cylinder loop

def _cyl_runs(params: Params, kcps, step: float, duration: float, ideal: bool, linear_plant: bool):
    over = {"sim.switching": False, "sim.current.dither_amplitude": 0.0, "sim.cylinder.position_resolution": 0.0}
    if linear_plant:
        over.update({"cylinder.plant.kb1": float(params.cylinder.plant.ka1), "sim.valve.spring_pressure": 0.0})
    base = params.with_overrides(over)
    batch = [base.with_overrides({"cylinder.branch1.kcp": float(k)}) for k in kcps]
    n = int(round(duration / params.current.sample_time))
    ref = np.full(n, step)
    r = cascade.run_batch(batch, "cylinder", ref, overrides_rows={"IDEAL_CURRENT": 1.0} if ideal else None)
    return r


def cylinder_entries(runs: Runs) -> list[ValidationEntry]:
    params = runs.params
    out = []
    loopA = loops.cylinder_loop(params, 1, "A")
    n_cyl = int(round(params.cylinder.sample_time / params.current.sample_time))
    # step response in region 1, switching disabled, full hardware
    step = 10.0
    r = _cyl_runs(params, [params.cylinder.branch1.kcp], step, 8.0, ideal=False, linear_plant=False)
    osc = run_oscillation("10 mm step, branch 1 only (switching disabled), dither off, 8 s", r.t,
                          {"current": (r["i"][0], r["i_ref"][0]), "cylinder": (r["y"][0], step)},
                          (4.0, float(r.t[-1])), gated=False)
    y_sim = r["y"][0][::n_cyl]
    t = r.t[::n_cyl]
    y_mod = step * model_step(loopA, len(t))
    dev = float(np.max(np.abs(y_sim - y_mod)) / step)
    r_id = _cyl_runs(params, [params.cylinder.branch1.kcp], step, 8.0, ideal=True, linear_plant=True)
    dev_id = float(np.max(np.abs(r_id["y"][0][::n_cyl] - y_mod)) / step)
    poles = loopA.poles()
    ana = f"branch 1 in region 1A (Eq. 5 on ZOH(ka1/s)): poles {_poles_text(poles)}"
    sim_txt, sim_settles = _step_text(y_sim, t, 0.0, step, "mm")
    sim_txt = f"10 mm step, switching disabled, full hardware: {sim_txt}"
    hw = ("the hardware the analysis drops (current loop with filter, 15 ms spool lag, supply-pressure and spring "
          "load, kb1 != ka1 on the overshoot)")
    value = None
    if float(np.max(np.abs(poles))) >= 1.0:
        finding = AGREES if not sim_settles else CONSERVATIVE
        ana += f": {_outside(poles)}, the response diverges"
        why = ("the implementation does not settle either" if finding == AGREES else
               "the implementation settles where the analysis predicts divergence (the analysis is conservative here)")
    else:
        os_mod, ts_mod = step_overshoot(y_mod, 0, step), band_settling_time(t, y_mod, 0, step)
        ana += f", overshoot {os_mod:.1%}, 5% settling {ts_mod:.2f} s"
        if not sim_settles:
            finding, why = OPTIMISTIC, "the analysis predicts a settling response, the implementation does not settle"
        else:
            os_sim, ts_sim = step_overshoot(y_sim, 0, step), band_settling_time(t, y_sim, 0, step)
            dt = loopA.dt
            worse = max(os_sim - os_mod, (ts_sim - ts_mod - dt) / max(ts_mod, dt))
            better = max(os_mod - os_sim, (ts_mod - ts_sim - dt) / max(ts_mod, dt))
            finding = one_sided(worse, better, HARDWARE_MATCH_TOL)
            value = worse
            sim_txt += f", max deviation {dev:.3f} of the step"
            why = {AGREES: "the implementation overshoots and settles as predicted",
                   CONSERVATIVE: "the implementation overshoots less or settles faster than predicted (the analysis "
                                 "is conservative here)",
                   OPTIMISTIC: f"the implementation overshoots more or settles slower than predicted, by {worse:.3g} "
                               "(of the step on the overshoot, relative on the settling time)"}[finding]
    if value is None:   # an unstable model or a response that does not settle: no step figures
        note = f"{why}; 10 mm step, switching disabled, 8 s run."
    else:
        note = (f"{why}; tolerance {HARDWARE_MATCH_TOL:g} (of the step on the overshoot, relative on the settling "
                f"time, plus one sample) for {hw}; with ideal actuation and ka1 = kb1 the deviation is {dev_id:.1e}.")
    out.append(_entry("CYL-STEP-POLES", ana, sim_txt, finding, note, value=value, sense="max", oscillation=osc))
    # bound of region 1 with switching disabled
    b_lin = linear_bound(loopA)
    rad_lo = _spectral_radius(loopA, (1 - BOUND_MARGIN) * b_lin)
    dur = min(max(math.log(1e-4) / math.log(rad_lo), 100) * params.cylinder.sample_time, 300.0)
    small = 0.2  # mm: keeps |uc| = Kcp |e| below uc_max (no saturation) at the bound
    rb = _cyl_runs(params, [(1 - BOUND_MARGIN) * b_lin, (1 + BOUND_MARGIN) * b_lin], small, dur, ideal=True, linear_plant=True)
    e = rb["y"] - small
    conv_lo, conv_hi = converges(e[0], 1e-3 * small), converges(e[1], 1e-3 * small)
    osc_b = run_oscillation(f"Kcp = {(1 - BOUND_MARGIN) * b_lin:.1f} (below the bound), {small} mm step, ideal "
                            "actuation, ka1 = kb1", rb.t, {"cylinder": (rb["y"][0], small)},
                            (0.5 * float(rb.t[-1]), float(rb.t[-1])), gated=False)
    out.append(_entry(
        "CYL-BOUND",
        f"region 1 (Eq. 5 on ZOH(ka1/s)) is stable for Kcp < {b_lin:.2f} (poles of models.loops.cylinder_loop)",
        f"branch 1 only, ideal actuation, ka1 = kb1: Kcp = {(1 - BOUND_MARGIN) * b_lin:.1f} "
        f"{'converges' if conv_lo else 'does not converge'}, Kcp = {(1 + BOUND_MARGIN) * b_lin:.1f} "
        f"{'converges' if conv_hi else 'diverges'}",
        bracket_finding(conv_lo, conv_hi),
        {AGREES: "the implementation changes from converging to diverging at the analysis' bound",
         CONSERVATIVE: "the implementation still converges above the analysis' bound (the analysis is "
                       "conservative here)",
         OPTIMISTIC: "the implementation does not converge below the analysis' bound"}[bracket_finding(conv_lo, conv_hi)]
        + f"; {small} mm step so that |uc| stays below uc_max; {dur:.0f} s runs.", oscillation=osc_b))
    kept: list = []
    b_impl = implementation_cylinder_bound(params, b_lin, keep=kept)
    b_B = linear_bound(loops.cylinder_loop(params, 1, "B"))
    out.append(_entry(
        "CYL-BOUND-HARDWARE",
        f"Kcp < {b_lin:.1f} (region 1A), < {b_B:.1f} (region 1B, kb1 = {params.cylinder.plant.kb1:g})",
        f"the implementation with its hardware (branch 1 only) holds a 5 mm setpoint within +/-{CYL_HOLD_BAND_MM:g} mm "
        f"up to Kcp = {b_impl:.1f} ({b_impl / min(b_lin, b_B):.0%} of the branch's bound)",
        bound_finding(b_impl, min(b_lin, b_B), BOUND_MARGIN),
        _bound_note(b_impl, min(b_lin, b_B), "Kcp") + " (the analysis' bound of branch 1 is the lower of its regions'"
        " bounds, as the gate's stability check of the branch; the hardware's oscillation about the setpoint alternates "
        "between regions 1A and 1B and passes the current loop with its filter, the spool and the deadzones at each sign "
        "change; nan: not even the lowest gain tried holds)", value=b_impl / min(b_lin, b_B), sense="min",
        oscillation=kept[-1] if kept else None))
    out.append(position_limit_cycle_entry(runs))
    return out


CYL_HOLD_BAND_MM = 1.0      # the implementation 'holds' a setpoint when it stays within Sec. 3.2's +/-1 mm


def measured_position_oscillation(params: Params) -> dict:
    """The implementation's position oscillation at a 5 mm hold, branch 1 only, with the
    current loop ideal, the valve linear (kb1 = ka1, no spring load) and the dither off, so
    that the position sensor's quantisation is the one nonlinearity left."""
    over = {"sim.switching": False, "sim.current.dither_amplitude": 0.0,
            "cylinder.plant.kb1": float(params.cylinder.plant.ka1), "sim.valve.spring_pressure": 0.0}
    tc = float(params.current.sample_time)
    n = int(round(LC_POSITION_HOLD_S / tc))
    r = cascade.run_batch(params.with_overrides(over), "cylinder", np.full(n, 5.0), overrides_rows={"IDEAL_CURRENT": 1.0})
    y = r["y"][0]
    q = n // 4
    rec = run_oscillation("5 mm hold, branch 1 only, current loop ideal, valve linear, dither off", r.t,
                          {"cylinder": (y, 5.0)}, (float(r.t[n // 2]), float(r.t[-1])), gated=False)
    if not np.all(np.isfinite(y)):
        return {"amplitude": math.inf, "frequency_hz": None, "sustained": True, "record": rec}
    amp, amp_prev = 0.5 * float(np.ptp(y[-q:])), 0.5 * float(np.ptp(y[-2 * q:-q]))
    x = y[n // 2:] - np.mean(y[n // 2:])
    spec = np.abs(np.fft.rfft(x))
    f = np.fft.rfftfreq(len(x), tc)
    sustained = amp > LC_MIN_AMPLITUDE_MM and amp >= LC_SUSTAINED * amp_prev
    return {"amplitude": amp, "frequency_hz": float(f[1 + int(np.argmax(spec[1:]))]), "sustained": bool(sustained),
            "record": rec}


def position_limit_cycle_entry(runs: Runs) -> ValidationEntry:
    """LC-POSITION-QUANT: the describing function of the position quantisation on branch 1
    (:func:`windrower_verify.analysis.limit_cycles.position_quantisation`) against the
    implementation; one-sided."""
    from ..analysis.limit_cycles import position_quantisation
    params = runs.params
    lc = position_quantisation(params)
    m = runs.get("lc-position", lambda: measured_position_oscillation(params))
    if lc.exists:
        ana = (f"describing function: a limit cycle of {lc.amplitude:.4f} mm at {lc.frequency_hz:.2f} Hz "
               f"({lc.gain_key} = {lc.gain:g}, bound {lc.critical_gain:.4g}; quantiser step {lc.level:g} mm)")
    else:
        ana = f"describing function: no limit cycle ({lc.method.split(': ')[-1]})"
    if m["sustained"]:
        sim = f"sustained oscillation of {m['amplitude']:.4f} mm (half peak to peak) at {m['frequency_hz']:.2f} Hz"
    else:
        sim = f"no sustained oscillation (amplitude {m['amplitude']:.2g} mm over the last {LC_POSITION_HOLD_S / 4:g} s)"
    return _entry("LC-POSITION-QUANT", ana, sim, lc.exists or not m["sustained"],
                  f"one-sided: the analysis may not miss an oscillation the implementation shows; 5 mm hold, branch 1 "
                  f"only, current loop ideal, valve linear, dither off, {LC_POSITION_HOLD_S:g} s; 'sustained' = above "
                  f"{LC_MIN_AMPLITUDE_MM:g} mm and not decaying. {lc.method}.", oscillation=m["record"])


def implementation_cylinder_bound(params: Params, guess: float, keep: list | None = None) -> float:
    """Largest branch-1 gain at which the full implementation (switching disabled) holds a
    5 mm setpoint within +/-1 mm over the last 20 % of a 30 s run.  (With its hardware,
    branch 1 alone never converges exactly: it keeps the small oscillation of the Remark,
    so the bound is where that oscillation stops being small.)  ``keep`` (a list) gets the
    sustained oscillation (:func:`run_oscillation`) of the largest holding gain's run."""
    kcps = np.linspace(0.05 * guess, 1.4 * guess, 28)

    def holds(r, b):
        return converges(r["y"][b] - 5.0, CYL_HOLD_BAND_MM)

    def record(r, b, k):
        if keep is not None:
            keep.append(run_oscillation(f"Kcp = {k:.1f} (the largest holding gain found), 5 mm hold, branch 1 only, "
                                        "full hardware, dither off", r.t,
                                        {"current": (r["i"][b], r["i_ref"][b]), "cylinder": (r["y"][b], 5.0)},
                                        (15.0, float(r.t[-1])), gated=False))
    r = _cyl_runs(params, kcps, 5.0, 30.0, ideal=False, linear_plant=False)
    ok = [holds(r, b) for b in range(len(kcps))]
    lo, lo_b = None, None
    for b, (k, good) in enumerate(zip(kcps, ok)):
        if not good:
            break
        lo, lo_b = k, b
    if lo is None:
        return float("nan")
    record(r, lo_b, lo)
    hi = lo + (kcps[1] - kcps[0])
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        rm = _cyl_runs(params, [mid], 5.0, 30.0, ideal=False, linear_plant=False)
        if holds(rm, 0):
            lo = mid
            record(rm, 0, mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def switching_runs(runs: Runs):
    params = runs.params
    tc = params.current.sample_time

    def go():
        n = int(round(30.0 / tc))
        ref = np.full(n, 10.0)
        ref[int(round(15.0 / tc)):] = -8.0
        both = [params.with_overrides({"sim.switching": s}) for s in (False, True)]
        return cascade.run_batch(both, "cylinder", ref), ref
    return runs.get("switching", go)


def switching_metrics(runs: Runs) -> dict:
    r, ref = switching_runs(runs)
    params = runs.params
    tc = params.current.sample_time
    n_cyl = int(round(params.cylinder.sample_time / tc))
    res = {}
    for b, tag in ((0, "branch1"), (1, "switched")):
        windows = []
        for t0, t1 in ((7.0, 15.0), (22.0, 30.0)):
            k0, k1 = int(round(t0 / tc)), int(round(t1 / tc))
            i_ref = r["i_ref"][b][k0:k1:n_cyl]
            sgn = np.sign(i_ref)
            changes = int(np.sum(sgn[1:] * sgn[:-1] < 0))
            y = r["y"][b][k0:k1]
            windows.append({"circuit_changes": changes, "ptp": float(np.ptp(y)),
                            "mean_error": float(np.mean(y - ref[k0:k1]))})
        osc = all(w["circuit_changes"] >= OSC_MIN_SWITCHES and w["ptp"] > OSC_MIN_PTP_MM for w in windows)
        res[tag] = {"windows": windows, "oscillates": osc}
    return res


def tracking_metrics(runs: Runs) -> dict:
    res = runs.get("cylinder-steps", lambda: scenarios.run_scenario(runs.params, "cylinder-steps"))
    c = res.columns
    params = runs.params
    tc = params.current.sample_time
    n_cyl = int(round(params.cylinder.sample_time / tc))
    t, y, r, br, i_ref = c["t"], c["y"], c["y_ref"], c["branch"], c["i_ref"]
    ends = [t0 for t0, _ in scenarios.CYLINDER_SCHEDULE[1:]] + [float(t[-1]) + tc]
    ss = []
    for te in ends:
        w = (t >= te - 1.0) & (t < te - 1e-9)
        ss.append(float(np.max(np.abs(y[w] - r[w]))))
    ys, bs, ii = y[::n_cyl], br[::n_cyl], i_ref[::n_cyl]
    kinks, jumps = [], []
    rs = r[::n_cyl]
    res_mm = float(params.sim.cylinder.position_resolution)
    discont = []
    for k in range(3, len(bs) - 2):
        # branch changes of the switching logic itself, not those a setpoint step causes
        if bs[k] != bs[k - 1] and bs[k - 1] != 0 and np.all(rs[k - 3:k + 2] == rs[k]):
            before, across, after = ys[k] - ys[k - 1], ys[k + 1] - ys[k], ys[k + 2] - ys[k + 1]
            kinks.append(abs(across - before))
            jumps.append(abs(ii[k] - ii[k - 1]))
            # a discontinuity: the position jumps (moves more across the change than on either
            # side) or reverses at the change
            jump = abs(across) > max(abs(before), abs(after)) + res_mm
            reverse = before * across < -res_mm ** 2
            discont.append(bool(jump or reverse))
    branches = sorted(set(int(b) for b in bs if b > 0))
    return {"steady_state": ss, "max_ss": max(ss), "kink": max(kinks) if kinks else 0.0,
            "jump": max(jumps) if jumps else 0.0, "branches": branches, "n_changes": len(kinks),
            "discontinuities": int(sum(discont))}


# --------------------------------------------------------------------------- velocity loop

def velocity_step_metrics(runs: Runs) -> dict:
    res = runs.get("velocity-step", lambda: scenarios.run_scenario(runs.params, "velocity-step"))
    c = res.columns
    t, v, vr = c["t"], c["v"], c["v_ref"]
    sched = scenarios.VELOCITY_SCHEDULE
    steps = []
    prev = 0.0
    for j, (t0, val) in enumerate(sched):
        t1 = sched[j + 1][0] if j + 1 < len(sched) else float(t[-1]) + 1e-9
        w = (t >= t0) & (t < t1)
        os_ = step_overshoot(v[w], prev, val)
        tail = (t >= t1 - 2.0) & (t < t1)
        ss = float(np.max(np.abs(v[tail] - val)) / abs(val))
        settling = band_settling_time(t[w] - t0, v[w], prev, val)
        settles = bool(math.isfinite(settling) and not _diverges(v[w] - prev, val - prev))
        steps.append({"from": prev, "to": val, "overshoot": os_ if settles else None, "settles": settles, "ss": ss,
                      "settling": settling if settles else None})
        prev = val
    return {"steps": steps, "t": t, "v": v}


def identification(runs: Runs) -> dict:
    def go():
        params = quiet_params(runs.params)
        tc = params.current.sample_time
        ts = params.velocity.sample_time
        unit = params.velocity.input_unit_mm
        n_per = int(round(ts / tc))
        # step test: cylinder reference 10 -> 20 mm after 20 s at rest on level ground
        n = int(round(40.0 / tc))
        ref = np.full(n, 10.0)
        ref[int(round(20.0 / tc)):] = 20.0
        r = cascade.run_batch(params, "cylinder", ref)
        osc = run_oscillation("step test: cylinder reference 10 -> 20 mm, dither off", r.t,
                              {"current": (r["i"][0], r["i_ref"][0]), "cylinder": (r["y"][0], ref)},
                              (30.0, float(r.t[-1])), gated=False)
        delay = identify.tangent_delay(r.t, r["v"][0], 20.0)
        d = max(int(round(delay / ts)), 0)
        # persistent excitation about 11-12 km/h
        n2 = int(round(240.0 / tc))
        u = identify.prbs_hold(n2, tc, 14.0, 24.0, 1.5, 5.0)
        r2 = cascade.run_batch(params, "cylinder", u)
        idx = np.arange(0, n2, n_per)
        uu, vv, tt = u[idx] / unit, r2["v"][0][idx], r2.t[idx]
        skip = int(round(10.0 / ts))
        fit = identify.fit_first_order(uu[skip:], vv[skip:], ts, d)
        yh = identify.simulate_fopdt(tt[skip:], uu[skip:], fit["gain"], fit["time_constant"], d * ts, y0=vv[skip],
                                     u0=uu[skip])
        yp = identify.simulate_fopdt(tt[skip:], uu[skip:], params.velocity.plant_gain, params.velocity.time_constant,
                                     params.velocity.delay, y0=vv[skip], u0=uu[skip])
        return {"delay": delay, "delay_samples": d, "gain": fit["gain"], "tau": fit["time_constant"],
                "kappa_id": identify.kappa(vv[skip:], yh), "kappa_paper": identify.kappa(vv[skip:], yp),
                "oscillation": osc}
    return runs.get("identification", go)


def velocity_entries(runs: Runs) -> list[ValidationEntry]:
    params = runs.params
    out = []
    m = velocity_step_metrics(runs)
    s0 = m["steps"][0]
    model = loops.velocity_loop(params, delay="exact")
    tv = params.velocity.sample_time
    tc = params.current.sample_time
    n_per = int(round(tv / tc))
    # a small step about the field speed (linear region: no rate limit of the valve)
    v1, dv, t_step = float(params.sim.terrain.reference_speed), 1.0, 30.0
    n = int(round(60.0 / tc))
    ref = np.full(n, v1)
    ref[int(round(t_step / tc)):] = v1 + dv
    rs = runs.get("vel-small-step", lambda: cascade.run_batch(quiet_params(params), "velocity", ref))
    t, v = rs.t, rs["v"][0]
    osc = run_oscillation(f"{v1:g} -> {v1 + dv:g} km/h step, dither off", t,
                          {"current": (rs["i"][0], rs["i_ref"][0]), "cylinder": (rs["y"][0], rs["y_ref"][0]),
                           "velocity": (v, rs["v_ref"][0])}, (float(t[-1]) - 10.0, float(t[-1])), gated=False)
    w = t >= t_step
    vs = v[w][::n_per]
    vm = v1 + dv * model_step(model, len(vs))
    dev = float(np.max(np.abs(vs - vm)) / dv)
    ts_ = np.arange(len(vs)) * tv
    poles = model.poles()
    if float(np.max(np.abs(poles))) >= 1.0:
        ana = f"{_outside(poles)}, the response diverges"
    else:
        ana = (f"overshoot {step_overshoot(vm, v1, v1 + dv):.1%}, "
               f"5% settling {band_settling_time(ts_, vm, v1, v1 + dv):.2f} s")
    sim_txt, sim_settles = _step_text(vs, ts_, v1, v1 + dv, "km/h")
    big = "; ".join(f"{x['from']:g} -> {x['to']:g}: " + (
        f"overshoot {x['overshoot']:.1%}" if x.get("settles", True) else "does not settle") for x in m["steps"])
    out.append(_entry(
        "VEL-STEP-POLES",
        f"Eq. 14 on ZOH(Gv) with the delay kept: poles {_poles_text(poles)}: {ana}",
        f"{v1:g} -> {v1 + dv:g} km/h in the cascade: {sim_txt}"
        + (f", max deviation {dev:.3f} of the step" if sim_settles else ""),
        sim_settles and dev <= HARDWARE_MATCH_TOL,
        f"tolerance {HARDWARE_MATCH_TOL:g}: the cascade is Gv only approximately (branch switching, deadzones, "
        f"region-3 return). Large steps leave the linear region (the valve's flow limits the cylinder speed): "
        + big, oscillation=osc))
    idr = identification(runs)
    g_ok = abs(idr["gain"] - params.velocity.plant_gain) <= ID_GAIN_TOL * params.velocity.plant_gain
    tau_ok = abs(idr["tau"] - params.velocity.time_constant) <= ID_TAU_TOL * params.velocity.time_constant
    d_paper = int(round(params.velocity.delay / tv))
    d_ok = abs(idr["delay_samples"] - d_paper) <= ID_DELAY_SAMPLES
    out.append(_entry(
        "VEL-GV-ID",
        f"Gv(s) = {params.velocity.plant_gain:g} e^-{params.velocity.delay:g}s/({params.velocity.time_constant:g}s + 1), kappa 78.9 (Eq. 12-13)",
        f"step test (Ziegler-Nichols tangent) delay {idr['delay']:.3f} s -> {idr['delay_samples']} samples; "
        f"RLS (forgetting 0.995) gain {idr['gain']:.2f}, time constant {idr['tau']:.3f} s; kappa of the identified "
        f"model {idr['kappa_id']:.1f}, of the paper's Gv on the same data {idr['kappa_paper']:.1f}",
        g_ok and tau_ok and d_ok,
        f"tolerances: gain {ID_GAIN_TOL:.0%}, time constant {ID_TAU_TOL:.0%}, delay {ID_DELAY_SAMPLES} sample; the "
        f"drivetrain was chosen to make the chain close to Gv, so this checks the chain and the procedure; "
        f"noise-free data give kappa far above the printed 78.9, which reflects the vehicle's noise and disturbances.",
        oscillation=idr["oscillation"]))
    out.append(gv_cascade_entry(runs))
    return out


def gv_cascade(runs: Runs):
    """Eq. 12 against the linearised cascade (:func:`windrower_verify.analysis.cascade.eq12_reduction`)."""
    from ..analysis.cascade import eq12_reduction
    return runs.get("gv-cascade", lambda: eq12_reduction(runs.params))


def gv_cascade_agrees(params: Params, red) -> tuple[bool, bool, bool]:
    """(gain, time constant, delay) of the reduced cascade within the identification's
    tolerances of Eq. 12 (ID_GAIN_TOL, ID_TAU_TOL, ID_DELAY_SAMPLES velocity samples)."""
    v = params.velocity
    return (abs(red.gain - v.plant_gain) <= ID_GAIN_TOL * v.plant_gain,
            abs(red.time_constant - v.time_constant) <= ID_TAU_TOL * v.time_constant,
            abs(red.delay - v.delay) <= ID_DELAY_SAMPLES * v.sample_time + 1e-12)


def gv_cascade_entry(runs: Runs) -> ValidationEntry:
    params = runs.params
    red = gv_cascade(runs)
    ok = gv_cascade_agrees(params, red)
    v = params.velocity
    return _entry(
        "VEL-GV-CASCADE",
        f"Gv(s) = {v.plant_gain:g} e^-{v.delay:g}s/({v.time_constant:g}s + 1) (Eq. 12): total lag "
        f"{v.delay + v.time_constant:.3f} s",
        f"the lifted linear cascade ({red.combination}, velocity loop open, CAN delay {red.can_delay:g} s) reduced "
        f"to first order plus delay: gain {red.gain:.3f}, time constant {red.time_constant:.3f} s, delay "
        f"{red.delay:.3f} s (total lag {red.delay + red.time_constant:.3f} s); kappa (Eq. 13) of Eq. 12 on the "
        f"cascade's step {red.kappa_eq12:.1f}, of the reduction {red.kappa_reduced:.1f}",
        all(ok),
        f"tolerances as VEL-GV-ID: gain {ID_GAIN_TOL:.0%}, time constant {ID_TAU_TOL:.0%}, delay {ID_DELAY_SAMPLES} "
        f"velocity sample; {'every one holds' if all(ok) else 'outside: ' + ', '.join(n for n, o in zip(('gain', 'time constant', 'delay'), ok) if not o)}. "
        "The cascade's own inner loops (current loop, spool, cylinder loop) and the CAN bus add delay that a "
        "first-order-plus-delay fit books partly as dead time; a finding about the paper's model, reported, not gated.")


def field(runs: Runs) -> dict:
    return runs.get("field", lambda: scenarios.field_runs(runs.params))


def field_sensitivity(runs: Runs) -> list[tuple[float, float]]:
    def go():
        out = []
        for length in (float(runs.params.sim.vehicle.wheelbase), 20.0):
            p = runs.params.with_overrides({"sim.terrain.transition_length": length})
            f = scenarios.field_runs(p)
            out.append((length, f["closed_band"]))
        return out
    return runs.get("field-sensitivity", go)


# --------------------------------------------------------------------------- public

def _switching_entry(runs: Runs) -> ValidationEntry:
    sw = switching_metrics(runs)
    b1, sv = sw["branch1"], sw["switched"]
    r, ref = switching_runs(runs)
    osc = run_oscillation("the switched control's -8 mm hold (its last window)", r.t,
                          {"current": (r["i"][1], r["i_ref"][1]), "cylinder": (r["y"][1], ref)}, (22.0, 30.0),
                          gated=False)
    return _entry(
        "CYL-SWITCHING-SIM",
        "Remark (Sec. 2.4): branch 1 alone oscillates about the setpoint through regions 3A/3B; the switched control does not",
        f"circuit changes in the hold windows: branch 1 alone {[w['circuit_changes'] for w in b1['windows']]}, "
        f"switched {[w['circuit_changes'] for w in sv['windows']]}; peak-to-peak y {[round(w['ptp'], 3) for w in b1['windows']]} "
        f"vs {[round(w['ptp'], 3) for w in sv['windows']]} mm",
        (OPTIMISTIC if sv["oscillates"] else AGREES if b1["oscillates"] else CONSERVATIVE),
        ("the switched control oscillates about its setpoints: a limit cycle the analysis does not predict"
         if sv["oscillates"] else "the switched control holds its setpoints" + (
             ", branch 1 alone oscillates as the Remark says" if b1["oscillates"] else
             "; branch 1 alone does not oscillate either (the Remark's oscillation is not seen: no risk)")) + "; "
        f"setpoints +10 mm then -8 mm, 15 s each, windows the last 8 s of each; oscillation = at least "
        f"{OSC_MIN_SWITCHES} changes of solenoid and a peak-to-peak position above {OSC_MIN_PTP_MM} mm in every window.",
        oscillation=osc)


def _field_entry(runs: Runs) -> ValidationEntry:
    params = runs.params
    f = field(runs)
    c = f["closed"]
    osc = run_oscillation("the closed-loop field path (terrain disturbance: the figure includes the terrain's "
                          "forcing)", c.t, {"current": (c["i"][0], c["i_ref"][0]), "cylinder": (c["y"][0], c["y_ref"][0]),
                                            "velocity": (c["v"][0], c["v_ref"][0])},
                          (float(params.sim.terrain.settle_time), float(c.t[-1])), gated=False)
    return _entry(
        "VEL-FIELD-SIM",
        f"closed loop holds {params.sim.terrain.reference_speed:g} km/h within +/-{params.sim.terrain.closed_loop_error:.0%} "
        f"where the held cylinder gives +/-{params.sim.terrain.target_uncontrolled_error:.0%} (Sec. 3.3)",
        f"terrain scale calibrated to {f['scale']:.4f} (uncontrolled band {f['open_band']:.1%}); closed-loop band "
        f"{f['closed_band']:.1%} (peak {f['closed_peak']:.1%}, rms {f['closed_rms']:.1%})",
        abs(f["closed_band"] - params.sim.terrain.closed_loop_error) <= params.sim.terrain.error_tolerance,
        "band = 95 % quantile of |v - v_ref|/v_ref after the start-up, same metric for both runs.", oscillation=osc)


def validate(params: Params) -> list[ValidationEntry]:
    """The validation entries (id, analysis, simulation, agrees, note, gating), every one computed."""
    runs = runs_for(params)
    out = _guarded("CUR", lambda: current_entries(runs)) + _guarded("CYL", lambda: cylinder_entries(runs))
    out += _guarded("CYL-SWITCHING-SIM", lambda: [_switching_entry(runs)])
    out += _guarded("VEL", lambda: velocity_entries(runs))
    out += _guarded("VEL-FIELD-SIM", lambda: [_field_entry(runs)])
    out += _guarded("LC", lambda: limit_cycle_entries(runs))
    return out


# --------------------------------------------------------------------------- cascade responses

#: A response is called diverging when it leaves this multiple of its setpoint (or is not finite).
DIVERGENCE_FACTOR = 10.0


def _diverges(y: np.ndarray, scale: float) -> bool:
    return bool(not np.all(np.isfinite(y)) or np.max(np.abs(y)) > DIVERGENCE_FACTOR * max(abs(scale), 1e-12))


def cascade_responses(params: Params) -> dict:
    """The paper's response specs measured on the reference cascade, each naming the
    scenario that replays it (``windrower-verify simulate SCENARIO``):

    ``velocity_step``   the first step of ``velocity-step`` (from rest to the field speed, the
                        experiment's reference): overshoot (Sec. 3.3: less than 3 %) and the
                        steady-state error over the last 2 s, as a fraction of the setpoint;
    ``cylinder_steps``  ``cylinder-steps``: the largest |y - y_ref| over the last 1 s before each
                        setpoint change (Sec. 3.2: +/-1 mm).

    A diverging response (not finite, or beyond :data:`DIVERGENCE_FACTOR` times its setpoint)
    is reported as such, with no overshoot or error figure.
    """
    runs = runs_for(params)
    vm = velocity_step_metrics(runs)
    s0 = vm["steps"][0]
    v_div = _diverges(np.asarray(vm["v"]), s0["to"])
    ss_tol = velocity_steady_state_limit(params, s0["to"])
    sched = scenarios.VELOCITY_SCHEDULE
    t1 = sched[1][0] if len(sched) > 1 else float(np.asarray(vm["t"])[-1])
    vel = {"scenario": "velocity-step", "from": s0["from"], "to": s0["to"], "window": [sched[0][0], float(t1)],
           "diverges": v_div, "settles": bool(s0["settles"]) and not v_div,
           "overshoot": None if v_div else s0["overshoot"],
           "steady_state_error": None if v_div else s0["ss"], "steady_state_limit": ss_tol,
           "peak": float(np.nanmax(np.abs(vm["v"]))) if np.any(np.isfinite(vm["v"])) else None}
    osc = oscillation_metrics(runs, t1)
    res = runs.get("cylinder-steps", lambda: scenarios.run_scenario(runs.params, "cylinder-steps"))
    y = np.asarray(res.columns["y"])
    ref = max(abs(v) for _, v in scenarios.CYLINDER_SCHEDULE) or 1.0
    y_div = _diverges(y, ref) or bool(np.max(np.abs(y)) >= float(params.cylinder.plant.stroke) - 1e-9)
    cyl = {"scenario": "cylinder-steps", "diverges": y_div}
    # the sustained oscillation in the last hold (the final setpoint's last half), as every run measures it
    tc_ = np.asarray(res.columns["t"])
    t_last = float(scenarios.CYLINDER_SCHEDULE[-1][0])
    cyl["oscillation"] = run_oscillation(
        "cylinder-steps, the last hold", tc_, {"current": (res.columns["i"], res.columns["i_ref"]),
                                               "cylinder": (y, res.columns["y_ref"])},
        (0.5 * (t_last + float(tc_[-1])), float(tc_[-1])), gated=False)
    if not y_div:
        tm = tracking_metrics(runs)
        cyl.update({"steady_state_mm": tm["steady_state"], "max_steady_state_error_mm": tm["max_ss"]})
    else:
        cyl.update({"steady_state_mm": None, "max_steady_state_error_mm": None,
                    "peak_mm": float(np.nanmax(np.abs(y))) if np.any(np.isfinite(y)) else None})
    return {"velocity_step": vel, "cylinder_steps": cyl, "oscillation": osc}


#: The window of the sustained-oscillation measurement: the last OSC_WINDOW seconds before
#: the velocity step's next setpoint change (the response has settled by then: 5 % settling
#: of the shipped design is about 5 s).
OSC_WINDOW = 10.0
#: signal -> (columns: measured, reference; unit; the spec key of its amplitude)
OSC_SIGNALS = {"current": (("i", "i_ref"), "A", "limit_cycle_current_a"),
               "cylinder": (("y", "y_ref"), "mm", "limit_cycle_cylinder_mm"),
               "velocity": (("v", "v_ref"), "km/h", "limit_cycle_velocity_kmh")}


def oscillation_metrics(runs: Runs, t_end: float) -> dict:
    """Sustained oscillation after settling in the reference cascade's speed step
    (``velocity-step``, the last :data:`OSC_WINDOW` s before ``t_end``): amplitude and
    frequency (:func:`windrower_verify.sim.identify.oscillation`) of the tracking error of
    the current, the cylinder position and the speed.  A diverging run has none."""
    res = runs.get("velocity-step", lambda: scenarios.run_scenario(runs.params, "velocity-step"))
    c = res.columns
    t = np.asarray(c["t"])
    w = (t >= t_end - OSC_WINDOW - 1e-9) & (t < t_end - 1e-9)
    out = {"scenario": "velocity-step", "window": [float(t_end - OSC_WINDOW), float(t_end)]}
    for name, ((col, ref), unit, spec) in OSC_SIGNALS.items():
        e = np.asarray(c[col])[w] - np.asarray(c[ref])[w]
        full = np.asarray(c[col])
        div = _diverges(full, max(float(np.max(np.abs(np.asarray(c[ref])))), 1e-9))
        amp, freq = identify.oscillation(t[w], e)
        a, f = float(amp[0]), float(freq[0])
        out[name] = {"unit": unit, "spec": f"specs.{spec}", "diverges": bool(div or not math.isfinite(a)),
                     "amplitude": None if div or not math.isfinite(a) else a,
                     "frequency_hz": None if div or not math.isfinite(f) else f}
    return out


# --------------------------------------------------------------------------- limit cycles: inversion mismatch, anti-windup
#
# Limit-cycle predictions of the mismatched deadzone inversion and of the velocity PID's
# anti-windup checked on the reference implementation (issue 23, part 3).
#
# Two validation entries, one-sided as the other limit-cycle entries of
# :mod:`windrower_verify.validation` (the analysis may not miss an oscillation the
# implementation shows; predicting one the implementation does not show is conservative):
#
# ``LC-INVERSION-MISMATCH``
#     :func:`windrower_verify.analysis.limit_cycles.inversion_mismatch` for an inversion whose
#     cracking currents to P lie the declared valve-to-valve spread
#     (``montecarlo.cracking_current_rel_uncertainty`` of ``cylinder.valve.i_ap``) above and
#     below the valve's, against a 5 mm hold of the implementation with that calibration error
#     (row fields ``INV_SHIFT_A/B``): branch 1, the current loop ideal, the valve linear
#     (``kb1 = ka1``, no spring load), no position quantisation, dither off, so that the
#     mismatch is the one nonlinearity left.
# ``LC-VELOCITY-AW``
#     :func:`windrower_verify.analysis.limit_cycles.velocity_antiwindup` against a speed hold
#     of the whole implementation (the real current loop; switching off, dither, quantisation
#     and spring load off, ``kb1 = ka1``) at the speed that puts the velocity module's output at
#     :data:`AW_HOLD_FRACTION` of ``velocity.u_max``: near that limit its saturation, not the
#     valve's flow limit, is the first nonlinearity a growing oscillation meets.
#
# The measurement of a hold: amplitude = half the peak-to-peak of the last quarter,
# 'sustained' = above the entry's threshold and not decaying (the last quarter at least
# ``LC_SUSTAINED`` of the one before); the fundamental (FFT peak, its leakage bins summed)
# is what a describing function predicts and what the tests compare.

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
    m = _hold_measure(r["y"][0], tc, LC_MIN_AMPLITUDE_MM)
    t = np.arange(n) * tc
    m["record"] = run_oscillation(f"5 mm hold, crack {'over' if shift > 0 else 'under'}estimated by {abs(shift):.3g} A",
                                  t, {"cylinder": (r["y"][0], 5.0)}, (t[-1] / 2, t[-1]), gated=False)
    return m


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
    ana, sim, found, records = [], [], [], []
    for shift in mismatch_shifts(params):
        lc = inversion_mismatch(p, shift)
        m = runs.get(("lc-mismatch", shift), lambda s=shift: measured_mismatch_oscillation(params, s))
        tag = f"crack {'over' if shift > 0 else 'under'}estimated by {abs(shift):.3g} A"
        ana.append(f"{tag}: " + (f"a limit cycle of {lc.amplitude:.4f} mm at {lc.frequency_hz:.2f} Hz"
                                 if lc.exists else "no limit cycle"))
        sim.append(f"{tag}: {_sim_text(m, 'mm', 4)}")
        found.append(_finding(lc.exists, m["sustained"]))
        records.append(m["record"])
    e = _entry("LC-INVERSION-MISMATCH", "describing function: " + "; ".join(ana), "; ".join(sim), _worst(found),
               "one-sided: the analysis may not miss an oscillation the implementation shows; the inversion's cracking "
               "currents to P set the declared spread (montecarlo.cracking_current_rel_uncertainty of "
               "cylinder.valve.i_ap) above and below the valve's; 5 mm hold, branch 1 only, current loop ideal, valve "
               f"linear, no quantisation, dither off, {MISMATCH_HOLD_S:g} s; 'sustained' = above {LC_MIN_AMPLITUDE_MM:g} "
               f"mm and not decaying. {inversion_mismatch(p, mismatch_shifts(params)[0]).method}.",
               oscillation=records[0])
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
    m = _hold_measure(r["v"][0], tc, LC_MIN_AMPLITUDE_KMH)
    t = np.arange(n) * tc
    m["record"] = run_oscillation(f"speed hold at {v0:.4g} km/h", t, {"velocity": (r["v"][0], v0)},
                                  (t[-1] / 2, t[-1]), gated=False)
    return m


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
               f"'sustained' = above {LC_MIN_AMPLITUDE_KMH:g} km/h and not decaying. {lc.method}.",
               oscillation=m["record"])
    return replace(e, keys=("velocity.kp", "velocity.tau_i", "velocity.tau_d", "velocity.u_min", "velocity.u_max",
                            "velocity.sample_time", "velocity.input_unit_mm", "sim.vehicle.can_delay",
                            "sim.vehicle.speed_per_mm", "sim.vehicle.drive_time_constant"))


def limit_cycle_entries(runs: Runs) -> list:
    """The two entries of this module."""
    return [inversion_mismatch_entry(runs), velocity_antiwindup_entry(runs)]
