"""The linear step response of a loop, drawn from the results document.

Drawing only: :func:`plot_step` reads a loop's ``figure_data.step`` (the sampled step of
the linear closed loop) and the loop's record (its dominant poles and settling time).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["plot_step"]


def plot_step(data: Mapping, L: Mapping, name: str, path: Path) -> None:
    """The closed loop's linear step (``figure_data.step``) with the envelope the reported
    dominant poles predict, 1 +/- e^(-zeta wn t)/sqrt(1 - zeta^2), and the reported settling time.

    Parameters
    ----------
    data : Mapping
        ``figure_data.step.NAME``: ``t`` and ``y``.
    L : Mapping
        The loop object (``damping_ratio``, ``natural_frequency``, ``settling_time_5pct``).
    name : str
        The loop's catalogue name (the title when the loop has none).
    path : Path
        The figure file, ``.svg`` or ``.png`` (deterministic bytes).
    """
    from . import style as ps

    t = np.asarray(data["t"], dtype=float)
    y = np.asarray(data["y"], dtype=float)
    ts = L.get("settling_time_5pct")
    yf = 1.0 - float((L.get("step") or {}).get("steady_state_error") or 0.0)
    zeta, wn = L.get("damping_ratio"), L.get("natural_frequency")
    with ps.context():
        fig = ps.figure((ps.WIDTH, 4.4))
        ax = fig.add_subplot(1, 1, 1)
        ax.axhspan(0.95 * yf, 1.05 * yf, color=ps.COLORS["band"], lw=0, zorder=0, label="±5 % band")
        ax.step(t, y, where="post", color="k", lw=1.1, label="linear closed loop, step response")
        if isinstance(zeta, (int, float)) and isinstance(wn, (int, float)) and wn > 0 and zeta > 0:
            amp = 1.0 / math.sqrt(1 - zeta ** 2) if zeta < 1 else 1.0
            env = amp * np.exp(-zeta * wn * t)
            ax.plot(t, yf * (1 + env), color=ps.COLORS["locus"], lw=0.9, ls="--",
                    label=f"dominant-pole envelope (ζ = {zeta:.3g}, ωn = {wn:.3g} rad/s)")
            ax.plot(t, yf * (1 - env), color=ps.COLORS["locus"], lw=0.9, ls="--")
        if isinstance(ts, (int, float)):
            ax.axvline(ts, color=ps.COLORS["design"], lw=0.9, ls=":", label=f"predicted 5 % settling, {ts:.3g} s")
        ax.set_xlim(0, t[-1])
        ax.set_ylim(min(0.0, float(np.nanmin(y))) - 0.05, max(1.6, float(np.nanmax(y)) * 1.05))
        ax.set_xlabel("Time (s)")
        ax.set_ylabel("Output / reference")
        ax.set_title(ps.wrap_title(f"Step response: {L.get('title', name)}", 70))
        ps.legend_below(ax, ncol=1, bbox_to_anchor=(0.5, -0.2))
        ax.grid(True)
        fig.tight_layout()
        ps.save(fig, path)
