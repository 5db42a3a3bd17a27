"""``report.html``: the report's markdown as one HTML page (figures and videos by relative link).

The page is made from the very text of ``report.md`` (so the two never disagree), through a converter for
the small part of markdown the reports use: headings (``#`` to ``####``), paragraphs, ``-`` lists, ``>``
notes, pipe tables with an alignment row, ``**bold**``, inline code, links and images. A paragraph that is
only an image becomes a figure; one that is only a link to a ``.mp4`` or ``.webm`` file becomes a video
player (with the link kept below it). Every controller's name in a table cell carries its colour
(:mod:`aeromanip.reporting.colors`).
"""

from __future__ import annotations

import html
import re
from collections.abc import Iterable

from aeromanip.reporting.colors import controller_color

__all__ = ["markdown_to_html", "report_page", "VIDEO_SUFFIXES"]

#: Link targets shown as a video player.
VIDEO_SUFFIXES = (".mp4", ".webm")

_IMAGE = re.compile(r"^!\[([^\]]*)\]\(([^)\s]+)\)$")
_LINK_ONLY = re.compile(r"^\[([^\]]+)\]\(([^)\s]+)\)$")
_INLINE = re.compile(r"`([^`]+)`|!\[([^\]]*)\]\(([^)\s]+)\)|\[([^\]]+)\]\(([^)\s]+)\)|\*\*(.+?)\*\*")

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; }
th { background: #f2f2f2; }
td.r, th.r { text-align: right; } td.c, th.c { text-align: center; }
figure { margin: 1em 0; } figure img { max-width: 100%; height: auto; }
video { max-width: 100%; background: #000; }
blockquote { border-left: 4px solid #bbb; margin: 1em 0; padding: 0.2em 1em; background: #fafafa; }
code { background: #f4f4f4; padding: 0 0.2em; }
.ctl { font-weight: 600; border-bottom: 3px solid; }
"""


def _inline(text: str, controllers: Iterable[str] = ()) -> str:
    """Escape ``text`` and turn its inline markdown into HTML."""
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos : m.start()]))
        code, ialt, isrc, ltext, lhref, bold = m.groups()
        if code is not None:
            out.append(f"<code>{html.escape(code)}</code>")
        elif isrc is not None:
            out.append(f'<img src="{html.escape(isrc)}" alt="{html.escape(ialt)}">')
        elif lhref is not None:
            out.append(f'<a href="{html.escape(lhref)}">{_inline(ltext)}</a>')
        else:
            out.append(f"<strong>{_inline(bold)}</strong>")
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


def _cell(text: str, tag: str, align: str, controllers: set[str]) -> str:
    cls = f' class="{align}"' if align else ""
    raw = text.strip().replace("\\|", "|")
    if raw in controllers:
        body = f'<span class="ctl" style="border-color:{controller_color(raw)}">{html.escape(raw)}</span>'
    else:
        body = _inline(raw)
    return f"<{tag}{cls}>{body}</{tag}>"


def _split_row(line: str) -> list[str]:
    cells = re.split(r"(?<!\\)\|", line.strip().strip("|"))
    return cells


def _table(lines: list[str], controllers: set[str]) -> str:
    head = _split_row(lines[0])
    aligns = []
    for spec in _split_row(lines[1]):
        spec = spec.strip()
        aligns.append(
            "c" if spec.startswith(":") and spec.endswith(":") else "r" if spec.endswith(":") else ""
        )
    rows = ["<table>", "<thead><tr>"]
    rows += [_cell(c, "th", a, controllers) for c, a in zip(head, aligns)]
    rows += ["</tr></thead>", "<tbody>"]
    for line in lines[2:]:
        cells = _split_row(line)
        rows.append("<tr>" + "".join(_cell(c, "td", a, controllers) for c, a in zip(cells, aligns)) + "</tr>")
    rows += ["</tbody>", "</table>"]
    return "\n".join(rows)


def _paragraph(text: str, controllers: set[str]) -> str:
    img = _IMAGE.match(text)
    if img:
        alt, src = img.groups()
        return f'<figure><img src="{html.escape(src)}" alt="{html.escape(alt)}" loading="eager"></figure>'
    link = _LINK_ONLY.match(text)
    if link and link.group(2).lower().endswith(VIDEO_SUFFIXES):
        label, src = link.groups()
        kind = "video/webm" if src.lower().endswith(".webm") else "video/mp4"
        return (
            f'<figure><video controls preload="metadata" src="{html.escape(src)}" type="{kind}"></video>'
            f'<figcaption><a href="{html.escape(src)}">{_inline(label)}</a></figcaption></figure>'
        )
    return f"<p>{_inline(text)}</p>"


def markdown_to_html(text: str, controllers: Iterable[str] = ()) -> str:
    """The HTML body of the report markdown ``text`` (see the module docstring for what is understood).

    Parameters
    ----------
    text : str
        The report's markdown.
    controllers : iterable of str, optional
        The names whose table cells are drawn with the controller's colour.

    Returns
    -------
    str
        HTML elements, one block per line group, without ``<html>`` or ``<body>``.
    """
    ctl = set(controllers)
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if not stripped:
            i += 1
            continue
        h = re.match(r"^(#{1,4})\s+(.*)$", stripped)
        if h:
            n = len(h.group(1))
            anchor = re.sub(r"[^a-z0-9]+", "-", h.group(2).lower()).strip("-")
            out.append(f'<h{n} id="{anchor}">{_inline(h.group(2))}</h{n}>')
            i += 1
            continue
        if (
            stripped.startswith("|")
            and i + 1 < len(lines)
            and re.match(r"^\|[\s:|-]+\|$", lines[i + 1].strip())
        ):
            block = []
            while i < len(lines) and lines[i].strip().startswith("|"):
                block.append(lines[i])
                i += 1
            out.append(_table(block, ctl))
            continue
        if stripped.startswith("- "):
            items = []
            while i < len(lines) and lines[i].strip().startswith("- "):
                items.append(f"<li>{_inline(lines[i].strip()[2:])}</li>")
                i += 1
            out.append("<ul>\n" + "\n".join(items) + "\n</ul>")
            continue
        if stripped.startswith(">"):
            quote = []
            while i < len(lines) and lines[i].strip().startswith(">"):
                quote.append(lines[i].strip()[1:].strip())
                i += 1
            out.append(f"<blockquote><p>{_inline(' '.join(quote))}</p></blockquote>")
            continue
        para = []
        while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||- |>)", lines[i].strip()):
            para.append(lines[i].strip())
            i += 1
        out.append(_paragraph(" ".join(para), ctl))
    return "\n".join(out)


def report_page(markdown: str, title: str, controllers: Iterable[str] = ()) -> str:
    """A complete HTML5 document of the report ``markdown`` (UTF-8, styles inline, no scripts).

    Parameters
    ----------
    markdown : str
        The report's markdown.
    title : str
        The page title (escaped).
    controllers : iterable of str, optional
        The names whose table cells are drawn with the controller's colour.

    Returns
    -------
    str
        The document's text.
    """
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<link rel="icon" href="data:,">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        f"{markdown_to_html(markdown, controllers)}\n</body>\n</html>\n"
    )
