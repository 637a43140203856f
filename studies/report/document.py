"""The report as data: a :class:`Document` of :class:`Section` objects (title, paragraphs, bullet
points, tables, figures, folded tables), rendered by two small renderers, :func:`to_markdown`
(``report.md``) and :func:`to_html` (one self-contained ``report.html``, figures embedded)."""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd


def _fmt(v: Any) -> str:
    if v is pd.NA:
        return "-"
    if isinstance(v, float | np.floating):
        return "-" if math.isnan(float(v)) else f"{float(v):.3f}"
    return str(v)


def _md_table(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(lines)


def _html_table(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in row) + "</tr>"
        for row in df.itertuples(index=False)
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


CSS = (
    "body{font-family:sans-serif;max-width:1360px;margin:auto;padding:0 12px}"
    "table{border-collapse:collapse;font-size:12px}"
    "td,th{border:1px solid #ccc;padding:2px 6px;white-space:nowrap}th{background:#f2f2f2}"
    "tbody tr:nth-child(even){background:#fafafa}td{text-align:right}"
    "td:first-child,td:nth-child(2){text-align:left}.scroll{overflow-x:auto;max-width:100%}"
    "details{margin:8px 0}summary{cursor:pointer;font-weight:bold}img{max-width:100%}"
    ".legend{font-size:13px;color:#444}figure{margin:12px 0}figcaption{font-size:13px;color:#444}"
    "pre{background:#f6f6f6;padding:6px;overflow-x:auto;font-size:12px}code{font-size:12px}"
)
"""The report page's style: compact tables, wide ones scroll inside their box instead of the page."""


def _md_details(summary_line: str, body: str) -> list[str]:
    """A folded block in Markdown (HTML ``<details>``, which GitHub and most viewers fold)."""
    return ["<details>", f"<summary>{html.escape(summary_line)}</summary>", "", body, "", "</details>", ""]


def _html_details(summary_line: str, body: str) -> str:
    return (
        f"<details><summary>{html.escape(summary_line)}</summary><div class='scroll'>{body}</div></details>"
    )


@dataclass(frozen=True)
class Table:
    """A table of the report: its frame, an optional caption (a heading above it) and legend (a
    paragraph above it); ``folded`` tables are ``<details>`` blocks titled by the caption."""

    frame: pd.DataFrame
    caption: str = ""
    legend: str = ""
    folded: bool = False


@dataclass(frozen=True)
class Figure:
    """A PNG of the report (``figures/<name>.png``) with its caption and an optional note under it."""

    caption: str
    path: Path
    note: str = ""


@dataclass(frozen=True)
class Section:
    """One ``##`` section: paragraphs, bullet points, then its tables and figures, in that order."""

    title: str
    paragraphs: tuple[str, ...] = ()
    bullets: tuple[str, ...] = ()
    tables: tuple[Table, ...] = ()
    figures: tuple[Figure, ...] = ()
    code: tuple[str, ...] = field(default=())
    """Shell commands shown as one code block after the bullets."""
    figures_first: bool = False
    """Draw the figures right after the paragraphs, before the bullets and tables (the Answer's curves
    read before its long list of effects)."""


@dataclass(frozen=True)
class Document:
    """The whole report: a title, an introduction (paragraphs and bullets) and its sections."""

    title: str
    intro: tuple[str, ...]
    facts: tuple[str, ...]
    sections: tuple[Section, ...]


def to_markdown(doc: Document) -> str:
    """``report.md``: GitHub-flavoured Markdown (folded tables as ``<details>``)."""
    md = [f"# {doc.title}", ""]
    for p in doc.intro:
        md += [p.strip(), ""]
    md += [f"- {f}" for f in doc.facts] + [""]
    for s in doc.sections:
        md += [f"## {s.title}", ""]
        for p in s.paragraphs:
            md += [p, ""]
        if s.figures_first:
            md += _md_figures(s.figures)
        if s.bullets:
            md += [f"- {b}" for b in s.bullets] + [""]
        if s.code:
            md += ["```sh", *s.code, "```", ""]
        for t in s.tables:
            if t.folded:
                md += _md_details(t.caption, _md_table(t.frame))
                continue
            if t.caption:
                md += [f"**{t.caption}**", ""]
            if t.legend:
                md += [t.legend, ""]
            md += [_md_table(t.frame), ""]
        if not s.figures_first:
            md += _md_figures(s.figures)
    return "\n".join(md) + "\n"


def _md_figures(figures: tuple[Figure, ...]) -> list[str]:
    md: list[str] = []
    for f in figures:
        md += [f"![{f.caption}](figures/{f.path.name})", ""]
        md += [f"*{f.caption}.*" + (f" {f.note}" if f.note else ""), ""]
    return md


def _html_text(text: str) -> str:
    """A paragraph: escaped, with Markdown's inline ``code`` kept as ``<code>``."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def to_html(doc: Document) -> str:
    """``report.html``: one self-contained page (figures embedded as base64 PNG, wide tables scroll in
    their own box, so nothing widens the page)."""
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(doc.title)}</title><style>{CSS}</style></head><body>",
        f"<h1>{html.escape(doc.title)}</h1>",
        *(f"<p>{_html_text(p.strip())}</p>" for p in doc.intro),
        "<ul>",
        *(f"<li>{_html_text(f)}</li>" for f in doc.facts),
        "</ul>",
    ]
    for s in doc.sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        parts += [f"<p class='legend'>{_html_text(p)}</p>" for p in s.paragraphs]
        if s.figures_first:
            parts += _html_figures(s.figures)
        if s.bullets:
            parts += ["<ul>", *(f"<li>{_html_text(b)}</li>" for b in s.bullets), "</ul>"]
        if s.code:
            parts.append("<pre>" + html.escape("\n".join(s.code)) + "</pre>")
        for t in s.tables:
            if t.folded:
                parts.append(_html_details(t.caption, _html_table(t.frame)))
                continue
            if t.caption:
                parts.append(f"<h3>{html.escape(t.caption)}</h3>")
            if t.legend:
                parts.append(f"<p class='legend'>{_html_text(t.legend)}</p>")
            parts.append(f"<div class='scroll'>{_html_table(t.frame)}</div>")
        if not s.figures_first:
            parts += _html_figures(s.figures)
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _html_figures(figures: tuple[Figure, ...]) -> list[str]:
    parts = []
    for f in figures:
        data = base64.b64encode(f.path.read_bytes()).decode()
        alt = html.escape(f.caption)
        parts.append(f"<figure><img alt='{alt}' src='data:image/png;base64,{data}'>")
        note = f" {_html_text(f.note)}" if f.note else ""
        parts.append(f"<figcaption>{alt}.{note}</figcaption></figure>")
    return parts
