"""`python -m app.report RUN_DIR`: one run's report, written into RUN_DIR/report/. The API makes
reports this way, in a process of their own: a report takes a core and, for a long run, much
memory, and its analysis uses the twin's physics, which the API's process never imports.
Exit status 2, with the reason on stderr, when the run cannot give a report (not a run, a
damaged file, a run too long, a report that cannot be written there); 3 when the disk is full."""

from __future__ import annotations

import errno
import sys
from pathlib import Path

from app.report.run_report import write_run_report


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m app.report RUN_DIR", file=sys.stderr)
        return 2
    try:
        write_run_report(Path(argv[0]))
    except ValueError as error:
        print(error, file=sys.stderr)
        return 2
    except OSError as error:
        print(f"the report cannot be written: {error.strerror}", file=sys.stderr)
        return 3 if error.errno in (errno.ENOSPC, errno.EDQUOT) else 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
