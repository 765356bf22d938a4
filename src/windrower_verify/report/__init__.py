"""The stability report: ``DIR/index.html`` (one self-contained file), ``DIR/report.md``,
``DIR/results.json`` and ``DIR/figures/``, rendered from the results document only.

:func:`write_report` renders; :func:`cmd_report` builds the results and the figures
first (the figure functions live with their analyses) and then renders.
"""

from .render import cmd_report, collect_figures, render_report, write_report

__all__ = ["write_report", "cmd_report", "collect_figures", "render_report"]
