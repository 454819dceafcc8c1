"""The reproduction report: one list of blocks rendered twice, as Markdown (figures linked)
and as self-contained HTML (figures embedded as base64 PNG, no external resource)."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Para:
    text: str


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Figure:
    path: str  # relative to the report's folder
    caption: str


@dataclass(frozen=True)
class Code:
    text: str


Block = Heading | Para | Table | Figure | Code


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks: list[Block]) -> str:
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, Para):
            out.append(b.text)
        elif isinstance(b, Table):
            out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            out.append("|" + "---|" * len(b.header))
            out.extend("| " + " | ".join(_md_cell(c) for c in r) + " |" for r in b.rows)
        elif isinstance(b, Figure):
            out.append(f"![{_md_cell(b.caption)}]({b.path})\n\n*{b.caption}*")
        elif isinstance(b, Code):
            out.append("```\n" + b.text.rstrip("\n") + "\n```")
        out.append("")
    return "\n".join(out)


CSS = """
body { font-family: sans-serif; max-width: 72em; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }
th, td { border: 1px solid #bbb; padding: 0.3em 0.5em; vertical-align: top; text-align: left; }
th { background: #eee; }
img { max-width: 100%; border: 1px solid #ddd; }
figure { margin: 1.5em 0; }
figcaption { font-style: italic; color: #444; }
pre { background: #f5f5f5; padding: 0.6em; overflow-x: auto; }
td.v-reproduced { background: #dff0d8; }
td.v-reproduced-qualitatively { background: #fcf8e3; }
td.v-not-reproduced { background: #f2dede; }
"""


def to_html(blocks: list[Block], base: Path, title: str) -> str:
    """Self-contained HTML; figure paths are read from ``base`` and embedded."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>"]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            out.append(f"<p>{_inline(b.text)}</p>")
        elif isinstance(b, Table):
            out.append("<table><thead><tr>" + "".join(f"<th>{html.escape(h)}</th>"
                                                      for h in b.header) + "</tr></thead><tbody>")
            for r in b.rows:
                cells = []
                for c in r:
                    cls = ""
                    if c in ("reproduced", "reproduced qualitatively", "not reproduced"):
                        cls = f' class="v-{c.replace(" ", "-")}"'
                    cells.append(f"<td{cls}>{_inline(c)}</td>")
                out.append("<tr>" + "".join(cells) + "</tr>")
            out.append("</tbody></table>")
        elif isinstance(b, Figure):
            p = base / b.path
            if p.is_file():
                data = base64.b64encode(p.read_bytes()).decode("ascii")
                img = (f'<img alt="{html.escape(b.caption)}" '
                       f'src="data:image/png;base64,{data}">')
            else:
                img = f"<p><em>missing figure {html.escape(b.path)}</em></p>"
            out.append(f"<figure>{img}<figcaption>{html.escape(b.caption)}</figcaption>"
                       "</figure>")
        elif isinstance(b, Code):
            out.append(f"<pre>{html.escape(b.text)}</pre>")
    out.append("</body></html>")
    return "\n".join(out)


def _inline(text: str) -> str:
    """Escape, then render ``code`` spans (the only inline markup the report uses)."""
    parts = html.escape(str(text)).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


__all__ = ["Block", "Code", "Figure", "Heading", "Para", "Table", "to_html", "to_markdown"]
