"""Sec. 2.6: root locus of the velocity loop (Eq. 14 PID with tachometric derivative on
ZOH(Gv)), with the 0.15 s delay dropped (the paper's poles) and kept.

Usage: python analyses/sec26_velocity_root_locus.py [--config FILE]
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
    for name, fname in (("velocity", "sec26_velocity_root_locus.svg"),
                        ("velocity.with_delay", "sec26_velocity_root_locus_with_delay.svg")):
        print(f"wrote {plot_root_locus(params, name, FIGURES / fname)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
