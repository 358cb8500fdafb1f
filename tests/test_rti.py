"""The real-time iteration (one QP per step) on the small oval: its step lands near the
full IPOPT solution, it drives a clean lap, a failed QP is counted with the shifted plan
as the fallback, and its closed loop is the simulator's."""

import numpy as np
import pytest

from racing_lib import rti
from racing_lib.nmpc import NMPCOptions, Planner
from racing_lib.overtaking import OvertakingPlanner
from racing_lib.params import av21
from racing_lib.simulation import OpponentSpec, drive_laps, race, start_state

CAR = av21()
OPT = NMPCOptions(max_opponents=0)


@pytest.fixture
def setup(oval_mincurv):
    return oval_mincurv


def _advance(planner: Planner, line, steps: int):
    """Open loop along the planner's own prediction: (state, s, u) after ``steps``."""
    x, s, u = start_state(line, speed=30.0), 0.0, np.zeros(2)
    for _ in range(steps):
        plan = planner.solve(x, s, u)
        assert plan.success, plan.status
        x, s, u = plan.states[1], float(plan.s[1]) % line.length, plan.u
    return x, s, u, plan


def test_an_rti_step_lands_close_to_the_full_solution(setup):
    track, line = setup
    planner = rti.RTIPlanner(line, track, CAR, OPT)
    x, s, u, _ = _advance(planner, line, 5)
    assert planner.qp_solves == 4 and planner.failures == 0  # the first was IPOPT's
    # The same state from the same warm start, solved to convergence by IPOPT.
    full = Planner(line, track, CAR, OPT)
    full._z_prev = planner._z_prev.copy()
    full._lam_prev = tuple(a.copy() for a in planner._lam_prev)
    plan, exact = planner.solve(x, s, u), full.solve(x, s, u)
    assert plan.success and plan.status.startswith("RTI_"), plan.status
    assert exact.success
    assert np.abs(plan.states[:, :2] - exact.states[:, :2]).max() < 0.3  # m
    assert np.abs(plan.inputs - exact.inputs).max() < 0.05  # rad and [-]
    assert np.abs(plan.s - exact.s).max() < 0.3  # m


@pytest.mark.slow
def test_a_closed_loop_lap_stays_inside_the_track(setup):
    track, line = setup
    planner = rti.RTIPlanner(line, track, CAR, OPT)
    log = drive_laps(line, track, CAR, laps=1, options=OPT, planner=planner)
    assert log.laps_completed == 1 and log.track_limit_violations == 0
    assert log.summary()["solver_failures"] == 0
    assert planner.qp_solves >= len(log.solve_s) - 2  # all but the first are one QP
    assert log.lap_times[0] < 1.05 * line.lap_time
    late = log.lateral_errors(line)[len(log.s) // 2:]
    assert np.abs(late).max() < 1.0


def test_a_failed_qp_is_counted_and_the_shifted_plan_applied(setup):
    track, line = setup
    # qrqp with no iterations allowed cannot solve anything; no second solver.
    stuck = rti.RTIOptions(qpsol_options={"max_iter": 0}, backup_qpsol=None)
    planner = rti.RTIPlanner(line, track, CAR, OPT, rti=stuck)
    x, s, u, good = _advance(planner, line, 1)  # the first solve is IPOPT's
    plan = planner.solve(x, s, u)
    assert not plan.success and planner.failures == 1
    assert plan.status.startswith("RTI_") and "teration" in plan.status
    # The applied input is the last plan's second one (the plan shifted by one step).
    assert np.allclose(plan.u, good.inputs[1])
    assert np.allclose(plan.states[1:-1], good.states[2:])
    # After a failure the next solve is the full IPOPT one again.
    again = planner.solve(plan.states[1], float(plan.s[1]), plan.u)
    assert again.success and not again.status.startswith("RTI_")


def test_a_failed_qp_is_retried_with_the_second_solver_and_counted(setup):
    track, line = setup
    options = rti.RTIOptions(qpsol_options={"max_iter": 0}, backup_qpsol="proxqp")
    planner = rti.RTIPlanner(line, track, CAR, OPT, rti=options)
    x, s, u, _ = _advance(planner, line, 1)
    plan = planner.solve(x, s, u)
    assert plan.success and plan.retried and planner.retries == 1
    assert "->" in plan.status and "PROXQP" in plan.status


def test_the_faster_reference_is_the_planners(setup):
    track, line = setup
    planner = rti.RTIPlanner(line, track, CAR, OPT)
    s = np.r_[np.linspace(0.0, line.length, 26)[:-1], line.length - 0.3]
    assert np.allclose(planner._reference(s), Planner._reference(planner, s), atol=1e-12)


def test_the_convexified_hessian_is_positive_definite_and_keeps_a_convex_one(setup):
    track, line = setup
    planner = rti.RTIPlanner(line, track, CAR, OPT)
    _advance(planner, line, 3)
    qp = planner._qp(0)
    conv = qp.convexify
    rows, cols = (np.asarray(a) for a in conv.sparsity.get_triplet())

    def dense(values: np.ndarray) -> np.ndarray:
        H = np.zeros((conv.n, conv.n))
        H[rows, cols] = values
        return H

    upper = np.array(qp.derivs.res["hess"])
    out = np.zeros(conv.nnz)
    conv(upper, out)
    H = dense(out)
    assert np.allclose(H, H.T)
    assert np.linalg.eigvalsh(H).min() > 0.5 * planner.rti.eigen_floor
    # Made convex by a large diagonal, the same Hessian comes back unchanged.
    ur, uc = (np.asarray(a) for a in qp.derivs.fn.sparsity_out("hess").get_triplet())
    convex = upper + 1e4 * (ur == uc)
    conv(convex, out)
    given = np.zeros((conv.n, conv.n))
    given[ur, uc] = convex
    given = given + given.T - np.diag(np.diag(given))
    assert np.allclose(dense(out), given, atol=2 * planner.rti.eigen_floor)


@pytest.mark.slow
def test_the_rti_race_is_the_simulators_race_with_another_planner(setup):
    track, line = setup
    options = NMPCOptions(max_opponents=1)
    spec = [OpponentSpec(gap=25.0, speed_fraction=0.7)]
    ref = race(line, track, CAR, spec, laps=1, options=options, max_time=1.2)
    ipopt = OvertakingPlanner(line, track, CAR, options)
    same = race(line, track, CAR, spec, laps=1, options=options, max_time=1.2,
                planner=ipopt)
    assert np.allclose(same.states, ref.states) and same.statuses == ref.statuses
    quick = rti.race(line, track, CAR, spec, laps=1, options=options, max_time=1.2)
    assert quick.states.shape == ref.states.shape
    assert all(s.startswith("RTI_") or s in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
               for s in quick.statuses)


def test_bad_rti_options_are_refused():
    with pytest.raises(ValueError, match="QP solvers"):
        rti.RTIOptions(qpsol="simplex")
    with pytest.raises(ValueError, match="iterations"):
        rti.RTIOptions(iterations=0)


def test_the_indexed_shifts_are_the_planners(setup):
    track, line = setup
    planner = rti.RTIPlanner(line, track, CAR, OPT)
    _advance(planner, line, 2)
    z, (lam_x, lam_g) = planner._z_prev, planner._lam_prev
    state = planner._z_prev[6:12] + 0.01
    assert np.allclose(planner._shifted(z, state), Planner._shifted(planner, z, state))
    assert np.array_equal(planner._shifted_lam_x(lam_x), Planner._shifted_lam_x(planner, lam_x))
    assert np.array_equal(planner._shifted_lam_g(lam_g), Planner._shifted_lam_g(planner, lam_g))


@pytest.mark.slow
def test_the_bench_record_has_the_rti_and_its_lap_time_against_the_tuned_solve(
        setup, tmp_path, monkeypatch):
    from shapes import oval

    from racing_lib import bench

    track_csv = tmp_path / "oval.csv"
    oval().to_csv(track_csv)
    # Interpreted derivatives: compiling them would take minutes in a fresh cache.
    monkeypatch.setitem(bench.CONFIGS, "rti", {})
    record = bench.run(("tuned", "rti"), str(track_csv), per_step=True)
    tuned, real_time = record["configurations"]["tuned"], record["configurations"]["rti"]
    assert tuned["lap_time_s"] and real_time["lap_time_s"]
    expected = 100.0 * (real_time["lap_time_s"] - tuned["lap_time_s"]) / tuned["lap_time_s"]
    assert real_time["lap_time_vs_tuned_pct"] == pytest.approx(expected, abs=1e-3)
    assert abs(real_time["lap_time_vs_tuned_pct"]) < 0.5
    assert len(real_time["status_per_step"]) == len(real_time["solve_ms"]) == real_time["steps"]
    assert any(s.startswith("RTI_") for s in real_time["status_per_step"])
    assert "lap_time_vs_tuned_pct" not in tuned and record["missing"] == {}
    assert "solve_ms_median" not in record  # the default configuration (early) did not run
