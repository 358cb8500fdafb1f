"""Key numbers: each chapter prints its results as one marked JSON line, and the
reproducibility chapter (10) reads them back from the chapters' *stored* outputs.

In a chapter notebook, the last code cell (tagged ``nbval-check-output`` in its
metadata, so that nbval compares its output as text)::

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
with the ``nbval-check-output`` tag (or reports with tolerances), a
``KEY_NUMBERS_MEASURED`` line from one that does not.

Tolerances. Numbers from a solver or a closed loop move with the last bit of the floating
point (another CPU's BLAS kernel, maths without FMA, a raceline solved afresh), so they
are not compared as text. Their report cell has no ``nbval-check-output`` tag and
passes ``tolerances`` instead::

    report("05_cost_terms", numbers, tolerances={
        "*_lap_s": Tolerance(abs=0.05, why="closed-loop lap, measured spread 0.02 s"),
        "*_failures": unchecked("a solve near IPOPT's limit fails or not"),
    })

``report`` then compares every number with the one stored in the notebook's own file
(``notebooks/NAME.ipynb``, the committed output) and raises :class:`KeyNumbersMovedError`
naming each number that moved by more than its tolerance, and by how much. A key is
matched by its exact name first, then by the first ``fnmatch`` pattern that fits, in
the order given; a key that no entry names must be equal. With ``$KEY_NUMBERS_RECORD``
set (``scripts/execute_notebooks.py`` sets it) nothing is compared: the run is the new
reference.

Rounding. nbval compares text, so a number must be printed with no more digits than
reproduce. Either round each float yourself (``round(x, 2)``: the precision is then
visible where the number is chosen) or pass ``sig=3`` to round every float to that many
significant digits. A float with more than ``MAX_DIGITS`` significant digits is refused,
so that a forgotten rounding is an error and not a flaky check.
"""

from __future__ import annotations

import fnmatch
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import nbformat

MARKER = "KEY_NUMBERS"
MEASURED_MARKER = "KEY_NUMBERS_MEASURED"
CHECK_TAG = "nbval-check-output"  # the cell tag with which nbval compares a cell's output
CHECK_COMMENT = "# NBVAL_CHECK_OUTPUT"  # nbval's comment marker, the same in the source
MAX_DIGITS = 6  # significant digits a reported float may have
TOLERANCE_ARG = "tolerances="  # a report cell checked with tolerances says so in its source
RECORD_ENV = "KEY_NUMBERS_RECORD"  # set: report records, it does not compare
HERE = Path(__file__).resolve().parent

__all__ = ["KeyNumbers", "KeyNumbersError", "KeyNumbersMovedError", "Tolerance", "collect",
           "compare", "format_line", "is_checked", "parse_line", "read_notebook", "report",
           "unchecked"]


class KeyNumbersError(ValueError):
    """A chapter's key numbers are missing or malformed; the message names the notebook."""


class KeyNumbersMovedError(AssertionError):
    """A fresh run's key numbers differ from the stored ones by more than their
    tolerances; the message lists each number, its two values and the tolerance."""


@dataclass(frozen=True)
class Tolerance:
    """How far a fresh number may be from the stored one: ``abs + rel * |stored|``.

    Attributes:
        abs: absolute tolerance, in the number's unit (default 0).
        rel: relative tolerance [-] (default 0).
        why: where the tolerance comes from (the measured spread), shown in a failure.
    """

    abs: float = 0.0
    rel: float = 0.0
    why: str = ""

    def __post_init__(self) -> None:
        if not (self.abs >= 0 and self.rel >= 0):
            raise ValueError(f"tolerances must be >= 0, got abs={self.abs}, rel={self.rel}")

    @property
    def checked(self) -> bool:
        """False for :func:`unchecked` (an infinite tolerance)."""
        return math.isfinite(self.abs) and math.isfinite(self.rel)

    def allows(self, stored: object, fresh: object) -> bool:
        """Whether ``fresh`` is within the tolerance of ``stored``. Anything that is not
        a number (bool, str, None) must be equal, unless the number is unchecked."""
        if not self.checked:
            return True
        numeric = (int, float)
        if (isinstance(stored, bool) or isinstance(fresh, bool)
                or not isinstance(stored, numeric) or not isinstance(fresh, numeric)):
            return stored == fresh
        # 1e-9 of slack: a tolerance equal to the rounding step is met by a one-step move.
        return abs(fresh - stored) <= self.abs + self.rel * abs(stored) + 1e-9


def unchecked(why: str) -> Tolerance:
    """A number that is reported but not compared, with the reason (a count that can
    flip, the side of a near-tie)."""
    if not why:
        raise ValueError("say why a number is left unchecked")
    return Tolerance(abs=math.inf, why=why)


EXACT = Tolerance()


def _tolerance_for(key: str, tolerances: Mapping[str, Tolerance]) -> Tolerance:
    if key in tolerances:
        return tolerances[key]
    for pattern, tolerance in tolerances.items():
        if fnmatch.fnmatchcase(key, pattern):
            return tolerance
    return EXACT


def _describe(key: str, stored: object, fresh: object, tolerance: Tolerance) -> str:
    text = f"{key}: stored {stored!r}, now {fresh!r}"
    numeric = (isinstance(stored, (int, float)) and isinstance(fresh, (int, float))
               and not isinstance(stored, bool) and not isinstance(fresh, bool))
    if numeric:
        text += f" (moved {fresh - stored:+.6g}"
        limit = tolerance.abs + tolerance.rel * abs(stored)
        text += f", allowed {limit:.6g}" if limit else ", must be equal"
        text += f": {tolerance.why})" if tolerance.why else ")"
    return text


def compare(stored: Mapping[str, object], fresh: Mapping[str, object],
            tolerances: Mapping[str, Tolerance] | None = None) -> list[str]:
    """One line per key number of ``fresh`` that moved beyond its tolerance from
    ``stored``, or that only one of them has; an empty list when all hold."""
    tolerances = tolerances or {}
    problems = [f"{key}: new, not in the stored output" for key in sorted(set(fresh) - set(stored))]
    problems += [f"{key}: stored, missing now" for key in sorted(set(stored) - set(fresh))]
    for key in sorted(set(stored) & set(fresh)):
        tolerance = _tolerance_for(key, tolerances)
        if not tolerance.allows(stored[key], fresh[key]):
            problems.append(_describe(key, stored[key], fresh[key], tolerance))
    return problems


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
           measured: bool = False, tolerances: Mapping[str, Tolerance] | None = None) -> None:
    """Print the chapter's key numbers as one marked JSON line (see the module docstring).

    Args:
        chapter: the notebook's file name without ``.ipynb``, e.g. ``"05_cost_terms"``.
        numbers: a flat mapping of names to bools, ints, floats, strings or None. Put the
            unit in the name (``lap_s``, ``distance_m``), as in the CLI's JSON fields.
        sig: round every float to this many significant digits (default: as given; a
            float must then have at most ``MAX_DIGITS`` significant digits).
        measured: wall-clock measurements, printed with ``KEY_NUMBERS_MEASURED`` in a cell
            that nbval does not check.
        tolerances: compare with the stored numbers of ``notebooks/<chapter>.ipynb``
            within these tolerances (key or pattern -> :class:`Tolerance`) and raise
            :class:`KeyNumbersMovedError` if any moved further; default None, for a cell that
            nbval checks as text.

    Example:
        >>> report("00_demo", {"lap_s": 71.7})
        KEY_NUMBERS {"chapter": "00_demo", "numbers": {"lap_s": 71.7}}
    """
    line = format_line(chapter, numbers, sig=sig, measured=measured)
    print(line)
    if tolerances is None or measured or os.environ.get(RECORD_ENV):
        return
    stored = read_notebook(HERE / f"{chapter}.ipynb")["numbers"]
    problems = compare(stored, parse_line(line)[3], tolerances)
    if problems:
        raise KeyNumbersMovedError(f"{chapter}: {len(problems)} key number(s) moved beyond their "
                              "tolerance:\n  " + "\n  ".join(problems))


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


def is_checked(cell: Mapping) -> bool:
    """Whether nbval compares this cell's output as text: the ``nbval-check-output`` tag
    in its metadata, or nbval's comment marker on its first line."""
    tags = cell.get("metadata", {}).get("tags", [])
    return CHECK_TAG in tags or cell.get("source", "").lstrip().startswith(CHECK_COMMENT)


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
        checked = is_checked(cell) or TOLERANCE_ARG in cell.source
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
                    f"{where}: key numbers in a cell without {CHECK_TAG} or tolerances= "
                    "(nothing would check that they reproduce)"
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
