"""notebooks/key_numbers.py and the key-numbers cells of the chapters.

Each chapter ends with a checked cell that prints its key numbers as one marked line;
chapter 10 reads them back from the stored outputs. These tests run no notebook: they
check the helper on small notebooks made here, and the structure and the stored outputs
of the book's notebooks as they are committed (nbval, in `make test`, checks that the
stored outputs reproduce).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
sys.path.insert(0, str(NOTEBOOKS))

import key_numbers as kn  # noqa: E402

CHAPTERS = sorted(NOTEBOOKS.glob("0[1-9]_*.ipynb"))
REPRO = NOTEBOOKS / "10_reproducibility.ipynb"


# --- report -------------------------------------------------------------------------


def test_report_prints_one_marked_json_line(capsys):
    kn.report("05_cost_terms", {"lap_s": 71.71, "passed": True, "laps": 5, "track": "ims",
                                "missing": None})
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and out.startswith("KEY_NUMBERS {")
    marker, measured, chapter, numbers = kn.parse_line(out)
    assert (marker, measured, chapter) == ("KEY_NUMBERS", False, "05_cost_terms")
    assert numbers == {"lap_s": 71.71, "passed": True, "laps": 5, "track": "ims",
                       "missing": None}


def test_measured_numbers_have_their_own_marker():
    line = kn.format_line("09_real_time", {"solve_ms": 2.4}, measured=True)
    assert line.startswith("KEY_NUMBERS_MEASURED {")
    assert kn.parse_line(line)[1] is True


def test_the_line_is_the_same_whatever_the_order_of_the_keys():
    a = kn.format_line("x", {"b": 1, "a": 2.5})
    b = kn.format_line("x", {"a": 2.5, "b": 1})
    assert a == b


def test_sig_rounds_every_float():
    _, _, _, numbers = kn.parse_line(kn.format_line("x", {"a": 71.712345, "b": 0.000123456},
                                                    sig=3))
    assert numbers == {"a": 71.7, "b": 0.000123}


def test_an_unrounded_float_is_refused():
    with pytest.raises(ValueError, match="round it"):
        kn.format_line("x", {"lap_s": 0.1 + 0.2})


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_non_finite_number_is_refused(value):
    with pytest.raises(ValueError, match="finite"):
        kn.format_line("x", {"v": value})


@pytest.mark.parametrize("value", [[1, 2], {"a": 1}, (1,), object(), np.array([1.0, 2.0])])
def test_only_scalars_are_key_numbers(value):
    with pytest.raises(TypeError, match="bool, int, float, str or None"):
        kn.format_line("x", {"v": value})


def test_numpy_scalars_become_json_numbers():
    line = kn.format_line("x", {"f": np.float64(1.5), "i": np.int64(3), "b": np.bool_(True)})
    assert kn.parse_line(line)[3] == {"f": 1.5, "i": 3, "b": True}
    assert json.loads(line.split(" ", 1)[1])["numbers"]["b"] is True


def test_minus_zero_prints_as_zero():
    assert '"g": 0.0' in kn.format_line("x", {"g": round(-0.04, 1)})


@pytest.mark.parametrize("chapter, numbers", [("", {"a": 1}), ("x", {}), ("x", {1: 2})])
def test_bad_calls_are_refused(chapter, numbers):
    with pytest.raises((ValueError, TypeError)):
        kn.format_line(chapter, numbers)


# --- reading notebooks ---------------------------------------------------------------------


def _notebook(path: Path, cells: list) -> Path:
    nbformat.write(new_notebook(cells=cells), path)
    return path


def _report_cell(chapter: str, numbers: dict, *, checked=True, measured=False,
                 stored=True, split=False) -> nbformat.NotebookNode:
    cell = new_code_cell(f"report({chapter!r}, ...)")
    if checked:
        cell.metadata["tags"] = ["nbval-check-output"]
    if stored:
        line = kn.format_line(chapter, numbers, measured=measured) + "\n"
        parts = [line[:10], line[10:]] if split else [line]
        cell.outputs = [new_output("stream", name="stdout", text=p) for p in parts]
    return cell


def test_read_notebook_finds_checked_and_measured_numbers(tmp_path):
    path = _notebook(tmp_path / "09_x.ipynb", [
        new_markdown_cell("# 9. X"),
        _report_cell("09_x", {"t_ms": 2.4}, checked=False, measured=True),
        _report_cell("09_x", {"steps": 400}, split=True),
    ])
    entry = kn.read_notebook(path)
    assert entry["chapter"] == "09_x"
    assert entry["numbers"] == {"steps": 400}
    assert entry["measured"] == {"t_ms": 2.4}


def test_a_report_cell_without_stored_output_names_the_notebook(tmp_path):
    path = _notebook(tmp_path / "05_x.ipynb", [_report_cell("05_x", {"a": 1}, stored=False)])
    with pytest.raises(kn.KeyNumbersError, match=r"05_x\.ipynb: no stored key numbers.*execute"):
        kn.read_notebook(path)


def test_a_notebook_without_a_report_cell_says_so(tmp_path):
    path = _notebook(tmp_path / "05_x.ipynb", [new_code_cell("print(1)")])
    with pytest.raises(kn.KeyNumbersError, match="no cell that calls report"):
        kn.read_notebook(path)


def test_checked_numbers_must_be_in_a_checked_cell(tmp_path):
    path = _notebook(tmp_path / "05_x.ipynb", [_report_cell("05_x", {"a": 1}, checked=False)])
    with pytest.raises(kn.KeyNumbersError, match="without nbval-check-output"):
        kn.read_notebook(path)


def test_measured_numbers_must_not_be_in_a_checked_cell(tmp_path):
    path = _notebook(tmp_path / "05_x.ipynb", [
        _report_cell("05_x", {"t_ms": 1.0}, measured=True),
        _report_cell("05_x", {"a": 1}),
    ])
    with pytest.raises(kn.KeyNumbersError, match="measured numbers in a nbval-check-output"):
        kn.read_notebook(path)


def test_the_chapter_must_be_the_notebooks_name(tmp_path):
    path = _notebook(tmp_path / "05_x.ipynb", [_report_cell("06_y", {"a": 1})])
    with pytest.raises(kn.KeyNumbersError, match="reports chapter '06_y', expected '05_x'"):
        kn.read_notebook(path)


def test_a_chapter_reports_once(tmp_path):
    path = _notebook(tmp_path / "05_x.ipynb", [_report_cell("05_x", {"a": 1}),
                                               _report_cell("05_x", {"a": 2})])
    with pytest.raises(kn.KeyNumbersError, match="a second report"):
        kn.read_notebook(path)


def test_a_stored_error_in_the_report_cell_is_named(tmp_path):
    cell = _report_cell("05_x", {"a": 1}, stored=False)
    cell.outputs = [new_output("error", ename="KeyError", evalue="'lap'", traceback=[])]
    path = _notebook(tmp_path / "05_x.ipynb", [cell])
    with pytest.raises(kn.KeyNumbersError, match="stored an error .KeyError."):
        kn.read_notebook(path)


def test_collect_names_every_missing_notebook_at_once(tmp_path):
    good = _notebook(tmp_path / "01_a.ipynb", [_report_cell("01_a", {"a": 1})])
    bad1 = _notebook(tmp_path / "02_b.ipynb", [_report_cell("02_b", {"a": 1}, stored=False)])
    bad2 = _notebook(tmp_path / "03_c.ipynb", [new_code_cell("1")])
    with pytest.raises(kn.KeyNumbersError) as err:
        kn.collect([good, bad1, bad2])
    assert "02_b.ipynb" in str(err.value) and "03_c.ipynb" in str(err.value)
    assert "01_a" not in str(err.value)
    found = kn.collect([good, bad1, bad2], allow_missing=True)
    assert set(found.chapters) == {"01_a"} and set(found.missing) == {"02_b", "03_c"}
    assert found.has("01") and not found.has("02")
    with pytest.raises(kn.KeyNumbersError, match="02_b"):
        found.get("02", "a")


def test_get_by_number_prefix_and_a_clear_key_error(tmp_path):
    path = _notebook(tmp_path / "05_cost.ipynb", [
        _report_cell("05_cost", {"lap_s": 71.71}),
        _report_cell("05_cost", {"solve_ms": 9.5}, checked=False, measured=True),
    ])
    found = kn.collect([path])
    assert found.get("05", "lap_s") == 71.71
    assert found.get("05_cost", "solve_ms", measured=True) == 9.5
    with pytest.raises(KeyError, match=r"reports no key number 'lap'.*lap_s"):
        found.get("05", "lap")
    with pytest.raises(KeyError, match="no single chapter"):
        found.get("06", "lap_s")


# --- the book's notebooks ----------------------------------------------------------------


def _code_cells(path: Path) -> list:
    return [c for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code"]


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_every_chapter_ends_with_its_checked_report(path):
    cell = _code_cells(path)[-1]
    last = cell.source
    assert kn.is_checked(cell) or kn.TOLERANCE_ARG in last, (
        f"{path.name}: the last code cell must be the checked key-numbers cell")
    assert f'report("{path.stem}", ' in last, f"{path.name}: report under another name"


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_the_key_numbers_are_introduced_in_words(path):
    cells = nbformat.read(path, as_version=4).cells
    first_report = next(i for i, c in enumerate(cells)
                        if c.cell_type == "code" and "report(" in c.source
                        and "from key_numbers import" in c.source)
    before = cells[first_report - 1]
    assert before.cell_type == "markdown" and "key numbers" in before.source.lower()
    assert any(c.cell_type == "markdown" and "## Key numbers" in c.source for c in cells), (
        f"{path.name} has no 'Key numbers' section")


@pytest.mark.parametrize("path", [*CHAPTERS, REPRO], ids=lambda p: p.stem)
def test_every_chapter_says_what_it_reproduces(path):
    cells = nbformat.read(path, as_version=4).cells
    opening = "\n".join(c.source for c in cells[:2] if c.cell_type == "markdown")
    assert "what this chapter reproduces" in opening.lower(), (
        f"{path.name}: the opening does not say what of the paper it reproduces")


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_timings_are_not_in_checked_cells(path):
    """A cell that reports measured numbers carries no marker; a checked report cell
    reports no solve time, wall time or real-time factor."""
    for cell in _code_cells(path):
        if "from key_numbers import" not in cell.source or "report(" not in cell.source:
            continue
        checked = kn.is_checked(cell) or kn.TOLERANCE_ARG in cell.source
        assert checked != ("measured=True" in cell.source), cell.source[:80]
        if checked:
            for word in ("solve_ms", "wall", "realtime_factor", "perf_counter"):
                assert word not in cell.source, f"{path.name}: {word} in a checked cell"


def test_every_chapter_has_stored_key_numbers():
    """Fails, naming the notebooks, until every chapter has been executed since its
    key-numbers cell was added (python scripts/execute_notebooks.py NOTEBOOK)."""
    found = kn.collect(CHAPTERS)
    assert len(found.chapters) == len(CHAPTERS) == 9


def test_the_reproducibility_table_is_not_left_provisional():
    """Chapter 10's stored table was built after every chapter had stored its numbers
    (a provisional run, RACING_LIB_ALLOW_MISSING_KEY_NUMBERS=1, must not be committed
    once they all have)."""
    found = kn.collect(CHAPTERS, allow_missing=True)
    stored = json.dumps([c.get("outputs", []) for c in _code_cells(REPRO)])
    if found.missing:
        pytest.skip(f"chapters without stored key numbers: {sorted(found.missing)} "
                    "(test_every_chapter_has_stored_key_numbers fails for them)")
    assert "not measured yet" not in stored and "MISSING" not in stored, (
        "notebooks/10_reproducibility.ipynb still shows the provisional table: execute it "
        "again (python scripts/execute_notebooks.py notebooks/10_reproducibility.ipynb)")


# --- tolerances ----------------------------------------------------------------------------


def test_a_tolerance_allows_up_to_its_bound_and_not_past_it():
    tol = kn.Tolerance(abs=0.05, rel=0.01)
    assert tol.allows(10.0, 10.0 + 0.05 + 0.1 - 1e-6)
    assert not tol.allows(10.0, 10.0 + 0.05 + 0.1 + 1e-6)
    assert tol.allows(3, 3)
    assert not kn.Tolerance().allows(71.7, 71.71)


def test_a_tolerance_equal_to_the_rounding_step_allows_one_step():
    assert kn.Tolerance(abs=0.1).allows(69.5, 69.4)
    assert not kn.Tolerance(abs=0.1).allows(69.5, 69.3)


def test_words_and_flags_must_be_equal_and_unchecked_numbers_are_free():
    tol = kn.Tolerance(abs=10.0)
    assert not tol.allows(True, False) and not tol.allows("left", "right")
    assert not tol.allows(None, 1.0)
    free = kn.unchecked("a near-tie")
    assert free.allows(True, False) and free.allows(2, 9) and not free.checked


def test_a_tolerance_must_be_non_negative_and_unchecked_must_say_why():
    with pytest.raises(ValueError, match=">= 0"):
        kn.Tolerance(abs=-1.0)
    with pytest.raises(ValueError, match="why"):
        kn.unchecked("")


def test_compare_takes_the_exact_key_before_the_first_matching_pattern():
    tolerances = {"road_lap_s": kn.Tolerance(), "*_lap_s": kn.Tolerance(abs=0.1),
                  "*": kn.Tolerance(abs=100.0)}
    stored = {"road_lap_s": 71.7, "ims_lap_s": 47.9, "distance_m": 4190.0}
    assert kn.compare(stored, {"road_lap_s": 71.7, "ims_lap_s": 48.0,
                               "distance_m": 4280.0}, tolerances) == []
    moved = kn.compare(stored, {"road_lap_s": 71.71, "ims_lap_s": 48.1,
                                "distance_m": 4190.0}, tolerances)
    assert [m.split(":")[0] for m in moved] == ["ims_lap_s", "road_lap_s"]


def test_compare_names_new_and_missing_numbers():
    moved = kn.compare({"a": 1, "b": 2}, {"a": 1, "c": 3})
    assert moved == ["c: new, not in the stored output", "b: stored, missing now"]


def _stored_chapter(folder: Path, numbers: dict) -> None:
    cell = new_code_cell('report("05_x", numbers, tolerances=TOLERANCES)')
    cell.outputs = [new_output("stream", name="stdout",
                               text=kn.format_line("05_x", numbers) + "\n")]
    _notebook(folder / "05_x.ipynb", [cell])


def test_report_with_tolerances_compares_with_the_stored_notebook(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(kn, "HERE", tmp_path)
    monkeypatch.delenv(kn.RECORD_ENV, raising=False)
    _stored_chapter(tmp_path, {"lap_s": 71.70, "failures": 2, "passed": True})
    tolerances = {"lap_s": kn.Tolerance(abs=0.05, why="measured 0.02 s"),
                  "failures": kn.unchecked("a solve at IPOPT's limit")}
    kn.report("05_x", {"lap_s": 71.74, "failures": 5, "passed": True}, tolerances=tolerances)
    assert capsys.readouterr().out.startswith("KEY_NUMBERS {")
    with pytest.raises(kn.KeyNumbersMovedError) as err:
        kn.report("05_x", {"lap_s": 71.76, "failures": 2, "passed": False},
                  tolerances=tolerances)
    message = str(err.value)
    assert "2 key number(s) moved" in message
    assert "lap_s: stored 71.7, now 71.76 (moved +0.06, allowed 0.05: measured 0.02 s)" in message
    assert "passed: stored True, now False" in message


def test_report_records_without_comparing_when_asked(tmp_path, monkeypatch):
    monkeypatch.setattr(kn, "HERE", tmp_path)
    monkeypatch.setenv(kn.RECORD_ENV, "1")
    _stored_chapter(tmp_path, {"lap_s": 71.70})
    kn.report("05_x", {"lap_s": 99.0}, tolerances={})  # no error: a new reference


def test_a_report_with_tolerances_counts_as_checked(tmp_path):
    _stored_chapter(tmp_path, {"lap_s": 71.70})
    assert kn.read_notebook(tmp_path / "05_x.ipynb")["numbers"] == {"lap_s": 71.7}


@pytest.mark.parametrize("path", [p for p in CHAPTERS if p.stem[:2] in
                                  ("04", "05", "06", "07", "08", "09")], ids=lambda p: p.stem)
def test_the_solver_chapters_check_their_key_numbers_with_tolerances(path):
    """Chapters 4 to 9 report numbers from IPOPT or a closed loop: compared within
    tolerances, not as text (last-bit floating-point changes move them)."""
    cell = _code_cells(path)[-1]
    assert kn.TOLERANCE_ARG in cell.source and not kn.is_checked(cell)


def test_every_tolerance_names_a_number_its_chapter_reports():
    """A pattern of notebooks/tolerances.py that matches no stored key number is a dead
    tolerance (a renamed key would silently become an exact check, or a loose one stay)."""
    import fnmatch

    import tolerances

    for chapter, table in tolerances.BY_CHAPTER.items():
        numbers = kn.read_notebook(NOTEBOOKS / f"{chapter}.ipynb")["numbers"]
        for pattern, tolerance in table.items():
            assert any(fnmatch.fnmatchcase(key, pattern) for key in numbers), (chapter, pattern)
            assert tolerance.why, f"{chapter}: {pattern} does not say where it comes from"


@pytest.mark.parametrize("path", [*CHAPTERS, REPRO], ids=lambda p: p.stem)
def test_nbval_markers_are_tags_not_comments(path):
    """The reader sees no test machinery: nbval's marker is a cell tag, not a comment."""
    for cell in _code_cells(path):
        assert "NBVAL_" not in cell.source, f"{path.name}: a comment marker in {cell.source[:60]!r}"
