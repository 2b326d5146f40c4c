"""Offline analyses over runs: identification, BIBO fit, local certificate, robustness."""
