"""What the report tests read out of a page: every link and source, the tables as text, the definition lists."""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote


class PageParser(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.refs: list[tuple[str, str, str]] = []  # (tag, attribute, value)
        self.tags: list[str] = []
        self.tables: list[list[list[str]]] = []
        self.facts: dict[str, str] = {}
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._dt: str | None = None
        self._text: list[str] | None = None
        self.style = ""
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("href", "src", "srcset", "data", "action", "poster") and v is not None:
                self.refs.append((tag, k, v))
            if k == "style" and v:
                self.style += v
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
        elif tag in ("dt", "dd"):
            self._text = []
        elif tag == "style":
            self._in_style = True

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1].append(self._row)
            self._row = None
        elif tag == "dt":
            self._dt = "".join(self._text or []).strip()
        elif tag == "dd" and self._dt is not None:
            self.facts[self._dt] = "".join(self._text or []).strip()
            self._dt = None
        elif tag == "style":
            self._in_style = False

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        if self._text is not None:
            self._text.append(data)
        if self._in_style:
            self.style += data


def parse(out: Path) -> PageParser:
    """OUT/index.html parsed, after the checks every page passes: UTF-8, every reference a file inside OUT (or an
    anchor of the page), nothing external, no script, no style sheet or font fetched."""
    raw = (out / "index.html").read_bytes()
    text = raw.decode("utf-8")  # valid UTF-8, or UnicodeDecodeError
    assert text.startswith("<!DOCTYPE html>") and '<meta charset="utf-8">' in text
    p = PageParser()
    p.feed(text)
    p.close()
    assert "script" not in p.tags and "link" not in p.tags and "iframe" not in p.tags, p.tags
    assert "http://" not in text and "https://" not in text and "url(" not in p.style and "@import" not in p.style
    assert "@font-face" not in p.style
    root = out.resolve()
    for tag, attr, value in p.refs:
        assert not value.startswith("//") and ":" not in value.split("/")[0], (tag, attr, value)
        if value.startswith("#"):
            assert f'id="{value[1:]}"' in text, value
            continue
        target = (out / unquote(value)).resolve()
        assert target.is_file() and target.is_relative_to(root), (tag, attr, value)
    imgs = [v for t, k, v in p.refs if t == "img"]
    for src in imgs:
        assert (out / unquote(src)).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", src
    return p


def table_with(p: PageParser, header_cell: str) -> list[list[str]]:
    """The first table whose header row holds ``header_cell``."""
    for t in p.tables:
        if t and header_cell in t[0]:
            return t
    raise AssertionError(f"no table with a {header_cell!r} column: {[t[0] for t in p.tables if t]}")
