"""Falsification of the paper's requirements on the reference cascade (placeholder)."""
