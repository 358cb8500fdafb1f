#!/usr/bin/env python3
"""Copy the book's offline JavaScript from book/node_modules to book/_offline/vendor.

`npm ci` (run by `make book-assets`) installs the versions pinned in
book/package.json and book/package-lock.json. This script copies the files
the built book loads (with MathJax's licence file; the manifest records
each package's licence):

    _offline/vendor/mathjax/          MathJax 3 (es5 build; tex-mml-chtml.js)
    _offline/vendor/require.js        RequireJS (needed by the widget manager)
    _offline/vendor/html-manager/     @jupyter-widgets/html-manager: embed-amd.js + fonts
    _offline/vendor/widgets-mathjax3.js  ours (scripts/book_js/): widget labels -> MathJax 3

book/_config.yml lists book/_offline in `html_extra_path`, so Sphinx copies
vendor/ to the root of the built site without adding <script> tags for it,
and points `mathjax_path` and `nb_ipywidgets_js` at these files. A manifest
(vendor/MANIFEST.json) records the versions; `make` uses it as its stamp.

Usage: python3 scripts/book_assets.py [BOOK_DIR]   (stdlib only)
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

# MathJax files that would fetch code from a CDN (latest.js) or that only
# serve Node.js (node-main.js): never copied.
MATHJAX_SKIP = {"latest.js", "node-main.js"}
# Files of the html-manager dist that the page does not load: the standalone
# build (embed.js), the AMD library build (libembed-amd.js) and source maps.
HTML_MANAGER_SKIP = {"embed.js", "libembed-amd.js"}
HTML_MANAGER_SKIP_SUFFIXES = (".map", ".LICENSE.txt")
LICENCE_NAMES = ("LICENSE", "LICENSE.txt", "LICENSE.md", "license")


def fail(msg: str) -> None:
    print(f"book_assets: {msg}", file=sys.stderr)
    raise SystemExit(1)


def package(node_modules: Path, name: str, wanted: str) -> tuple[Path, str, str]:
    root = node_modules / name
    meta = root / "package.json"
    if not meta.is_file():
        fail(f"{meta} is missing: run `npm ci` in the book folder (make book-assets)")
    info = json.loads(meta.read_text(encoding="utf-8"))
    version = info["version"]
    if version != wanted:
        fail(
            f"{name} {version} is installed but book/package.json pins {wanted}: "
            "run `npm ci` in the book folder again"
        )
    return root, version, str(info.get("license", "see package"))


def copy_licence(src_root: Path, dest_dir: Path) -> None:
    for name in LICENCE_NAMES:
        if (src_root / name).is_file():
            dest_dir.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src_root / name, dest_dir / f"LICENSE-{src_root.name}")
            return


def main(argv: list[str]) -> int:
    book = Path(argv[1] if len(argv) > 1 else "book").resolve()
    pins = json.loads((book / "package.json").read_text(encoding="utf-8"))["dependencies"]
    node_modules = book / "node_modules"
    vendor = book / "_offline" / "vendor"
    if vendor.exists():
        shutil.rmtree(vendor)
    vendor.mkdir(parents=True)
    manifest: dict[str, dict[str, str]] = {}

    # MathJax 3
    root, version, licence = package(node_modules, "mathjax", pins["mathjax"])
    if not version.startswith("3."):
        fail(f"MathJax {version}: the book needs MathJax 3")
    shutil.copytree(
        root / "es5",
        vendor / "mathjax",
        ignore=lambda _d, names: [n for n in names if n in MATHJAX_SKIP],
    )
    copy_licence(root, vendor / "mathjax")
    manifest["mathjax"] = {
        "version": version,
        "license": licence,
        "entry": "mathjax/tex-mml-chtml.js",
    }

    # RequireJS
    root, version, licence = package(node_modules, "requirejs", pins["requirejs"])
    shutil.copy2(root / "require.js", vendor / "require.js")
    copy_licence(root, vendor)
    manifest["requirejs"] = {"version": version, "license": licence, "entry": "require.js"}

    # Jupyter widgets HTML manager (AMD build: defines @jupyter-widgets/base,
    # controls and output for RequireJS, so standard widgets need no CDN).
    name = "@jupyter-widgets/html-manager"
    root, version, licence = package(node_modules, name, pins[name])
    dest = vendor / "html-manager"
    dest.mkdir()
    for f in sorted((root / "dist").iterdir()):
        if (
            f.is_file()
            and f.name not in HTML_MANAGER_SKIP
            and not f.name.endswith(HTML_MANAGER_SKIP_SUFFIXES)
        ):
            shutil.copy2(f, dest / f.name)
    copy_licence(root, dest)
    manifest[name] = {"version": version, "license": licence, "entry": "html-manager/embed-amd.js"}

    # Our own shim: lets the widget manager (MathJax 2 API) typeset with MathJax 3.
    shim = Path(__file__).resolve().parent / "book_js" / "widgets-mathjax3.js"
    shutil.copy2(shim, vendor / shim.name)
    manifest["racing_lib"] = {"version": "-", "license": "MIT", "entry": shim.name}

    for info in manifest.values():
        entry = vendor / info["entry"]
        if not entry.is_file() or entry.stat().st_size == 0:
            fail(f"{entry} was not copied")
    (vendor / "MANIFEST.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    size = sum(f.stat().st_size for f in vendor.rglob("*") if f.is_file())
    print(
        "book_assets: copied "
        + ", ".join(f"{k} {v['version']}" for k, v in manifest.items())
        + f" to {vendor} ({size / 1e6:.1f} MB)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
