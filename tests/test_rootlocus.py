"""Root loci: python-control root_locus_map data against feedback poles; figures."""

import numpy as np
import pytest

from windrower_verify.analysis.rootlocus import locus, model_for
from windrower_verify.figures import rootlocus as frl

#: Issue 25: the root-locus tests printed scipy's "Badly conditioned filter coefficients"
#: (BadCoefficients) from the filtered loop's ss->tf conversion; the library now handles it
#: where it arises (models.plants, analysis.rootlocus), so here the warning is an error.
pytestmark = pytest.mark.filterwarnings("error::scipy.signal.BadCoefficients")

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
    a = frl.plot_locus(locus(params, "cylinder.branch1.A"), tmp_path / "a.svg").read_bytes()
    b = frl.plot_locus(locus(params, "cylinder.branch1.A"), tmp_path / "b.svg").read_bytes()
    assert a == b and b"<svg" in a


def test_figure_png(params, tmp_path):
    out = frl.plot_locus(locus(params, "current"), tmp_path / "f.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- adaptive locus

import control as ct

from windrower_verify.analysis import rootlocus as rl


@pytest.fixture(scope="module")
def loci(params):
    return {n: rl.locus(params, n) for n in ("current", "velocity", "velocity.with_delay", "cylinder.branch1.A")}


@pytest.mark.parametrize("name", ["current", "velocity", "velocity.with_delay", "cylinder.branch1.A"])
def test_locus_points_are_feedback_poles(loci, params, name):
    """Every locus point (a sample of them) is the pole set of control.feedback(k L)."""
    lc = loci[name]
    L = model_for(params, name).open_loop(1.0)
    for i in list(range(1, len(lc.gains), 17)) + [len(lc.gains) - 1]:  # k = 0: the open-loop poles
        k = lc.gains[i]
        assert k > 0
        ref = np.asarray(ct.feedback(k * L).poles())
        got = lc.loci[i]
        assert len(got) == len(ref)
        assert max(np.min(np.abs(ref - z)) for z in got) < 1e-9 * max(1.0, np.max(np.abs(ref)))
        assert max(np.min(np.abs(got - z)) for z in ref) < 1e-9 * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("name", ["current", "velocity", "velocity.with_delay", "cylinder.branch1.A"])
def test_locus_is_refined_and_complete(loci, name):
    """No branch steps farther than the step limit or turns sharper than MAX_TURN in view,
    and the last point has a branch at each finite zero in view."""
    lc = loci[name]
    view = rl.view_limit(lc.ol_poles, lc.ol_zeros, lc.poles_at_gain)
    feats = rl._features(lc.ol_poles, lc.ol_zeros, lc.poles_at_gain, view)
    step, allowed = rl.locus_steps(lc.loci, feats, view)
    assert np.all(step <= allowed * (1 + 1e-9))
    c = rl.clip_to_view(lc.loci, view)
    seg = np.diff(c, axis=0)
    a, b = seg[:-1], seg[1:]
    long_ = (np.abs(a) > allowed[:-1] / 8) & (np.abs(b) > allowed[1:] / 8)
    turn = np.abs(np.angle(b[long_] / a[long_]))
    assert turn.size == 0 or turn.max() <= rl.MAX_TURN
    zeros = lc.ol_zeros[np.abs(lc.ol_zeros) < view * np.sqrt(2)]
    for z in zeros:
        assert np.min(np.abs(lc.loci[-1] - z)) <= rl.ZERO_TOL
    assert len(lc.gains) <= rl.MAX_POINTS


def test_current_branch_reaches_its_zero(loci, params):
    """The real-axis branch ends at the zero of Ci (Fig. 5's z = -0.276), not short of it;
    the coarse grid of 1.6 times the bound stops far from it."""
    lc = loci["current"]
    zero = float(np.real(lc.ol_zeros[np.argmin(np.abs(lc.ol_zeros.imag))]))
    assert np.isclose(zero, -0.276, atol=5e-4)
    assert np.min(np.abs(lc.loci[-1] - zero)) <= rl.ZERO_TOL
    coarse = ct.root_locus_map(model_for(params, "current").open_loop(1.0), [1.6 * lc.bounds[0][0]]).loci[0]
    assert np.min(np.abs(coarse - zero)) > 10 * rl.ZERO_TOL  # the extension is what reaches it


def test_refinement_inserts_points_where_needed(params):
    """A grid too coarse for the step limit is refined; the cap is honoured."""
    m = model_for(params, "current")
    L = m.open_loop(1.0)
    g = np.geomspace(0.01, 100, 20)
    view = 1.15
    feats = np.asarray(ct.tf(L).poles())
    out = rl.refine_gains(L, g, feats, view, max_points=400)
    assert 20 < len(out) <= 400 and np.all(np.diff(out) > 0) and set(g) <= set(out)


def test_cluster_box_only_when_crowded(loci):
    cur, vel = loci["current"], loci["velocity"]
    for lc, crowded in ((cur, False), (vel, True)):
        view = rl.view_limit(lc.ol_poles, lc.ol_zeros, lc.poles_at_gain)
        box = frl.cluster_box(lc.poles_at_gain, np.concatenate([lc.ol_poles, lc.ol_zeros]), view)
        assert (box is not None) == crowded
    view = rl.view_limit(vel.ol_poles, vel.ol_zeros, vel.poles_at_gain)
    x0, x1, y0, y1 = frl.cluster_box(vel.poles_at_gain, np.concatenate([vel.ol_poles, vel.ol_zeros]), view)
    near = vel.poles_at_gain[np.abs(vel.poles_at_gain - 1) < 0.1]
    assert near.size and all(x0 < p.real < x1 and y0 < p.imag < y1 for p in near)
    assert x1 - x0 < 0.2 * view


def test_overlay_figure(params, tmp_path):
    """Fig. 10: regions 1A and 1B on one figure, both design-pole sets and both bounds named."""
    lcs = [rl.locus(params, n) for n in ("cylinder.branch1.A", "cylinder.branch1.B")]
    a = frl.plot_overlay(lcs, tmp_path / "a.svg").read_text()
    b = frl.plot_overlay(lcs, tmp_path / "b.svg").read_text()
    assert a == b
    for text in ("region 1A", "region 1B", "(1A)", "(1B)", "stability bound", "Fig. 10"):
        assert text in a, text
    A, B = rl.locus(params, "cylinder.branch1.A", n=50), rl.locus(params, "cylinder.branch1.B", n=50)
    assert f"{A.bounds[0][2]} (1A)" in a and f"{B.bounds[0][2]} (1B)" in a
    assert "<g id=\"axes_2\">" in a  # the zoom inset on the crowded closed-loop poles


def test_annotation_beside_its_marker_and_off_the_avoided_box():
    """annotate_beside puts the label next to the marker and flips it off an avoided box."""
    from windrower_verify.figures import style as ps
    with ps.context():
        fig = ps.figure("wide")
        ax = fig.add_subplot(1, 1, 1)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        avoid = [(0.5, 0.5, 1.0, 1.0)]  # the upper right of the marker
        t = ps.annotate_beside(ax, "stability bound", (0.5, 0.5), direction=(1, 1), avoid=avoid)
        r = fig.canvas.get_renderer()
        bb = t.get_window_extent(r)
        mx, my = ax.transData.transform((0.5, 0.5))
        ax_bb = ax.get_window_extent(r)
        fx0 = (bb.x0 - ax_bb.x0) / ax_bb.width
        fy0 = (bb.y0 - ax_bb.y0) / ax_bb.height
        fx1 = (bb.x1 - ax_bb.x0) / ax_bb.width
        fy1 = (bb.y1 - ax_bb.y0) / ax_bb.height
        assert not (fx0 < 1.0 and fx1 > 0.5 and fy0 < 1.0 and fy1 > 0.5)  # not on the avoided box
        dist = max(0.0, bb.x0 - mx, mx - bb.x1) + max(0.0, bb.y0 - my, my - bb.y1)
        assert dist < 30  # pixels: beside the marker
        assert len(avoid) == 2  # later labels avoid this one


@pytest.mark.parametrize("name", ["current", "current.with_filter", "cylinder.branch1.B", "velocity.with_delay"])
def test_refinement_branches_are_python_controls(name):
    """The refinement passes' stacked-eigenvalue branches equal python-control's
    root_locus_map (roots and their sorting into branches), so they choose the gains the
    final python-control locus would."""
    import control as ct
    import numpy as np
    from windrower_verify import catalogue
    from windrower_verify.analysis.rootlocus import _branches
    from windrower_verify.config import default_params

    L = catalogue.get(name).loop_model(default_params()).open_loop(1.0)
    gains = np.concatenate([[0.0], np.geomspace(1e-4, 1e3, 80)])
    ours = _branches(L)(gains)
    ref = np.asarray(ct.root_locus_map(L, gains).loci)
    assert ours.shape == ref.shape
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)
