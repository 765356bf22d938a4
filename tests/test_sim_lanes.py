"""The lanes kernel (run axis innermost) against the per-run fine-step kernel: the same bits.

Tolerance: none.  Both kernels evaluate the same IEEE expressions in the same order
(no fast-math, no FMA contraction; sqrt, floor and division correctly rounded in vector
and scalar form), so every logged column of every scenario must be equal exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from windrower_verify.config import default_params
from windrower_verify.sim import cascade, layout, scenarios, vehicle
from windrower_verify.sim._jit import HAVE_NUMBA


@pytest.fixture(scope="module")
def params():
    return default_params()


def _forced(monkeypatch, kernel, used):
    real = cascade.run_rows

    def run_rows(*args, **kw):
        kw["kernel"] = kernel
        used.append(kernel)
        return real(*args, **kw)

    monkeypatch.setattr(cascade, "run_rows", run_rows)


def _scenario(params, name, monkeypatch, kernel):
    used = []
    with monkeypatch.context() as m:
        _forced(m, kernel, used)
        if name == "field-path":
            res = scenarios.field_path(params, scenarios.field_runs(params, scale=0.6))
        else:
            res = scenarios.run_scenario(params, name)
    assert used and set(used) == {kernel}
    return res


@pytest.mark.parametrize("name", ["current-step", "cylinder-steps", "velocity-step", "field-path"])
def test_every_scenario_is_bit_identical(params, name, monkeypatch):
    ref = _scenario(params, name, monkeypatch, "per-run")
    new = _scenario(params, name, monkeypatch, "lanes")
    assert set(ref.columns) == set(new.columns)
    for col in ref.columns:
        a, b = np.asarray(ref.columns[col]), np.asarray(new.columns[col])
        assert a.shape == b.shape and a.size > 0
        assert np.array_equal(a, b), f"{name}: column {col} differs (max {np.nanmax(np.abs(a - b)):g})"


def _mc_rows(params, n, scale):
    rng = np.random.default_rng(7)
    ka1, ka3 = float(params.cylinder.plant.ka1), float(params.cylinder.plant.ka3)
    members = []
    for _ in range(n):
        u = rng.random(5)
        members.append(params.with_overrides({
            "cylinder.plant.ka1": ka1 * (0.8 + 0.4 * u[0]),
            "cylinder.plant.kb1": ka1 * params.cylinder.plant.area_ratio * (0.8 + 0.4 * u[1]),
            "cylinder.plant.ka3": ka3 * (0.8 + 0.4 * u[2]),
            "cylinder.valve.i_at": float(params.cylinder.valve.i_at) * (0.95 + 0.1 * u[3]),
            "sim.vehicle.can_delay": [0.1, 0.15, 0.2][int(3 * u[4])]}))
    rows = layout.param_rows(members)
    rows[:, layout.TERRAIN_SCALE] = scale * (0.5 + rng.random(n))
    return rows


def test_monte_carlo_batch_bit_identical_across_groups(params):
    """40 runs: one full group of 32 lanes and one padded group; each run as the per-run kernel."""
    rows = _mc_rows(params, 40, 0.6)
    table, ds = vehicle.terrain_table(params)
    n = int(round(25.0 / float(params.current.sample_time)))
    ref = np.full(n, float(params.sim.terrain.reference_speed))
    ref[: n // 5] = 0.0
    a = cascade.run_rows(rows, "velocity", ref, table=table, table_ds=ds, kernel="per-run")
    b = cascade.run_rows(rows, "velocity", ref, table=table, table_ds=ds, kernel="lanes")
    assert np.array_equal(a.data, b.data)
    # a run does not depend on its lane or on the other runs of its group
    c = cascade.run_rows(rows[[37, 3, 21]], "velocity", ref, table=table, table_ds=ds, kernel="lanes")
    assert np.array_equal(c.data, a.data[[37, 3, 21]])
    # the runs differ (the test would pass trivially on identical rows otherwise)
    assert np.ptp(a["v"][:, -1]) > 0.0


def _per_lane_batch(params, mode):
    """12 runs, each with its own reference, terrain table, plant row and sensor noise."""
    rng = np.random.default_rng(11)
    members = [params.with_overrides({
        "cylinder.plant.ka1": float(params.cylinder.plant.ka1) * (0.8 + 0.4 * rng.random()),
        "sim.terrain.segment_roughness": [x * (0.5 + rng.random()) for x in params.sim.terrain.segment_roughness],
        "sim.terrain.roughness_wavelengths": [x * (0.5 + 1.5 * rng.random())
                                              for x in params.sim.terrain.roughness_wavelengths]})
        for _ in range(12)]
    rows = layout.param_rows(members)
    rows[:, layout.TERRAIN_SCALE] = 0.8 * rng.random(12)
    tables = np.stack([vehicle.terrain_table(m)[0] for m in members])
    n = int(round(8.0 / float(params.current.sample_time)))
    lo, hi = {"velocity": (3.0, 14.0), "cylinder": (-20.0, 20.0), "current": (-1.0, 1.0)}[mode]
    ref = np.empty((12, n))
    for b in range(12):
        k = int(rng.integers(50, n - 50))
        ref[b, :k], ref[b, k:] = lo + (hi - lo) * rng.random(2)
    amp = np.where(np.arange(12) % 3 == 0, 0.0, 1.0)[:, None]     # every third run without noise
    nv = amp * 0.05 * rng.standard_normal((12, n))
    ny = amp * 0.1 * rng.standard_normal((12, n))
    return rows, ref, tables, nv, ny


@pytest.mark.parametrize("mode", ["velocity", "cylinder", "current"])
def test_per_run_references_terrains_and_noise_bit_identical(params, mode):
    """One batch of runs that differ in everything (reference, terrain, plant, noise) gives
    each run the bits of the per-run kernel run alone on its own inputs."""
    rows, ref, tables, nv, ny = _per_lane_batch(params, mode)
    ds = vehicle.TABLE_DS
    kw = dict(table=tables, table_ds=ds, speed_noise=nv, position_noise=ny)
    a = cascade.run_rows(rows, mode, ref, kernel="lanes", **kw)
    b = cascade.run_rows(rows, mode, ref, kernel="per-run", **kw)
    assert np.array_equal(a.data, b.data)
    for j in (0, 4, 11):
        one = cascade.run_rows(rows[j], mode, ref[j], table=tables[j], table_ds=ds, kernel="per-run",
                               speed_noise=nv[j], position_noise=ny[j])
        assert np.array_equal(one.data[0], a.data[j]), f"run {j}"
    # the runs differ, and the noise acts (the test would pass trivially otherwise)
    assert len({a.data[j].tobytes() for j in range(12)}) == 12
    quiet = cascade.run_rows(rows, mode, ref, table=tables, table_ds=ds, kernel="lanes")
    noisy = [j for j in range(12) if j % 3]
    if mode != "current":
        assert not np.array_equal(quiet.data[noisy], a.data[noisy])
    # zero noise is no noise, bit for bit
    assert np.array_equal(quiet.data[::3], a.data[::3])


def test_per_run_inputs_rejected_with_the_wrong_shape(params):
    rows = layout.param_rows([params] * 3)
    with pytest.raises(ValueError, match="ref"):
        cascade.run_rows(rows, "velocity", np.zeros((2, 50)))
    with pytest.raises(ValueError, match="speed_noise"):
        cascade.run_rows(rows, "velocity", np.zeros(50), speed_noise=np.zeros((3, 49)))


def test_ideal_current_and_lifted_limits_bit_identical(params):
    rows = layout.param_rows([params] * 3)
    rows[1, layout.IDEAL_CURRENT] = 1.0
    rows[2, layout.UMIN_I] = -5.0
    n = int(round(6.0 / float(params.current.sample_time)))
    ref = np.zeros(n)
    ref[100:300], ref[300:] = 12.0, -7.0
    a = cascade.run_rows(rows, "cylinder", ref, kernel="per-run", decimate=3)
    b = cascade.run_rows(rows, "cylinder", ref, kernel="lanes", decimate=3)
    assert np.array_equal(a.data, b.data)


def test_columns_subset_equals_full_log(params):
    rows = layout.param_rows([params] * 2)
    ref = np.full(500, 5.0)
    full = cascade.run_rows(rows, "velocity", ref, kernel="lanes")
    for kernel in ("lanes", "per-run"):
        part = cascade.run_rows(rows, "velocity", ref, columns=("v", "t"), kernel=kernel)
        assert part.columns == ("t", "v") and part.data.shape[1] == 2
        assert np.array_equal(part["v"], full["v"]) and np.array_equal(part.t, full.t)


def test_auto_kernel_choice_and_bad_arguments(params):
    rows = layout.param_rows([params] * cascade.LANES_MIN_BATCH)
    ref = np.full(50, 5.0)
    auto = cascade.run_rows(rows, "velocity", ref)
    assert np.array_equal(auto.data, cascade.run_rows(rows, "velocity", ref, kernel="per-run").data)
    with pytest.raises(ValueError, match="kernel"):
        cascade.run_rows(rows, "velocity", ref, kernel="fast")
    with pytest.raises(ValueError, match="columns"):
        cascade.run_rows(rows, "velocity", ref, columns=("v", "speed"))
    mixed = rows.copy()
    mixed[1, layout.N_SUB] = 10
    with pytest.raises(ValueError, match="lanes kernel"):
        cascade.run_rows(mixed, "velocity", ref, kernel="lanes")


_NO_NUMBA = """
import sys
sys.modules["numba"] = None
import numpy as np
from windrower_verify.config import default_params
from windrower_verify.sim import cascade, layout, vehicle
from windrower_verify.sim._jit import HAVE_NUMBA
assert not HAVE_NUMBA
p = default_params()
rows = layout.param_rows([p] * 2)
rows[:, layout.TERRAIN_SCALE] = [0.0, 0.7]
table, ds = vehicle.terrain_table(p)
ref = np.full(12, 7.0)
kw = dict(table=table, table_ds=ds, init=np.array([3.0, 2.0]))
a = cascade.run_rows(rows, "velocity", ref, kernel="per-run", **kw)
b = cascade.run_rows(rows, "velocity", ref, kernel="lanes", **kw)
c = cascade.run_rows(rows, "velocity", ref, **kw)
assert np.array_equal(a.data, b.data) and np.array_equal(a.data, c.data)
print("ok")
"""


def test_plain_python_fallback_without_numba():
    """Without numba both kernels run as plain Python and still agree bit for bit."""
    import os
    import subprocess
    import sys
    env = dict(os.environ)
    src = str(__import__("pathlib").Path(cascade.__file__).resolve().parents[2])
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", _NO_NUMBA], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


@pytest.mark.skipif(not HAVE_NUMBA, reason="the plain-Python fallback is exercised without numba")
def test_lanes_kernel_is_compiled():
    from windrower_verify.sim import lanes
    assert hasattr(lanes.run_lanes, "signatures")
