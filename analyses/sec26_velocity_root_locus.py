"""Sec. 2.6: root locus of the velocity loop (Eq. 14 PID with tachometric derivative on
ZOH(Gv)), with the 0.15 s delay dropped (the paper's poles) and kept.

Usage: python analyses/sec26_velocity_root_locus.py [--config FILE]
"""

import sys

from _paths import FIGURES, run
from windrower_verify.analysis.rootlocus import locus
from windrower_verify.figures.rootlocus import plot_locus


def draw(params):
    yield plot_locus(locus(params, "velocity"), FIGURES / "sec26_velocity_root_locus.svg")
    yield plot_locus(locus(params, "velocity.with_delay"), FIGURES / "sec26_velocity_root_locus_with_delay.svg")


if __name__ == "__main__":
    sys.exit(run(__doc__, draw))
