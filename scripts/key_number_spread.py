"""How far two runs of the same chapters apart are: the key numbers that differ.

    python scripts/key_number_spread.py notebooks/ /tmp/portable/ [--json]

Each argument is a folder of executed notebooks (or one notebook); chapters present in
both are compared, number by number. This is how the chapters' tolerances were chosen:
execute the chapters under another CPU's floating point into a folder
(`env OPENBLAS_CORETYPE=Sandybridge GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA
RACING_LIB_CACHE=$(mktemp -d) python scripts/execute_notebooks.py --out /tmp/portable
notebooks/05_cost_terms.ipynb`) and compare it with the committed one.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "notebooks"))

from key_numbers import KeyNumbersError, read_notebook  # noqa: E402


def _notebooks(path: Path) -> dict[str, Path]:
    files = [path] if path.is_file() else sorted(path.glob("[0-9][0-9]_*.ipynb"))
    return {p.stem: p for p in files}


def differences(a: Path, b: Path) -> dict[str, dict[str, list]]:
    """{chapter: {key: [value in a, value in b]}} for every key number that differs."""
    left, right = _notebooks(a), _notebooks(b)
    out: dict[str, dict[str, list]] = {}
    for chapter in sorted(set(left) & set(right)):
        try:
            x, y = read_notebook(left[chapter])["numbers"], read_notebook(right[chapter])["numbers"]
        except KeyNumbersError as err:
            out[chapter] = {"error": [str(err), None]}
            continue
        out[chapter] = {k: [x.get(k), y.get(k)] for k in sorted(set(x) | set(y))
                        if x.get(k) != y.get(k)}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    for path in (args.a, args.b):
        if not path.exists():
            print(f"key_number_spread: no such file or folder {path}", file=sys.stderr)
            return 2
    diff = differences(args.a, args.b)
    if args.json:
        print(json.dumps(diff, sort_keys=True))
        return 0
    for chapter, keys in diff.items():
        print(f"{chapter}: {len(keys)} key number(s) differ")
        for key, (x, y) in keys.items():
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (x, y))
            moved = f"  ({y - x:+.6g})" if numeric else ""
            print(f"  {key}: {x!r} -> {y!r}{moved}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
