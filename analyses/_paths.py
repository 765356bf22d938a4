"""Paths and the shared command line of the analysis scripts, defined once."""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The scripts' figures live beside them: ``reports/`` is the report of the shipped design,
#: replaced whole (atomically) by ``windrower-verify report``.
FIGURES = ROOT / "analyses" / "figures"


def run(doc: str, draw) -> int:
    """Parse ``[--config FILE]``, load the parameters and call ``draw(params)``, which
    yields the paths it wrote; exit 2 with the loader's message on a bad configuration."""
    import warnings
    from scipy.signal import BadCoefficients
    from windrower_verify.config import ConfigError, load_config

    warnings.filterwarnings("ignore", category=BadCoefficients)  # as the CLI does

    ap = argparse.ArgumentParser(description=doc)
    ap.add_argument("--config", help="TOML file merged over the shipped paper design")
    args = ap.parse_args()
    try:
        params = load_config(args.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for out in draw(params):
        print(f"wrote {out}")
    return 0
