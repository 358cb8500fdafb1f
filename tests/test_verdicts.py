"""notebooks/verdicts.py (the verdict rules of chapter 10) and notebooks/claims.py (the
claims they decide).

For every rule a number just inside and just past each threshold must change the
verdict. No notebook is executed: the claims are evaluated on small sets of key numbers
made here, and on the key numbers stored in the committed chapters (for their structure
only, not for today's values).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
sys.path.insert(0, str(NOTEBOOKS))

import claims as cl  # noqa: E402
import key_numbers as kn  # noqa: E402
import verdicts as vd  # noqa: E402
from verdicts import (  # noqa: E402
    BY_CONSTRUCTION,
    DOES_NOT_HOLD,
    HOLDS,
    NOT_REPRODUCED,
    PARTLY,
    Verdict,
)

NOISES = [vd.LAP_TIME_NOISE_S, vd.DISTANCE_NOISE_M, vd.SPEED_NOISE_MPS, vd.SWITCH_NOISE, 0.02]


def category(verdict: Verdict) -> str:
    return verdict.category


# --- Verdict ------------------------------------------------------------------------------


def test_five_categories():
    assert vd.CATEGORIES == (HOLDS, PARTLY, NOT_REPRODUCED, DOES_NOT_HOLD, BY_CONSTRUCTION)
    assert set(vd.MEANINGS) == set(vd.CATEGORIES)


def test_a_verdict_must_be_a_category():
    with pytest.raises(ValueError, match="unknown verdict"):
        Verdict("mostly")
    assert str(Verdict(HOLDS, "why")) == HOLDS


@pytest.mark.parametrize("value, text", [(0.8000000000000007, "0.8"), (-0.05, "-0.05"),
                                         (1234.5, "1230"), (4.0, "4"), (-0.0, "0"),
                                         (44.75, "44.8")])
def test_numbers_in_reasons(value, text):
    assert vd.number(value) == text


# --- The noise rule -------------------------------------------------------------------------


@pytest.mark.parametrize("noise", NOISES)
@pytest.mark.parametrize("sign", [1, -1])
def test_inside_the_band_is_not_reproduced_whatever_the_sign(noise, sign):
    for effect in (0.0, 0.99 * noise, -0.99 * noise, noise, -noise):
        assert category(vd.compare_difference(effect, noise, expected_sign=sign)) == NOT_REPRODUCED


@pytest.mark.parametrize("noise", NOISES)
def test_just_past_the_band_the_sign_decides(noise):
    assert category(vd.compare_difference(1.01 * noise, noise, expected_sign=1)) == HOLDS
    assert category(vd.compare_difference(-1.01 * noise, noise, expected_sign=1)) == DOES_NOT_HOLD
    assert category(vd.compare_difference(-1.01 * noise, noise, expected_sign=-1)) == HOLDS
    assert category(vd.compare_difference(1.01 * noise, noise, expected_sign=-1)) == DOES_NOT_HOLD


@pytest.mark.parametrize("a, b", [(5.8, 5.7), (4.2, 4.1), (71.8, 71.7), (0.3, 0.2)])
def test_a_difference_of_one_printed_step_is_inside_a_band_of_one_step(a, b):
    """5.8 - 5.7 is 0.0999...96, 4.2 - 4.1 is 0.1000...05: both are one step."""
    assert category(vd.compare_difference(a - b, 0.1)) == NOT_REPRODUCED
    assert category(vd.compare_difference(b - a, 0.1)) == NOT_REPRODUCED


def test_a_band_of_zero_leaves_only_no_difference_unreproduced():
    assert category(vd.compare_difference(0.0, 0.0)) == NOT_REPRODUCED
    assert category(vd.compare_difference(1e-6, 0.0)) == HOLDS
    assert category(vd.compare_difference(-1e-6, 0.0)) == DOES_NOT_HOLD


def test_the_full_size_separates_holds_from_partly():
    noise, full = 0.1, 1.0
    assert category(vd.compare_difference(0.99 * full, noise, full=full)) == PARTLY
    assert category(vd.compare_difference(1.01 * noise, noise, full=full)) == PARTLY
    assert category(vd.compare_difference(full, noise, full=full)) == HOLDS
    assert category(vd.compare_difference(1.01 * full, noise, full=full)) == HOLDS
    assert category(vd.compare_difference(0.99 * noise, noise, full=full)) == NOT_REPRODUCED
    assert category(vd.compare_difference(-1.01 * full, noise, full=full)) == DOES_NOT_HOLD


def test_the_reason_gives_the_effect_and_the_band():
    verdict = vd.compare_difference(-0.8000000000000007, 1.0, expected_sign=-1, unit="m")
    assert verdict.reason == "-0.8 m, within ±1 m"
    assert vd.compare_difference(0.3, 0.1, unit="m/s").reason == "+0.3 m/s, beyond ±0.1 m/s"
    assert "the other way" in vd.compare_difference(-0.3, 0.1).reason


@pytest.mark.parametrize("kwargs", [{"expected_sign": 0}, {"expected_sign": 2}])
def test_bad_signs_are_refused(kwargs):
    with pytest.raises(ValueError, match="expected_sign"):
        vd.compare_difference(1.0, 0.1, **kwargs)


def test_a_negative_band_is_refused():
    with pytest.raises(ValueError, match=">= 0"):
        vd.compare_difference(1.0, -0.1)
    with pytest.raises(ValueError, match=">= 0"):
        vd.verdict_for_effect(1.0, 0.0, 0.1, -0.01)


def test_verdict_for_effect_uses_abs_plus_rel_of_the_baseline():
    band = 0.5 + 0.01 * 100.0
    assert category(vd.verdict_for_effect(100.0 + 0.99 * band, 100.0, 0.5, 0.01)) == NOT_REPRODUCED
    assert category(vd.verdict_for_effect(100.0 + 1.01 * band, 100.0, 0.5, 0.01)) == HOLDS
    assert category(vd.verdict_for_effect(100.0 - 1.01 * band, 100.0, 0.5, 0.01)) == DOES_NOT_HOLD
    # "ours shorter": the paper predicts ours - baseline < 0
    assert category(vd.verdict_for_effect(98.0, 100.0, 0.5, 0.01, -1)) == HOLDS


def test_the_bands_cover_the_moves_they_were_measured_from():
    """A lap executed again on another CPU: 71.71 -> 71.70 s, 71.78 -> 71.69 s, 4190.0 ->
    4190.5 m, 4190.6 -> 4191.3 m; failed solves 5 -> 4 and 2 -> 4."""
    for a, b, band in [(71.71, 71.70, vd.LAP_TIME_NOISE_S), (71.78, 71.69, vd.LAP_TIME_NOISE_S),
                       (4190.0, 4190.5, vd.DISTANCE_NOISE_M),
                       (4190.6, 4191.3, vd.DISTANCE_NOISE_M),
                       (5, 4, vd.FAILED_SOLVE_NOISE), (2, 4, vd.FAILED_SOLVE_NOISE),
                       (3, 4, vd.BATCH_COLLISION_NOISE)]:
        assert category(vd.verdict_for_effect(a, b, band)) == NOT_REPRODUCED, (a, b)


def test_every_band_is_shown_in_the_table():
    table = vd.noise_table()
    assert table.count("\n") == len(vd.NOISE_BANDS) + 1
    for band in vd.NOISE_BANDS:
        assert band.quantity in table
    assert "±0.1 s" in table and "a factor 2" in table


# --- By construction, conditions, thresholds, factors --------------------------------------


def test_by_construction_fails_when_the_code_no_longer_does_it():
    assert category(vd.by_construction(True, "k_c")) == BY_CONSTRUCTION
    verdict = vd.by_construction(False, "k_c")
    assert category(verdict) == DOES_NOT_HOLD and "k_c" in verdict.reason


@pytest.mark.parametrize("holds, partly, expected", [
    (True, False, HOLDS), (True, True, HOLDS), (False, True, PARTLY),
    (False, False, DOES_NOT_HOLD)])
def test_conditions(holds, partly, expected):
    assert category(vd.verdict_for_conditions(holds, partly)) == expected


def test_threshold_higher_is_better():
    assert category(vd.verdict_for_threshold(1.01, 1.0)) == HOLDS
    assert category(vd.verdict_for_threshold(1.0, 1.0)) == HOLDS
    assert category(vd.verdict_for_threshold(0.99, 1.0)) == DOES_NOT_HOLD
    assert category(vd.verdict_for_threshold(0.99, 1.0, 0.5)) == PARTLY
    assert category(vd.verdict_for_threshold(0.51, 1.0, 0.5)) == PARTLY
    assert category(vd.verdict_for_threshold(0.49, 1.0, 0.5)) == DOES_NOT_HOLD


def test_threshold_lower_is_better():
    assert category(vd.verdict_for_threshold(0.99, 1.0, higher_is_better=False)) == HOLDS
    assert category(vd.verdict_for_threshold(1.01, 1.0, higher_is_better=False)) == DOES_NOT_HOLD
    assert category(vd.verdict_for_threshold(1.01, 1.0, 2.0, higher_is_better=False)) == PARTLY
    assert category(vd.verdict_for_threshold(2.01, 1.0, 2.0,
                                             higher_is_better=False)) == DOES_NOT_HOLD
    with pytest.raises(ValueError, match="worse side"):
        vd.verdict_for_threshold(1.0, 1.0, 0.5, higher_is_better=False)


@pytest.mark.parametrize("direction", [1, -1])
def test_factor_either_way(direction):
    def at(factor):
        return category(vd.verdict_for_factor(5.0 * factor ** direction, 5.0, 2.0, 4.0))

    assert at(1.0) == HOLDS and at(1.99) == HOLDS and at(2.0) == HOLDS
    assert at(2.01) == PARTLY and at(3.99) == PARTLY
    assert at(4.01) == DOES_NOT_HOLD
    assert category(vd.verdict_for_factor(5.0 * 2.01 ** direction, 5.0, 2.0)) == DOES_NOT_HOLD


def test_bad_factors_are_refused():
    with pytest.raises(ValueError):
        vd.verdict_for_factor(0.0, 5.0, 2.0)
    with pytest.raises(ValueError):
        vd.verdict_for_factor(1.0, 5.0, 0.5)
    with pytest.raises(ValueError):
        vd.verdict_for_factor(1.0, 5.0, 2.0, 1.5)


# --- Combining cases and seeds ---------------------------------------------------------------

H, P, N, D, B = (Verdict(c) for c in (HOLDS, PARTLY, NOT_REPRODUCED, DOES_NOT_HOLD,
                                      BY_CONSTRUCTION))


@pytest.mark.parametrize("parts, expected", [
    ([H, H], HOLDS), ([N, N], NOT_REPRODUCED), ([D, D], DOES_NOT_HOLD), ([P], PARTLY),
    ([B, B], BY_CONSTRUCTION), ([H, N], PARTLY), ([H, D], PARTLY), ([P, D], PARTLY),
    ([N, D], DOES_NOT_HOLD), ([N, N, H], PARTLY)])
def test_all_cases(parts, expected):
    assert category(vd.verdict_for_all({f"case {i}": v for i, v in enumerate(parts)})) == expected


def test_all_cases_refuses_nothing_and_a_mix_with_by_construction():
    with pytest.raises(ValueError):
        vd.verdict_for_all({})
    with pytest.raises(ValueError, match="by construction"):
        vd.verdict_for_all({"a": B, "b": H})


def test_the_reason_groups_the_cases_by_verdict():
    verdict = vd.verdict_for_all({"road": Verdict(HOLDS, "+2 m"), "IMS": Verdict(NOT_REPRODUCED,
                                                                                "+0.3 m")})
    assert verdict.reason == "holds: road (+2 m); not reproduced: IMS (+0.3 m)"
    same = vd.verdict_for_all({"road": Verdict(NOT_REPRODUCED, "a"),
                               "IMS": Verdict(NOT_REPRODUCED)})
    assert same.reason == "road (a)"


def test_seeds_hold_only_when_every_required_seed_holds():
    assert category(vd.verdict_for_seeds({0: H, 1: H, 2: H}, (0, 1, 2))) == HOLDS
    one = vd.verdict_for_seeds({0: H}, (0, 1, 2))
    assert category(one) == PARTLY
    assert "not reproduced on all seeds" in one.reason and "seeds 1, 2" in one.reason
    assert category(vd.verdict_for_seeds({0: H, 1: H}, (0, 1, 2))) == PARTLY
    assert category(vd.verdict_for_seeds({0: H}, ())) == HOLDS
    assert category(vd.verdict_for_seeds({0: H, 5: H}, (0,))) == HOLDS


def test_one_disagreeing_seed_leaves_partly_and_all_disagreeing_does_not_hold():
    mixed = vd.verdict_for_seeds({0: H, 1: H, 2: Verdict(DOES_NOT_HOLD, "56 steps")}, (0, 1, 2))
    assert category(mixed) == PARTLY
    assert mixed.reason == "holds on seeds 0, 1; does not hold on seed 2 (56 steps)"
    two = vd.verdict_for_seeds({0: Verdict(DOES_NOT_HOLD, "3 steps"), 1: H,
                                2: Verdict(DOES_NOT_HOLD, "56 steps")}, (0, 1, 2))
    assert two.reason == ("holds on seed 1; does not hold on seeds 0, 2 (seed 0: 3 steps; "
                          "seed 2: 56 steps)")
    assert vd.verdict_for_seeds({0: H}).reason == "on seed 0"
    assert vd.verdict_for_seeds({0: P}, (0, 1)).reason == "on seed 0; seed 1 not in the key numbers"
    assert category(vd.verdict_for_seeds({0: D, 1: D, 2: D}, (0, 1, 2))) == DOES_NOT_HOLD
    assert category(vd.verdict_for_seeds({2: D}, (0, 1, 2))) == DOES_NOT_HOLD
    assert category(vd.verdict_for_seeds({0: N, 1: N}, ())) == NOT_REPRODUCED
    with pytest.raises(ValueError):
        vd.verdict_for_seeds({}, (0,))


def test_the_summary_counts_every_category():
    verdicts = [H, H, P, N, D, B, None]
    counts = vd.count_verdicts(verdicts)
    assert counts == {HOLDS: 2, PARTLY: 1, NOT_REPRODUCED: 1, DOES_NOT_HOLD: 1,
                      BY_CONSTRUCTION: 1, "-": 1}
    assert vd.summary_line(verdicts) == ("7 claims and figures: 2 holds, 1 partly, 1 not "
                                         "reproduced, 1 does not hold, 1 by construction, 1 "
                                         "not measured yet")
    assert vd.summary_line([H]).endswith("0 by construction")


# --- The claims on key numbers made here ----------------------------------------------------

LAP = {"violations": 0, "failures": 0, "lap_s": 71.7, "distance_m": 4190.0}


def _numbers(chapters: dict[str, dict]) -> cl.Numbers:
    return cl.Numbers(kn.KeyNumbers({name: {"numbers": numbers, "measured": {}}
                                     for name, numbers in chapters.items()}, {}))


def _lane(**batch) -> cl.Numbers:
    ch05 = {f"{t}_{c}_{k}": v for t, c in cl.FLYING_LAPS for k, v in LAP.items()}
    ch05 |= {"starts": 12, "starts_without_violation": 12}
    ch06 = {"scenarios": 20, "track_limit_steps": 0, "scenarios_with_track_limit_steps": 0}
    return _numbers({"05_cost_terms": ch05, "06_overtaking": ch06 | batch,
                     "08_the_race": {"track_limit_steps": 0}})


def test_within_lane_from_seed_0_alone_is_not_holds():
    verdict = cl.within_lane(_lane())
    assert category(verdict) == PARTLY
    assert "seeds 1, 2 not in the key numbers" in verdict.reason
    assert "seed 0" in cl.CLAIMS[14].number(_lane())


def test_within_lane_on_every_seed():
    clean = {"seed1_track_limit_steps": 0, "seed2_track_limit_steps": 0}
    assert category(cl.within_lane(_lane(**clean))) == HOLDS
    spun = cl.within_lane(_lane(seed1_track_limit_steps=0, seed2_track_limit_steps=56))
    assert category(spun) == PARTLY and "does not hold on seed 2 (56 steps)" in spun.reason
    assert category(cl.within_lane(_lane(seed=3, **clean))) == PARTLY  # seed 0 missing


def test_a_track_limit_step_without_opponents_is_seen():
    numbers = _lane(seed1_track_limit_steps=0, seed2_track_limit_steps=0)
    numbers.kn.chapters["08_the_race"]["numbers"]["track_limit_steps"] = 3
    verdict = cl.within_lane(numbers)
    assert category(verdict) == PARTLY and "race (3 steps)" in verdict.reason


def _laps(road: tuple[float, float], ims: tuple[float, float], key: str) -> cl.Numbers:
    return _numbers({"05_cost_terms": {f"road_paper_{key}": road[0],
                                       f"road_contouring_{key}": road[1],
                                       f"ims_paper_{key}": ims[0],
                                       f"ims_contouring_{key}": ims[1]}})


def test_lap_time_claim_follows_the_lap_band():
    band = vd.LAP_TIME_NOISE_S
    assert category(cl.faster_lap(_laps((71.7, 71.69), (47.92, 47.87), "lap_s"))) == NOT_REPRODUCED
    faster = 1.01 * band
    assert category(cl.faster_lap(_laps((71.7 - faster, 71.7), (47.9 - faster, 47.9),
                                        "lap_s"))) == HOLDS
    assert category(cl.faster_lap(_laps((71.7 - faster, 71.7), (47.9, 47.9), "lap_s"))) == PARTLY
    assert category(cl.faster_lap(_laps((71.7 + faster, 71.7), (47.9, 47.9),
                                        "lap_s"))) == DOES_NOT_HOLD


def test_distance_claim_follows_the_distance_band():
    band = vd.DISTANCE_NOISE_M
    near = _laps((4191.3 - 0.99 * band, 4191.3), (3996.7 - 0.99 * band, 3996.7), "distance_m")
    assert category(cl.shorter_lap(near)) == NOT_REPRODUCED
    far = _laps((4191.3 - 1.01 * band, 4191.3), (3996.7 - 1.01 * band, 3996.7), "distance_m")
    assert category(cl.shorter_lap(far)) == HOLDS


def _ch07(**numbers) -> cl.Numbers:
    return _numbers({"07_drafting_in_traffic": numbers})


def test_speed_gain_claim():
    band = vd.SPEED_NOISE_MPS
    assert category(cl.speed_gain(_ch07(base_speed_gain_max_mps=-band,
                                        ceiling_103_speed_gain_max_mps=band))) == NOT_REPRODUCED
    assert category(cl.speed_gain(_ch07(base_speed_gain_max_mps=-band,
                                        ceiling_103_speed_gain_max_mps=0.3))) == PARTLY
    assert category(cl.speed_gain(_ch07(base_speed_gain_max_mps=1.01 * band,
                                        ceiling_103_speed_gain_max_mps=0.3))) == HOLDS


def _passes(times: dict[str, tuple[float | None, float | None]]) -> cl.Numbers:
    numbers = {}
    for variant, pair in times.items():
        for which, time in zip(("with", "without"), pair, strict=True):
            numbers[f"{variant}_{which}_passed"] = time is not None
            numbers[f"{variant}_{which}_time_to_pass_s"] = time
    return _ch07(**numbers)


def test_quicker_pass_claim():
    today = {"base": (5.8, 5.7), "ceiling_103": (4.1, 4.1), "leader_2m": (14.6, 14.6)}
    assert category(cl.quicker_pass(_passes(today))) == NOT_REPRODUCED
    quicker = {"base": (5.6, 5.8), "ceiling_103": (3.9, 4.1), "leader_2m": (14.0, None)}
    assert category(cl.quicker_pass(_passes(quicker))) == HOLDS
    assert category(cl.quicker_pass(_passes(today | {"base": (5.6, 5.8)}))) == PARTLY
    assert category(cl.quicker_pass(_passes(today | {"base": (None, 5.8)}))) == DOES_NOT_HOLD
    assert category(cl.quicker_pass_one(_passes({"base": (None, None)}), "base")) == NOT_REPRODUCED


def test_memory_claim():
    def memory(on, off, passed=True):
        return _numbers({"06_overtaking": {"memory_on_switches": on, "memory_off_switches": off,
                                           "memory_on_passed": passed}})

    assert category(cl.memory_prevents_flip_flop(memory(0, 0))) == NOT_REPRODUCED
    assert category(cl.memory_prevents_flip_flop(memory(0, vd.SWITCH_NOISE))) == NOT_REPRODUCED
    assert category(cl.memory_prevents_flip_flop(memory(0, vd.SWITCH_NOISE + 1))) == HOLDS
    assert category(cl.memory_prevents_flip_flop(memory(vd.SWITCH_NOISE + 1, 0))) == DOES_NOT_HOLD
    assert category(cl.memory_prevents_flip_flop(memory(0, 5, passed=False))) == DOES_NOT_HOLD


# --- The claims on the stored key numbers (structure, not values) ---------------------------


@pytest.fixture(scope="module")
def stored() -> kn.KeyNumbers:
    found = kn.collect(sorted(NOTEBOOKS.glob("0[1-9]_*.ipynb")), allow_missing=True)
    if found.missing:
        pytest.skip(f"chapters without stored key numbers: {sorted(found.missing)}")
    return found


def test_every_claim_reads_its_numbers_and_gets_a_verdict(stored):
    rows = cl.evaluate(cl.CLAIMS, stored)
    assert len(rows) == len(cl.CLAIMS) == 28
    assert all(row.verdict is not None and row.verdict.category in vd.CATEGORIES for row in rows)
    assert all(row.number != "not measured yet" for row in rows)


def test_the_rows_that_only_check_the_code_are_by_construction(stored):
    rows = cl.evaluate(cl.CLAIMS, stored)
    assert [row.index for row in rows if row.verdict.category == BY_CONSTRUCTION] == [
        1, 4, 7, 9, 16]


def test_the_tables_and_rules_are_markdown(stored):
    rows = cl.evaluate(cl.CLAIMS, stored)
    tables = cl.tables(rows, stored)
    assert list(tables) == list(dict.fromkeys(c.part for c in cl.CLAIMS))
    assert sum(len(re.findall(r"^\| \d+ \|", t, re.MULTILINE)) for t in tables.values()) == 28
    assert cl.rules_table(cl.CLAIMS).count("\n") == 29


def test_chapter_10_prose_names_no_issue_or_commit():
    nb = nbformat.read(NOTEBOOKS / "10_reproducibility.ipynb", as_version=4)
    prose = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    prose += "\n".join(b.measured for b in vd.NOISE_BANDS) + cl.rules_table(cl.CLAIMS)
    assert not re.search(r"\bissues?\b|#\d|\b[0-9a-f]{7,40}\b", prose, re.IGNORECASE)
