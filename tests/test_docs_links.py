"""README.md and docs/*.md: every relative link leads to a file or folder of the repository (and, with #anchor, to a
heading of that page), and every `docs/<page>.md` they name exists; the README stays a short page."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _prose(path: Path) -> str:
    """The page without its fenced code blocks (a shell line there is not a link)."""
    return FENCE.sub("", path.read_text(encoding="utf-8"))


def slugs(path: Path) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces to hyphens, -1, -2 on repeats."""
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^#{1,6} (.+)$", _prose(path), flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def links(path: Path) -> list[str]:
    return [t for t in LINK.findall(_prose(path)) if not re.match(r"[a-z]+:", t)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_relative_links_resolve(page):
    for target in links(page):
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        assert dest.exists(), f"{page.name}: link {target!r}: {dest} does not exist"
        assert dest.is_relative_to(REPO), f"{page.name}: link {target!r} leaves the repository"
        if anchor:
            assert dest.suffix == ".md", f"{page.name}: link {target!r}: an anchor into a file that is not a page"
            assert anchor in slugs(dest), f"{page.name}: link {target!r}: no heading #{anchor} in {dest.name}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_named_docs_pages_exist(page):
    for name in re.findall(r"\bdocs/([\w-]+\.md)\b", page.read_text(encoding="utf-8")):
        assert (REPO / "docs" / name).exists(), f"{page.name} names docs/{name}, which does not exist"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_named_repository_paths_exist(page):
    """Every distill/, benchmarks/, scripts/, configs/, tests/ or docs/results/ path a page names (globs aside)."""
    pattern = r"(?<![\w/.])((?:distill|benchmarks|scripts|configs|tests|docs/results)/[\w./-]*[\w/])"
    for path in re.findall(pattern, page.read_text(encoding="utf-8")):
        assert (REPO / path).exists(), f"{page.name} names {path}, which does not exist"


def test_the_readme_is_short_and_links_every_docs_page():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 200
    linked = {(REPO / t.partition("#")[0]).resolve() for t in links(REPO / "README.md")}
    missing = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not missing, f"README links no docs page {missing}"


def test_the_link_check_sees_a_broken_link(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# A title\n\n[ok](#a-title) [gone](nothing.md) ![img](pic.png)\n```\n[x](in-code.md)\n```\n")
    assert links(page) == ["#a-title", "nothing.md", "pic.png"]
    assert slugs(page) == {"a-title"}
