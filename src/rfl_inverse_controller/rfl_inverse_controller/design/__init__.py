"""Model-based controller designs exported as policies: LQR and PID."""
