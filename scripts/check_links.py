"""Checks the internal links of the built documentation site (no network): every relative
``<a href>``, ``<img src>``, ``<link href>`` and ``<script src>`` of every built page must resolve
to a built file, and its ``#fragment`` to an element id (or anchor name) of that file.

    python scripts/check_links.py docs/_build/html

External URLs (with a scheme, or ``//host``) are not fetched. Besides, it prints notes that do not
fail the check: the figures of docs/figures/ that no page shows, and the user pages (every page
but the lab notebook) that name an issue number.
"""

from __future__ import annotations

import re
import sys
from functools import lru_cache
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

ROOT = Path(__file__).resolve().parent.parent
# Pages that are not the site's own (copied in): their links are their generator's business.
SKIP_DIRS = ("_static", "_sources", "rustdoc")
LINK_ATTRS = {"a": "href", "img": "src", "link": "href", "script": "src", "source": "src"}


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.refs: list[tuple[str, str]] = []  # (tag, url)
        self.text: list[str] = []
        self._skip = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        for key in ("id", "name") if tag == "a" else ("id",):
            if a.get(key):
                self.ids.add(a[key])
        url = a.get(LINK_ATTRS.get(tag, ""))
        if url is not None:
            self.refs.append((tag, url))
        if tag in ("script", "style"):
            self._skip += 1

    def handle_endtag(self, tag: str) -> None:
        if tag in ("script", "style") and self._skip:
            self._skip -= 1

    def handle_data(self, data: str) -> None:
        if not self._skip:
            self.text.append(data)


@lru_cache(maxsize=None)
def parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8", errors="replace"))
    return page


def is_external(url: str) -> bool:
    parts = urlsplit(url)
    return bool(parts.scheme) or url.startswith("//")


def resolve(page: Path, url: str) -> tuple[Path, str]:
    """The file and fragment a relative ``url`` of ``page`` points to."""
    parts = urlsplit(url)
    if not parts.path:
        return page, unquote(parts.fragment)
    target = (page.parent / unquote(parts.path)).resolve()
    if parts.path.endswith("/") or target.is_dir():
        target = target / "index.html"
    return target, unquote(parts.fragment)


def check_ref(page: Path, url: str) -> str | None:
    """``None`` if the relative ``url`` of ``page`` resolves, else why not."""
    target, fragment = resolve(page, url)
    if not target.is_file():
        return f"no file {target}"
    if fragment and target.suffix == ".html" and fragment not in parse(target).ids:
        return f"no anchor #{fragment} in {target.name}"
    return None


def pages(site: Path) -> list[Path]:
    return sorted(p for p in site.rglob("*.html") if not any(part in SKIP_DIRS for part in p.relative_to(site).parts))


def broken_links(site: Path) -> list[str]:
    errors = []
    for page in pages(site):
        for tag, url in parse(page).refs:
            if url and not is_external(url):
                why = check_ref(page, url)
                if why:
                    errors.append(f"{page.relative_to(site)}: <{tag}> {url}: {why}")
    return errors


def unused_figures(site: Path) -> list[str]:
    shown = {Path(urlsplit(url).path).name for page in pages(site) for tag, url in parse(page).refs if tag == "img"}
    figures = ROOT / "docs" / "figures"
    return sorted(f.name for f in figures.iterdir() if f.is_file() and f.name not in shown) if figures.is_dir() else []


def issue_mentions(site: Path) -> list[str]:
    notes = []
    for page in pages(site):
        if page.name in ("notebook.html", "genindex.html", "search.html"):
            continue
        found = sorted(set(re.findall(r"\bissues? \d+\b", " ".join(parse(page).text))))
        if found:
            notes.append(f"{page.relative_to(site)}: {', '.join(found)}")
    return notes


def main(argv: list[str]) -> int:
    site = Path(argv[0] if argv else ROOT / "docs" / "_build" / "html").resolve()
    if not (site / "index.html").is_file():
        print(f"check_links: no built site at {site}", file=sys.stderr)
        return 2
    errors = broken_links(site)
    for note in unused_figures(site):
        print(f"check_links: note: docs/figures/{note} is shown on no page")
    for note in issue_mentions(site):
        print(f"check_links: note: a user page names an issue: {note}")
    for e in errors:
        print(f"check_links: broken: {e}", file=sys.stderr)
    n = sum(1 for page in pages(site) for _, url in parse(page).refs if url and not is_external(url))
    print(f"check_links: {len(pages(site))} pages, {n} internal links, {len(errors)} broken")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
