"""Fig. 5: root locus of the current control loop (Eq. 3 on ZOH(Gs), 100 Hz).

Also writes the fuller model with the anti-aliasing filter Gf kept in the loop.
Usage: python analyses/fig05_current_root_locus.py [--config FILE]
"""

import argparse
import sys

from _paths import FIGURES
from windrower_verify.analysis.rootlocus import plot_root_locus
from windrower_verify.config import ConfigError, load_config


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config")
    args = ap.parse_args(argv)
    try:
        params = load_config(args.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, fname in (("current", "fig05_current_root_locus.svg"),
                        ("current.with_filter", "fig05b_current_root_locus_with_filter.svg")):
        out = plot_root_locus(params, name, FIGURES / fname)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
