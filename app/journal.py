"""The processes' log: one line per event on stderr, with its level, in a form systemd's
journal keeps.

Under systemd, whose journal is then the process's stderr (it sets JOURNAL_STREAM), each line
starts with its syslog priority, `<3>` error, `<4>` warning, `<6>` info (sd-daemon(3)): the
journal takes it as the entry's level and strips it (`journalctl -p warning` shows what
went wrong). Elsewhere the line says its level in words when it is not info. Either way the
line names the process (`helixlab supervisor: …`, `helixlab rig: …`, `helixlab api: …`), and
an event of several lines (a traceback) is kept on one, its line breaks shown as " ⏎ ".
"""

from __future__ import annotations

import logging
import os
import sys


def priority(level: int) -> int:
    """The syslog priority of a logging level."""
    for at_least, value in ((logging.CRITICAL, 2), (logging.ERROR, 3), (logging.WARNING, 4)):
        if level >= at_least:
            return value
    return 6 if level >= logging.INFO else 7


class JournalFormatter(logging.Formatter):
    def __init__(self, process: str, journal: bool) -> None:
        super().__init__()
        self.process = process
        self.journal = journal

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record).replace("\r", "").replace("\n", " ⏎ ")
        level = record.levelno
        if self.journal:
            return f"<{priority(level)}>helixlab {self.process}: {text}"
        said = "" if level == logging.INFO else f"{record.levelname}: "
        return f"helixlab {self.process}: {said}{text}"


def configure(process: str) -> logging.Logger:
    """This process's log on stderr (every logger's, at info and above); its own logger."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JournalFormatter(process, journal="JOURNAL_STREAM" in os.environ))
    root = logging.getLogger()
    for old in [h for h in root.handlers if isinstance(h.formatter, JournalFormatter)]:
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    return logging.getLogger(f"helixlab.{process}")
