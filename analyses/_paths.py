"""Paths used by the analysis scripts, defined once."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "reports" / "figures"
