"""Root-locus figures in the style of Figs. 5 and 10, drawn from computed loci.

Drawing only: every function reads :class:`~windrower_verify.analysis.rootlocus.Locus`
records (:func:`windrower_verify.analysis.rootlocus.locus`,
:func:`~windrower_verify.analysis.rootlocus.cascade_pair`): open-loop poles (x), zeros (o),
the closed-loop poles at the configured gain (triangles), the unit circle, the
constant-damping curve of the specification, and the poles at each stability bound
marked with their gain.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.rootlocus import Locus, view_limit

__all__ = ["plot_locus", "plot_loci", "plot_overlay", "plot_cascade_pair", "overlay_label", "overlay_title",
           "cluster_box"]


def _zeta_curve(zeta: float, n: int = 400) -> np.ndarray:
    """z = e^{sT} along s = wn(-zeta + j sqrt(1 - zeta^2)), wn T in [0, pi/sqrt(1-zeta^2)]."""
    th = np.linspace(0, np.pi, n)
    a = zeta / np.sqrt(1 - zeta ** 2)
    return np.exp(-a * th + 1j * th)


def plot_overlay(lcs, path: str | Path, *, title: str | None = None) -> Path:
    """Write several computed loci overlaid on one figure (Fig. 10: the cylinder loop in
    regions 1A and 1B), each named by :func:`overlay_label`, titled by :func:`overlay_title`.

    Parameters
    ----------
    lcs : sequence of Locus
        One or two loci.
    path : str or Path
        The figure file, ``.svg`` or ``.png``; its directory must exist.
    title : str, optional
        The title; by default :func:`overlay_title` of the loci.

    Returns
    -------
    Path
        ``path``, written with deterministic bytes.
    """
    lcs = list(lcs)
    return plot_loci(lcs, path, labels=[overlay_label(lc) for lc in lcs], title=title or overlay_title(lcs))


def overlay_label(lc: Locus) -> str:
    """The legend name of one locus of an overlay: its valve region, else its loop name.

    Parameters
    ----------
    lc : Locus
        A computed locus.

    Returns
    -------
    str
        E.g. ``"region 1A (KA1)"``.
    """
    parts = lc.name.split(".")
    if len(parts) >= 3 and parts[0] == "cylinder" and parts[2] in ("A", "B"):
        return f"region 1{parts[2]} (K{parts[2]}1)"
    return lc.name


def overlay_title(lcs) -> str:
    """The title of an overlay: the loops' titles with the region named once for all.

    Parameters
    ----------
    lcs : sequence of Locus
        The loci drawn together.

    Returns
    -------
    str
        The title.
    """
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
    """The zoom box around closed-loop poles at the configured gain that sit closer than
    5 % of the view's width to another marked point.

    Parameters
    ----------
    design : array of complex
        The closed-loop poles at the configured gain.
    markers : array of complex
        The other marked points (open-loop poles and zeros, poles at the bounds).
    view : float
        The half-width of the drawn z-plane.

    Returns
    -------
    tuple of float or None
        ``(x0, x1, y0, y1)``, or None when no pole is crowded.
    """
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
    """Write the root-locus figure of one computed locus (Figs. 5 and 10).

    Parameters
    ----------
    lc : Locus
        From :func:`windrower_verify.analysis.rootlocus.locus`.
    path : str or Path
        The figure file, ``.svg`` or ``.png``; its directory must exist.
    zeta_spec : float, optional
        The damping of the constant-damping curve; by default the locus's specification.

    Returns
    -------
    Path
        ``path``, written with deterministic bytes.
    """
    return plot_loci([lc], path, zeta_spec=zeta_spec)


def plot_loci(lcs, path: str | Path, *, labels=None, title: str | None = None,
              zeta_spec: float | None = None) -> Path:
    """Write the root-locus figure of one or two computed loci (overlaid, distinct styles) in
    the style of Figs. 5 and 10.

    The z-plane with the unit circle, open-loop poles (x) and zeros (o), the closed-loop poles
    at the configured gain (triangles, labelled beside them), the poles at each stability
    bound (squares, labelled), the constant-damping curve of the specification, the legend
    below the axes and, where closed-loop poles crowd other marks, an inset zoomed on them
    with its box drawn.

    Parameters
    ----------
    lcs : sequence of Locus
        One or two loci.
    path : str or Path
        The figure file, ``.svg``, ``.png`` or ``.pdf``.
    labels : sequence of str, optional
        The legend name of each locus.
    title : str, optional
        The title; by default the first locus's.
    zeta_spec : float, optional
        The damping of the constant-damping curve; by default the first locus's specification.

    Returns
    -------
    Path
        ``path``, written with deterministic bytes.
    """
    from . import style as ps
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


def plot_cascade_pair(own: Locus, cas: Locus, path: str | Path) -> Path:
    """The gain's locus inside the cascade beside (overlaid on) the loop's own, on the
    cascade's frame.

    Parameters
    ----------
    own : Locus
        The loop's own locus on the cascade's frame.
    cas : Locus
        The gain's locus inside the lifted cascade (the pair of
        :func:`windrower_verify.analysis.rootlocus.cascade_pair`).
    path : str or Path
        The figure file, ``.svg`` or ``.png``; its directory must exist.

    Returns
    -------
    Path
        ``path``, written with deterministic bytes.
    """
    # the overlay tags each mark with its label's second word: "(alone)", "(cascade)"
    return plot_loci([own, cas], path, labels=["loop alone", "in cascade"], title=cas.title)
