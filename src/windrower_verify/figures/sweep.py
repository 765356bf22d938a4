"""Stability maps drawn from a computed sweep.

Drawing only: :func:`plot_sweep` reads a
:class:`~windrower_verify.analysis.sweep.SweepResult` (and the exact bounds of
:func:`~windrower_verify.analysis.sweep.exact_bounds`): the stable grid points shaded, the
exact bounds as lines, the design marked.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from ..analysis.sweep import SweepResult
from ..config import ConfigError

__all__ = ["plot_sweep"]


_LABELS = {"current.kpi": r"$K_{pi}$", "velocity.kp": r"$K_p$", "velocity.tau_i": r"$\tau_i$ (s)",
           "velocity.tau_d": r"$\tau_d$ (s)", "velocity.delay": "delay (s)",
           "velocity.time_constant": "time constant (s)", "cylinder.plant.ka1": r"$K_{A1}$ (1/s)",
           "cylinder.plant.kb1": r"$K_{B1}$ (1/s)"}


def _label(key: str) -> str:
    if key in _LABELS:
        return f"{_LABELS[key]}   [{key}]"
    if key.endswith(".kcp"):
        return rf"$K_{{cp}}$   [{key}]"
    return key


def _grey_map():
    from matplotlib.colors import ListedColormap
    return ListedColormap(["0.85"])


def _runs(mask: np.ndarray):
    """(start, stop) index pairs of runs of True."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def plot_sweep(result: SweepResult, path: str | Path, bounds=None) -> Path:
    """Draw the stability map: stable grid points shaded, exact bounds as lines, design marked.

    Parameters
    ----------
    result : SweepResult
        From :func:`windrower_verify.analysis.sweep.sweep`.
    path : str or Path
        The figure file, ``.svg``, ``.png`` or ``.pdf``.
    bounds : optional
        None; an interval with ``lower``/``upper`` (or a ``(lower, upper)`` pair) on the gain
        key; or ``{label: (x, y)}`` curves in data coordinates (``x`` along axis0, ``y``
        along axis1), as :func:`windrower_verify.analysis.sweep.exact_bounds` returns.

    Returns
    -------
    Path
        ``path``, written with deterministic bytes.

    Raises
    ------
    ConfigError
        For another suffix.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from . import style as ps

    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("svg", "png", "pdf"):
        raise ConfigError(f"expected a figure file ending in .svg or .png, found {str(path)!r}", file="--plot")
    with ps.context():
        fig = ps.figure("wide" if result.axis1 is None else "map")
        ax = fig.add_subplot(1, 1, 1)
        handles = []
        x = np.asarray(result.axis0)
        ival = None
        if bounds is not None and not isinstance(bounds, Mapping):
            ival = (bounds.lower, bounds.upper) if hasattr(bounds, "lower") else tuple(bounds)
        if result.axis1 is None:
            r = np.asarray(result.spectral_radius)
            top = float(max(1.2, min(np.nanmax(r) * 1.05, 3.0)))
            for a, b in _runs(np.asarray(result.stable)):
                lo = x[a] - (0.5 * (x[a] - x[a - 1]) if a > 0 else 0)
                hi = x[b - 1] + (0.5 * (x[b] - x[b - 1]) if b < len(x) else 0)
                ax.axvspan(lo, hi, color="0.85", lw=0, zorder=0)
            handles.append(Patch(color="0.85", label="stable grid points"))
            ax.plot(x, r, color="k", lw=1.0, zorder=3)
            handles.append(Line2D([], [], color="k", lw=1.0, label="spectral radius"))
            ax.axhline(1.0, color="k", lw=0.6, ls=":", zorder=2)
            ax.set_ylim(0, top)
            ax.set_ylabel(r"largest closed-loop $|z|$")
            if ival is not None:
                for v in ival:
                    if v is not None and np.isfinite(v):
                        ax.axvline(float(v), color="k", lw=0.9, ls="--", zorder=4)
                lab = ", ".join(f"{v:.4g}" for v in ival if v is not None)
                handles.append(Line2D([], [], color="k", lw=0.9, ls="--", label=f"exact bounds ({lab})"))
            ax.plot([result.shipped[0]], [result.shipped_radius], marker="^", ms=7, mfc="k",
                    mec="k", ls="none", zorder=5)
            handles.append(Line2D([], [], marker="^", mfc="k", mec="k", ls="none",
                                  label=f"design, {result.shipped[0]:g}"))
            if x[0] < x[-1]:
                ax.set_xlim(x[0], x[-1])
        else:
            y = np.asarray(result.axis1)
            S = np.asarray(result.stable, float).T
            R = np.asarray(result.spectral_radius).T
            ax.pcolormesh(x, y, np.ma.masked_less(S, 0.5), shading="nearest", cmap=_grey_map(),
                          vmin=0, vmax=1, rasterized=True, zorder=0, linewidth=0)
            handles.append(Patch(color="0.85", label="stable grid points"))
            if len(x) > 1 and len(y) > 1:
                Rs = R[S > 0.5]
                lv = [v for v in (0.2, 0.4, 0.6, 0.8, 0.9, 0.95, 0.98)
                      if Rs.size and Rs.min() < v < Rs.max()]
                if lv:
                    cs = ax.contour(x, y, np.where(S > 0.5, R, np.nan), levels=lv, colors="0.45",
                                    linewidths=0.5, linestyles="-", zorder=2)
                    ax.clabel(cs, fmt="%g", fontsize=ps.TICK_SIZE - 1)
                    handles.append(Line2D([], [], color="0.45", lw=0.5,
                                          label=r"contours of largest $|z|$"))
            if isinstance(bounds, Mapping):
                for i, (lab, (bx, by)) in enumerate(bounds.items()):
                    ax.plot(bx, by, color="k", lw=1.1, ls="--" if i == 0 else "-.", zorder=4)
                    handles.append(Line2D([], [], color="k", lw=1.1, ls="--" if i == 0 else "-.", label=lab))
            elif ival is not None and result.gain_key in result.names:
                gi = result.names.index(result.gain_key)
                other = result.shipped[1 - gi]
                for v in ival:
                    if v is not None and np.isfinite(v):
                        pt = (float(v), other) if gi == 0 else (other, float(v))
                        # a small open diamond on the bound (off the tick labels even on the
                        # axis), its value beside it
                        ax.plot([pt[0]], [pt[1]], marker="D", ms=6, mfc="white", mec="k", mew=1.3,
                                ls="none", zorder=6, clip_on=False)
                        ps.annotate_beside(ax, f"{float(v):.4g}", pt, direction=(1.0, 0.7), distance=7)
                handles.append(Line2D([], [], marker="D", ms=6, mfc="white", mec="k", mew=1.3,
                                      ls="none", label="exact bounds at the design"))
            ax.plot([result.shipped[0]], [result.shipped[1]], marker="^", ms=7, mfc="k", mec="k",
                    ls="none", zorder=5)
            handles.append(Line2D([], [], marker="^", mfc="k", mec="k", ls="none", label="design"))
            if x[0] < x[-1]:
                ax.set_xlim(x[0], x[-1])
            if y[0] < y[-1]:
                ax.set_ylim(y[0], y[-1])
            ax.set_ylabel(_label(result.names[1]))
        ax.set_xlabel(_label(result.names[0]))
        n_st = int(np.count_nonzero(result.stable))
        ax.set_title(ps.wrap_title(f"Stability map, {result.loop}: {n_st} of {result.stable.size} grid points "
                                   "stable", 70))
        ps.legend_below(ax, handles, ncol=2, bbox_to_anchor=(0.5, -0.22 if result.axis1 is None else -0.14))
        fig.tight_layout()
        ps.save(fig, path)
    return path
