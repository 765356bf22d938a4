"""Fig. 5: root locus of the current control loop (Eq. 3 on ZOH(Gs), 100 Hz), and the
fuller model with the anti-aliasing filter Gf kept on the measurement (ZOH(Gs Gf)).

Usage: python analyses/fig05_current_root_locus.py [--config FILE]
"""

import sys

from _paths import FIGURES, run
from windrower_verify.analysis.rootlocus import locus
from windrower_verify.figures.rootlocus import plot_locus


def draw(params):
    yield plot_locus(locus(params, "current"), FIGURES / "fig05_current_root_locus.svg")
    yield plot_locus(locus(params, "current.with_filter"), FIGURES / "fig05b_current_root_locus_with_filter.svg")


if __name__ == "__main__":
    sys.exit(run(__doc__, draw))
