"""Key numbers: each chapter prints its results as one marked JSON line, and the
reproducibility chapter (10) reads them back from the chapters' *stored* outputs.

In a chapter notebook, the last code cell::

    # NBVAL_CHECK_OUTPUT
    from key_numbers import report
    report("05_cost_terms", {"road_paper_lap_s": round(p["lap"], 2), ...})

prints ``KEY_NUMBERS {"chapter": "05_cost_terms", "numbers": {...}}``. The cell is
checked by nbval like the chapter's other checked cells, so `make test` fails when a
fresh run of the chapter gives other numbers than the ones stored in the notebook.

Numbers that are *measured*, not computed (wall-clock times: solve times, real-time
factors), differ from run to run and must not be in a checked cell. They go into a cell
*without* the marker, with ``measured=True``::

    report("09_real_time", {"rti_solve_ms_median": ...}, measured=True)

which prints ``KEY_NUMBERS_MEASURED {...}``. Chapter 10 reads those too (from the stored
output of the run that was committed) and marks them "measured on the machine that
executed the chapter, not checked": they are as reproducible as the machine they ran on.

`collect` enforces both rules: a ``KEY_NUMBERS`` line must come from a cell that starts
with ``# NBVAL_CHECK_OUTPUT``, a ``KEY_NUMBERS_MEASURED`` line from one that does not.

Rounding. nbval compares text, so a number must be printed with no more digits than
reproduce. Either round each float yourself (``round(x, 2)``: the precision is then
visible where the number is chosen) or pass ``sig=3`` to round every float to that many
significant digits. A float with more than ``MAX_DIGITS`` significant digits is refused,
so that a forgotten rounding is an error and not a flaky check.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import nbformat

MARKER = "KEY_NUMBERS"
MEASURED_MARKER = "KEY_NUMBERS_MEASURED"
CHECK_TAG = "# NBVAL_CHECK_OUTPUT"
MAX_DIGITS = 6  # significant digits a reported float may have

__all__ = ["KeyNumbers", "KeyNumbersError", "collect", "format_line", "parse_line", "read_notebook",
           "report"]


class KeyNumbersError(ValueError):
    """A chapter's key numbers are missing or malformed; the message names the notebook."""


def _significant(value: float, digits: int) -> float:
    """``value`` rounded to ``digits`` significant digits."""
    return float(f"{value:.{digits}g}")


def _digits(value: float) -> int:
    """Significant digits of the shortest repr of ``value`` (4190.0 -> 3, 71.71 -> 4)."""
    mantissa = repr(abs(value)).lower().split("e")[0].replace(".", "")
    return len(mantissa.strip("0")) or 1


def _clean(key: str, value: object, sig: int | None) -> object:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if hasattr(value, "item") and getattr(value, "shape", None) == ():
        value = value.item()  # numpy scalar -> Python scalar
        if isinstance(value, bool):
            return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"key number {key!r} is {value}: report a finite number or None")
        if sig is not None:
            value = _significant(value, sig)
        if _digits(value) > MAX_DIGITS:
            raise ValueError(
                f"key number {key!r} = {value!r} has more than {MAX_DIGITS} significant "
                "digits: round it (round(x, n)) or pass sig=..., so that nbval compares "
                "digits that reproduce"
            )
        return value + 0.0  # -0.0 -> 0.0
    raise TypeError(
        f"key number {key!r} is a {type(value).__name__}: use a bool, int, float, str or None"
    )


def format_line(chapter: str, numbers: Mapping[str, object], *, sig: int | None = None,
                measured: bool = False) -> str:
    """The marked line that :func:`report` prints (keys sorted, floats rounded)."""
    if not chapter or not isinstance(chapter, str):
        raise ValueError("chapter must be the notebook's file name without .ipynb")
    if not numbers:
        raise ValueError(f"{chapter}: no key numbers given")
    clean = {}
    for key, value in numbers.items():
        if not isinstance(key, str) or not key:
            raise TypeError(f"{chapter}: key numbers need non-empty string keys, got {key!r}")
        clean[key] = _clean(key, value, sig)
    payload = json.dumps({"chapter": chapter, "numbers": clean}, sort_keys=True,
                         ensure_ascii=False, allow_nan=False)
    return f"{MEASURED_MARKER if measured else MARKER} {payload}"


def report(chapter: str, numbers: Mapping[str, object], *, sig: int | None = None,
           measured: bool = False) -> None:
    """Print the chapter's key numbers as one marked JSON line (see the module docstring).

    Args:
        chapter: the notebook's file name without ``.ipynb``, e.g. ``"05_cost_terms"``.
        numbers: a flat mapping of names to bools, ints, floats, strings or None. Put the
            unit in the name (``lap_s``, ``distance_m``), as in the CLI's JSON fields.
        sig: round every float to this many significant digits (default: as given; a
            float must then have at most ``MAX_DIGITS`` significant digits).
        measured: wall-clock measurements, printed with ``KEY_NUMBERS_MEASURED`` in a cell
            that nbval does not check.
    """
    print(format_line(chapter, numbers, sig=sig, measured=measured))


def parse_line(line: str) -> tuple[str, bool, str, dict]:
    """(marker, measured, chapter, numbers) of one marked line; KeyNumbersError if bad."""
    marker, _, payload = line.strip().partition(" ")
    if marker not in (MARKER, MEASURED_MARKER):
        raise KeyNumbersError(f"not a key-numbers line: {line[:60]!r}")
    try:
        data = json.loads(payload)
        chapter, numbers = data["chapter"], data["numbers"]
    except (ValueError, KeyError, TypeError) as err:
        raise KeyNumbersError(f"malformed key-numbers line ({err}): {line[:80]!r}") from err
    if not isinstance(numbers, dict):
        raise KeyNumbersError(f"key numbers are not a mapping: {line[:80]!r}")
    return marker, marker == MEASURED_MARKER, chapter, numbers


def _stream_text(outputs: Iterable[Mapping]) -> str:
    return "".join(
        "".join(o.get("text", "")) if isinstance(o.get("text"), list) else o.get("text", "")
        for o in outputs
        if o.get("output_type") == "stream" and o.get("name") == "stdout"
    )


def _shown(path: Path) -> str:
    """How a notebook is named in messages: ``notebooks/NAME.ipynb`` (as seen from the
    repository's root, where `make` and scripts/execute_notebooks.py run) for a notebook
    in a folder called notebooks, else the path as given."""
    if path.resolve().parent.name == "notebooks":
        return f"notebooks/{path.name}"
    return path.as_posix()


def read_notebook(path: str | Path) -> dict:
    """The key numbers stored in one notebook's outputs.

    Returns ``{"chapter", "path", "numbers", "measured"}``; ``measured`` is ``{}`` when
    the chapter reports no measured numbers. Raises :class:`KeyNumbersError` naming the
    notebook when it has no stored checked key numbers (not executed since its report
    cell was added), reports twice, reports under another chapter name, or breaks the
    checked / measured rule.
    """
    path = Path(path)
    name = _shown(path)
    if not path.is_file():
        raise KeyNumbersError(f"{name}: no such notebook")
    chapter = path.stem
    nb = nbformat.read(path, as_version=4)
    found: dict[bool, dict] = {}
    reporting_cells = 0
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        checked = cell.source.lstrip().startswith(CHECK_TAG)
        calls_report = "report(" in cell.source
        reporting_cells += calls_report
        errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
        lines = [ln for ln in _stream_text(cell.get("outputs", [])).splitlines()
                 if ln.startswith((MARKER + " ", MEASURED_MARKER + " "))]
        if calls_report and errors:
            raise KeyNumbersError(
                f"{name}: cell {index} stored an error ({errors[0].get('ename')}) instead of "
                "its key numbers: fix it and execute the notebook again"
            )
        for line in lines:
            _, measured, named, numbers = parse_line(line)
            where = f"{name}: cell {index}"
            if named != chapter:
                raise KeyNumbersError(f"{where} reports chapter {named!r}, expected {chapter!r}")
            if measured and checked:
                raise KeyNumbersError(
                    f"{where}: measured numbers in a {CHECK_TAG} cell (nbval would compare "
                    "timings); move them to a cell without the marker"
                )
            if not measured and not checked:
                raise KeyNumbersError(
                    f"{where}: key numbers in a cell without {CHECK_TAG} (nbval would not "
                    "check that they reproduce)"
                )
            if measured in found:
                raise KeyNumbersError(f"{where}: a second {'measured ' * measured}report")
            found[measured] = numbers
    if False not in found:
        hint = ("its report cell has no stored output: execute the notebook "
                f"(python scripts/execute_notebooks.py {name}) and commit it"
                if reporting_cells else "it has no cell that calls report(...)")
        raise KeyNumbersError(f"{name}: no stored key numbers ({MARKER} line); {hint}")
    return {"chapter": chapter, "path": path, "numbers": found[False],
            "measured": found.get(True, {})}


class KeyNumbers:
    """The collected key numbers: ``kn.get("05", "road_paper_lap_s")``.

    Chapters are named by their notebook's stem (``"05_cost_terms"``) or by its
    number prefix (``"05"``). ``missing`` maps the chapters that have no stored key
    numbers to the reason (only with ``collect(..., allow_missing=True)``).
    """

    def __init__(self, chapters: dict[str, dict], missing: dict[str, str]):
        self.chapters = chapters
        self.missing = missing

    def chapter(self, chapter: str) -> str:
        """The full chapter name of a stem or of its number prefix."""
        names = [n for n in (*self.chapters, *self.missing)
                 if n == chapter or n.split("_", 1)[0] == chapter]
        if len(names) != 1:
            raise KeyError(f"no single chapter {chapter!r} among {sorted(self.chapters)}")
        return names[0]

    def has(self, chapter: str) -> bool:
        """Whether the chapter's key numbers were found."""
        return self.chapter(chapter) in self.chapters

    def get(self, chapter: str, key: str, *, measured: bool = False) -> object:
        """One number; KeyNumbersError if the chapter is missing, KeyError naming the
        chapter's keys if it has no such number."""
        name = self.chapter(chapter)
        if name in self.missing:
            raise KeyNumbersError(self.missing[name])
        numbers = self.chapters[name]["measured" if measured else "numbers"]
        if key not in numbers:
            kind = "measured " if measured else ""
            raise KeyError(f"{name} reports no {kind}key number {key!r}; it has {sorted(numbers)}")
        return numbers[key]


def collect(paths: Iterable[str | Path], *, allow_missing: bool = False) -> KeyNumbers:
    """The key numbers stored in every notebook of ``paths`` (see :func:`read_notebook`).

    A notebook without stored key numbers raises :class:`KeyNumbersError`, whose message
    names every such notebook and how to fix it. With ``allow_missing`` those chapters
    are listed in ``KeyNumbers.missing`` instead, for a provisional table.
    """
    chapters: dict[str, dict] = {}
    missing: dict[str, str] = {}
    for path in paths:
        try:
            entry = read_notebook(path)
        except KeyNumbersError as err:
            missing[Path(path).stem] = str(err)
            continue
        chapters[entry["chapter"]] = entry
    if missing and not allow_missing:
        raise KeyNumbersError("\n".join(missing.values()))
    return KeyNumbers(chapters, missing)
