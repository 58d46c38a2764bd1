"""`python -m app.cli`: the same as the `helixlab` script (the supervisor starts the server so)."""

import sys

from app.cli import main

sys.exit(main())
