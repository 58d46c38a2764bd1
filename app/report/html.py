"""One self-contained report.html: the numbers as tables, the pictures embedded (base64), no
script and no link outside it, so that it reads offline and travels as one file."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

STYLE = """
body { font: 14px/1.45 system-ui, sans-serif; margin: 2em auto; max-width: 72em; color: #111827; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
td, th { border: 1px solid #d1d5db; padding: 0.2em 0.6em; text-align: right; }
th { background: #f3f4f6; } td:first-child, th:first-child { text-align: left; }
.missing { color: #92400e; } img { max-width: 100%; border: 1px solid #e5e7eb; margin: 0.5em 0; }
"""


def number(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return html.escape(str(value))


def table(rows: list[list[Any]], head: list[str]) -> str:
    header = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{number(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{header}</tr></thead><tbody>{body}</tbody></table>"


def image(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'


def page(
    title: str,
    sections: list[str],
    missing: list[str],
    report: dict[str, Any],
    pictures: list[Path],
) -> str:
    """The page: its sections (HTML already escaped), what could not be computed, the
    pictures, and the whole report.json at the end for whoever wants every number."""
    notes = "".join(f"<li>{html.escape(m)}</li>" for m in missing) or "<li>nothing</li>"
    raw = html.escape(json.dumps(report, indent=1, default=str))
    return (
        f"<!doctype html><html lang=en><head><meta charset=utf-8><title>{html.escape(title)}"
        f"</title><style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>"
        + "".join(sections)
        + f'<h2>Not computed</h2><ul class="missing">{notes}</ul>'
        + "<h2>Plots</h2>"
        + "".join(image(p) for p in pictures)
        + f"<details><summary>report.json</summary><pre>{raw}</pre></details></body></html>"
    )
