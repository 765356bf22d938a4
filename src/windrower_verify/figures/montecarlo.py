"""The Monte-Carlo campaign's figure, drawn from a computed campaign.

Drawing only: :func:`plot_campaign` reads a
:class:`~windrower_verify.analysis.montecarlo.CampaignResult` (a fresh one or
:func:`~windrower_verify.analysis.montecarlo.campaign_from_dict` of the results document's
``robustness``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.montecarlo import OSCILLATION, SPECS, CampaignResult
from ..config import ConfigError

__all__ = ["plot_campaign"]


def _labels(result: CampaignResult) -> dict:
    c = result.conditions
    step = f"{c['step_from']:g} -> {c['step_to']:g} km/h step"
    return {"settling_time": (f"{c['settling_band']:.0%} settling time after the {step}", "s", 1.0),
            "overshoot": (f"overshoot of the {step}", "%", 100.0),
            "steady_state_error": (f"steady-state error of the {step}", "% of setpoint", 100.0),
            "field_band": (f"field-path error band ({c['field_band_quantile']:.0%} of samples)",
                           f"% of {c['field_speed']:g} km/h", 100.0),
            **{f"{name}_oscillation": (f"sustained oscillation of the {name} after the {step}", unit, 1.0)
               for name, (_cols, _key, unit) in OSCILLATION.items()}}


def plot_campaign(result: CampaignResult, path) -> Path:
    """Histograms (left) and empirical CDFs (right) of the spec metrics, spec and nominal marked.

    Parameters
    ----------
    result : CampaignResult
        A campaign (:func:`windrower_verify.analysis.montecarlo.campaign`, or
        ``campaign_from_dict`` of a results document's ``robustness``).
    path : str or Path
        The figure file, ``.svg`` or ``.png``; its directory must exist.

    Returns
    -------
    Path
        ``path``, written with deterministic bytes.

    Raises
    ------
    ConfigError
        For another suffix.
    """
    from . import style as ps

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".png", ".svg"):
        raise ConfigError(f"expected a figure file ending in .png or .svg, found {str(path)!r}", file="--plot")
    frac = result.fraction_meeting()
    labels = _labels(result)
    with ps.context():
        fig = ps.figure((ps.WIDTH, 2.55 * len(SPECS) + 0.5))
        for row, m in enumerate(SPECS):
            title, unit, f = labels[m]
            x = np.asarray(result.metrics[m], dtype=float)
            fin = np.sort(x[np.isfinite(x)]) * f
            n_inf = int(x.size - fin.size)
            lim = result.specs[m]["limit"] * f
            nomv = result.nominal["metrics"][m] * f
            ax_h = fig.add_subplot(len(SPECS), 2, 2 * row + 1)
            ax_c = fig.add_subplot(len(SPECS), 2, 2 * row + 2)
            if fin.size:
                lo, hi = min(fin[0], lim, nomv), max(fin[-1], lim, nomv)
                pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1e-9) * 0.05
                bins = np.linspace(lo - pad, hi + pad, 31)
                ax_h.hist(fin, bins=bins, color="0.6", edgecolor="0.3", linewidth=0.4)
                ax_c.step(fin, np.arange(1, fin.size + 1) / x.size, "k-", lw=0.9, where="post")
            for ax in (ax_h, ax_c):
                ax.axvline(lim, color="k", ls="--", lw=1.0)
                ax.axvline(nomv, color="0.4", ls=":", lw=1.4)
                ax.grid(True)
            # the metric named once per row, across both panels
            ax_h.set_xlabel(ps.wrap_title(f"{title} ({unit})", 60), x=1.1)
            ax_h.set_ylabel("runs")
            ax_c.set_ylabel("fraction of runs")
            ax_c.set_ylim(0.0, 1.02)
            note = f"{frac[m]:.1%} of {result.n_runs} runs meet the spec"
            if n_inf:
                note += f"; {n_inf} never settle"
            ax_h.set_title(note)
            ax_c.set_title(f"spec {result.specs[m]['sense']} {lim:.3g}; configured {nomv:.3g}")
        from matplotlib.lines import Line2D
        fig.legend(handles=[Line2D([], [], color="k", ls="--", lw=1.0, label="spec limit"),
                            Line2D([], [], color="0.4", ls=":", lw=1.4, label="configured plant")],
                   loc="lower center", ncol=2, bbox_to_anchor=(0.5, 0.0))
        fig.suptitle(ps.wrap_title(f"Monte-Carlo robustness of the reference cascade (seed {result.seed}, "
                                   f"{result.n_runs} runs; all specs met: {frac['all']:.1%})", 72),
                     fontsize=ps.TITLE_SIZE)
        fig.tight_layout(rect=(0, 0.03, 1, 0.96), h_pad=1.2)
        ps.save(fig, path)
    return path
