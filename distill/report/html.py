"""A small HTML writer for the report pages: headings, paragraphs, fact lists, tables, images and preformatted
text, every value escaped with ``html.escape``; one inline style sheet, no script, no external resource."""

from __future__ import annotations

import json
import re
import shutil
from html import escape as _escape
from pathlib import Path
from urllib.parse import quote

from distill.labels.atomic import write_text_atomic
from distill.version import __version__

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif;
       margin: 0 auto; max-width: 1200px; padding: 1.5rem 2rem 3rem; color: #1d1d1f; background: #fff;
       line-height: 1.45; }
h1 { font-size: 1.6rem; margin: 0 0 .3rem; }
h2 { font-size: 1.2rem; margin: 2rem 0 .6rem; padding-bottom: .2rem; border-bottom: 1px solid #d8d8dc; }
h3 { font-size: 1rem; margin: 1.2rem 0 .4rem; }
p.lead { color: #55555a; margin: 0 0 1rem; }
p.note { color: #55555a; font-size: .9rem; }
nav { font-size: .9rem; margin: .6rem 0 1rem; }
nav a { margin-right: 1rem; color: #0a58ca; text-decoration: none; }
table { border-collapse: collapse; margin: .4rem 0 1rem; font-size: .88rem; }
th, td { border: 1px solid #d8d8dc; padding: .25rem .55rem; text-align: left; vertical-align: top; }
td.long { overflow-wrap: anywhere; }
th { background: #f3f3f5; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr:nth-child(even) td { background: #fafafb; }
dl.facts { display: grid; grid-template-columns: max-content 1fr; gap: .2rem 1.2rem; margin: .4rem 0 1rem; }
dl.facts dt { font-weight: 600; color: #3a3a3f; }
dl.facts dd { margin: 0; overflow-wrap: anywhere; }
pre { background: #f6f6f8; border: 1px solid #e2e2e6; padding: .7rem .9rem; overflow-x: auto; font-size: .82rem; }
figure { margin: .6rem 0 1.4rem; }
figure img { max-width: 100%; height: auto; border: 1px solid #e2e2e6; }
figcaption { font-size: .85rem; color: #55555a; margin-top: .3rem; }
.good { color: #1a7f37; font-weight: 600; }
.bad { color: #b42318; font-weight: 600; }
footer { margin-top: 3rem; font-size: .8rem; color: #8a8a90; }
"""

_NUMBER = re.compile(r"^[-+]?\d[\d.]*( ± \d[\d.]*| \(\d[\d.]*–\d[\d.]*\))?$")  # 6.15, 6.15 ± 0.06, 8.34 (8.33–8.35)
Cell = object  # str, int, float, bool, None or Raw


def escape(s: str, quote: bool = False) -> str:
    """``s`` for the page: &, < and > escaped, and quotes too with ``quote`` (attribute values)."""
    return _escape(s, quote=quote)


class Raw(str):
    """HTML that goes into the page as it is (built by this module's functions, its values already escaped)."""


def text(value: object, decimals: int = 2) -> str:
    """``value`` for a table cell or a fact: floats to ``decimals`` places, None as "–", dicts and lists as JSON."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        shown = f"{value:.{decimals}f}"
        return shown[1:] if shown.startswith("-") and not shown.strip("-0.") else shown  # no "-0.00"
    if isinstance(value, dict | list | tuple):
        return json.dumps(value, ensure_ascii=False)
    return str(value)


def verdict(value: bool | None) -> Raw:
    """yes / no in green / red (None: "–")."""
    if value is None:
        return Raw("–")
    return Raw('<span class="good">yes</span>' if value else '<span class="bad">no</span>')


def _cell(value: Cell, decimals: int, tag: str = "td") -> str:
    if isinstance(value, Raw):
        return f"<{tag}>{value}</{tag}>"
    numeric = (isinstance(value, int | float) and not isinstance(value, bool)) or (
        isinstance(value, str) and _NUMBER.match(value) is not None)
    shown = text(value, decimals)
    long_word = max((len(w) for w in shown.split()), default=0) > 40  # a hash, a path: may break anywhere
    cls = ' class="num"' if numeric and tag == "td" else ' class="long"' if long_word and tag == "td" else ""
    return f"<{tag}{cls}>{escape(shown)}</{tag}>"


class Page:
    """One page, built top to bottom, written as ``index.html`` beside its images by ``write``.

    Args:
        out: the folder the page and its images go to.
        title: the page's title (its ``<title>`` and ``<h1>``).
        lead: one line under the title.
    """

    def __init__(self, out: Path, title: str, lead: str = "") -> None:
        self.out = Path(out)
        self.title = title
        self.lead = lead
        self.parts: list[str] = []
        self.sections: list[tuple[str, str]] = []
        self.images: list[str] = []  # the images' names, relative to OUT

    def section(self, title: str) -> None:
        anchor = f"s{len(self.sections) + 1}"
        self.sections.append((anchor, title))
        self.parts.append(f'<h2 id="{anchor}">{escape(title)}</h2>')

    def h3(self, title: str) -> None:
        self.parts.append(f"<h3>{escape(title)}</h3>")

    def p(self, words: str, note: bool = False) -> None:
        cls = ' class="note"' if note else ""
        self.parts.append(f"<p{cls}>{escape(words)}</p>")

    def facts(self, pairs: list[tuple[str, Cell]], decimals: int = 2) -> None:
        """A definition list: name, value."""
        body = "".join(f"<dt>{escape(k)}</dt><dd>{v if isinstance(v, Raw) else escape(text(v, decimals))}</dd>"
                       for k, v in pairs)
        self.parts.append(f'<dl class="facts">{body}</dl>')

    def table(self, header: list[str], rows: list[list[Cell]], decimals: int = 2, cls: str = "") -> None:
        head = "".join(_cell(h, decimals, "th") for h in header)
        body = "".join("<tr>" + "".join(_cell(c, decimals) for c in r) + "</tr>" for r in rows)
        attr = f' class="{escape(cls, quote=True)}"' if cls else ""
        self.parts.append(f"<table{attr}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")

    def pre(self, content: str) -> None:
        self.parts.append(f"<pre>{escape(content)}</pre>")

    def image(self, name: str, caption: str, alt: str | None = None) -> None:
        """``OUT/name`` (a file the page's folder holds) as a figure with its caption."""
        if not (self.out / name).is_file():
            raise FileNotFoundError(self.out / name)
        self.images.append(Path(name).as_posix())
        src = escape(quote(Path(name).as_posix()), quote=True)
        self.parts.append(f'<figure><a href="{src}"><img src="{src}" alt="{escape(alt or caption, quote=True)}">'
                          f"</a><figcaption>{escape(caption)}</figcaption></figure>")

    def copy_image(self, source: Path, name: str, caption: str) -> None:
        """Copy ``source`` to ``OUT/name`` and show it."""
        dest = self.out / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, dest)
        self.image(name, caption)

    def html(self) -> str:
        nav = "".join(f'<a href="#{a}">{escape(t)}</a>' for a, t in self.sections)
        lead = f'<p class="lead">{escape(self.lead)}</p>' if self.lead else ""
        return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
                f"<title>{escape(self.title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
                f"<h1>{escape(self.title)}</h1>\n{lead}\n<nav>{nav}</nav>\n" + "\n".join(self.parts)
                + f"\n<footer>written by distill report (distill {__version__})</footer>\n</body>\n</html>\n")

    def write(self) -> Path:
        """Write ``OUT/index.html`` (UTF-8, atomically); returns its path."""
        self.out.mkdir(parents=True, exist_ok=True)
        path = self.out / "index.html"
        write_text_atomic(path, self.html())
        return path
