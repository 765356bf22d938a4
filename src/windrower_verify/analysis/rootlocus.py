"""Root loci (python-control ``root_locus_map``) and figures in the style of Figs. 5 and 10.

Computing is separate from drawing: :func:`locus` returns the data, :func:`plot_root_locus`
draws it: open-loop poles (x), zeros (o), the closed-loop poles at the configured gain
(triangles), the unit circle, the constant-damping curve of the specification, and the
poles at each stability bound marked with their gain.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from .. import catalogue
from ..config import Params
from ..models import loops
from . import exact_range


@dataclass(frozen=True)
class Locus:
    name: str
    title: str
    gain_key: str
    gain: float
    dt: float
    gains: np.ndarray
    loci: np.ndarray          # [len(gains), n] closed-loop poles
    ol_poles: np.ndarray
    ol_zeros: np.ndarray
    poles_at_gain: np.ndarray
    bounds: tuple             # ((gain, poles ndarray, label), ...)
    zeta_spec: float | None = None  # the damping specification drawn as a curve

    def to_dict(self) -> dict:
        """JSON-ready (complex numbers as [re, im] pairs); :meth:`from_dict` inverts it."""
        def pairs(z):
            return [[float(complex(x).real), float(complex(x).imag)] for x in np.ravel(z)]
        return {"name": self.name, "title": self.title, "gain_key": self.gain_key, "gain": float(self.gain),
                "dt": float(self.dt), "gains": [float(g) for g in self.gains],
                "loci": [pairs(row) for row in self.loci], "ol_poles": pairs(self.ol_poles),
                "ol_zeros": pairs(self.ol_zeros), "poles_at_gain": pairs(self.poles_at_gain),
                "bounds": [[float(g), pairs(p), str(lbl)] for g, p, lbl in self.bounds],
                "zeta_spec": self.zeta_spec}

    @classmethod
    def from_dict(cls, d) -> "Locus":
        def cplx(ps):
            return np.array([complex(re, im) for re, im in ps], dtype=complex)
        return cls(d["name"], d["title"], d["gain_key"], d["gain"], d["dt"], np.asarray(d["gains"], dtype=float),
                   np.array([cplx(row) for row in d["loci"]], dtype=complex), cplx(d["ol_poles"]),
                   cplx(d["ol_zeros"]), cplx(d["poles_at_gain"]),
                   tuple((g, cplx(p), lbl) for g, p, lbl in d["bounds"]), d.get("zeta_spec"))


def model_for(params: Params, name: str) -> loops.LoopModel:
    """The loop model of a catalogue name (:func:`windrower_verify.catalogue.get`)."""
    return catalogue.get(name).loop_model(params)


#: Resolution of the locus: between consecutive gains no branch moves farther in the
#: z-plane than ``STEP_FRACTION`` of its distance to the nearest marked point (an
#: open-loop pole or zero, a closed-loop pole at the configured gain), and never farther
#: than ``MAX_STEP`` nor (where it is that close) needs to be nearer than ``MIN_STEP``;
#: a branch turns by at most ``MAX_TURN`` radians between segments longer than an eighth of
#: that step.  ``MAX_POINTS`` caps the gains.
MAX_STEP, MIN_STEP, STEP_FRACTION = 0.02, 0.0015, 0.1
MAX_TURN = np.radians(12.0)
MAX_POINTS = 2400
#: The gain range extends (by doublings, at most ``MAX_EXTENSION`` times the range the
#: bounds give) until each finite zero in view has a branch within ``ZERO_TOL`` of it.
ZERO_TOL = 0.01
MAX_EXTENSION = 1e4


def view_limit(ol_poles, ol_zeros, poles_at_gain) -> float:
    """Half-width of the square z-plane view of a locus figure: the unit circle, the poles,
    the zeros within |z| < 2 and the closed-loop poles, with a margin (at most 2.2)."""
    z = np.asarray(ol_zeros, dtype=complex)
    pts = np.concatenate([np.asarray(ol_poles, dtype=complex), z[np.abs(z) < 2],
                          np.asarray(poles_at_gain, dtype=complex)])
    return float(min(max(1.15, float(np.nanmax(np.abs(pts))) * 1.1), 2.2))


def step_limit(z, features, view: float) -> np.ndarray:
    """The largest step allowed at locus points ``z`` (see :data:`MAX_STEP`)."""
    z = np.asarray(z, dtype=complex)
    f = np.asarray(features, dtype=complex)
    d = np.min(np.abs(z[..., None] - f), axis=-1) if f.size else np.full(z.shape, np.inf)
    return np.clip(STEP_FRACTION * d, MIN_STEP, MAX_STEP)


def clip_to_view(z, view: float) -> np.ndarray:
    """Locus points outside the disc of radius ``view * sqrt(2)`` (the view's corners)
    moved radially onto it: steps out of sight need no refinement."""
    z = np.asarray(z, dtype=complex)
    r = view * np.sqrt(2.0)
    a = np.abs(z)
    return np.where(a > r, z * (r / np.where(a > 0, a, 1.0)), z)


def _features(ol_poles, ol_zeros, design, view) -> np.ndarray:
    f = np.concatenate([np.asarray(ol_poles, complex), np.asarray(ol_zeros, complex), np.asarray(design, complex)])
    return f[np.isfinite(f) & (np.abs(f) < 2 * view)]


def locus_steps(loci, features, view: float) -> tuple[np.ndarray, np.ndarray]:
    """Per gain interval: the largest branch step in view and the step allowed there."""
    c = clip_to_view(loci, view)
    step = np.abs(np.diff(c, axis=0))
    allowed = np.minimum(step_limit(c[:-1], features, view), step_limit(c[1:], features, view))
    return step, allowed


#: Leading numerator coefficients below this fraction of the largest are the round-off of
#: python-control's state-space to transfer-function conversion, not a zero: a loop whose
#: delay is a whole number of samples has num = [2.7e-15, -3.7e-15, 4.7e-16, 3.09, -5.82, 2.74],
#: whose three "zeros" at |z| ~ 1e5 are cube roots of noise (they moved from 1.9e5 to 1.05e5
#: between two dependency sets and drew a marker 22000 px outside the figure).
NEGLIGIBLE_COEFFICIENT = 1e-12


def open_loop_polynomials(L) -> tuple[np.ndarray, np.ndarray]:
    """(numerator, denominator) of a SISO loop in descending powers of z, each without
    leading coefficients that are zero or negligible (:data:`NEGLIGIBLE_COEFFICIENT`,
    relative to the polynomial's largest coefficient)."""
    tf = ct.tf(L)

    def trimmed(c):
        c = np.atleast_1d(np.asarray(c, dtype=float))
        scale = float(np.max(np.abs(c))) if c.size and np.all(np.isfinite(c)) else 0.0
        k = 0
        while k < c.size - 1 and abs(c[k]) <= NEGLIGIBLE_COEFFICIENT * scale:
            k += 1
        return c[k:]
    return trimmed(tf.num[0][0]), trimmed(tf.den[0][0])


def open_loop_zeros(L) -> np.ndarray:
    """The finite zeros of a SISO loop: the roots of its trimmed numerator
    (:func:`open_loop_polynomials`); zeros at infinity are not listed."""
    num, _ = open_loop_polynomials(L)
    return np.roots(num) if num.size > 1 else np.zeros(0, dtype=complex)


def _branches(L):
    """``gains -> loci`` for the refinement passes: the roots of den + k num for a batch of
    gains from one stacked eigenvalue call (companion matrices, as ``numpy.roots`` builds
    them), sorted into branches the way python-control's root locus sorts them (each root
    to the nearest free branch of the previous gain).  The final locus is python-control's
    (``root_locus_map``); this only chooses where to insert gains, several times faster.
    None when the leading coefficient can vanish (a biproper loop): python-control then."""
    num, den = open_loop_polynomials(L)
    n = den.size - 1
    if n < 1 or num.size > n or not np.all(np.isfinite(num)) or not np.all(np.isfinite(den)):
        return None
    num = np.concatenate([np.zeros(n + 1 - num.size), num])

    def loci(gains):
        g = np.asarray(gains, dtype=float)
        P = den[None, :] + g[:, None] * num[None, :]
        C = np.zeros((g.size, n, n))
        C[:, 0, :] = -P[:, 1:] / P[:, :1]
        if n > 1:
            C[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        R = np.sort(np.linalg.eigvals(C), axis=1)
        out = np.empty_like(R)
        out[0] = R[0]
        for i in range(1, g.size):
            prev, free = out[i - 1], list(range(n))
            for elem in R[i]:
                j = int(np.argmin(np.abs(elem - prev[free])))
                out[i, free.pop(j)] = elem
        return out
    return loci


def refine_gains(L, gains, features, view: float, *, max_points: int = MAX_POINTS,
                 with_loci: bool = False):
    """Insert gains where a branch steps farther than :func:`step_limit` or turns by more
    than :data:`MAX_TURN` (python-control's ``root_locus_map`` gives the branches), until
    none does or ``max_points`` is reached.  An interval whose step exceeds the allowed one
    ``r`` times gets ``ceil(r) - 1`` gains (at most 7) spaced geometrically in one pass,
    so that few passes are needed; ``with_loci`` also returns the last pass's branches."""
    gains = np.unique(np.asarray(gains, dtype=float))
    fast = _branches(L)
    loci = None
    for _ in range(60):
        loci = fast(gains) if fast is not None else np.asarray(ct.root_locus_map(L, gains).loci)
        step, allowed = locus_steps(loci, features, view)
        ratio = (step / allowed).max(axis=1)
        bad = ratio > 1
        c = clip_to_view(loci, view)
        seg = np.diff(c, axis=0)
        a, b = seg[:-1], seg[1:]
        long_ = (np.abs(a) > allowed[:-1] / 8) & (np.abs(b) > allowed[1:] / 8)
        with np.errstate(invalid="ignore", divide="ignore"):
            turn = np.abs(np.angle(b / np.where(a == 0, 1, a)))
        turned = np.any(long_ & (turn > MAX_TURN), axis=1)
        bad[:-1] |= turned
        bad[1:] |= turned
        lo, hi = gains[:-1], gains[1:]
        bad &= (hi - lo) > 1e-10 * np.maximum(hi, 1e-300)
        idx = np.flatnonzero(bad)
        room = max_points - gains.size
        if idx.size == 0 or room <= 0:
            break
        if idx.size > room:  # the largest excess first
            idx = np.sort(idx[np.argsort(-ratio[idx], kind="stable")[:room]])
        pieces = np.clip(np.ceil(np.where(ratio[idx] > 1, ratio[idx], 2.0)), 2, 8).astype(int)
        new = []
        for i, m in zip(idx, pieces):
            l, h = lo[i], hi[i]
            t = np.arange(1, m) / m
            new.append(l * (h / l) ** t if l > 0 else h * t)
        new = np.concatenate(new)
        if gains.size + new.size > max_points:
            new = new[: max_points - gains.size]
        gains = np.unique(np.concatenate([gains, new]))
        loci = None
    if loci is None or fast is not None:  # the locus itself is python-control's
        loci = np.asarray(ct.root_locus_map(L, gains).loci)
    return (gains, loci) if with_loci else gains


def gain_top(L, top: float, zeros, view: float) -> float:
    """The largest gain of the locus: ``top`` doubled until every finite zero in view has a
    closed-loop pole within :data:`ZERO_TOL` and every other closed-loop pole has left the
    view (at most ``top * MAX_EXTENSION``)."""
    z = np.asarray(zeros, dtype=complex)
    r = view * np.sqrt(2.0)
    z = z[np.isfinite(z) & (np.abs(z) < r)]
    limit = top * MAX_EXTENSION
    k = top
    while k < limit:
        poles = np.asarray(ct.root_locus_map(L, [k]).loci)[0]
        near = np.zeros(poles.shape, bool)
        for zz in z:
            near[np.argmin(np.abs(poles - zz) + 1e9 * near)] = True
        reached = all(np.min(np.abs(poles - zz)) <= ZERO_TOL for zz in z)
        if reached and np.all(near | (np.abs(poles) > r)):
            break
        k *= 2.0
    return float(min(k, limit))


def locus(params: Params, name: str, n: int = 300, *, max_points: int = MAX_POINTS) -> Locus:
    """The root locus of a catalogue loop: ``n`` log-spaced gains up to 1.6 times the upper
    stability bound (10 times the gain without one), extended until the branches reach the
    finite zeros (:func:`gain_top`), then refined (:func:`refine_gains`)."""
    entry = catalogue.get(name)
    model = entry.loop_model(params)
    gi = exact_range.gain_interval(entry.params_for(params), entry.model_name)
    top = (gi.upper if gi.upper else 10 * model.gain) * 1.6
    top = max(top, 2 * model.gain)
    L = model.open_loop(1.0)
    import warnings
    from scipy.signal import BadCoefficients
    with warnings.catch_warnings():  # ss -> tf leaves a ~1e-17 leading numerator coefficient (plants.zoh)
        warnings.simplefilter("ignore", BadCoefficients)
        tf = ct.tf(L)
        ol_poles, ol_zeros = np.asarray(tf.poles()), np.asarray(open_loop_zeros(L), dtype=complex)
    design = np.asarray(model.char_poles())
    view = view_limit(ol_poles, ol_zeros, design)
    end = gain_top(L, top, ol_zeros, view)
    per_decade = n / 5.0
    extra = max(int(np.ceil(per_decade * np.log10(end / top))), 0)
    gains = np.concatenate([[0.0], np.geomspace(top * 1e-5, top, n), np.geomspace(top, end, extra + 1),
                            [model.gain]])
    gains, loci = refine_gains(L, gains, _features(ol_poles, ol_zeros, design, view), view, max_points=max_points,
                               with_loci=True)
    bounds = []
    for g, kind in ((gi.lower, gi.boundary_kinds[0]), (gi.upper, gi.boundary_kinds[1])):
        if g is not None and g > 0:
            bounds.append((float(g), np.asarray(model.char_poles(g)), f"{model.gain_key.split('.')[-1]} = {g:.4g}"))
    zeta = params.specs.current_damping if name.startswith("current") else params.specs.cylinder_damping
    return Locus(name, model.title, model.gain_key, model.gain, model.dt, np.asarray(gains, dtype=float), loci,
                 ol_poles, ol_zeros, design, tuple(bounds), float(zeta))


def _zeta_curve(zeta: float, n: int = 400) -> np.ndarray:
    """z = e^{sT} along s = wn(-zeta + j sqrt(1 - zeta^2)), wn T in [0, pi/sqrt(1-zeta^2)]."""
    th = np.linspace(0, np.pi, n)
    a = zeta / np.sqrt(1 - zeta ** 2)
    return np.exp(-a * th + 1j * th)


def plot_root_locus(params: Params, name: str, path: str | Path, *, zeta_spec: float | None = None) -> Path:
    """Compute and write the root-locus figure of a loop (``.svg`` or ``.png``)."""
    return plot_locus(locus(params, name), path, zeta_spec=zeta_spec)


def plot_root_loci(params: Params, names, path: str | Path, *, title: str | None = None) -> Path:
    """Compute the loci of several loops and write them overlaid on one figure (Fig. 10:
    the cylinder loop in regions 1A and 1B)."""
    lcs = [locus(params, n) for n in names]
    return plot_loci(lcs, path, labels=[overlay_label(lc) for lc in lcs], title=title or overlay_title(lcs))


def overlay_label(lc: Locus) -> str:
    """The legend name of one locus of an overlay: its valve region, else its loop name."""
    parts = lc.name.split(".")
    if len(parts) >= 3 and parts[0] == "cylinder" and parts[2] in ("A", "B"):
        return f"region 1{parts[2]} (K{parts[2]}1)"
    return lc.name


def overlay_title(lcs) -> str:
    """The title of an overlay: the loops' titles with the region named once for all."""
    titles = [lc.title for lc in lcs]
    if all(lc.name.startswith("cylinder.branch") for lc in lcs):
        regions = " and ".join(overlay_label(lc).split(" ")[1] for lc in lcs)
        head = titles[0].split(", region")[0]
        return f"{head}, regions {regions} (cf. Fig. 10)"
    return "; ".join(titles)


_STYLES = ({"color": "locus", "ls": "-", "lw": 2.6, "alpha": 0.55, "design": "design", "bound": "bound",
            "marker": "^"},
           {"color": "locus2", "ls": (0, (4, 2)), "lw": 1.3, "alpha": 1.0, "design": "design2", "bound": "bound2",
            "marker": "v"})


def _unique(z, tol: float = 1e-6) -> np.ndarray:
    out: list = []
    for x in np.ravel(np.asarray(z, dtype=complex)):
        if np.isfinite(x) and not any(abs(x - y) <= tol * max(1.0, abs(x)) for y in out):
            out.append(x)
    return np.array(out, dtype=complex)


def cluster_box(design, markers, view: float):
    """The zoom box (x0, x1, y0, y1) around closed-loop poles at the configured gain that sit
    closer than 5 % of the view's width to another marked point, or None when none does."""
    design = _unique(design)
    markers = _unique(np.concatenate([np.asarray(markers, complex), design]))
    near = 0.05 * 2 * view
    crowded = []
    for p in design[design.imag >= -1e-12]:  # the lower half mirrors the upper
        others = markers[(np.abs(markers - p) > 1e-9) & (np.abs(markers - np.conj(p)) > 1e-9)]
        if others.size and np.min(np.abs(others - p)) < near:
            crowded.append(p)
    if not crowded:
        return None
    crowded = np.array(crowded)
    # a conjugate pair is zoomed on whole only when its halves are themselves close
    pts = np.concatenate([crowded, [np.conj(p) for p in crowded if abs(p.imag) < near / 2]])
    close = markers[np.min(np.abs(markers[:, None] - pts[None, :]), axis=1) < near]
    pts = np.concatenate([pts, close])
    x0, x1, y0, y1 = pts.real.min(), pts.real.max(), pts.imag.min(), pts.imag.max()
    half = 0.5 * max(x1 - x0, y1 - y0) * 1.35 + 0.01 * view
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return (cx - half, cx + half, cy - half, cy + half)


def plot_locus(lc: Locus, path: str | Path, *, zeta_spec: float | None = None) -> Path:
    """Write the root-locus figure of computed locus data; deterministic bytes."""
    return plot_loci([lc], path, zeta_spec=zeta_spec)


def plot_loci(lcs, path: str | Path, *, labels=None, title: str | None = None,
              zeta_spec: float | None = None) -> Path:
    """Write the root-locus figure of one or two computed loci (overlaid, distinct styles) in the
    style of Figs. 5 and 10: the z-plane with the unit circle, open-loop poles (x) and zeros
    (o), the closed-loop poles at the configured gain (triangles, labelled beside them), the
    poles at each stability bound (squares, labelled), the constant-damping curve of the
    specification, the legend below the axes and, where closed-loop poles crowd other marks,
    an inset zoomed on them with its box drawn.  Deterministic bytes."""
    from .. import plotstyle as ps
    from matplotlib.lines import Line2D

    lcs = list(lcs)
    if not 1 <= len(lcs) <= len(_STYLES):
        raise ValueError(f"plot_loci draws 1 to {len(_STYLES)} loci, got {len(lcs)}")
    path = ps.check_path(path, (".svg", ".png", ".pdf"))
    labels = list(labels) if labels is not None else (["root locus"] if len(lcs) == 1 else [lc.name for lc in lcs])
    first = lcs[0]
    zeta_spec = zeta_spec if zeta_spec is not None else (first.zeta_spec if first.zeta_spec is not None else 0.707)
    ol_poles = _unique(np.concatenate([lc.ol_poles for lc in lcs]))
    ol_zeros = _unique(np.concatenate([lc.ol_zeros for lc in lcs]))
    design_all = np.concatenate([lc.poles_at_gain for lc in lcs])
    lim = max(view_limit(lc.ol_poles, lc.ol_zeros, lc.poles_at_gain) for lc in lcs)
    bound_pts = []
    for lc in lcs:
        for g, poles, label in lc.bounds:
            gap = np.abs(np.abs(poles) - 1)
            bound_pts.append(poles[gap <= gap.min() + 1e-6])
    markers = np.concatenate([ol_poles, ol_zeros[np.abs(ol_zeros) < 2 * lim]] + bound_pts)
    box = cluster_box(design_all, markers, lim)
    C = ps.COLORS
    with ps.context():
        n_handles = 3 + len(lcs) * 2 + (1 if len(ol_zeros) else 0) + (1 if bound_pts else 0)
        side, left, bottom = 5.0, 0.95, 0.85 + 0.23 * ((n_handles + 1) // 2)  # inches: the legend below
        fig = ps.figure((ps.WIDTH, bottom + side + 0.6))
        fw, fh = fig.get_size_inches()
        ax = fig.add_axes((left / fw, bottom / fh, side / fw, side / fh))
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        axes = [ax]
        axins = None
        avoid: list = []
        if box is not None:
            f0, f1 = ps.axes_fraction(ax, (box[0], box[2])), ps.axes_fraction(ax, (box[1], box[3]))
            keep = (f0[0] - 0.02, f0[1] - 0.02, f1[0] + 0.02, f1[1] + 0.02)
            curves = [lc.loci[:, j] for lc in lcs for j in range(lc.loci.shape[1])]
            rect = ps.choose_inset(ax, curves, np.concatenate([markers, design_all]), keep)
            axins = ax.inset_axes(rect)
            axes.append(axins)
            # tick labels on the inset's sides that face the middle of the plane
            if rect[0] < 0.25:
                axins.yaxis.tick_right()
            if rect[1] < 0.25:
                axins.xaxis.tick_top()
            pad = 0.08
            avoid.append((rect[0] - pad, rect[1] - pad, rect[0] + rect[2] + pad, rect[1] + rect[3] + pad))
        handles = []
        t = np.linspace(0, 2 * np.pi, 721)
        zc = _zeta_curve(zeta_spec)
        for a in axes:
            a.plot(np.cos(t), np.sin(t), color=C["guide"], lw=0.9, ls="--")
            a.plot(zc.real, zc.imag, color="0.7", lw=0.8, ls=":")
            a.plot(zc.real, -zc.imag, color="0.7", lw=0.8, ls=":")
            a.axhline(0, color="0.85", lw=0.6, zorder=0)
            a.axvline(0, color="0.85", lw=0.6, zorder=0)
        handles.append(Line2D([], [], color=C["guide"], lw=0.9, ls="--", label="unit circle"))
        handles.append(Line2D([], [], color="0.7", lw=0.8, ls=":", label=f"ζ = {zeta_spec:g}"))
        for i, (lc, st) in enumerate(zip(lcs, _STYLES)):
            for a in axes:
                for j in range(lc.loci.shape[1]):
                    br = lc.loci[:, j]
                    a.plot(br.real, br.imag, color=C[st["color"]], lw=st["lw"], ls=st["ls"], alpha=st["alpha"],
                           solid_capstyle="round", zorder=2 + i)
            handles.append(Line2D([], [], color=C[st["color"]], lw=st["lw"], ls=st["ls"], alpha=st["alpha"],
                                  label=labels[i] if len(lcs) > 1 else "root locus"))
        for a in axes:
            a.plot(ol_poles.real, ol_poles.imag, "x", color="k", ms=9 if a is ax else 8, mew=1.6, zorder=7)
            if len(ol_zeros):
                a.plot(ol_zeros.real, ol_zeros.imag, "o", mfc="none", mec="k", ms=8 if a is ax else 7, mew=1.3,
                       zorder=7)
        handles.append(Line2D([], [], marker="x", color="k", ms=8, mew=1.6, ls="none", label="open-loop poles"))
        if len(ol_zeros):
            handles.append(Line2D([], [], marker="o", mfc="none", mec="k", ms=7, mew=1.3, ls="none",
                                  label="open-loop zeros"))
        ax.set_aspect("equal")
        if axins is not None:
            axins.set_xlim(box[0], box[1])
            axins.set_ylim(box[2], box[3])
            axins.set_aspect("equal")
            axins.tick_params(labelsize=ps.TICK_SIZE - 1)
            axins.set_facecolor("white")
            ax.indicate_inset_zoom(axins, edgecolor="0.35", lw=0.8)

        def in_box(z):
            return box is not None and box[0] <= z.real <= box[1] and box[2] <= z.imag <= box[3]

        # closed-loop poles at the configured gain, labelled beside the dominant one
        for i, (lc, st) in enumerate(zip(lcs, _STYLES)):
            p = lc.poles_at_gain
            key = lc.gain_key.split(".")[-1]
            for a in axes:
                a.plot(p.real, p.imag, st["marker"], color=C[st["design"]], ms=8, mec="white", mew=0.5, zorder=8)
            tag = f"{key} = {lc.gain:g}" + (f" ({labels[i].split(' ')[1]})" if len(lcs) > 1 else "")
            handles.append(Line2D([], [], marker=st["marker"], color=C[st["design"]], ms=8, ls="none",
                                  label=f"closed loop, {tag}"))
            upper = p[p.imag >= -1e-12] if np.any(p.imag >= -1e-12) else p
            dom = upper[np.argmax(np.abs(upper))]
            target = axins if in_box(dom) else ax
            # beside the pole, away from the real axis; two sets: one to the left, one to the right
            d = ((-1.0, 0.6) if i == 0 else (1.0, -0.6)) if len(lcs) > 1 else (1.0, 0.6)
            ps.annotate_beside(target, tag, (dom.real, dom.imag), direction=d, color=C[st["design"]],
                               distance=11, avoid=avoid if target is ax else [])
        # stability bounds: one label per crossing point, every gain that puts poles there
        marks: list = []
        for i, (lc, st) in enumerate(zip(lcs, _STYLES)):
            for g, poles, label in lc.bounds:
                gap = np.abs(np.abs(poles) - 1)
                on = poles[gap <= gap.min() + 1e-6]
                for a in axes:
                    a.plot(on.real, on.imag, "s", mfc="none", mec=C[st["bound"]], ms=9 + 3 * i, mew=1.5, zorder=9)
                top = on[np.argmax(on.imag)]
                tag = label + (f" ({labels[i].split(' ')[1]})" if len(lcs) > 1 else "")
                for m in marks:
                    if abs(m["z"] - top) < 0.02 * lim:
                        m["tags"].append(tag)
                        break
                else:
                    marks.append({"z": top, "tags": [tag], "color": C[st["bound"]]})
        if marks:
            handles.append(Line2D([], [], marker="s", mfc="none", mec=C["bound"], ms=9, mew=1.5, ls="none",
                                  label="poles at a stability bound"))
        for m in marks:
            z = m["z"]
            d = (np.sign(z.real) or 1.0, 0.8 * (np.sign(z.imag) or 1.0))
            ps.annotate_beside(ax, "stability bound\n" + "\n".join(m["tags"]), (z.real, z.imag), direction=d,
                               color=m["color"] if len(m["tags"]) == 1 else "k", distance=12, avoid=avoid)
        ax.set_xlabel("Real axis")
        ax.set_ylabel("Imaginary axis")
        ax.set_title(ps.wrap_title(title or first.title, 64), fontsize=ps.TITLE_SIZE)
        ps.legend_below(ax, handles, ncol=2, bbox_to_anchor=(0.5, -0.6 / side))
        ps.save(fig, path)
    return path


def loop_name(params: Params, loop: str, *, branch: int | None = None, region: str | None = None,
              variant: str = "paper") -> str:
    """The catalogue name of a loop chosen on the command line (:func:`catalogue.choose`)."""
    return catalogue.choose(loop, branch=branch, region=region, variant=variant).name


# --------------------------------------------------------------------------- inside the cascade

#: The loop each family's gain is drawn beside inside the cascade (the hardware models the
#: lifted cascade contains, :func:`windrower_verify.analysis.cascade.loop_entries`).
CASCADE_LOOPS = {"current": "current.with_filter", "velocity": "velocity.with_delay"}


def _sorted_branches(R: np.ndarray) -> np.ndarray:
    """Eigenvalues per gain (rows) sorted into continuous branches (each root to the nearest
    free branch of the previous gain, as :func:`_branches`)."""
    out = np.empty_like(R)
    out[0] = np.sort_complex(R[0])
    n = R.shape[1]
    for i in range(1, R.shape[0]):
        prev, free = out[i - 1], list(range(n))
        for elem in R[i]:
            j = int(np.argmin(np.abs(elem - prev[free])))
            out[i, free.pop(j)] = elem
    return out


def cascade_locus(params: Params, name: str, n: int = 300) -> Locus:
    """The locus of a catalogue loop's gain inside the lifted cascade
    (:mod:`windrower_verify.analysis.cascade`): the eigenvalues of the lifted matrix on ``n``
    log-spaced gains up to 1.6 times the cascade's upper bound, every other gain as
    configured, on the cascade's frame (z of the frame period).  The cylinder loop's branch and
    region choose the combination; the current and velocity loops are drawn in branch 1,
    region 1A."""
    from . import cascade as ca
    entry = catalogue.get(name)
    branch, side = (entry.branch, entry.side) if entry.family == "cylinder" else (1, "A")
    key = entry.gain_key
    at = ca.matrix_of_gain(params, branch, side, key)
    rng = next(g for g in ca.gain_ranges(params, branch, side) if g.gain_key == key)
    k0 = float(params.get_path(key))
    top = 1.6 * (rng.cascade[1] if not rng.empty and rng.cascade[1] else 10 * k0)
    gains = np.unique(np.concatenate([[0.0], np.geomspace(top * 1e-5, top, n), [k0]]))
    R = np.array([np.linalg.eigvals(at(g)) for g in gains])
    loci = _sorted_branches(R)
    frame = ca.lifted_model(params, branch, side).frame
    bounds = []
    for g in rng.cascade if not rng.empty else ():
        if g is not None and g > 0:
            bounds.append((float(g), np.linalg.eigvals(at(g)), f"{key.split('.')[-1]} = {g:.4g}"))
    zeta = params.specs.current_damping if entry.family == "current" else params.specs.cylinder_damping
    title = (f"{key} inside the cascade (branch {branch}, region 1{side}, lifted to {frame:g} s) beside "
             f"the {entry.label} loop alone")
    return Locus(f"cascade.branch{branch}.1{side}.{key}", title, key, k0, frame, gains, loci,
                 np.linalg.eigvals(at(0.0)), np.zeros(0, dtype=complex), np.linalg.eigvals(at(k0)), tuple(bounds),
                 float(zeta))


def on_frame(lc: Locus, frame: float) -> Locus:
    """A locus at sample time ``dt`` drawn on the z-plane of a longer ``frame`` (a whole
    multiple): every pole z becomes z^(frame/dt), the same s-plane point (s = ln z / T)."""
    m = int(round(frame / lc.dt))
    if m == 1:
        return lc
    from dataclasses import replace
    pw = lambda z: np.asarray(z) ** m  # noqa: E731
    return replace(lc, dt=frame, loci=pw(lc.loci), ol_poles=pw(lc.ol_poles), ol_zeros=pw(lc.ol_zeros),
                   poles_at_gain=pw(lc.poles_at_gain),
                   bounds=tuple((g, pw(p), lbl) for g, p, lbl in lc.bounds),
                   title=lc.title + f" (poles raised to the power {m}: the z-plane of {frame:g} s)")


def plot_cascade_locus(params: Params, name: str, path: str | Path) -> Path:
    """The gain's locus inside the cascade beside (overlaid on) the loop's own, on the
    cascade's frame (:func:`cascade_locus`, :func:`on_frame`)."""
    cas = cascade_locus(params, name)
    own = on_frame(locus(params, name), cas.dt)
    # the overlay tags each mark with its label's second word: "(alone)", "(cascade)"
    return plot_loci([own, cas], path, labels=["loop alone", "in cascade"], title=cas.title)


def cascade_loop_name(loop: str, *, branch: int | None = None, region: str | None = None) -> str:
    """The catalogue loop whose gain ``rlocus LOOP --variant cascade`` draws."""
    if loop in CASCADE_LOOPS:
        if branch is not None or region is not None:
            raise ValueError("--branch and --region apply to the cylinder loop only; the current and velocity "
                             "loops are drawn inside the cascade in branch 1, region 1A")
        return CASCADE_LOOPS[loop]
    if loop == "cylinder":
        return catalogue.choose("cylinder", branch=branch, region=region).name
    raise ValueError(f"--variant cascade takes a family (current, cylinder, velocity), not {loop!r}")
