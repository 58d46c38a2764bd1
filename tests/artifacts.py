"""Where tests leave what a person should look at (screenshots, plots): git-ignored."""

from pathlib import Path

ARTIFACTS = Path(__file__).resolve().parents[1] / ".artifacts"
