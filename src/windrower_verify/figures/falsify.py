"""Figures of a falsification: the search's progress and a replayed counterexample.

Drawing only: the figures read the section of
:func:`windrower_verify.falsify.search.section_from` or a
:class:`windrower_verify.falsify.replay.Replay`; ``.png`` or ``.svg`` by suffix, deterministic bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import ConfigError

__all__ = ["plot_search", "plot_replay", "check_figure_path"]

_SIGNALS = {"speed-step": (("v_ref", "k--", "speed setpoint"), ("v", "k-", "speed (filtered)"), "km/h"),
            "field": (("v_ref", "k--", "speed setpoint"), ("v", "k-", "speed (filtered)"), "km/h"),
            "cylinder-step": (("y_ref", "k--", "cylinder setpoint"), ("y", "k-", "cylinder position"), "mm"),
            "current-step": (("i_ref", "k--", "current setpoint"), ("i", "k-", "current measured (filtered)"), "A")}


def check_figure_path(path, source: str = "--plot") -> Path:
    """A figure path the falsification figures can write.

    Parameters
    ----------
    path : str or Path
        The figure file.
    source : str
        The option that named it, for the error message.

    Returns
    -------
    Path
        ``Path(path)``.

    Raises
    ------
    ConfigError
        When it does not end in ``.png`` or ``.svg``.
    """
    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg"):
        raise ConfigError(f"expected a figure file ending in .png or .svg, found {str(path)!r}", file=source)
    return path


def _save(fig, path: Path) -> None:
    from . import style as ps
    ps.save(fig, path)


def _running_min(xs) -> np.ndarray:
    a = np.array([-np.inf if x is None else float(x) for x in xs])
    return np.minimum.accumulate(a) if a.size else a


def plot_search(section: dict, path) -> Path:
    """Least robustness so far against simulations, CMA-ES and random, one panel per requirement.

    Parameters
    ----------
    section : dict
        The falsification section (:func:`windrower_verify.falsify.search.section_from`).
    path : str or Path
        The figure file, ``.png`` or ``.svg`` (deterministic bytes).

    Returns
    -------
    Path
        The written figure.
    """
    from . import style as ps
    path = check_figure_path(path)
    ids = list(section)
    with ps.context():
        fig = ps.figure((ps.WIDTH, 2.3 * len(ids) + 0.6))
        for k, rid in enumerate(ids):
            e = section[rid]
            ax = fig.add_subplot(len(ids), 1, k + 1)
            for name, style, label in (("cma-es", "k-", "CMA-ES"), ("random", "0.55", "uniform random")):
                y = _running_min(e["history"][name])
                x = np.arange(1, y.size + 1)
                ax.step(x, np.maximum(y, -10.0), style, where="post", lw=1.0, label=label)
            ax.axhline(0.0, color="k", ls=":", lw=0.8)
            ax.set_ylabel("least robustness\n(clipped at -10)")
            verdict = (f"falsified after {e['simulations_to_violation']} simulations" if e["falsified"]
                       else f"not falsified in {e['budget']}")
            ax.set_title(f"{rid} (Sec. {e['section']}): {verdict}; random: "
                         + (f"after {e['random']['simulations_to_violation']}" if e["random"]["falsified"]
                            else "none"))
            ax.grid(True)
            ax.legend(loc="upper right")
        fig.axes[-1].set_xlabel("simulations")
        fig.tight_layout()
        _save(fig, path)
    return path


def plot_replay(rep, experiment: str, path, *, requirement=None, violation=None) -> Path:
    """The replayed run: setpoint and response, the monitored part shaded.

    Parameters
    ----------
    rep : Replay
        A replayed counterexample (:func:`windrower_verify.falsify.replay.replay`).
    experiment : str
        Its experiment (``speed-step``, ``field``, ``cylinder-step``, ``current-step``).
    path : str or Path
        The figure file, ``.png`` or ``.svg`` (deterministic bytes).
    requirement : Requirement, optional
        With it, its tolerance band about the setpoint over the monitored part (the robustness
        scale, in the requirement's unit).
    violation : Mapping, optional
        With it, a mark at the time of the largest violation.

    Returns
    -------
    Path
        The written figure.
    """
    from . import style as ps
    path = check_figure_path(path)
    ref, sig, unit = _SIGNALS[experiment]
    c = rep.columns
    t = np.asarray(c["t"])
    with ps.context():
        fig = ps.figure("wide")
        ax = fig.add_subplot(1, 1, 1)
        for name, style, label in (ref, sig):
            ax.plot(t, c[name], style, lw=0.9, label=label)
        n = len(next(iter(rep.trace.values())))
        t_end = t[-1]
        t0 = t_end - (n - 1) * rep.period
        ax.axvspan(t0, t_end, color="0.92", zorder=0, label="monitored")
        scale = getattr(requirement, "scale", None)
        if isinstance(scale, str) and scale in rep.trace and ref[0] in c:
            tol = float(rep.trace[scale][0])
            w = t >= t0 - 1e-9
            r = np.asarray(c[ref[0]])[w]
            ax.fill_between(t[w], r - tol, r + tol, color="0.75", alpha=0.5, lw=0, zorder=1,
                            label=f"tolerance +/-{tol:.3g} {unit}")
        if violation and violation.get("time_s") is not None and (violation.get("amount") or 0) > 0:
            tv = t0 + float(violation["time_s"])
            ax.axvline(tv, color="k", ls=":", lw=1.0,
                       label=f"violation {violation['amount']:.3g} {violation.get('unit') or unit}, t = {tv:.2f} s")
        ax.set_xlabel("Time (s)")
        ax.set_ylabel(unit)
        ax.set_title(f"{rep.requirement}: replayed {rep.which}, robustness {rep.robustness:.4g}")
        ax.grid(True)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
        fig.tight_layout()
        _save(fig, path)
    return path
