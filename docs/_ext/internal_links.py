"""Check every internal link of the built site: the page exists and so does its anchor.

The ``-W`` build already refuses a MyST link or ``{doc}`` role whose page or heading is
missing; this check reads the HTML the build wrote, so it also covers what reaches the
pages another way (autodoc's and numpydoc's references, the gallery's pages, the theme's
navigation). External links (``http:``, ``https:``, ``mailto:``) are not followed: the site
is checked without a network, and they are not ours to keep.

Usage: ``python docs/_ext/internal_links.py docs/_build/html`` (exit 1 listing every
broken link as ``page: href``).
"""

from __future__ import annotations

import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

#: Link schemes left alone.
EXTERNAL = ("http", "https", "mailto", "ftp", "javascript", "data")
#: Built files that are not pages of ours (search index, the theme's assets).
SKIPPED = ("_static", "_sources", "_images", "_downloads")


class _Page(HTMLParser):
    """The ids a page defines and the links it makes."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs) -> None:
        attrs = dict(attrs)
        for key in ("id", "name"):
            if attrs.get(key):
                self.ids.add(attrs[key])
        if tag in ("a", "link") and attrs.get("href"):
            rel = attrs.get("rel") or ""
            if "stylesheet" not in rel and "preload" not in rel and "icon" not in rel:
                self.links.append(attrs["href"])


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8", errors="replace"))
    return page


def broken_links(site: Path) -> list[str]:
    """Every internal link of the built site that leads nowhere.

    Parameters
    ----------
    site : Path
        The HTML build folder (``docs/_build/html``).

    Returns
    -------
    list of str
        ``"page: href (why)"`` per broken link, sorted; empty when every link resolves.
    """
    site = Path(site).resolve()
    pages = {
        p: _parse(p)
        for p in sorted(site.rglob("*.html"))
        if not set(p.relative_to(site).parts) & set(SKIPPED)
    }
    broken = []
    for path, page in pages.items():
        for href in page.links:
            parts = urlsplit(href)
            if parts.scheme in EXTERNAL or parts.netloc:
                continue
            target = (path.parent / unquote(parts.path)).resolve() if parts.path else path
            if target.is_dir():
                target = target / "index.html"
            where = path.relative_to(site).as_posix()
            if not target.exists():
                broken.append(f"{where}: {href} (no such file)")
                continue
            if parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if unquote(parts.fragment) not in ids:
                    broken.append(f"{where}: {href} (no such anchor)")
    return sorted(set(broken))


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    site = Path(args[0] if args else "docs/_build/html")
    if not (site / "index.html").exists():
        print(f"{site}: no built site (index.html missing)", file=sys.stderr)
        return 1
    broken = broken_links(site)
    for line in broken:
        print(line, file=sys.stderr)
    pages = len(list(site.rglob("*.html")))
    print(f"internal links: {pages} built pages checked, {len(broken)} broken links")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
