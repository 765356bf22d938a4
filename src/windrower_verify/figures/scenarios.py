"""The figures of the reference cascade's scenarios, drawn from their results.

Drawing only: :func:`plot_scenario` reads a
:class:`~windrower_verify.sim.scenarios.ScenarioResult` (of
:func:`~windrower_verify.sim.scenarios.run_scenario`, or rebuilt from the results
document's ``figure_data``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sim.scenarios import ScenarioResult

__all__ = ["plot_scenario"]


def plot_scenario(result: ScenarioResult, path) -> None:
    """The paper-style figure of a scenario; the field path with Sec. 3.3's +/-4 % band about
    the setpoint (``meta["paper_band"]``).

    Parameters
    ----------
    result : ScenarioResult
        From :func:`windrower_verify.sim.scenarios.run_scenario` (or rebuilt from the results
        document's ``figure_data.scenarios``).
    path : str or Path
        The figure file, ``.svg`` or ``.png`` (deterministic bytes).

    Raises
    ------
    ValueError
        For another suffix.
    """
    from . import style as ps

    c = result.columns
    suffix = Path(path).suffix.lower()
    if suffix not in (".svg", ".png"):
        raise ValueError(f"plot file must end in .png or .svg, not {suffix!r}")
    K, G = ps.COLORS["data"], ps.COLORS["data2"]
    with ps.context():
        if result.name == "current-step":
            fig = ps.figure("wide")
            ax = fig.add_subplot(1, 1, 1)
            ax.plot(c["t"], c["i_ref"], "--", color=K, lw=1.1, label="current setpoint")
            ax.plot(c["t"], c["i"], "-", color=K, lw=1.0, label="current measured (filtered, signed: A +, B -)")
            ax.set_xlabel("Time (s)")
            ax.set_ylabel("Current (A)")
            ax.set_title("Simulation of the current control loop (cf. Fig. 11)")
            ps.legend_below(ax, ncol=2, bbox_to_anchor=(0.5, -0.2))
        elif result.name == "cylinder-steps":
            fig = ps.figure("three")
            ax1, ax2, ax3 = (fig.add_subplot(3, 1, k) for k in (1, 2, 3))
            ax1.plot(c["t"], c["y_ref"], "--", color=K, lw=1.1, label="cylinder position setpoint")
            ax1.plot(c["t"], c["y"], "-", color=K, lw=1.0, label="cylinder position")
            ax1.set_ylabel("Position (mm)")
            ax1.set_title("Cylinder position control (cf. Figs. 13-14)")
            ax1.legend(loc="lower left")
            ax2.plot(c["t"], c["i_ref"], "-", color=K, lw=0.9)
            ax2.set_ylabel("Valve current\nsetpoint (A)")
            ax3.step(c["t"], c["branch"], "-", color=K, lw=0.9, where="post")
            ax3.set_yticks([1, 2, 3, 4])
            ax3.set_ylabel("Branch")
            ax3.set_xlabel("Time (s)")
        elif result.name == "velocity-step":
            fig = ps.figure("wide")
            ax = fig.add_subplot(1, 1, 1)
            ax.plot(c["t"], c["v_ref"], "--", color=K, lw=1.1, label="velocity setpoint")
            ax.plot(c["t"], c["v"], "-", color=K, lw=1.0, label="velocity measured (filtered)")
            ax.set_xlabel("Time (s)")
            ax.set_ylabel("Velocity (km/h)")
            ax.set_title("Undisturbed PID velocity control, simulation (cf. Fig. 15)")
            ps.legend_below(ax, ncol=2, bbox_to_anchor=(0.5, -0.2))
        elif result.name == "field-path":
            fig = ps.figure("two")
            ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
            m = result.meta
            t = np.asarray(c["t"])
            v_ref = np.asarray(c["v_ref"])
            band = m.get("paper_band")
            if isinstance(band, (int, float)):
                ax1.fill_between(t, v_ref * (1 - band), v_ref * (1 + band), color=ps.COLORS["band"], lw=0,
                                 zorder=0, label=f"±{band:.0%} of the setpoint (Sec. 3.3)")
            ax1.plot(t, v_ref, "--", color=K, lw=1.1, label="velocity setpoint")
            ax1.plot(t, c["v_open"], "-", color=G, lw=0.9,
                     label=f"cylinder held (error band {m['open_band']:.1%}, calibrated)")
            ax1.plot(t, c["v"], "-", color=K, lw=1.0, label=f"closed loop (error band {m['closed_band']:.1%})")
            ax1.set_ylabel("Velocity (km/h)")
            ax1.set_title("Velocity control on the field path (cf. Figs. 16-17), simulation")
            ax1.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
            ax2.plot(t, c["disturbance"], "-", color=K, lw=0.9)
            ax2.set_ylabel("Terrain load, closed-loop\nrun (fraction of speed)")
            ax2.set_xlabel("Time (s)")
        else:  # pragma: no cover
            raise ValueError(result.name)
        for ax in fig.axes:
            ax.grid(True)
        if result.name == "field-path":
            fig.tight_layout(h_pad=0.8)
        else:
            fig.tight_layout()
        ps.save(fig, path)
