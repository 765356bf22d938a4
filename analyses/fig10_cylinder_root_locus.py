"""Fig. 10: root locus of the cylinder position loop in regions 1A and 1B (Eq. 5, 20 Hz),
and the same for every branch in every region it drives, plus Eq. 5 with its printed sign.

Usage: python analyses/fig10_cylinder_root_locus.py [--config FILE]
"""

import argparse
import sys

from _paths import FIGURES
from windrower_verify.analysis.rootlocus import plot_root_locus
from windrower_verify.config import ConfigError, load_config
from windrower_verify.models.loops import BRANCH_REGION1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config")
    args = ap.parse_args(argv)
    try:
        params = load_config(args.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = plot_root_locus(params, "cylinder.branch1.A", FIGURES / "fig10_cylinder_root_locus.svg")
    print(f"wrote {out}")
    for b, sides in BRANCH_REGION1.items():
        for s in sides:
            out = plot_root_locus(params, f"cylinder.branch{b}.{s}", FIGURES / f"fig10_branch{b}_region1{s}.svg")
            print(f"wrote {out}")
    printed = params.with_overrides({"cylinder.branch1.zero": -abs(params.cylinder.branch1.zero)})
    out = plot_root_locus(printed, "cylinder.branch1.A", FIGURES / "fig10_eq5_as_printed.svg")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
