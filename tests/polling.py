"""Waiting for a condition on something that runs in another thread or process."""

import time


def wait_for(predicate, timeout_s: float = 60.0, interval_s: float = 0.05):
    """The first truthy value of `predicate()`; AssertionError after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval_s)
    raise AssertionError(f"timed out after {timeout_s} s")
