"""Drivers for the real instruments. Never imports `app` or `simulators`."""
