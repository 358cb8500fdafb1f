#!/usr/bin/env python3
"""Check that every file named in book/_toc.yml exists.

    python scripts/book_toc.py BOOK_DIR                 exit 1 naming each missing file
    python scripts/book_toc.py BOOK_DIR --partial OUT   write OUT: the toc without them

The second form lets `make book ALLOW_MISSING_CHAPTERS=1` build a book while
chapters are still being written; `make test` always uses the first.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

SUFFIXES = (".md", ".ipynb", ".rst")


def source_of(book: Path, docname: str) -> Path | None:
    """The source file of a toc entry (given without or with its suffix)."""
    candidate = book / docname
    if candidate.suffix in SUFFIXES and candidate.is_file():
        return candidate
    for suffix in SUFFIXES:
        path = book / f"{docname}{suffix}"
        if path.is_file():
            return path
    return None


def entries(node) -> list[str]:
    """Every `file:` (and `root:`) in a toc, depth first."""
    found: list[str] = []
    if isinstance(node, dict):
        for key in ("root", "file"):
            if isinstance(node.get(key), str):
                found.append(node[key])
        for value in node.values():
            if isinstance(value, (dict, list)):
                found.extend(entries(value))
    elif isinstance(node, list):
        for item in node:
            found.extend(entries(item))
    return found


def without(node, missing: set[str]):
    """A copy of the toc without the entries whose file is missing."""
    if isinstance(node, list):
        kept = [without(item, missing) for item in node]
        return [item for item in kept if item is not None]
    if isinstance(node, dict):
        if node.get("file") in missing:
            return None
        out = {key: without(value, missing) for key, value in node.items()}
        for key in ("chapters", "sections", "parts"):
            if key in out and not out[key]:
                del out[key]
        if "caption" in out and set(out) == {"caption"}:
            return None  # a part left with no chapters
        return out
    return node


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("book", type=Path)
    parser.add_argument("--partial", type=Path, metavar="OUT")
    args = parser.parse_args(argv)
    toc = yaml.safe_load((args.book / "_toc.yml").read_text(encoding="utf-8"))
    missing = [name for name in entries(toc) if source_of(args.book, name) is None]
    if not missing:
        if args.partial:
            args.partial.unlink(missing_ok=True)
            args.partial.parent.mkdir(parents=True, exist_ok=True)
            args.partial.write_text(yaml.safe_dump(toc, sort_keys=False), encoding="utf-8")
        return 0
    for name in missing:
        print(
            f"book_toc: {args.book}/_toc.yml names {name!r}, which has no file "
            f"({' / '.join(name + s for s in SUFFIXES)})",
            file=sys.stderr,
        )
    if args.partial is None:
        print(
            "book_toc: write the missing chapters, or build with "
            "`make book ALLOW_MISSING_CHAPTERS=1` to leave them out",
            file=sys.stderr,
        )
        return 1
    if toc.get("root") in missing:
        print("book_toc: the root page is missing; cannot build", file=sys.stderr)
        return 1
    args.partial.parent.mkdir(parents=True, exist_ok=True)
    args.partial.write_text(
        yaml.safe_dump(without(toc, set(missing)), sort_keys=False), encoding="utf-8"
    )
    print(f"book_toc: building without {len(missing)} missing chapter(s): {args.partial}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
