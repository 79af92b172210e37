"""Analyses over many runs: sweeps (robustness maps), comparison and reports."""
