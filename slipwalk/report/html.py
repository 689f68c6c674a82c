"""The HTML page of ``slipwalk report``: tables, units of metrics keys, embedded figures.

The page is self-contained: CSS inline, every PNG a base64 ``data:`` URI, links only to
anchors of the page itself.
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from slipwalk.report.common import FigureFile, Report

__all__ = [
    "column_header",
    "page",
    "scalar_rows",
    "table",
    "unit_of",
    "write_text_atomic",
]

_UNIT_TOKENS = {"s": "s", "m": "m", "mps": "m/s", "us": "us", "n": "N", "nm": "N m", "ms": "ms"}
_DIMENSIONLESS = (
    "share",
    "ratio",
    "recall",
    "precision",
    "utilization",
    "factor",
    "sigma",
    "mu",
    "over",
    "mae",
)


def _suffix_unit(key: str) -> str:
    """The unit a key's suffix names (``_s``, ``_m``, ``_mps``, ``_us``, ``_n``), or ``""``."""
    for tok in reversed(key.lower().split("_")):
        if tok in _UNIT_TOKENS:
            return _UNIT_TOKENS[tok]
    return ""


def unit_of(key: str, value: Any) -> str:
    """The unit of a metrics key: from its suffix, else from its name and value."""
    unit = _suffix_unit(key)
    if unit:
        return unit
    if "per_step" in key:
        return "1/step"
    if isinstance(value, bool | str):
        return "-"
    if isinstance(value, int) or key.endswith(("_count", "_samples", "_events")):
        return "count"
    if any(word in key.lower().split("_") for word in _DIMENSIONLESS):
        return "1"
    return "1" if isinstance(value, float) else "-"


def column_header(key: str) -> str:
    """A table header: the key with the unit its suffix names."""
    unit = _suffix_unit(key)
    return f"{key} ({unit})" if unit else key


def _fmt(value: Any) -> str:
    """A value as table text (4 significant digits, ``n/a`` for None)."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "n/a" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, list):
        shown = ", ".join(_fmt(v) for v in value[:12])
        return f"[{shown}{', ...' if len(value) > 12 else ''}] ({len(value)})"
    if isinstance(value, dict):
        return "; ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) or "-"
    return str(value)


_DECIMAL_TEXT = re.compile(r"^[-+]?(\d+\.\d*|\.\d+|\d+(\.\d*)?[eE][-+]?\d+)$")


def _cell(value: Any) -> str:
    """A table cell's text: numbers (and text that is a decimal number, as CSV cells are) to
    4 significant digits; other text as it is."""
    if isinstance(value, str):
        return _fmt(float(value)) if _DECIMAL_TEXT.match(value.strip()) else value
    return _fmt(value)


def table(header: Sequence[str], rows: Sequence[Sequence[Any]], cls: str = "") -> str:
    """An HTML table; every cell rounded (:func:`_cell`) and escaped."""
    e = html.escape
    head = "".join(f"<th>{e(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{e(_cell(c))}</td>" for c in r) + "</tr>" for r in rows)
    attr = f' class="{cls}"' if cls else ""
    return f"<table{attr}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def scalar_rows(data: Mapping[str, Any], skip: Sequence[str] = ()) -> list[list[Any]]:
    """(key, value, unit) rows of the scalars and plain lists of ``data``."""
    return [
        [k, v, unit_of(k, v)]
        for k, v in data.items()
        if k not in skip
        and not isinstance(v, dict)
        and not (isinstance(v, list) and v and isinstance(v[0], dict))
    ]


_CSS = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1250px; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
td:nth-child(n+2) { font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #444; max-width: 1100px; }
.note { color: #8a4b00; }
"""


def _figure_html(fig: FigureFile) -> str:
    """A figure as an embedded base64 PNG with its caption."""
    data = base64.b64encode(fig.path.read_bytes()).decode("ascii")
    e = html.escape
    return (
        f'<figure id="{e(fig.path.stem)}"><img alt="{e(fig.path.name)}" '
        f'src="data:image/png;base64,{data}"><figcaption><b>{e(fig.path.name)}</b>: '
        f"{e(fig.caption)}</figcaption></figure>"
    )


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def page(title: str, sections: Sequence[tuple[str, str]], report: Report) -> str:
    """The self-contained HTML page: title, notes, contents, sections, then the figures."""
    e = html.escape
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{e(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{e(title)}</h1>",
        f"<p>Output folder: <code>{e(str(report.folder))}</code> (a <code>slipwalk "
        f"{e(report.kind)}</code> output). Figures: {len(report.figures)}.</p>",
    ]
    for note in report.notes:
        parts.append(f'<p class="note">{e(note)}</p>')
    links = [f'<a href="#section{i}">{e(h)}</a>' for i, (h, _) in enumerate(sections)]
    links += [f'<a href="#{e(f.path.stem)}">{e(f.path.name)}</a>' for f in report.figures]
    parts.append(f"<p>Contents: {' | '.join(links)}</p>")
    for i, (heading, body) in enumerate(sections):
        parts.append(f'<h2 id="section{i}">{e(heading)}</h2>{body}')
    if report.figures:
        parts.append("<h2>Figures</h2>")
        parts += [_figure_html(f) for f in report.figures]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
