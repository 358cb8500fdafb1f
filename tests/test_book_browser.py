"""Headless Chromium opens the built book and we read back what it rendered.

Run by `make browser-check` (the last step of `make test`) after the book is
built; it sets RACING_LIB_BOOK_HTML to book/_build/html. Without that variable
(a plain `pytest tests`) the module is skipped.

For every page of book/_toc.yml, Chromium loads the page from file:// with all
host names unresolvable (so nothing can come from the network), lets its
scripts run (virtual time) and dumps the DOM. We check:
  * math: MathJax 3 typeset every math element (mjx-container), without TeX
    errors (mjx-merror); every chapter has some math;
  * figures: every <img> resolves (a file in the site or a data: image);
    every chapter has a figure;
  * widgets: on a page with saved widget views, the widget manager rendered
    each view (a widget-subarea holding jupyter-widgets elements);
  * no uncaught script error, and no request to the network (Chromium net log);
  * scripts/check_offline.py finds no CDN and no external resource.
Chromium missing: skipped, with the reason, unless CI is set (then it fails);
`make browser-check` installs it first when run as root.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import book_toc
import pytest

ROOT = Path(__file__).resolve().parents[1]
BOOK_HTML = os.environ.get("RACING_LIB_BOOK_HTML", "")
STRICT = bool(os.environ.get("CI")) or bool(os.environ.get("RACING_LIB_REQUIRE_BROWSER"))
VIRTUAL_TIME_MS = int(os.environ.get("RACING_LIB_BROWSER_BUDGET_MS", "15000"))

if not BOOK_HTML:
    pytest.skip(
        "browser check of the built book: run by `make browser-check` (and `make test`) "
        "after the book build, which sets RACING_LIB_BOOK_HTML",
        allow_module_level=True,
    )

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    # Every host name fails to resolve: the page gets nothing from the network.
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--enable-logging=stderr",
    "--v=0",
]
VOID = {
    "area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta",
    "param", "source", "track", "wbr",
}  # fmt: skip
CONSOLE_RE = re.compile(r':INFO:CONSOLE[^\]]*\] "(?P<msg>.*)", source: (?P<src>\S*)')


# --- reading HTML -------------------------------------------------------------


@dataclass
class Summary:
    """What we need to know of one HTML document."""

    math_elements: int = 0  # Sphinx/myst math: class "math"
    mjx_containers: int = 0
    mjx_errors: list[str] = field(default_factory=list)
    images: list[str] = field(default_factory=list)
    output_svgs: int = 0
    widget_views: int = 0  # <script type="application/vnd.jupyter.widget-view+json">
    widget_subareas: int = 0
    filled_subareas: int = 0
    widget_elements: int = 0  # class jupyter-widgets
    raw_tex_labels: list[str] = field(default_factory=list)  # "$" left in a widget label


class _Reader(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.s = Summary()
        self.stack: list[dict] = []
        self._merror_depth = 0
        self._merror_text: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = {k: (v or "") for k, v in attrs}
        classes = set(a.get("class", "").split())
        s = self.s
        if "math" in classes and tag in ("span", "div"):
            s.math_elements += 1
        if tag == "mjx-container":
            s.mjx_containers += 1
        if tag == "mjx-merror":
            self._merror_depth += 1
        if tag == "img":
            s.images.append(a.get("src", ""))
        in_output = any(el["classes"] & {"cell_output", "output"} for el in self.stack)
        if tag == "svg" and in_output and not any(el["tag"] == "svg" for el in self.stack):
            s.output_svgs += 1
        if tag == "script" and a.get("type") == "application/vnd.jupyter.widget-view+json":
            s.widget_views += 1
        if "jupyter-widgets" in classes:
            s.widget_elements += 1
            for el in self.stack:
                if el["subarea"] and not el["filled"]:
                    el["filled"] = True
                    s.filled_subareas += 1
        node = {"tag": tag, "classes": classes, "subarea": "widget-subarea" in classes}
        node["filled"] = False
        if node["subarea"]:
            s.widget_subareas += 1
        if tag not in VOID:
            self.stack.append(node)

    def handle_endtag(self, tag):
        if tag == "mjx-merror" and self._merror_depth:
            self._merror_depth -= 1
            if not self._merror_depth:
                self.s.mjx_errors.append("".join(self._merror_text).strip()[:120])
                self._merror_text = []
        for i in range(len(self.stack) - 1, -1, -1):
            if self.stack[i]["tag"] == tag:
                del self.stack[i:]
                break

    def handle_data(self, data):
        if self._merror_depth:
            self._merror_text.append(data)
        if "$" in data and any("widget-label" in el["classes"] for el in self.stack):
            self.s.raw_tex_labels.append(data.strip()[:80])


def summarise(html: str) -> Summary:
    reader = _Reader()
    reader.feed(html)
    reader.close()
    return reader.s


# --- the book and the browser -------------------------------------------------


@dataclass
class Page:
    docname: str  # e.g. "notebooks/03_drafting"
    html: Path
    chapter: bool  # a notebook chapter: must have math and a figure


@dataclass
class Rendered:
    page: Page
    source: Summary
    dom: Summary
    dom_text: str
    console_errors: list[str]
    network_requests: list[str]
    returncode: int
    stderr_tail: str


def _toc_docnames(book: Path) -> list[str]:
    import yaml

    return book_toc.entries(yaml.safe_load((book / "_toc.yml").read_text(encoding="utf-8")))


def _source_exists(book: Path, docname: str) -> bool:
    return book_toc.source_of(book, docname) is not None


@pytest.fixture(scope="session")
def site() -> Path:
    path = Path(BOOK_HTML).resolve()
    if not (path / "intro.html").is_file():
        pytest.fail(f"the book is not built: {path}/intro.html is missing (run `make book`)")
    return path


@pytest.fixture(scope="session")
def book_dir(site: Path) -> Path:
    # book/_build/html -> book
    book = site.parent.parent
    if not (book / "_toc.yml").is_file():
        book = ROOT / "book"
    return book


@pytest.fixture(scope="session")
def pages(site: Path, book_dir: Path) -> list[Page]:
    found = []
    for docname in _toc_docnames(book_dir):
        if not _source_exists(book_dir, docname):
            continue  # a missing chapter is reported by test_packaging and the build
        found.append(
            Page(
                docname=docname,
                html=site / f"{docname}.html",
                chapter=docname.startswith("notebooks/"),
            )
        )
    return found


@pytest.fixture(scope="session")
def chromium() -> str:
    for name in (os.environ.get("CHROMIUM", ""), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    message = (
        "chromium is not installed, so the built book was NOT checked in a browser. "
        "`make browser-check` installs it when run as root; otherwise: apt-get install chromium"
    )
    if STRICT:
        pytest.fail(message + " (CI is set: this is an error)")
    pytest.skip(message)


def _page_requests(netlog: Path) -> list[str]:
    """URLs the page itself asked the network for (not Chromium's own requests)."""
    try:
        data = json.loads(netlog.read_text(encoding="utf-8", errors="replace"))
    except (OSError, ValueError):
        # Chromium may stop before closing the JSON; take what is there.
        text = netlog.read_text(encoding="utf-8", errors="replace") if netlog.exists() else ""
        return sorted(
            set(re.findall(r'"network_isolation_key":"file://[^"]*"[^}]*?"url":"([^"]+)"', text))
        )
    start_job = data.get("constants", {}).get("logEventTypes", {}).get("URL_REQUEST_START_JOB")
    urls = set()
    for event in data.get("events", []):
        params = event.get("params") or {}
        if event.get("type") != start_job or "url" not in params:
            continue
        from_page = str(params.get("network_isolation_key", "")).startswith("file://")
        if from_page and urlsplit(params["url"]).scheme != "file":
            urls.add(params["url"])
    return sorted(urls)


def _render(chromium: str, page: Page) -> Rendered:
    source_html = page.html.read_text(encoding="utf-8")
    with tempfile.TemporaryDirectory(prefix="racing-lib-chromium-") as tmp:
        netlog = Path(tmp) / "netlog.json"
        cmd = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp}/profile",
            f"--log-net-log={netlog}",
            f"--virtual-time-budget={VIRTUAL_TIME_MS}",
            "--dump-dom",
            page.html.as_uri(),
        ]
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=180, stdin=subprocess.DEVNULL
        )
        requests = _page_requests(netlog)
    errors = []
    for line in proc.stderr.splitlines():
        m = CONSOLE_RE.search(line)
        if m and "Uncaught" in m.group("msg"):
            errors.append(f"{m.group('msg')} ({m.group('src')})")
    tail = "\n".join(line for line in proc.stderr.splitlines() if "dbus" not in line)[-1500:]
    return Rendered(
        page=page,
        source=summarise(source_html),
        dom=summarise(proc.stdout),
        dom_text=proc.stdout,
        console_errors=errors,
        network_requests=requests,
        returncode=proc.returncode,
        stderr_tail=tail,
    )


@pytest.fixture(scope="session")
def rendered(chromium: str, pages: list[Page]) -> dict[str, Rendered]:
    missing = [p.docname for p in pages if not p.html.is_file()]
    if missing:
        pytest.fail(f"pages listed in _toc.yml were not built: {missing}")
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda p: _render(chromium, p), pages))
    return {r.page.docname: r for r in results}


def _docnames() -> list[str]:
    book = ROOT / "book"
    try:
        return [d for d in _toc_docnames(book) if _source_exists(book, d)]
    except Exception:  # noqa: BLE001 - reported by the tests themselves
        return ["intro"]


DOCNAMES = _docnames()


# --- tests ----------------------------------------------------------------------


def check(condition: object, message: str) -> None:
    """Fail with just the message (no dump of the rendered page)."""
    if not condition:
        pytest.fail(message, pytrace=False)


@pytest.mark.parametrize("docname", DOCNAMES)
def test_page_renders(rendered, docname):
    r = rendered[docname]
    check(
        r.returncode == 0 and "<html" in r.dom_text[:2000].lower(),
        f"{docname}: chromium --dump-dom failed (exit {r.returncode}):\n{r.stderr_tail}",
    )
    check(not r.console_errors, f"{docname}: uncaught script errors: {r.console_errors}")


@pytest.mark.parametrize("docname", DOCNAMES)
def test_nothing_from_the_network(rendered, docname):
    r = rendered[docname]
    check(
        not r.network_requests,
        f"{docname}: the page asked the network for {r.network_requests} "
        "(the book must work offline)",
    )


@pytest.mark.parametrize("docname", DOCNAMES)
def test_math_is_typeset(rendered, docname):
    r = rendered[docname]
    if r.page.chapter or docname == "intro":
        check(r.source.math_elements > 0, f"{docname}: the page has no math at all")
    if r.source.math_elements == 0:
        return
    check(
        r.dom.mjx_containers > 0,
        f"{docname}: {r.source.math_elements} math elements, but MathJax typeset none "
        "(no mjx-container in the DOM: is vendor/mathjax there and mathjax_path right?)",
    )
    check(
        r.dom.mjx_containers >= r.source.math_elements,
        f"{docname}: MathJax typeset {r.dom.mjx_containers} of "
        f"{r.source.math_elements} math elements",
    )
    check(not r.dom.mjx_errors, f"{docname}: MathJax reports TeX errors: {r.dom.mjx_errors}")


def _image_problem(page: Page, src: str) -> str | None:
    if not src:
        return "an <img> without src"
    if src.startswith("data:"):
        head, _, payload = src.partition(",")
        return None if payload.strip() else f"an empty data: image ({head})"
    parts = urlsplit(src)
    if parts.scheme and parts.scheme != "file":
        return f"image from another host: {src}"
    path = (
        Path(unquote(parts.path))
        if parts.scheme == "file"
        else page.html.parent / unquote(parts.path)
    )
    if not path.is_file() or path.stat().st_size == 0:
        return f"image {src} -> {path} does not exist or is empty"
    return None


@pytest.mark.parametrize("docname", DOCNAMES)
def test_figures_are_there(rendered, docname):
    r = rendered[docname]
    problems = [p for src in r.dom.images if (p := _image_problem(r.page, src))]
    check(not problems, f"{docname}: " + "; ".join(problems))
    if r.page.chapter:
        check(r.dom.images or r.dom.output_svgs, f"{docname}: the chapter shows no figure")


def _widget_docnames() -> list[str]:
    """Chapters whose notebook saved widget state (myst-nb then embeds the views)."""
    names = []
    for docname in DOCNAMES:
        path = ROOT / "book" / f"{docname}.ipynb"
        if path.is_file():
            try:
                meta = json.loads(path.read_text(encoding="utf-8")).get("metadata", {})
            except ValueError:
                continue
            if meta.get("widgets"):
                names.append(docname)
    return names


WIDGET_DOCNAMES = _widget_docnames()


@pytest.mark.parametrize("docname", WIDGET_DOCNAMES or ["(none)"])
def test_widgets_are_rendered(rendered, docname):
    if docname == "(none)":
        pytest.skip("no chapter notebook saves widget state")
    r = rendered[docname]
    views = r.source.widget_views
    if views == 0:
        pytest.skip(f"{docname}: the notebook saves widget state but displays no widget")
    check(
        r.dom.widget_elements > 0,
        f"{docname}: {views} widget view(s) saved, but no rendered widget in the DOM "
        "(no .jupyter-widgets element: did require.js and html-manager/embed-amd.js load?)",
    )
    check(
        r.dom.filled_subareas >= views,
        f"{docname}: the widget manager rendered {r.dom.filled_subareas} of {views} views",
    )
    check(
        not r.dom.raw_tex_labels,
        f"{docname}: math in widget labels was not typeset: {r.dom.raw_tex_labels}",
    )


def test_every_page_with_widgets_is_checked(rendered):
    unchecked = [
        d for d, r in rendered.items() if r.source.widget_views and d not in WIDGET_DOCNAMES
    ]
    check(not unchecked, f"pages with widget views not covered by the widget test: {unchecked}")


def test_built_site_names_no_cdn(site):
    spec = importlib.util.spec_from_file_location(
        "check_offline", ROOT / "scripts" / "check_offline.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    problems = module.find_problems(site)
    check(not problems, "\n".join(f"{name}: {p}" for name, ps in problems.items() for p in ps))


def test_mathjax_path_resolves_from_sub_folders(site, pages):
    """The relative mathjax_path must reach vendor/ from pages at any depth."""
    checked = 0
    for page in pages:
        if not page.html.is_file() or "/" not in page.docname:
            continue
        for src in re.findall(r'<script[^>]+src="([^"]*mathjax[^"]*)"', page.html.read_text()):
            target = (page.html.parent / urlsplit(src).path).resolve()
            check(target.is_file(), f"{page.docname}: MathJax script {src} -> {target} missing")
            check(target.is_relative_to(site), f"{page.docname}: {src} points outside the site")
            checked += 1
    if not checked:
        pytest.skip("no page in a sub-folder loads MathJax")
