"""Stability maps (analysis/sweep.py): the vectorised map against independent computations.

* per point: the closed-loop poles of the python-control LoopModel (models/loops.py) on
  the overridden configuration, on coarse grids of every loop;
* on every grid line of the 2nd-order loops: the interval of the closed-form Jury
  inequalities, derived here from the python-control open loop ``N/D`` (not from the
  sweep's own coefficients);
* the lead's exact intervals (analysis/exact_range.py).
"""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from windrower_verify.progress import progress_enabled

from windrower_verify.analysis import sweep as S
from windrower_verify.cli import run_sweep
from windrower_verify.figures.sweep import plot_sweep
from windrower_verify.config import ConfigError, default_params


@pytest.fixture(scope="module")
def params():
    return default_params()


def _point_params(params, result, idx):
    ov = {result.names[0]: float(result.axis0[idx[0]])}
    if result.axis1 is not None:
        ov[result.names[1]] = float(result.axis1[idx[1]])
    return S.override(params, ov)


def _per_point(params, result):
    """Spectral radius of LoopModel.poles at every grid point (python-control, slow)."""
    rho = np.empty(result.shape)
    for idx in np.ndindex(result.shape):
        model = S.loop_model(_point_params(params, result, idx), result.loop)
        rho[idx] = np.abs(model.poles()).max()
    return rho


COARSE = [
    ("current", [("current.kpi", -5.0, 80.0, 18)]),
    ("current", [("current.kpi", 0.0, 80.0, 9), ("current.solenoid_pole", 100.0, 900.0, 5)]),
    ("current", [("current.plant_gain", 0.01, 0.2, 6), ("current.zero", -0.9, 0.9, 5)]),
    ("current.with_filter", [("current.kpi", 0.0, 60.0, 7), ("current.sample_time", 0.005, 0.02, 4)]),
    ("cylinder.branch1.A", [("cylinder.branch1.kcp", 0.0, 1000.0, 11), ("cylinder.branch1.pole", 0.65, 0.95, 4)]),
    ("cylinder.branch3.B", [("cylinder.plant.kb1", 0.02, 0.2, 5), ("cylinder.sample_time", 0.01, 0.1, 4)]),
    ("velocity", [("velocity.kp", 0.0, 1.2, 7), ("velocity.tau_i", 0.2, 3.0, 4)]),
    ("velocity", [("velocity.tau_d", 0.0, 1.5, 6), ("velocity.time_constant", 0.3, 2.0, 4)]),
    # whole and fractional delays on one grid (0.0, 0.0375, ... : most not whole samples)
    ("velocity.with_delay", [("velocity.kp", 0.01, 1.0, 5), ("velocity.delay", 0.0, 0.3, 9)]),
    ("velocity.with_delay", [("velocity.kp", 0.01, 1.0, 4), ("velocity.sample_time", 0.02, 0.1, 5)]),
    ("velocity.with_delay.samples", [("velocity.kp", 0.01, 1.0, 4), ("velocity.delay", 0.0, 0.3, 7)]),
]


@pytest.mark.parametrize("loop,grids", COARSE, ids=[f"{l}:{'x'.join(g[0] for g in gs)}" for l, gs in COARSE])
def test_map_matches_per_point_poles(params, loop, grids):
    result = S.sweep(params, loop, grids)
    rho = _per_point(params, result)
    np.testing.assert_allclose(result.spectral_radius, rho, rtol=1e-9, atol=1e-12)
    away = np.abs(rho - 1.0) > 1e-9
    assert np.array_equal(result.stable[away], (rho < 1.0)[away])
    assert result.stable.shape == result.spectral_radius.shape == tuple(len(a) for a in
                                                                        (result.axis0, result.axis1) if a is not None)


def test_coarse_grids_are_not_trivial(params):
    """A check that cannot fail is a defect: the grids above cross the boundary."""
    for loop, grids in COARSE[:2] + COARSE[4:5] + COARSE[6:7] + COARSE[8:9]:
        r = S.sweep(params, loop, grids)
        assert r.stable.any() and not r.stable.all(), loop


# --------------------------------------------------------------------------- closed-form Jury

def _jury_interval(model) -> tuple[float, float]:
    """The gain interval of 1 + K N/D = 0 for a 2nd-order loop, from the closed-form Jury
    inequalities: with c(z) = z^2 + (al + K be) z + (ga + K de) (D monic, N of degree <= 1),
    c(1) > 0, c(-1) > 0 and |c(0)| < 1 are four inequalities u + K v > 0."""
    L = model.open_loop(1.0)
    num = np.atleast_1d(np.asarray(L.num[0][0], float))
    den = np.asarray(L.den[0][0], float)
    assert len(den) == 3, "a 2nd-order loop"
    num = np.concatenate([np.zeros(3 - len(num)), num]) / den[0]
    den = den / den[0]
    al, ga = den[1], den[2]
    be, de = num[1], num[2]
    ineq = [(1 + al + ga, be + de), (1 - al + ga, de - be), (1 - ga, -de), (1 + ga, de)]
    lo, hi = -math.inf, math.inf
    for u, v in ineq:
        if v > 0:
            lo = max(lo, -u / v)
        elif v < 0:
            hi = min(hi, -u / v)
        elif u <= 0:
            return (math.nan, math.nan)
    return lo, hi


def _check_against(result, intervals_per_row, gain_axis):
    """stable[i, j] == lo_i < K_j < hi_i away from rounding of the bound (gain on the last
    axis); returns the number of grid lines on which the transition was bracketed."""
    st = result.stable if result.axis1 is not None else result.stable[None, :]
    bracketed = 0
    for i, (lo, hi) in enumerate(intervals_per_row):
        k = gain_axis
        inside = (k > lo) & (k < hi)
        near = np.zeros_like(inside)
        for b in (lo, hi):
            if math.isfinite(b):
                near |= np.abs(k - b) <= 1e-9 * max(1.0, abs(b))
        row = st[i]
        assert np.array_equal(row[~near], inside[~near]), (i, lo, hi)
        if row.any() and not row.all():
            bracketed += 1
    return bracketed


@pytest.mark.parametrize("loop,n", [("current", 801), ("cylinder.branch1.A", 1001), ("cylinder.branch1.B", 1001),
                                    ("cylinder.branch2.A", 501), ("cylinder.branch3.B", 501),
                                    ("cylinder.branch4.A", 501)])
def test_1d_gain_map_is_the_jury_interval(params, loop, n):
    gk = S.gain_key(loop)
    lo, hi = _jury_interval(S.loop_model(params, loop))
    assert -1e-12 < lo < hi < math.inf
    r = S.sweep(params, loop, [(gk, -0.1 * hi, 1.2 * hi, n)])
    assert _check_against(r, [(lo, hi)], r.axis0) == 1
    # the transition lies between the grid points bracketing each bound
    for b in (lo, hi):
        j = np.searchsorted(r.axis0, b)
        assert r.stable[j - 1] != r.stable[j] or np.isclose(r.axis0[j], b)


@pytest.mark.parametrize("loop,other", [("current", ("current.zero", -0.95, 0.95, 39)),
                                        ("current", ("current.sample_time", 0.002, 0.05, 25)),
                                        ("current", ("current.plant_gain", 0.01, 0.3, 30)),
                                        ("cylinder.branch1.A", ("cylinder.plant.ka1", 0.02, 0.12, 26)),
                                        ("cylinder.branch1.A", ("cylinder.branch1.pole", 0.61, 1.0, 40)),
                                        ("cylinder.branch4.B", ("cylinder.branch4.zero", -1.0, 0.79, 37))])
def test_2d_map_brackets_the_jury_bound_on_every_line(params, loop, other):
    gk = S.gain_key(loop)
    k_hi = 1.3 * _jury_interval(S.loop_model(params, loop))[1]
    r = S.sweep(params, loop, [other, (gk, -0.05 * k_hi, k_hi, 301)])
    rows = [_jury_interval(S.loop_model(S.override(params, {other[0]: float(x)}), loop)) for x in r.axis0]
    assert _check_against(r, rows, r.axis1) >= len(r.axis0) // 2
    # and along the other direction: each fixed-gain line, point by point
    r2 = S.sweep(params, loop, [(gk, -0.05 * k_hi, k_hi, 41), other])
    assert np.array_equal(r2.axis1, r.axis0)
    for j, (lo, hi) in enumerate(rows):
        inside = (r2.axis0 > lo) & (r2.axis0 < hi)
        near = np.isclose(r2.axis0, lo, rtol=1e-9) | np.isclose(r2.axis0, hi, rtol=1e-9)
        assert np.array_equal(r2.stable[:, j][~near], inside[~near])


def test_jury_check_can_fail(params):
    """The comparator rejects a map whose bound is off by one grid step."""
    loop = "current"
    lo, hi = _jury_interval(S.loop_model(params, loop))
    r = S.sweep(params, loop, [("current.kpi", 0.0, 80.0, 801)])
    with pytest.raises(AssertionError):
        _check_against(r, [(lo, hi - 0.2)], r.axis0)


def test_exact_zero_gain_is_marginal(params):
    """c(1) = 0 at K = 0 (the PI integrator): computed through the factors, never 'stable'."""
    r = S.sweep(params, "current", [("current.kpi", 0.0, 10.0, 11)])
    assert not r.stable[0] and r.stable[1:].all()
    rv = S.sweep(params, "velocity.with_delay", [("velocity.kp", 0.0, 0.2, 5)])
    assert not rv.stable[0]


# --------------------------------------------------------------------------- exact_range

def _exact_range():
    from windrower_verify.analysis import exact_range   # the project's own module: a broken import fails
    return exact_range


@pytest.mark.parametrize("loop,top", [("current", 80.0), ("cylinder.branch1.A", 1000.0),
                                      ("velocity", 2.0), ("velocity.with_delay", 1.0)])
def test_1d_map_agrees_with_exact_range(params, loop, top):
    er = _exact_range()
    iv = er.gain_interval(params, loop)
    gk = S.gain_key(loop)
    r = S.sweep(params, loop, [(gk, 0.0, top, 401)])
    lo = -math.inf if iv.lower is None else iv.lower
    hi = math.inf if iv.upper is None else iv.upper
    assert lo < hi < top
    assert _check_against(r, [(lo, hi)], r.axis0) == 1


def test_exact_bounds_curves_follow_the_map(params):
    er = _exact_range()
    r = S.sweep(params, "cylinder.branch1.A", [("cylinder.branch1.kcp", 0.0, 1500.0, 151),
                                               ("cylinder.plant.ka1", 0.03, 0.1, 8)])
    curves = S.exact_bounds(params, r, er.gain_interval, samples=8)
    x, y = curves["exact upper bound"]
    assert np.allclose(y, r.axis1)
    for j, bound in enumerate(x):
        k = r.axis0
        far = np.abs(k - bound) > 1e-9 * bound
        assert np.array_equal(r.stable[:, j][far & (k > 0)], (k < bound)[far & (k > 0)])


# --------------------------------------------------------------------------- structure

def test_delay_degree_and_whole_samples(params):
    """20 Hz, 0.15 s = 3 whole samples: z (z - 1) z^3 (z - p) + ...: degree 6; a fractional
    delay adds one stored input (degree 7); rounding to samples keeps degree 6."""
    v = S.fixed_values(params, "velocity.with_delay")
    assert S.char_coefficients("velocity.with_delay", v).degree == 6
    v["velocity.delay"] = 0.16
    assert S.char_coefficients("velocity.with_delay", v).degree == 7
    assert S.char_coefficients("velocity.with_delay.samples", v).degree == 6


def test_loop_keys_follow_the_models(params):
    """Every key the loop claims to depend on moves its poles; the keys must exist."""
    from windrower_verify.config import known_keys
    for loop in S.loop_names():
        base = np.abs(S.loop_model(params, loop).poles()).max()
        for key in S.loop_keys(loop):
            assert key in known_keys()
            x = float(params.get_path(key))
            moved = S.override(params, {key: x * (0.5 if key.endswith('delay') else 0.9) if x else 0.05})
            assert np.abs(S.loop_model(moved, loop).poles()).max() != base, (loop, key)


def test_shipped_point(params):
    r = S.sweep(params, "current", [("current.kpi", 0.0, 80.0, 81)])
    assert r.shipped == (9.4,)
    assert r.shipped_stable
    assert r.shipped_radius == pytest.approx(np.abs(S.loop_model(params, "current").poles()).max(), rel=1e-12)


# --------------------------------------------------------------------------- files and CLI

def test_outputs_follow_the_contract(params, tmp_path):
    r2 = S.sweep(params, "current", [("current.kpi", 0.0, 80.0, 9), ("current.zero", -0.5, 0.5, 5)])
    r1 = S.sweep(params, "current", [("current.kpi", 0.0, 80.0, 9)])
    for r, dims in ((r2, 2), (r1, 1)):
        for ext in ("npz", "json"):
            a, b = tmp_path / f"a{dims}.{ext}", tmp_path / f"b{dims}.{ext}"
            a.write_bytes(S.encode_sweep(r, ext))
            b.write_bytes(S.encode_sweep(S.sweep(params, r.loop, [(n, ax[0], ax[-1], len(ax)) for n, ax in
                                                                  zip(r.names, (r.axis0, r.axis1))
                                                                  if ax is not None]), ext))
            assert a.read_bytes() == b.read_bytes()
            d = S.read_sweep(a)
            assert list(d["names"]) == list(r.names)
            assert np.array_equal(d["axis0"], r.axis0)
            assert ("axis1" in d) == (dims == 2)
            assert d["stable"].dtype == bool and d["stable"].shape == r.shape
            assert np.array_equal(d["spectral_radius"], r.spectral_radius)
    doc = json.loads((tmp_path / "a2.json").read_text())
    assert list(doc) == sorted(doc)
    assert np.asarray(doc["stable"]).shape == (9, 5)
    with np.load(tmp_path / "a2.npz", allow_pickle=False) as f:
        assert {"names", "axis0", "axis1", "stable", "spectral_radius"} <= set(f.files)


def test_cmd_sweep_writes_map_and_figure(params, tmp_path, capsys):
    out, fig = tmp_path / "m.npz", tmp_path / "m.svg"
    assert run_sweep(params, "cylinder.branch1.A", ["cylinder.branch1.kcp=0:1000:51"], str(out), str(fig)) == 0
    assert out.exists() and fig.exists()
    assert "51 points" in capsys.readouterr().out
    text = fig.read_text()
    assert "<dc:date>" not in text
    plot_sweep(S.sweep(params, "cylinder.branch1.A", [("cylinder.branch1.kcp", 0, 1000, 51)]),
                 tmp_path / "n.svg", (0.0, 800.0))
    plot_sweep(S.sweep(params, "cylinder.branch1.A", [("cylinder.branch1.kcp", 0, 1000, 51)]),
                 tmp_path / "o.svg", (0.0, 800.0))
    assert (tmp_path / "n.svg").read_bytes() == (tmp_path / "o.svg").read_bytes()


@pytest.mark.parametrize("loop,specs,words", [
    ("current", ["current.kpi"], ["KEY=LO:HI:N"]),
    ("current", ["current.kpi=0:10"], ["LO:HI:N", "current.kpi"]),
    ("current", ["current.kpi=a:10:5"], ["numbers", "current.kpi"]),
    ("current", ["current.kpi=0:10:x"], ["whole number", "current.kpi"]),
    ("current", ["current.kpi=10:0:5"], ["LO < HI", "current.kpi"]),
    ("current", ["current.kpi=0:10:0"], ["N >= 1"]),
    ("current", ["current.kip=0:10:5"], ["unknown key", "did you mean 'current.kpi'"]),
    ("current", ["velocity.kp=0:1:5"], ["does not depend", "velocity.kp", "current.kpi"]),
    ("velocity", ["velocity.delay=0:1:5"], ["does not depend", "velocity.delay"]),
    ("cylinder.branch1.A", ["cylinder.plant.kb1=0.01:0.1:5"], ["does not depend", "cylinder.plant.ka1"]),
    ("current", ["current.kpi=0:10:5", "current.kpi=0:10:5"], ["swept twice"]),
    ("current", ["current.kpi=0:10:5", "current.zero=0:1:3", "current.sample_time=0.01:0.02:2"], ["one or two"]),
    ("current", ["current.plant_gain=-1:1:5"], ["current.plant_gain", "domain"]),
    ("cylinder.branch1.A", ["cylinder.branch1.zero=0:0.9:5"], ["cylinder.branch1", "domain"]),
    ("cylinder", ["cylinder.branch1.kcp=0:10:5"], ["unknown loop", "cylinder.branch1.A"]),
    ("cylinder.branch2.B", ["cylinder.branch2.kcp=0:10:5"], ["unknown loop"]),
])
def test_cmd_sweep_errors(params, tmp_path, loop, specs, words):
    with pytest.raises(ConfigError) as exc:
        run_sweep(params, loop, specs, str(tmp_path / "x.npz"), None)
    for w in words:
        assert w in str(exc.value)


def test_cmd_sweep_bad_suffixes(params, tmp_path):
    with pytest.raises(ConfigError, match=r"\.npz or \.json"):
        run_sweep(params, "current", ["current.kpi=0:10:5"], str(tmp_path / "x.csv"), None)
    with pytest.raises(ConfigError, match=r"\.svg or \.png"):
        run_sweep(params, "current", ["current.kpi=0:10:5"], str(tmp_path / "x.npz"), str(tmp_path / "f.gif"))


def test_progress_off_in_ci_and_without_terminal(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert not progress_enabled(None, 1000)
    monkeypatch.delenv("CI")
    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert not progress_enabled(None, 1000)
    assert progress_enabled(True, 10)


def test_chunking_does_not_change_results(params):
    grids = [("velocity.kp", 0.01, 1.0, 37), ("velocity.delay", 0.0, 0.3, 23)]
    a = S.sweep(params, "velocity.with_delay", grids)
    b = S.sweep(params, "velocity.with_delay", grids, chunk_points=50)
    assert np.array_equal(a.stable, b.stable) and np.array_equal(a.spectral_radius, b.spectral_radius)


# --------------------------------------------------------------------------- Dask

def test_dask_local_cluster_gives_identical_results(params):
    distributed = pytest.importorskip("distributed")
    grids = [("velocity.kp", 0.01, 1.0, 41), ("velocity.delay", 0.0, 0.3, 17)]
    single = S.sweep(params, "velocity.with_delay", grids, chunk_points=100)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        dist = S.sweep(params, "velocity.with_delay", grids, scheduler=client, chunk_points=100)
        addr = S.sweep(params, "current", [("current.kpi", 0, 80, 50), ("current.zero", -0.5, 0.5, 20)],
                       scheduler=cluster.scheduler_address, chunk_points=100)
    assert np.array_equal(single.stable, dist.stable)
    assert np.array_equal(single.spectral_radius, dist.spectral_radius)
    ref = S.sweep(params, "current", [("current.kpi", 0, 80, 50), ("current.zero", -0.5, 0.5, 20)], chunk_points=100)
    assert np.array_equal(ref.spectral_radius, addr.spectral_radius) and np.array_equal(ref.stable, addr.stable)


def test_dask_default_local_cluster(params):
    pytest.importorskip("distributed")
    grids = [("current.kpi", 0, 80, 200), ("current.zero", -0.9, 0.9, 100)]
    assert np.array_equal(S.sweep(params, "current", grids, scheduler="local", chunk_points=2000).spectral_radius,
                          S.sweep(params, "current", grids, chunk_points=2000).spectral_radius)


def test_bad_scheduler(params):
    pytest.importorskip("distributed")
    with pytest.raises(ConfigError, match="scheduler"):
        S.sweep(params, "current", [("current.kpi", 0, 80, 5)], scheduler="bogus")


def test_loop_names_follow_the_catalogue():
    from windrower_verify import catalogue
    names = S.loop_names()
    assert "cylinder.branch2.A" in names and "cylinder.branch2.B" not in names
    assert set(names) == {e.name for e in catalogue.entries() if e.overrides is None}
