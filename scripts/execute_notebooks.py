"""Re-execute notebooks in place, keeping their widget state, so the committed outputs
are what nbval compares a fresh run against and what the book renders.

    python scripts/execute_notebooks.py notebooks/04_raceline.ipynb [more.ipynb ...]

Run it after changing a notebook or the library code it shows; then commit the result.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient


def execute(path: Path, timeout: int) -> float:
    nb = nbformat.read(path, as_version=4)
    t0 = time.perf_counter()
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            store_widget_state=True,
                            resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    nbformat.write(nb, path)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="+", type=Path)
    parser.add_argument("--timeout", type=int, default=3600, help="per cell [s]")
    args = parser.parse_args(argv)
    for path in args.notebooks:
        if not path.is_file():
            print(f"execute_notebooks: no notebook {path}", file=sys.stderr)
            return 2
        seconds = execute(path, args.timeout)
        print(f"{path}: executed in {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
