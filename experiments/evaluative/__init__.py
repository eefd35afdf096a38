"""Evaluative-feedback experiments: sweeps, reports, plots and the synthetic humans' oracles."""
