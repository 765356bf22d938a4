"""The lifted linear cascade (analysis.cascade): against the reference implementation with
its nonlinearities switched off, its intervals against an independent eigenvalue scan, its
certificate, and the gate's stability.cascade.* checks (issue 23)."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from windrower_verify import catalogue
from windrower_verify.analysis import cascade as ca
from windrower_verify.sim import cascade as sc
from windrower_verify.sim import layout as L

#: The lifted model is the implementation's linear part in its own update order: only
#: rounding separates the two (issue 23: "to 1e-9").
MATCH_TOL = 1e-9


def _linear_rows(params, side: str, band: float = 0.0):
    """The implementation's parameter row with its nonlinearities switched off: no dither,
    no position quantisation, no spring load, duty limits, stroke and PID limits lifted, CI
    off, the cracking currents at 0 (the valve linear through its crack, the region-1
    slope and flow gain kept: i_max - i_crack and G kept), the deadband of Eqs. 7-8 folded
    into the span so that the slope per uc is the model's."""
    q = params.with_overrides({"sim.current.dither_amplitude": 0.0, "sim.cylinder.position_resolution": 0.0,
                               "sim.valve.spring_pressure": 0.0})
    row = L.param_row(q)
    v = q.cylinder.valve
    g = row[L.G_A] if side == "A" else row[L.G_B]
    umax = v.uc_max if side == "A" else -v.uc_min
    span = (v.i_ap_max - v.i_ap) if side == "A" else (v.i_bp_max - v.i_bp)
    over = {"UMAX_I": 1e9, "UMIN_I": -1e9, "I_AP": 0.0, "I_AT": 0.0, "I_BP": 0.0, "I_BT": 0.0, "STROKE": 1e9,
            "U_MAX": 1e9, "U_MIN": -1e9, "CI_ON": 0.0, "I_AP_MAX": span * umax / (umax - band),
            "I_BP_MAX": span * umax / (umax - band), "G_A": g, "G_B": g, "DELTA2": 0.0, "DELTA3": 0.0}
    for k, x in over.items():
        row[L.FIELDS[k]] = x
    return q, row


def _compare(model, run, x0=None, frames=None):
    n = model.periods
    X = model.response(run["ref"][0][::n], x0)
    for name, col in (("y", "y"), ("vf", "v"), ("spool", "spool")):
        sim = run[col][0][::n][:frames]
        got = X[:len(sim), model.states.index(name)]
        scale = max(1.0, float(np.max(np.abs(sim))))
        assert np.max(np.abs(got - sim)) <= MATCH_TOL * scale, name


@pytest.mark.parametrize("side,sign,kcp", [("A", 1.0, None), ("B", -1.0, None), ("A", 1.0, 900.0)])
def test_lifted_model_matches_the_reference_implementation_velocity_closed(params, side, sign, kcp):
    """Branch 1 with the velocity loop closed: a speed ramp with a smooth start keeps the
    compensator output of one sign (one solenoid circuit, one valve side) over the whole run,
    also at Kcp = 900 (above the loop's own bound 808, inside the cascade's); the lifted model
    reproduces the implementation's position, filtered speed and spool at every frame."""
    p = params if kcp is None else params.with_overrides({"cylinder.branch1.kcp": kcp})
    q, row = _linear_rows(p.with_overrides({"sim.switching": False}), side)
    n = 600
    t = np.arange(n) * float(q.current.sample_time)
    ref = sign * 0.5 * t ** 3 / (t ** 2 + 1.0)
    r = sc.run_rows(row[None, :], "velocity", ref, kernel="per-run")
    uc = r["uc"][0][5::5]
    assert np.all(sign * uc >= 0) and np.max(np.abs(uc)) > 1.0   # the run never leaves the region
    model = ca.lifted_model(q, 1, side)
    run = {"ref": ref[None, :], "y": r["y"], "v": r["v"], "spool": r["spool"]}
    _compare(model, run)
    assert np.max(np.abs(r["y"])) > 1.0                               # it moved


def test_lifted_model_matches_branch4_and_branch2_with_the_velocity_loop_open(params):
    """Branch 4 (r = 0: from a held position the cylinder returns to neutral through region
    1B, Eq. 8's slope) and branch 2 (a small positive step inside delta1, Eq. 7's slope),
    both in cylinder mode (the drivetrain runs open loop)."""
    y0 = 2.0
    band = float(params.cylinder.delta3)
    q, row = _linear_rows(params, "B", band)
    n = 300
    r = sc.run_rows(row[None, :], "cylinder", np.zeros(n), init=np.array([[y0, 0.0]]), kernel="per-run")
    assert set(np.unique(r["branch"][0])) == {4.0}
    uc = r["uc"][0][::5]
    frames = int(np.argmax(uc > 0))          # up to the lag's overshoot through neutral (circuit change)
    assert frames >= 10 and np.all(uc[:frames] < 0)
    model = ca.lifted_model(q, 4, "B")
    x0 = np.zeros(len(model.states))
    x0[model.states.index("y")] = y0
    _compare(model, {"ref": np.zeros((1, n)), "y": r["y"], "v": r["v"], "spool": r["spool"]}, x0, frames + 1)

    band = float(params.cylinder.delta2)
    q, row = _linear_rows(params, "A", band)
    ref = np.full(n, 2.0)                                             # |e| <= delta1 = 3 mm: branch 2
    r = sc.run_rows(row[None, :], "cylinder", ref, kernel="per-run")
    assert set(np.unique(r["branch"][0][5:])) == {2.0} and np.all(r["uc"][0][5::5] >= 0)
    model = ca.lifted_model(q, 2, "A", outer="cylinder")
    _compare(model, {"ref": ref[None, :], "y": r["y"], "v": r["v"], "spool": r["spool"]})


def test_lifted_model_matches_branch3_and_branch4_on_their_other_sides(params):
    """The two combinations the tests above leave out: branch 4 in region 1A (from a held
    negative position the cylinder returns to neutral, Eq. 8's A piece) and branch 3 in
    region 1B (a small negative step inside delta1, Eq. 7 mirrored), velocity loop open."""
    n = 300
    q, row = _linear_rows(params, "A", float(params.cylinder.delta3))
    r = sc.run_rows(row[None, :], "cylinder", np.zeros(n), init=np.array([[-2.0, 0.0]]), kernel="per-run")
    assert set(np.unique(r["branch"][0])) == {4.0}
    uc = r["uc"][0][::5]
    frames = int(np.argmax(uc < 0))          # up to the lag's overshoot through neutral (circuit change)
    assert frames >= 10 and np.all(uc[:frames] > 0)
    model = ca.lifted_model(q, 4, "A")
    x0 = np.zeros(len(model.states))
    x0[model.states.index("y")] = -2.0
    _compare(model, {"ref": np.zeros((1, n)), "y": r["y"], "v": r["v"], "spool": r["spool"]}, x0, frames + 1)

    q, row = _linear_rows(params, "B", float(params.cylinder.delta2))
    ref = np.full(n, -2.0)                                            # |e| <= delta1, r < 0: branch 3
    r = sc.run_rows(row[None, :], "cylinder", ref, kernel="per-run")
    assert set(np.unique(r["branch"][0][5:])) == {3.0} and np.all(r["uc"][0][5::5] <= 0)
    model = ca.lifted_model(q, 3, "B", outer="cylinder")
    _compare(model, {"ref": ref[None, :], "y": r["y"], "v": r["v"], "spool": r["spool"]})
    assert np.min(r["y"][0]) < -1.0                                   # it moved


def test_controller_realisations_are_the_catalogue_loops(params):
    """The lifted model's unit controllers are the catalogue's (Eq. 3, Eq. 4, Eq. 14)."""
    k = ca._consts(params, 1, "A", ca._Floats)

    def tf(abcd, dt):
        a, b, c, d = abcd
        return ct.tf(ct.ss(a, b, c, d, dt))

    def same(g, h):
        assert np.allclose(ct.tfdata(ct.minreal(g - h, verbose=False))[0][0][0], 0.0, atol=1e-12)
    same(tf(k.pi, 0.01), catalogue.get("current.with_filter").loop_model(params).ctrl_unit)
    same(tf(k.lag, 0.05), catalogue.get("cylinder.branch1.A").loop_model(params).ctrl_unit)
    lm = catalogue.get("velocity.with_delay").loop_model(params)
    same(tf(k.pid, 0.05), lm.ctrl_unit)
    same(tf(k.der, 0.05), lm.fb_unit)


def test_lifted_matrix_is_affine_in_the_slow_gains_and_balls_hold_the_floats(params):
    for key in ("cylinder.branch1.kcp", "velocity.kp"):
        at = ca.matrix_of_gain(params, 1, "A", key)
        assert np.allclose(at(2.0) - at(0.0), 2 * (at(1.0) - at(0.0)), atol=1e-12)
        assert np.linalg.matrix_rank(at(1.0) - at(0.0), tol=1e-12) == 1
    B = ca.ball_matrix(params, 1, "A", ca.configured_gains(params, 1))
    A = ca.lifted_model(params, 1, "A").A
    # the float model (scipy expm, float64 products) within 1e-12 of the largest entry of the
    # exact matrix's ball enclosure (whose radius is below 1e-30)
    err = max(abs(float(B[i, j].mid()) - A[i, j]) for i in range(A.shape[0]) for j in range(A.shape[1]))
    assert err < 1e-12 * np.max(np.abs(A))
    assert max(float(B[i, j].rad()) for i in range(A.shape[0]) for j in range(A.shape[1])) < 1e-30


@pytest.fixture(scope="module")
def shipped_cascade(params):
    return ca.analyze_cascade(params)


def test_every_cascade_interval_against_an_independent_eigenvalue_scan(params, shipped_cascade):
    """Each gain's interval inside the cascade against numpy eigenvalues of the float lifted
    matrix: stable just inside both bounds (relative 1e-4), unstable just outside, and a
    40-point grid over [0, 1.5 upper] stable exactly inside (away from the bounds).  Every
    interval comes from the exact engine, Kpi's too (degree n_cur in the gain: the current PI
    runs five times per frame)."""
    for cid, b, s in ca.combinations():
        res = shipped_cascade.combinations[cid]
        assert res.stable is True
        for g in res.intervals:
            assert g.method.startswith("exact engine"), (cid, g.gain_key, g.method)
            assert all(t is not None for t in g.cascade_exact if t != "0"), (cid, g.gain_key)
            at = ca.matrix_of_gain(params, b, s, g.gain_key)

            def rho(k):
                return float(np.max(np.abs(np.linalg.eigvals(at(k)))))
            lo, hi = g.cascade
            assert hi is not None and g.contains(g.gain)
            assert rho(hi * (1 - 1e-4)) < 1.0 < rho(hi * (1 + 1e-4)), (cid, g.gain_key)
            if lo and lo > 0:
                assert rho(lo * (1 + 1e-3)) < 1.0 < rho(lo * (1 - 1e-3)), (cid, g.gain_key)
            for k in np.linspace(0.0, 1.5 * hi, 40)[1:]:
                inside = (k > (lo or 0.0) * 1.01) and k < hi * 0.99
                outside = k < (lo or 0.0) * 0.99 or k > hi * 1.01
                if inside:
                    assert rho(k) < 1.0, (cid, g.gain_key, k)
                elif outside:
                    assert rho(k) > 1.0 - 1e-9, (cid, g.gain_key, k)


def test_current_gain_46_destabilises_the_cascade(params):
    """Issue 23: at current.kpi = 46 the cascade is unstable (its Kpi bound lies near the
    current loop's own 44.15 with the filter), proved in ball arithmetic."""
    p = params.with_overrides({"current.kpi": 46.0})
    verdict, cert = ca.certify_stable(p, 1, "A", ca.configured_gains(p, 1))
    assert verdict is False and not ca.check_certificate(cert)
    assert ca.lifted_model(p, 1, "A").spectral_radius() > 1.0


def test_certificate_rechecks_and_a_tampered_one_fails(params, shipped_cascade):
    cert = dict(shipped_cascade.combinations["branch1.1A"].certificate)
    assert ca.check_certificate(cert)
    bad = dict(cert)
    bad["char_poly"] = list(cert["char_poly"])
    bad["char_poly"][0] = "[2.0 +/- 1e-30]"          # |c0| > |c_n| = 1: a root outside
    assert not ca.check_certificate(bad)


def test_ball_schur_cohn_agrees_with_the_exact_test():
    from fractions import Fraction

    import flint
    from flint import arb

    from windrower_verify.analysis.certify import schur_stable_poly
    rng = np.random.default_rng(3)
    with flint.ctx.workprec(128):
        for _ in range(60):
            roots = rng.uniform(0.3, 1.15, 5) * np.exp(1j * rng.uniform(0, np.pi, 5))
            c = np.real(np.poly(np.concatenate([roots, roots.conj()])))
            exact = schur_stable_poly([Fraction(x) for x in c])
            balls = [arb(Fraction(x).numerator) / arb(Fraction(x).denominator) for x in c[::-1]]
            assert ca.schur_stable_balls(balls) in (exact, None)
            assert ca.schur_stable_balls(balls) is not None


def test_time_scale_separation_is_computed(params, shipped_cascade):
    ts = shipped_cascade.combinations["branch1.1A"].time_scales
    assert set(ts.loops) == {"current.with_filter", "cylinder.branch1.A", "velocity.with_delay"}
    own = catalogue.get("velocity.with_delay").loop_model(params).poles()
    z = own[np.argmax(np.abs(own))]
    assert ts.loops["velocity.with_delay"]["rate"] == pytest.approx(-np.log(abs(z)) / 0.05, rel=1e-9)
    assert all(r > 1.0 for r in ts.separation.values())
    assert ts.cascade_over_outer > 0


def test_gate_checks_pass_on_the_shipped_design_and_fail_at_kpi_46(params, shipped_results):
    from windrower_verify.gate.blame import Blame
    from windrower_verify.gate.checks import _linear_cascade_checks
    checks = _linear_cascade_checks(shipped_results, Blame(params, None))
    ids = {c.id for c in checks}
    assert ids == {f"{kind}.cascade.{cid}" for cid, _, _ in ca.combinations()
                   for kind in ("stability", "robust_stability")}
    assert all(c.status == "pass" for c in checks)
    p = params.with_overrides({"current.kpi": 46.0})
    doc = {"cascade": {"linear": ca.analyze_cascade(p, robust=False).to_dict()}}
    bad = _linear_cascade_checks(doc, Blame(p, None))
    failed = [c for c in bad if c.id.startswith("stability.cascade.") and c.status == "fail"]
    assert failed and all(c.key == "current.kpi" for c in failed)
    assert "unstable" in failed[0].detail and "current.kpi" in failed[0].detail
    # no robust result: fails, never passes silently
    assert all(c.status == "fail" for c in bad if c.id.startswith("robust_stability.cascade."))
    assert _linear_cascade_checks({"cascade": {}}, Blame(p, None))[0].status == "fail"


def test_eq12_against_the_linearised_cascade(params, shipped_results):
    """Issue 23 (4): Eq. 12 (Sec. 2.6: Gv = 6 e^-0.15s/(0.85 s + 1)) against the cascade's own
    linearisation.  The DC gain is the drivetrain's speed_per_mm times Gv's input unit (the
    cylinder loop has unit DC gain: an integrator inside it), to 1e-9; the reduction's total
    lag lies within 10 % of Eq. 12's 1.0 s; a slower drivetrain moves the time constant
    outside the identification's 25 % and the comparison fails."""
    from windrower_verify.validation import gv_cascade_agrees
    red = ca.eq12_reduction(params)
    v = params.sim.vehicle
    assert red.gain == pytest.approx(v.speed_per_mm * params.velocity.input_unit_mm, rel=1e-9)
    assert red.delay + red.time_constant == pytest.approx(1.0, rel=0.1)
    assert red.delay > red.can_delay > 0
    slow = params.with_overrides({"sim.vehicle.drive_time_constant": 2.0})
    red_slow = ca.eq12_reduction(slow)
    assert not gv_cascade_agrees(slow, red_slow)[1]
    by = {e["id"]: e for e in shipped_results["validation"]}
    assert by["VEL-GV-CASCADE"]["gating"] is False
    assert f"{red.time_constant:.3f}" in by["VEL-GV-CASCADE"]["simulation"]
    note = next(c for c in shipped_results["claims"] if c["id"] == "VEL-MODEL")["note"]
    assert "VEL-GV-CASCADE" in note and f"{red.delay:.3f}" in note


def test_rlocus_variant_cascade(params, tmp_path):
    """`rlocus ... --variant cascade` (interface.md): the gain's locus inside the lifted cascade
    beside the loop's own; its poles at the configured gain are the lifted model's, its bound
    the cascade interval's; options that do not apply exit 2."""
    from windrower_verify.analysis import rootlocus as rl
    from windrower_verify.cli import main
    lc = rl.cascade_locus(params, "cylinder.branch1.A", n=40)
    assert np.allclose(np.sort_complex(lc.poles_at_gain), ca.lifted_model(params, 1, "A").poles())
    (g, poles, _), = lc.bounds
    rng = next(x for x in ca.gain_ranges(params, 1, "A") if x.gain_key == "cylinder.branch1.kcp")
    assert g == rng.cascade[1] and abs(np.max(np.abs(poles)) - 1.0) < 1e-6
    own = rl.on_frame(rl.locus(params, "current.with_filter", n=20), 0.05)
    assert own.dt == 0.05
    out = tmp_path / "c.svg"
    assert main(["rlocus", "velocity", "--variant", "cascade", "--out", str(out)]) == 0 and out.stat().st_size > 0
    assert main(["rlocus", "velocity", "--variant", "cascade", "--branch", "2", "--out", str(out)]) == 2


@pytest.mark.parametrize("kpi,oscillates", [(9.4, False), (30.0, False), (46.0, True), (50.0, True)])
def test_describing_function_against_the_implementation(params, kpi, oscillates):
    """Issue 23 (3): PWM saturation of the current loop (duty in [0, sim.current.u_max]).
    At two gains below the filter loop's bound 44.15 no cycle is predicted and none is
    measured; at two above it the describing function (Gelb & Vander Velde 1968; Khalil,
    Nonlinear Systems, Sec. 7.2) predicts the implementation's cycle within 10 % in amplitude
    and 1 Hz in frequency (harmonic balance neglects the harmonics; the FFT bin is 0.4 Hz)."""
    from windrower_verify.analysis.limit_cycles import current_saturation
    from windrower_verify.validation import Runs, current_limit_cycle_entry, measured_current_oscillation
    p = params.with_overrides({"current.kpi": kpi})
    lc = current_saturation(p)
    m = measured_current_oscillation(p)
    assert lc.exists is oscillates and m["sustained"] is oscillates
    if oscillates:
        assert lc.amplitude == pytest.approx(m["amplitude"], rel=0.10)
        assert abs(lc.frequency_hz - m["frequency_hz"]) <= 1.0
    assert current_limit_cycle_entry(Runs(p)).agrees


def test_limit_cycle_entry_fails_when_the_analysis_misses_an_oscillation(params, monkeypatch):
    """The one-sided entry is not a check that cannot fail: a prediction of no cycle against
    a measured one disagrees."""
    from windrower_verify.analysis import limit_cycles
    from windrower_verify.validation import Runs, current_limit_cycle_entry
    p = params.with_overrides({"current.kpi": 50.0})
    real = limit_cycles.current_saturation(p)
    from dataclasses import replace
    monkeypatch.setattr(limit_cycles, "current_saturation", lambda _p: replace(real, exists=False))
    assert not current_limit_cycle_entry(Runs(p)).agrees


@pytest.mark.parametrize("kcp,oscillates", [(35.1, False), (100.0, False), (700.0, True), (780.0, True)])
def test_quantisation_describing_function_against_the_implementation(params, kcp, oscillates):
    """Issue 23 (3): the position sensor's rounding quantiser (0.05 mm) on branch 1 (ideal
    current loop, linear valve).  No cycle at the shipped 35.1 and at 100; at 700 and 780
    (below the bound 808, above 808/(4/pi) = 635) the describing function predicts the
    implementation's amplitude within 10 %.  Its frequency is the bound's z = -1 crossing
    (10 Hz, the 20 Hz loop's Nyquist frequency); the implementation's cycle runs at 7.5-8.5 Hz,
    a sampled cycle can only approximate a period of two frames: within 2.5 Hz."""
    from windrower_verify.analysis.limit_cycles import position_quantisation
    from windrower_verify.validation import Runs, measured_position_oscillation, position_limit_cycle_entry
    p = params.with_overrides({"cylinder.branch1.kcp": kcp})
    lc = position_quantisation(p)
    m = measured_position_oscillation(p)
    assert lc.exists is oscillates and m["sustained"] is oscillates
    if oscillates:
        assert lc.amplitude == pytest.approx(m["amplitude"], rel=0.10)
        assert abs(lc.frequency_hz - m["frequency_hz"]) <= 2.5
    assert position_limit_cycle_entry(Runs(p)).agrees


def test_quantisation_entry_reports_the_cycle_the_describing_function_misses(params):
    """At Kcp = 300 the implementation hunts by about 0.026 mm at 2.5 Hz (an integrator and a
    bias across one quantisation step) where the single-sinusoid balance predicts nothing
    (808/300 = 2.7 > 4/pi): the one-sided entry disagrees, as it must."""
    from windrower_verify.validation import Runs, position_limit_cycle_entry
    e = position_limit_cycle_entry(Runs(params.with_overrides({"cylinder.branch1.kcp": 300.0})))
    assert not e.agrees and "sustained oscillation" in e.simulation and "no limit cycle" in e.analysis
