"""How far each chapter's key numbers may move between two correct runs.

Chapters 4 to 9 report numbers that come from IPOPT or from a closed loop. They move when
the floating point changes in the last bit, so their key-numbers cells compare a fresh
run with the stored one within the tolerances below (``key_numbers.report(...,
tolerances=BY_CHAPTER[chapter])``), not as text.

Each tolerance comes from the spread measured between runs of the same code under three
last-bit changes:

- **precision**: the raceline handed to the closed loop at full precision instead of
  rounded to 1e-6 (the old cache's text format);
- **portable**: `make test-portable`'s floating point (numpy's OpenBLAS on the Sandybridge
  kernel, glibc's maths without FMA and AVX2, every raceline solved afresh);
- **machine**: the chapters executed on another build machine of the same kind.

The largest move of each number over those runs is quoted in its ``why``; the tolerance
is about twice it (at least one printed step), since three runs are few samples of the
noise. Counts that are decided by near-ties are reported but not compared. To measure
again: execute the chapters into a folder under the portable environment
(``scripts/execute_notebooks.py --out``) and compare with ``scripts/key_number_spread.py``.
"""

from __future__ import annotations

from key_numbers import Tolerance, unchecked

__all__ = ["BY_CHAPTER"]

STEP = "one printed step: a fresh IPOPT solve lands about 1e-6 away, so a value on a "
STEP += "rounding boundary moves by one step (measured: no move)"
TIE = "the side of a near-tie: the candidates' costs differ by less than IPOPT's tolerance"

# Chapter 4's comparison of Eq. 1 as printed with brakes and combined slip, measured under
# three last-bit changes of its own (portable; OpenBLAS's Nehalem kernel alone; glibc's
# maths without FMA and AVX2 alone), each with the racelines solved afresh.
SAME = "measured: no move under three last-bit changes; the size of chapter 4's other "
SAME += "raceline tolerances, in a finer printed step"
WEAVE = "the weave of Eq. 1 as printed is a shallow optimum: every last-bit change gave the "
WEAVE += "same other weave (lap time unchanged), measured "

RACELINE = {  # chapter 4: three raceline solves per track
    "road_paper_braking_sbend_yaw_range_rad_s": Tolerance(abs=0.25, why=WEAVE + "0.12 rad/s"),
    "road_paper_braking_slide_*_mps": Tolerance(abs=0.1, why=WEAVE + "0.05 m/s"),
    "*_paper_braking_lap_s": Tolerance(abs=0.05, why=SAME),
    "*_brakes_lap_cost_s": Tolerance(abs=0.05, why=SAME),
    "*_vy_max_mps": Tolerance(abs=0.05, why=SAME),
    "*_slide_max_mps": Tolerance(abs=0.05, why=SAME),
    "*_slide_p95_mps": Tolerance(abs=0.05, why=SAME),
    "*_no_steady_turn_pct": Tolerance(abs=0.4, why=SAME + "; two of the lap's 500 points"),
    "*_above_safe_slip_pct": Tolerance(abs=0.4, why=SAME + "; two of the lap's 500 points"),
    "*_decel_max_g": Tolerance(abs=0.02, why=SAME),
    "*_beyond_straight_braking_g": Tolerance(abs=0.02, why=SAME),
    "*_sbend_yaw_range_rad_s": Tolerance(abs=0.02, why=SAME),
    "*_lap_s": Tolerance(abs=0.1, why=STEP),
    "*_pct": Tolerance(abs=0.1, why=STEP),
    "*_g": Tolerance(abs=0.1, why=STEP),
    "*_kmh": Tolerance(abs=1.0, why=STEP),
    "*_edge_clearance_m": Tolerance(abs=0.01, why=STEP),
    "projection_r1_error_10m_off_m": Tolerance(abs=0.1, why=STEP),
    "projection_r3_error_max_um": Tolerance(abs=0.2, why="measured: no move (portable); "
                                            "two printed steps"),
}

COST_TERMS = {  # chapter 5: 17 closed-loop laps
    # Measured again on the model with brakes and combined slip (portable against native):
    # the baseline's road lap 0.13 s, its largest excursion 0.7 m, its mean distance in
    # turns 0.03 m, 3 and 4 failed solves; a native re-run gave the same numbers exactly.
    "*_raceline_lap_s": Tolerance(abs=0.01, why=STEP),
    "*_raceline_length_m": Tolerance(abs=0.1, why=STEP),
    "road_contouring_qc005_lap_s": Tolerance(abs=0.4, why="measured 0.2 s (portable)"),
    "road_contouring_qc005_failures": Tolerance(abs=8, why="measured 4 (portable)"),
    "*_lap_s": Tolerance(abs=0.3, why="measured 0.13 s (portable)"),
    "*_distance_m": Tolerance(abs=3.0, why="measured 1.3 m (precision)"),
    "*_mean_d_*": Tolerance(abs=0.06, why="measured 0.03 m (portable)"),
    "*_max_d_m": Tolerance(abs=1.5, why="measured 0.7 m (portable)"),
    "*_failures": Tolerance(abs=6, why="measured 3 (portable): solves at IPOPT's limit"),
}

OVERTAKING = {  # chapter 6: two decisions, two memory runs, 20 passing scenarios
    "straight_decision_distinct": unchecked(TIE),
    "turn_decision_distinct": unchecked(TIE),
    "passed_on_*": unchecked(TIE),
    "memory_*_time_to_pass_s": Tolerance(abs=0.1, why=STEP),
    "memory_*_switches": Tolerance(abs=1, why="measured 0; one discrete decision"),
    "passed": Tolerance(abs=2, why="measured 1: scenario 5 passes or touches (portable)"),
    "collisions": Tolerance(abs=2, why="measured 1: scenario 5 (precision, portable)"),
    "scenarios_with_collision": Tolerance(abs=2, why="measured 1 (precision, portable)"),
    "time_to_pass_median_s": Tolerance(abs=0.8, why="measured 0.4 s (precision, portable)"),
    "time_to_pass_max_s": Tolerance(abs=4.0, why="measured 1.6 s (portable, the model with "
                                    "brakes): one scenario's pass, and which one is "
                                    "slowest moves with the last bit"),
    "solver_failures": Tolerance(abs=3, why="measured 1 (precision, portable)"),
    "side_switches": Tolerance(abs=4, why="measured 2 (precision, portable)"),
    "closest_centre_distance_m": Tolerance(abs=0.3, why="measured 0; three printed steps"),
}

DRAFTING_IN_TRAFFIC = {  # chapter 7: eight closed-loop passes (measured: no move at all)
    "*_time_to_pass_s": Tolerance(abs=0.1, why=STEP),
    "*_distance_to_pass_m": Tolerance(abs=4, why="one 40 ms control step at 84 m/s"),
    "*_wake_offset_m": Tolerance(abs=0.1, why=STEP),
    "*_alpha_cd_min": Tolerance(abs=0.01, why=STEP),
    "*_towed_s": Tolerance(abs=0.1, why=STEP),
    "*_drag_saved_peak_N": Tolerance(abs=10, why=STEP),
    "*_work_saved_kJ": Tolerance(abs=2, why=STEP),
    "*_solver_failures": Tolerance(abs=1, why="measured 0; one solve at IPOPT's limit"),
    "*_speed_gain_max_mps": Tolerance(abs=0.1, why=STEP),
}

THE_RACE = {  # chapter 8: a five-lap race (measured: no move)
    "*_lap_s": Tolerance(abs=0.1, why=STEP),
    "solver_failures": Tolerance(abs=2, why="measured 0; solves at IPOPT's limit"),
    "solves": Tolerance(abs=10, why="measured 0; the finish a few control steps apart"),
}

REAL_TIME = {  # chapter 9: five closed loops of 40 s (measured: no move)
    "*_failures": Tolerance(abs=2, why="measured 0; solves at IPOPT's limit"),
    "*_distance_m": Tolerance(abs=1.0, why="measured 0; chapter 5's laps move 1.3 m"),
    "rti_distance_vs_tuned_pct": Tolerance(abs=0.05, why="measured 0; 0.5 m of 955 m"),
    "rti_qp_steps": Tolerance(abs=10, why="measured 0; steps that take a second QP"),
}

# Chapter 11 races two scenarios of its stored sweep again and compares their records
# with the stored ones (its key numbers are read from the stored sweep: exact).
SWEEP_RECHECK = {
    "time_to_pass_s": Tolerance(abs=0.8, why="as chapter 6's median time to pass "
                                "(measured 0.4 s: precision, portable)"),
    "closest_m": Tolerance(abs=0.3, why="as chapter 6's closest centre distance"),
    "solver_failures": Tolerance(abs=1, why="a solve at IPOPT's limit fails or not"),
    "solves": Tolerance(abs=10, why="the pass done a few control steps apart"),
}

BY_CHAPTER = {
    "04_raceline": RACELINE,
    "05_cost_terms": COST_TERMS,
    "06_overtaking": OVERTAKING,
    "07_drafting_in_traffic": DRAFTING_IN_TRAFFIC,
    "08_the_race": THE_RACE,
    "09_real_time": REAL_TIME,
}
