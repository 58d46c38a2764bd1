"""The `helixlab` console script, run as a user runs it (for the CLI tests)."""

import os
import subprocess
import sys
from pathlib import Path

HELIXLAB = Path(sys.executable).with_name("helixlab")


def helixlab(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(HELIXLAB), *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=os.environ if env is None else env,
    )
