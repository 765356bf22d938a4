"""The analysis scripts (one per paper figure) draw what they say, into any folder."""

import importlib
import sys
from pathlib import Path

import pytest

ANALYSES = Path(__file__).resolve().parents[1] / "analyses"
SCRIPTS = {
    "fig05_current_root_locus": {"fig05_current_root_locus.svg", "fig05b_current_root_locus_with_filter.svg"},
    "fig10_cylinder_root_locus": {"fig10_cylinder_root_locus.svg", "fig10_eq5_as_printed.svg",
                                  "fig10_branch1_region1A.svg", "fig10_branch1_region1B.svg",
                                  "fig10_branch2_region1A.svg", "fig10_branch3_region1B.svg",
                                  "fig10_branch4_region1A.svg", "fig10_branch4_region1B.svg"},
    "sec26_velocity_root_locus": {"sec26_velocity_root_locus.svg", "sec26_velocity_root_locus_with_delay.svg"},
}


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_script_draws_its_figures(name, params, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ANALYSES))
    mod = importlib.import_module(name)
    monkeypatch.setattr(mod, "FIGURES", tmp_path)
    written = {Path(p).name for p in mod.draw(params)}
    assert written == SCRIPTS[name]
    for f in written:
        assert (tmp_path / f).read_bytes().startswith(b"<?xml")


def test_script_bad_config_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ANALYSES))
    import _paths
    bad = tmp_path / "bad.toml"
    bad.write_text("[current]\nkpi = \"x\"\n")
    monkeypatch.setattr(sys, "argv", ["fig05", "--config", str(bad)])
    assert _paths.run("doc", lambda p: []) == 2
    assert "current.kpi" in capsys.readouterr().err
