"""Analyses: pure functions from parameters to frozen results."""
