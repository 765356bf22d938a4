"""Fig. 10: root loci of the cylinder position loop in regions 1A and 1B (Eq. 5, 20 Hz) overlaid
as the paper draws them, each branch in every region it drives, and Eq. 5 with its printed sign.

Usage: python analyses/fig10_cylinder_root_locus.py [--config FILE]
"""

import sys

from _paths import FIGURES, run
from windrower_verify.analysis.rootlocus import locus
from windrower_verify.figures.rootlocus import plot_locus, plot_overlay
from windrower_verify.catalogue import BRANCH_REGIONS


def draw(params):
    yield plot_overlay([locus(params, n) for n in ("cylinder.branch1.A", "cylinder.branch1.B")],
                       FIGURES / "fig10_cylinder_root_locus.svg")
    for b, sides in BRANCH_REGIONS.items():
        for s in sides:
            yield plot_locus(locus(params, f"cylinder.branch{b}.{s}"), FIGURES / f"fig10_branch{b}_region1{s}.svg")
    printed = params.with_overrides({"cylinder.branch1.zero": -abs(params.cylinder.branch1.zero)})
    yield plot_locus(locus(printed, "cylinder.branch1.A"), FIGURES / "fig10_eq5_as_printed.svg")


if __name__ == "__main__":
    sys.exit(run(__doc__, draw))
