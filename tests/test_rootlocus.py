"""Root loci: python-control root_locus_map data against feedback poles; figures."""

import numpy as np
import pytest

from windrower_verify.analysis.rootlocus import locus, plot_root_locus, model_for

from test_exact_range import same_roots


@pytest.mark.parametrize("name", ["current", "cylinder.branch1.A", "velocity"])
def test_locus_branches_are_feedback_poles(params, name):
    lc = locus(params, name, n=200)
    m = model_for(params, name)
    for i in (5, 50, 150):
        assert same_roots(lc.loci[i], m.char_poles(lc.gains[i]), 1e-6)
    assert same_roots(lc.poles_at_gain, m.poles(), 1e-7)


def test_locus_marks_bounds_on_unit_circle(params):
    lc = locus(params, "current", n=200)
    (g, poles, label), = lc.bounds
    assert np.isclose(g, 55.998, atol=1e-3) and "56" in label
    assert np.min(np.abs(np.abs(poles) - 1)) < 1e-9


def test_figure_is_deterministic(params, tmp_path):
    a = plot_root_locus(params, "cylinder.branch1.A", tmp_path / "a.svg").read_bytes()
    b = plot_root_locus(params, "cylinder.branch1.A", tmp_path / "b.svg").read_bytes()
    assert a == b and b"<svg" in a


def test_figure_png(params, tmp_path):
    out = plot_root_locus(params, "current", tmp_path / "f.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
