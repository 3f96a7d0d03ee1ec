"""Preference-based optimization of the admittance parameters (GLISp). Arrives with its issue."""
