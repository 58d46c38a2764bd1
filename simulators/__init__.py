"""Simulated instruments and the physics twin they share. Never imports `app`."""
