"""Self-contained HTML reports: one file, figures embedded, no network, no scripts.

:func:`html_report` lays out sections of tables (rows as dicts), figures (PNG
files, embedded as base64 data URIs), preformatted text (say, the scenario
file) and key-value lists (versions). ``flexarm reproduce`` and ``flexarm
simulate`` write one as ``report.html`` beside their other outputs.
"""

from __future__ import annotations

import base64
import html
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Section", "html_report", "write_report"]

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1100px;
       color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; margin-top: 2em;
     border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f2f2f2; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #555; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.85em; border: 1px solid #e5e5e5; }
.meta { color: #666; font-size: 0.9em; } .note { font-size: 0.92em; }
"""


@dataclass
class Section:
    """One part of a report: a heading and any of text, a table, figures and preformatted text."""

    title: str
    text: str = ""
    table: Sequence[Mapping[str, Any]] = field(default_factory=list)
    figures: Sequence[tuple[str | Path, str]] = field(default_factory=list)  # (PNG path, caption)
    pre: str = ""
    items: Mapping[str, Any] = field(default_factory=dict)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


def _table(rows: Sequence[Mapping[str, Any]]) -> str:
    cols = list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{_cell(r.get(c))}</td>" for c in cols) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _figure(path: str | Path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    alt = html.escape(caption or Path(path).name)
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{alt}">'
        f"<figcaption>{html.escape(Path(path).name)}: {html.escape(caption)}</figcaption></figure>"
    )


def html_report(title: str, sections: Sequence[Section], subtitle: str = "") -> str:
    """The report as one HTML document (UTF-8), everything inline."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="meta">{html.escape(subtitle)} Written {time.strftime("%Y-%m-%d %H:%M:%S %Z")}.</p>',
    ]
    for s in sections:
        parts.append(f"<section><h2>{html.escape(s.title)}</h2>")
        if s.text:
            parts.append(f'<p class="note">{html.escape(s.text)}</p>')
        if s.table:
            parts.append(_table(s.table))
        for path, caption in s.figures:
            parts.append(_figure(path, caption))
        if s.items:
            parts.append(_table([{"": k, "value": v} for k, v in s.items.items()]))
        if s.pre:
            parts.append(f"<pre>{html.escape(s.pre)}</pre>")
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(path: str | Path, title: str, sections: Sequence[Section], subtitle: str = "") -> Path:
    """Write :func:`html_report` to ``path`` atomically."""
    from ._io import write_text

    return write_text(path, html_report(title, sections, subtitle))
