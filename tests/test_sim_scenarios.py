"""Scenarios, CSV and figures, batch runs of the reference implementation."""

import dataclasses

import numpy as np
import pytest

from windrower_verify.config import default_params
from windrower_verify.figures.scenarios import plot_scenario
from windrower_verify.sim import cascade, scenarios


@pytest.fixture(scope="module")
def params():
    return default_params()


@pytest.fixture(scope="module")
def results(params):
    return {name: scenarios.run_scenario(params, name) for name in scenarios.SCENARIOS}


CONTRACT = {
    "current-step": ("t", "i_ref", "i"),
    "cylinder-steps": ("t", "y_ref", "y", "branch", "i_ref"),
    "velocity-step": ("t", "v_ref", "v"),
    "field-path": ("t", "v_ref", "v", "v_open"),
}


def test_public_api():
    from windrower_verify import sim
    assert sim.SCENARIOS is scenarios.SCENARIOS
    assert callable(sim.run_batch) and not hasattr(sim, "validate")


def test_names():
    assert list(scenarios.SCENARIOS) == ["current-step", "cylinder-steps", "velocity-step", "field-path"]
    with pytest.raises(ValueError):
        scenarios.run_scenario(default_params(), "nope")


@pytest.mark.parametrize("name", list(CONTRACT))
def test_columns_and_frozen(results, name):
    r = results[name]
    for col in CONTRACT[name]:
        assert col in r.columns
    n = len(r.columns["t"])
    assert all(len(a) == n for a in r.columns.values())
    assert all(np.all(np.isfinite(a)) for a in r.columns.values())
    assert set(r.columns) <= set(scenarios.COLUMN_UNITS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.name = "x"
    with pytest.raises((TypeError, ValueError)):
        r.columns["t"][0] = 1.0


def test_current_step_tracks(results):
    c = results["current-step"].columns
    for t0, t1, val in ((0.3, 0.4, 0.8), (0.6, 0.7, 0.6), (0.9, 1.0, -0.7), (1.2, 1.3, 0.0)):
        w = (c["t"] >= t0) & (c["t"] < t1)
        assert np.max(np.abs(c["i"][w] - val)) < 0.05      # dither ripple only


def test_cylinder_steps_run_all_branches(results):
    c = results["cylinder-steps"].columns
    assert set(np.unique(c["branch"]).astype(int)) == {1, 2, 3, 4}
    assert np.any(c["y"] > 5) and np.any(c["y"] < -5)
    assert abs(c["y"][-1]) < 1.0


def test_velocity_step_reaches_setpoint(results):
    c = results["velocity-step"].columns
    assert abs(c["v"][-1] - c["v_ref"][-1]) < 0.1


def test_field_path_calibrated(results, params):
    m = results["field-path"].meta
    assert m["open_band"] == pytest.approx(params.sim.terrain.target_uncontrolled_error, abs=1e-3)
    assert 0 < m["closed_band"] < m["open_band"]


def test_csv_deterministic(results, tmp_path):
    r = results["cylinder-steps"]
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text(scenarios.csv_text(r))
    b.write_text(scenarios.csv_text(scenarios.run_scenario(default_params(), "cylinder-steps")))
    assert a.read_bytes() == b.read_bytes()
    lines = a.read_text().splitlines()
    assert lines[0].split(",")[:5] == ["t", "y_ref", "y", "y_meas", "branch"]
    assert lines[1].split(",")[4] in {"1", "2", "3", "4"}
    assert len(lines) == len(r.columns["t"]) + 1


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_plot_deterministic(results, tmp_path, suffix):
    r = results["current-step"]
    a, b = tmp_path / ("a" + suffix), tmp_path / ("b" + suffix)
    plot_scenario(r, a)
    plot_scenario(r, b)
    assert a.read_bytes() == b.read_bytes() and a.stat().st_size > 1000
    with pytest.raises(ValueError):
        plot_scenario(r, tmp_path / "c.pdf")


#: signals drawn per panel of each scenario's figure: Fig. 11 (current setpoint and
#: measured), Figs. 13-14 (position setpoint and position; current setpoint; branch),
#: Fig. 15 (velocity setpoint and measured), Figs. 16-17 (setpoint, cylinder held, closed
#: loop; terrain load)
PANELS = {"current-step": (2,), "cylinder-steps": (2, 1, 1), "velocity-step": (2,), "field-path": (3, 1)}


def _svg_panels(path):
    """Per axes of a matplotlib SVG: the vertex lists of its clipped line paths (data and grid)."""
    import re
    import xml.etree.ElementTree as ET
    ns = "{http://www.w3.org/2000/svg}"
    panels = []
    for g in ET.parse(path).iter(f"{ns}g"):
        if re.fullmatch(r"axes_\d+", g.get("id", "")):
            lines = []
            for line in g.iter(f"{ns}g"):
                if line.get("id", "").startswith("line2d_"):
                    for pth in line.findall(f"{ns}path"):
                        if pth.get("clip-path"):
                            nums = [float(v) for v in re.findall(r"[-+]?[0-9.]+(?:e[-+]?\d+)?|nan|inf", pth.get("d"))]
                            lines.append(list(zip(nums[0::2], nums[1::2])))
            panels.append(lines)
    return panels


def test_plot_every_scenario(results, tmp_path):
    """Every scenario draws its paper figure: one axes per panel, each with its signals drawn
    (clipped lines of more than two vertices, i.e. not grid lines), all coordinates finite."""
    for name, r in results.items():
        out = tmp_path / f"{name}.svg"
        plot_scenario(r, out)
        panels = _svg_panels(out)
        assert len(panels) == len(PANELS[name]), name
        for k, (lines, want) in enumerate(zip(panels, PANELS[name])):
            data = [v for v in lines if len(v) > 2]
            assert len(data) == want, (name, k)
            assert all(np.isfinite(v).all() for v in data), (name, k)
        assert all(np.isfinite(np.asarray(r.columns[c], dtype=float)).all() for c in CONTRACT[name]), name


def test_batch_equals_single_runs(params):
    n = 600
    ref = np.full(n, 8.0)
    ps = [params, params.with_overrides({"cylinder.plant.ka1": 0.045})]
    ps = ps * 16   # 32 members: the threaded path
    batch = cascade.run_batch(ps, "cylinder", ref)
    for b, p in enumerate(ps):
        single = cascade.run_batch(p, "cylinder", ref)
        np.testing.assert_array_equal(batch.data[b], single.data[0])
    assert not np.array_equal(batch["y"][0], batch["y"][1])


def test_batch_rejects_mixed_rates(params):
    with pytest.raises(ValueError):
        cascade.run_batch([params, params.with_overrides({"cylinder.sample_time": 0.1})], "cylinder", np.zeros(10))
    with pytest.raises(ValueError):
        cascade.run_batch(params, "position", np.zeros(10))


def test_switching_disabled_uses_branch1_only(params):
    p = params.with_overrides({"sim.switching": False})
    r = cascade.run_batch(p, "cylinder", np.concatenate([np.full(500, 10.0), np.zeros(500)]))
    assert set(np.unique(r["branch"][0][5:]).astype(int)) == {1}
