"""Re-execute notebooks in place, keeping their widget state, so the committed outputs
are what nbval compares a fresh run against and what the book renders.

    python scripts/execute_notebooks.py notebooks/04_raceline.ipynb [more.ipynb ...]

Run it after changing a notebook or the library code it shows; then commit the result.
It sets $KEY_NUMBERS_RECORD, so a chapter's key numbers become the new reference instead
of being compared with the stored ones. With --out DIR the executed copies go to DIR (the
kernel still runs in the notebook's own folder) and the committed notebooks stay as
they are: compare the two with scripts/key_number_spread.py.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient


def execute(path: Path, timeout: int, out: Path | None = None) -> float:
    nb = nbformat.read(path, as_version=4)
    t0 = time.perf_counter()
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            store_widget_state=True,
                            resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    nbformat.write(nb, out / path.name if out else path)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="+", type=Path)
    parser.add_argument("--timeout", type=int, default=3600, help="per cell [s]")
    parser.add_argument("--out", type=Path, help="write the executed copies to this folder")
    args = parser.parse_args(argv)
    if args.out and not args.out.is_dir():
        print(f"execute_notebooks: --out {args.out} is not a folder", file=sys.stderr)
        return 2
    os.environ["KEY_NUMBERS_RECORD"] = "1"  # the kernels inherit it
    for path in args.notebooks:
        if not path.is_file():
            print(f"execute_notebooks: no notebook {path}", file=sys.stderr)
            return 2
        seconds = execute(path, args.timeout, args.out)
        print(f"{path}: executed in {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
