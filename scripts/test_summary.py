#!/usr/bin/env python3
"""Add up the JUnit reports that `make test` wrote and print one closing line.

Usage: python scripts/test_summary.py REPORTS_DIR
Prints, per report, its counts, then `summary: N passed, N failed, N skipped`.
Exits 1 if any test failed or errored, or if no test ran at all.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def counts(report: Path) -> dict[str, int]:
    root = ET.parse(report).getroot()
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    total = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for suite in suites:
        for key in total:
            total[key] += int(suite.get(key, 0))
    return total


def main(argv: list[str]) -> int:
    reports = sorted(Path(argv[1] if len(argv) > 1 else "build/test-reports").glob("*.xml"))
    passed = failed = skipped = 0
    for report in reports:
        c = counts(report)
        p = c["tests"] - c["failures"] - c["errors"] - c["skipped"]
        print(
            f"  {report.stem}: {p} passed, {c['failures'] + c['errors']} failed, "
            f"{c['skipped']} skipped"
        )
        passed += p
        failed += c["failures"] + c["errors"]
        skipped += c["skipped"]
    print(f"summary: {passed} passed, {failed} failed, {skipped} skipped")
    if failed or passed == 0:
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
