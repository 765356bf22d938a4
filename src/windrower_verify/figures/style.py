"""The one style of every figure the suite draws, and the helpers the plot functions share.

Every plot function (root loci, stability maps, scenarios, the Monte-Carlo campaign, the
falsification figures, the report's step responses) draws inside :func:`context` and
writes with :func:`save`, so that fonts, line widths, colours and sizes are the same in
every figure and the bytes written depend on the drawing only:

* SVG: a fixed ``svg.hashsalt``, text kept as text (``svg.fonttype: none``), no date in
  the metadata; PNG: no software tag.  The same inputs give the same bytes.
* Sizes: the report embeds a figure at the column's width (about 800-1000 px on a
  desktop, 400 px on a phone).  A figure :data:`WIDTH` inches wide is drawn
  ``72 * WIDTH`` pt = ``96 * WIDTH`` px; at 800 px display width the scale is
  ``800 / (96 * WIDTH)``, so the :data:`TICK_SIZE` pt tick labels show at about
  ``TICK_SIZE * 4/3 * scale`` px (about 12 px for the defaults); legend text is never
  smaller than tick text.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = ["WIDTH", "SIZES", "COLORS", "RC", "DPI", "context", "figure", "check_path", "save", "legend_below",
           "axes_fraction", "annotate_beside", "choose_inset", "wrap_title"]

#: Figure width (inches) of every figure; heights from :data:`SIZES`.
WIDTH = 6.4
#: Named figure sizes (width, height) in inches.
SIZES = {
    "wide": (WIDTH, 3.9),        # one panel of a time response or a 1-D map
    "map": (WIDTH, 5.2),         # a 2-D stability map with the legend below
    "two": (WIDTH, 6.2),         # two stacked panels
    "three": (WIDTH, 7.0),       # three stacked panels
}
FONT_SIZE = 10.0
TICK_SIZE = 9.0
LEGEND_SIZE = 9.0          # not smaller than TICK_SIZE
TITLE_SIZE = 10.0
ANNOTATION_SIZE = 9.0
#: The raster resolution of ``.png`` output.
DPI = 130

#: Colours (the tab10 palette where colour carries meaning; black/grey for data as the paper).
COLORS = {"locus": "tab:blue", "locus2": "tab:orange", "design": "tab:red", "design2": "tab:purple",
          "bound": "tab:green", "bound2": "tab:olive", "guide": "0.55", "grid": "0.85",
          "band": "0.88", "data": "k", "data2": "0.55"}

RC = {
    "svg.hashsalt": "windrower-verify",
    "svg.fonttype": "none",
    "path.simplify": False,
    "font.family": "DejaVu Sans",
    "mathtext.fontset": "dejavusans",
    "font.size": FONT_SIZE,
    "axes.titlesize": TITLE_SIZE,
    "axes.labelsize": FONT_SIZE,
    "xtick.labelsize": TICK_SIZE,
    "ytick.labelsize": TICK_SIZE,
    "legend.fontsize": LEGEND_SIZE,
    "legend.framealpha": 0.92,
    "legend.edgecolor": "0.6",
    "legend.fancybox": False,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.2,
    "lines.markersize": 7.0,
    "grid.linewidth": 0.4,
    "grid.color": COLORS["grid"],
    "xtick.direction": "out",
    "ytick.direction": "out",
    "figure.dpi": 100,
    "savefig.dpi": DPI,
}


@contextmanager
def context(extra=None):
    """matplotlib's rc parameters of every figure, as a context manager.

    Parameters
    ----------
    extra : Mapping, optional
        rc parameters updating :data:`RC`.
    """
    import matplotlib
    rc = dict(RC)
    rc.update(extra or {})
    with matplotlib.rc_context(rc):
        yield


def figure(size: str = "wide"):
    """A new matplotlib figure (Agg canvas, no pyplot state).

    Parameters
    ----------
    size : str or tuple of float
        A name of :data:`SIZES` or ``(width, height)`` in inches.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=SIZES[size] if isinstance(size, str) else tuple(size))
    FigureCanvasAgg(fig)
    return fig


def check_path(path, suffixes=(".svg", ".png")) -> Path:
    """A figure path with an accepted suffix.

    Parameters
    ----------
    path : str or Path
        The figure file.
    suffixes : tuple of str
        The accepted suffixes.

    Returns
    -------
    Path
        ``Path(path)``.

    Raises
    ------
    ValueError
        For another suffix.
    """
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise ValueError(f"figure must end in {' or '.join(suffixes)}, not {path.name!r}")
    return path


def save(fig, path, *, what: str = "--plot") -> Path:
    """Write ``fig`` by the path's suffix (``.svg``, ``.png``, ``.pdf``) with deterministic bytes,
    atomically (:func:`windrower_verify.outputs.atomic_path`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        The file; its directory must exist (a missing one is an input error, never created).
    what : str
        The option that named the file, for the error message.

    Returns
    -------
    Path
        ``Path(path)``.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}, "png": {"Software": None}}[fmt]
    # written atomically (a temporary beside it, then a rename); its directory must exist:
    # a missing one is an input error (checked before the work by the commands), never created
    from ..outputs import atomic_path
    with atomic_path(path, what=what) as tmp:
        fig.savefig(tmp, format=fmt, metadata=meta, dpi=DPI)
    return path


def legend_below(ax, handles=None, ncol: int = 2, **kw):
    """The legend outside the axes, below them, so it covers no data or label.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes.
    handles : sequence of artists, optional
        The legend's entries; by default the axes' labelled artists.
    ncol : int
        Columns of the legend.
    **kw
        Further ``Axes.legend`` arguments (``bbox_to_anchor``, ...).

    Returns
    -------
    matplotlib.legend.Legend
        The legend.
    """
    kw.setdefault("loc", "upper center")
    kw.setdefault("bbox_to_anchor", (0.5, -0.13))
    kw.setdefault("ncol", ncol)
    kw.setdefault("borderaxespad", 0.0)
    kw.setdefault("handlelength", 1.8)
    kw.setdefault("columnspacing", 1.2)
    if handles is not None:
        return ax.legend(handles=handles, **kw)
    return ax.legend(**kw)


def _label_box(ax, text: str, xy, offset, ha, va, fontsize) -> tuple:
    """The label's box in axes fraction, estimated from its characters (no renderer needed)."""
    lines = text.split("\n")
    w_pt = 0.62 * fontsize * max(len(s) for s in lines)
    h_pt = 1.25 * fontsize * len(lines)
    bb = ax.get_position()
    fw, fh = ax.figure.get_size_inches()
    ax_w, ax_h = bb.width * fw * 72, bb.height * fh * 72
    fx, fy = axes_fraction(ax, xy)
    x = fx + offset[0] / ax_w
    y = fy + offset[1] / ax_h
    w, h = w_pt / ax_w, h_pt / ax_h
    x0 = {"left": x, "right": x - w, "center": x - w / 2}[ha]
    y0 = {"bottom": y, "top": y - h, "center": y - h / 2}[va]
    return (x0, y0, x0 + w, y0 + h)


def axes_fraction(ax, xy) -> tuple:
    """A data point in axes fraction.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes (their limits set).
    xy : tuple of float
        The point in data coordinates.

    Returns
    -------
    tuple of float
        ``(fx, fy)``, 0 to 1 inside the axes.
    """
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    return ((float(xy[0]) - x0) / (x1 - x0), (float(xy[1]) - y0) / (y1 - y0))


def _overlap(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return max(w, 0.0) * max(h, 0.0)


def annotate_beside(ax, text: str, xy, *, direction=None, distance: float = 10.0, color="k", avoid=(), **kw):
    """A label beside the marker at data point ``xy``.

    Offset ``distance`` points in ``direction`` (a vector in display orientation; default:
    away from the centre of the axes) and aligned so that the text grows away from the
    marker.  Of the direction and its mirror images the first whose label stays inside the
    axes and off the ``avoid`` boxes is taken; ``avoid`` grows by the label's box, so that
    later labels avoid it too.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes.
    text : str
        The label.
    xy : tuple of float
        The marker in data coordinates.
    direction : tuple of float, optional
        The preferred direction.
    distance : float
        The offset in points.
    color : color
        The text colour.
    avoid : list of tuple
        Boxes ``(x0, y0, x1, y1)`` in axes fraction to keep clear (e.g. an inset).
    **kw
        Further ``Axes.annotate`` arguments.

    Returns
    -------
    matplotlib.text.Annotation
        The label.
    """
    fx, fy = axes_fraction(ax, xy)
    if direction is None:
        direction = (fx - 0.5, fy - 0.5)
    dx, dy = float(direction[0]), float(direction[1])
    if dx == 0 and dy == 0:
        dx, dy = 1.0, 1.0
    kw.setdefault("fontsize", ANNOTATION_SIZE)
    best = None
    for sx, sy in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        ex, ey = sx * dx, sy * dy
        n = np.hypot(ex, ey)
        ox, oy = distance * ex / n, distance * ey / n
        ha = "left" if ox > 0.3 * distance else ("right" if ox < -0.3 * distance else "center")
        va = "bottom" if oy > 0.3 * distance else ("top" if oy < -0.3 * distance else "center")
        box = _label_box(ax, text, xy, (ox, oy), ha, va, kw["fontsize"])
        outside = (max(0.0, -box[0]) + max(0.0, box[2] - 1.0)) + (max(0.0, -box[1]) + max(0.0, box[3] - 1.0))
        cost = outside + sum(_overlap(box, a) for a in avoid) * 50
        if best is None or cost < best[0] - 1e-12:
            best = (cost, ox, oy, ha, va, box)
        if cost == 0:
            break
    _, ox, oy, ha, va, box = best
    if isinstance(avoid, list):
        avoid.append(box)
    kw.setdefault("bbox", {"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.85})
    return ax.annotate(text, (float(xy[0]), float(xy[1])), textcoords="offset points", xytext=(ox, oy), ha=ha,
                       va=va, color=color, zorder=10, annotation_clip=False, **kw)


def choose_inset(ax, curves, markers, keep_clear, size: float = 0.38) -> tuple:
    """The inset rectangle that hides the least of the axes.

    Of the corners and edge middles, the one covering the least length of ``curves``, the
    fewest ``markers`` and none of ``keep_clear``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes (their limits set).
    curves : sequence of arrays of complex
        The drawn curves, in data points.
    markers : array of complex
        The marked points.
    keep_clear : tuple of float or None
        A box ``(x0, y0, x1, y1)`` in axes fraction the inset must not cover.
    size : float
        The inset's side in axes fraction.

    Returns
    -------
    tuple of float
        ``(x0, y0, width, height)`` in axes fraction.
    """
    m = 0.03
    c = 0.5 - size / 2
    cands = [(m, 1 - m - size), (1 - m - size, 1 - m - size), (m, m), (1 - m - size, m),
             (c, 1 - m - size), (c, m), (m, c), (1 - m - size, c)]
    best = None
    for x0, y0 in cands:
        r = (x0, y0, x0 + size, y0 + size)
        score = 1e3 * _overlap(r, keep_clear) if keep_clear is not None else 0.0
        for z in curves:
            fx, fy = axes_fraction(ax, (0, 0))
            pts = np.array([axes_fraction(ax, (p.real, p.imag)) for p in np.asarray(z)])
            if len(pts) < 2:
                continue
            seg = np.hypot(*np.diff(pts, axis=0).T)
            mid = 0.5 * (pts[1:] + pts[:-1])
            inside = (mid[:, 0] > r[0]) & (mid[:, 0] < r[2]) & (mid[:, 1] > r[1]) & (mid[:, 1] < r[3])
            score += float(np.sum(np.minimum(seg, 0.2)[inside]))
        for p in np.asarray(markers):
            fx, fy = axes_fraction(ax, (p.real, p.imag))
            if r[0] - 0.03 < fx < r[2] + 0.03 and r[1] - 0.03 < fy < r[3] + 0.03:
                score += 1.0
        if best is None or score < best[0] - 1e-9:
            best = (score, (x0, y0, size, size))
    return best[1]


def wrap_title(text: str, width: int = 70) -> str:
    """A title wrapped on words.

    Parameters
    ----------
    text : str
        The title.
    width : int
        The longest line, in characters.

    Returns
    -------
    str
        The lines joined by newlines.
    """
    import textwrap
    return "\n".join(textwrap.wrap(text, width))
