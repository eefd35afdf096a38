"""Preference-learning experiments: alignment sweeps and the downstream SAC check."""
