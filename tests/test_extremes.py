"""Extreme valid values get a verdict in bounded work (issue 26, "Extreme valid values").

The simulation's work bounds are derived from the domains (config.domains: FINE_STEP_MIN,
CURRENT_SAMPLE_MIN, MAX_FINE_PER_SAMPLE, MAX_SIM_STEPS, MAX_CAMPAIGN_STEPS): these tests
check the arithmetic of the bounds, that the worst configurations they allow still load and
one step beyond is refused with the limit's name, and the python-control time-vector edge
of ``validation.model_step`` on a real one-sample window.  The worst cases are timed by
``benchmarks/bench_extremes.py`` (not here: each is a whole gate).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from windrower_verify import cli
from windrower_verify.config import ConfigError, default_params, load_config
from windrower_verify.config import domains as D


# --------------------------------------------------------------------------- model_step

def test_model_step_on_a_window_of_one_sample():
    """``cylinder.sample_time = 10`` (its domain's upper end) in the 8 s validation run leaves
    one sample: python-control reads a one-element time vector as a final time and failed
    ("only 0-dimensional arrays can be converted"); the first sample is the first sample of
    the longer response (Eq. 5 on ZOH(ka1/s) is strictly proper: y[0] = 0)."""
    from windrower_verify.models import loops
    from windrower_verify.validation import model_step
    p = default_params().with_overrides({"cylinder.sample_time": 10.0})
    loop = loops.cylinder_loop(p, 1, "A")
    longer = model_step(loop, 4)
    assert longer.shape == (4,) and longer[0] == 0.0 and longer[1] != 0.0
    for n in (1, 2, 3):
        assert np.array_equal(model_step(loop, n), longer[:n])
    with pytest.raises(ValueError, match="holds no sample"):
        model_step(loop, 0)


# --------------------------------------------------------------------------- the bounds' arithmetic

def test_the_work_bounds_are_derived_from_the_domains():
    from windrower_verify.sim import cascade, scenarios
    assert D.FINE_STEP_MIN == D.DOMAINS["sim.fine_step"].lo
    # what the rules leave of the fine step: the fastest simulated current loop over the most
    # fine steps per sample
    assert math.isclose(D.CURRENT_SAMPLE_MIN / D.MAX_FINE_PER_SAMPLE, D.FINE_STEP_MIN)
    assert D.MC_STEP_TEST_S == scenarios.VELOCITY_SCHEDULE[1][0]     # the campaign's step test ends there
    assert D.LOG_BYTES_PER_SAMPLE == cascade.N_COLUMNS * 8
    w = D.worst_case_work()
    assert w["fixed_run_fine_steps"] == pytest.approx(300.0 / 1e-5)            # 3e7: 300 s at 10 us
    assert w["fixed_run_logged_bytes"] == pytest.approx(300.0 / 1e-3 * 136)     # 40.8 MB per run
    assert w["configured_run_logged_bytes"] == D.MAX_SIM_STEPS * 136          # samples <= fine steps
    # the shipped design is well inside every bound (plant.toml: 120 s at 0.5 ms; 256 runs)
    shipped = default_params()
    h, tc = float(shipped.sim.fine_step), float(shipped.current.sample_time)
    assert 120.0 / h == 240_000 <= D.MAX_SIM_STEPS / 4
    assert tc / h == pytest.approx(20) and tc / h <= D.MAX_FINE_PER_SAMPLE / 5
    assert 256 * D.montecarlo_run_steps(120.0, h) == pytest.approx(77_312_000)


def _load(**over):
    return load_config(None, [f"{k.replace('__', '.')}={v!r}" for k, v in over.items()])


def test_the_worst_configurations_load_and_one_step_more_is_refused():
    """At the edges the bounds allow, a configuration loads (it gets a verdict; the
    benchmark times it); one fine step more, a faster current loop or a finer step per
    sample is exit 2 naming the limit."""
    h = D.FINE_STEP_MIN
    tc = D.CURRENT_SAMPLE_MIN
    du = D.MAX_SIM_STEPS * h                     # 10 s: exactly MAX_SIM_STEPS fine steps
    # every configured run within 10 s: the field run, and each falsification run (latest step
    # time plus hold)
    worst = {"current.sample_time": tc, "sim.fine_step": h, "sim.terrain.duration": du,
             "sim.terrain.settle_time": 5.0, "falsify.speed_step.hold": 9.0,
             "falsify.space.v_step_time.low": 0.0, "falsify.space.v_step_time.high": 1.0,
             "falsify.space.y_step_time.low": 0.0, "falsify.space.y_step_time.high": 1.0}
    p = load_config(None, [f"{k}={v!r}" for k, v in worst.items()])
    assert float(p.sim.terrain.duration) / float(p.sim.fine_step) == pytest.approx(D.MAX_SIM_STEPS)
    for over, limit in ((dict(worst, **{"sim.terrain.duration": du * 1.001}), "MAX_SIM_STEPS"),
                        (dict(worst, **{"falsify.space.v_step_time.high": 1.001}), "MAX_SIM_STEPS"),
                        (dict(worst, **{"current.sample_time": tc / 2, "sim.fine_step": tc / 20}),
                         "CURRENT_SAMPLE_MIN"),
                        ({"sim.fine_step": 1.25e-4, "sim.terrain.duration": 100.0, "current.sample_time": 0.025},
                         "MAX_FINE_PER_SAMPLE")):
        with pytest.raises(ConfigError, match=limit):
            load_config(None, [f"{k}={v!r}" for k, v in over.items()])


def test_a_campaign_is_bounded_in_fine_steps():
    shipped = default_params()
    per = D.montecarlo_run_steps(float(shipped.sim.terrain.duration), float(shipped.sim.fine_step))
    most = int(D.MAX_CAMPAIGN_STEPS // per)
    assert most == 6622                           # 2e9 / 302,000 steps per run
    load_config(None, [f"montecarlo.runs={most}"])
    with pytest.raises(ConfigError, match="MAX_CAMPAIGN_STEPS") as exc:
        load_config(None, [f"montecarlo.runs={most + 1}"])
    assert exc.value.key == "montecarlo.runs" and f"at most {most:,} Monte-Carlo runs" in str(exc.value)
    flat = {k: shipped.get_path(k) for k in D._FALSIFY_WORK_KEYS}
    assert D.falsify_run_steps(flat) == pytest.approx(120.0 / 5e-4)   # the field run is the longest
    with pytest.raises(ConfigError, match="MAX_CAMPAIGN_STEPS") as exc:
        load_config(None, ["falsify.budget=9000"])
    assert exc.value.key == "falsify.budget"


@pytest.mark.parametrize("argv,option", [
    (["montecarlo", "--runs", "100000", "--out", "{tmp}/mc.json"], "--runs"),
    (["falsify", "--all", "--budget", "100000", "--out", "{tmp}/cex.json"], "--budget"),
    (["gate", "--falsify-budget", "90000"], "--falsify-budget"),
    (["analyze", "--falsify-budget", "90000"], "--falsify-budget"),
])
def test_campaign_options_in_their_domain_are_refused_before_any_work_when_too_long(
        argv, option, tmp_path, monkeypatch, capsys):
    """``--runs 100000`` is in the option's domain but 3e10 fine steps at the shipped run
    lengths: exit 2 with one line naming the option and the most runs allowed, before any work."""
    import windrower_verify.analysis.montecarlo as mc
    import windrower_verify.falsify.search as fs
    import windrower_verify.results as res

    def work(*_a, **_k):
        raise AssertionError("the work started")
    for mod, name in ((res, "build_results"), (mc, "campaign"), (fs, "falsify")):
        monkeypatch.setattr(mod, name, work)
    code = cli.main([a.format(tmp=tmp_path) for a in argv])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"error: {option}: ") and "MAX_CAMPAIGN_STEPS" in lines[0] and "at most" in lines[0]
