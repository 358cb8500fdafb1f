#!/usr/bin/env python3
"""Check that the built book works without a network.

Usage: python scripts/check_offline.py book/_build/html

For every HTML page of the built site it fails on
  * any mention of a CDN host (jsDelivr, unpkg, cdnjs, Google Fonts, ...),
    wherever it stands: script, attribute, inline code or text;
  * any resource the browser would load from another host by itself: <script
    src>, <link rel=stylesheet|preload|icon|...>, <img>, <iframe>, <source>,
    CSS url() and @import (plain <a href> hyperlinks are fine);
  * any local resource of that kind whose file does not exist (this is what
    catches a wrong relative path to MathJax on a page in a sub-folder).
It also checks the site's CSS files for url() / @import of other hosts.
Exit status 1 names each problem with its page.
"""

from __future__ import annotations

import re
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

CDN_HOSTS = (
    "cdn.jsdelivr.net",
    "unpkg.com",
    "cdnjs.cloudflare.com",
    "ajax.googleapis.com",
    "fonts.googleapis.com",
    "fonts.gstatic.com",
    "code.jquery.com",
    "stackpath.bootstrapcdn.com",
    "maxcdn.bootstrapcdn.com",
    "use.fontawesome.com",
    "cdn.plot.ly",
    "polyfill.io",
)
CDN_RE = re.compile("|".join(re.escape(h) for h in CDN_HOSTS), re.IGNORECASE)
CSS_URL_RE = re.compile(r"""url\(\s*['"]?([^'")\s]+)['"]?\s*\)|@import\s+['"]([^'"]+)['"]""")
# <link rel=...> values that make the browser fetch something by itself.
FETCHING_RELS = {
    "stylesheet",
    "preload",
    "prefetch",
    "modulepreload",
    "preconnect",
    "dns-prefetch",
    "icon",
    "shortcut",
    "apple-touch-icon",
    "mask-icon",
    "manifest",
}
# (tag, attribute) pairs that load a resource.
RESOURCE_ATTRS = {
    ("script", "src"),
    ("img", "src"),
    ("img", "srcset"),
    ("source", "src"),
    ("source", "srcset"),
    ("iframe", "src"),
    ("video", "src"),
    ("video", "poster"),
    ("audio", "src"),
    ("embed", "src"),
    ("object", "data"),
    ("track", "src"),
    ("input", "src"),
}


class _Resources(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.urls: list[tuple[str, str]] = []  # (what, url)
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        a = {k: (v or "") for k, v in attrs}
        for (t, attr), value in ((k, a.get(k[1])) for k in RESOURCE_ATTRS if k[0] == tag):
            if value:
                for url in _split_srcset(value) if attr == "srcset" else [value]:
                    self.urls.append((f"<{t} {attr}>", url))
        if tag == "link" and a.get("href"):
            rels = set(a.get("rel", "").lower().split())
            if rels & FETCHING_RELS:
                self.urls.append((f"<link rel={a.get('rel')}>", a["href"]))
        if a.get("style"):
            self.urls.extend(("style=", u) for u in _css_urls(a["style"]))
        self._in_style = tag == "style"

    def handle_endtag(self, tag):
        if tag == "style":
            self._in_style = False

    def handle_data(self, data):
        if self._in_style:
            self.urls.extend(("<style>", u) for u in _css_urls(data))


def _split_srcset(value: str) -> list[str]:
    return [part.strip().split()[0] for part in value.split(",") if part.strip()]


def _css_urls(css: str) -> list[str]:
    return [m.group(1) or m.group(2) for m in CSS_URL_RE.finditer(css)]


def _is_external(url: str) -> bool:
    return url.startswith("//") or urlsplit(url).scheme in ("http", "https", "ftp", "ws", "wss")


def _local_target(page: Path, url: str) -> Path | None:
    """The file a relative URL points to, or None for data:, fragments and the like."""
    parts = urlsplit(url)
    if parts.scheme or not parts.path:
        return None
    return (page.parent / unquote(parts.path)).resolve()


def page_problems(page: Path, site: Path) -> list[str]:
    text = page.read_text(encoding="utf-8", errors="replace")
    problems: list[str] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for m in CDN_RE.finditer(line):
            snippet = line[max(0, m.start() - 60) : m.end() + 60].strip()
            problems.append(f"line {lineno}: names CDN host {m.group(0)}: ...{snippet}...")
    parser = _Resources()
    parser.feed(text)
    for what, url in parser.urls:
        if _is_external(url):
            problems.append(f"{what} loads from another host: {url}")
            continue
        target = _local_target(page, url)
        if target is not None and not target.is_file():
            try:
                shown = target.relative_to(site)
            except ValueError:
                shown = target
            problems.append(f"{what} {url} -> {shown} does not exist")
    return problems


def css_problems(css: Path) -> list[str]:
    text = css.read_text(encoding="utf-8", errors="replace")
    out = [
        f"url()/@import loads from another host: {u}" for u in _css_urls(text) if _is_external(u)
    ]
    out += [f"names CDN host {m.group(0)}" for m in CDN_RE.finditer(text)]
    return out


def pages_of(site: Path) -> list[Path]:
    """The HTML pages of a built site, without the theme's Jinja templates in _static."""
    return [
        p
        for p in sorted(site.rglob("*.html"))
        if p.relative_to(site).parts[0] not in ("_static", "_sources")
    ]


def find_problems(site: Path) -> dict[str, list[str]]:
    """{relative path: [problem, ...]} for every HTML and CSS file with a problem."""
    site = site.resolve()
    found: dict[str, list[str]] = {}
    for page in pages_of(site):
        if problems := page_problems(page, site):
            found[page.relative_to(site).as_posix()] = problems
    for css in sorted(site.rglob("*.css")):
        if problems := css_problems(css):
            found[css.relative_to(site).as_posix()] = problems
    return found


def main(argv: list[str]) -> int:
    site = Path(argv[1] if len(argv) > 1 else "book/_build/html")
    pages = pages_of(site)
    if not pages:
        print(f"check_offline: no HTML pages under {site}: build the book first", file=sys.stderr)
        return 1
    found = find_problems(site)
    for name, problems in found.items():
        for problem in problems:
            print(f"check_offline: {name}: {problem}", file=sys.stderr)
    if found:
        print(
            f"check_offline: {len(found)} file(s) would reach the network or miss a file",
            file=sys.stderr,
        )
        return 1
    print(f"check_offline: {len(pages)} pages load nothing from other hosts; no CDN named")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
