"""A real-time iteration (RTI) of the local NMPC: one QP per control step (issue 6).

The paper (Sec. VI) solves Eq. 10 with IPOPT at 5 Hz and suggests a linear time-varying
or iLQR scheme for real time. :class:`RTIPlanner` keeps the planner's NLP as it is (the
same cost terms, constraints, slacks and parameters as :class:`racing_lib.nmpc.Planner`)
and takes one sequential-quadratic-programming step of it per control step, from the
previous plan shifted one step on (Diehl's real-time iteration):

    min_dz  1/2 dz' H dz + grad f(z0)' dz
    s.t.    lbg - g(z0) <= J(z0) dz <= ubg - g(z0),   lbx - z0 <= dz <= ubx - z0

- H is the Hessian of the Lagrangian at the shifted multipliers, with each RK4 step's
  curvature from one Euler step (the planner's ``hessian="euler"``; ``"exact"`` uses the
  exact one), made positive definite block by block: the Hessian of Eq. 10 couples only
  the variables of one stage (x_k, u_k) except for the input-rate terms, which link
  u_{k-1} and u_k. Those couplings go into a diagonally dominant (so positive
  semi-definite) part; every stage block of the rest has its eigenvalues clipped from
  below (``eigen_floor``). A convex QP has one solution, which any QP solver finds.
- The gradient, the constraint Jacobian and the Hessian are the NLP's own (compiled C
  with ``NMPCOptions.codegen``, the same library as the ``generated`` IPOPT).
- The QP is solved by a CasADi conic solver (``qpsol``; ``qrqp``, bundled, sparse and
  active-set) warm-started with the shifted multipliers; the full step is taken. When
  ``qrqp`` fails, or returns a step that violates the linearised constraints, the same
  QP goes to ``proxqp`` (``backup_qpsol``), counted as a retry.
- The first solve, every solve from a given initial trajectory (Algorithm 1's two
  candidates), the one after a failure and, in :class:`RTIOvertakingPlanner`, the steps
  in which Algorithm 1 has a target are the parent's full IPOPT solve. Directly behind a
  car the plan sits on a saddle that one convexified step per control step does not
  leave (see :class:`RTIOptions`).
- Everything numeric goes through CasADi Function buffers on preallocated numpy arrays:
  converting arrays to CasADi matrices costs about 0.1 us per number, more than the
  compiled derivatives.

A QP that fails with both solvers (their status, or a non-finite or infeasible step) is
a counted failure (:attr:`Planner.failures`) and the shifted previous plan is applied,
exactly as for a failed IPOPT solve; the next step is a full solve. Each step's status
is the QP's, ``RTI_`` and the solver's return status, read from the buffer of the solve
that made it (``"a -> b"`` when the second solver took over).

Measured on the road course (one lap, one opponent, ``racing-lib bench``, 2 cores shared
with other work): median 1.8 ms, p95 11 ms per step, lap time 0.008 % from the full
solve's; 1708 of 1793 steps were one QP. Other QP solvers on the same QPs (the first
10 s of a lap without opponents, median per step): ``osqp`` 48 ms (often at its
iteration limit), ``proxqp`` 17 ms and ``daqp`` 21 ms (neither failed), ``qpoases``
about 40 ms (measured before the buffers). ``hpipm`` needs the variables
and constraints in stage order with only states and inputs; the slacks of stage N and
the steering-rate rows (which link u_{k-1} and u_k) would need an augmented state.

:func:`race` is :func:`racing_lib.simulation.race` with the ego car's Algorithm 1 on RTI
planners (the simulator has no argument for another planner).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from scipy import sparse

from racing_lib import simulation
from racing_lib.nmpc import (
    NMPCOptions,
    Opponent,
    Plan,
    Planner,
    _Problem,
    compiled_derivatives,
)
from racing_lib.overtaking import (
    Decision,
    OvertakingOptions,
    OvertakingPlanner,
    closest_in_vicinity,
)
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline
from racing_lib.simulation import OpponentSpec, RaceLog
from racing_lib.track import Track
from racing_lib.vehicle import N_CONTROLS, N_STATES, model

QP_SOLVERS = ("qrqp", "osqp", "daqp", "qpoases", "proxqp", "highs")
_QUIET: dict[str, dict[str, Any]] = {
    # min_lam: the multipliers of an IPOPT solve are tiny but nonzero on every bound;
    # without it qrqp starts with all of them active and can take 1000 iterations.
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
             "min_lam": 1e-6, "max_iter": 100},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                      "polish": True}},
    "qpoases": {"printLevel": "none", "sparse": True},
    "highs": {"highs": {"output_flag": False}},
}


@dataclass(frozen=True)
class RTIOptions:
    """Settings of the real-time iteration.

    Attributes:
        qpsol: CasADi conic solver of the QP (one of :data:`QP_SOLVERS`).
        qpsol_options: further options of that solver.
        backup_qpsol: a second solver for the same QP when the first one fails (qrqp,
            an active-set method, now and then stalls on a degenerate active set at
            full throttle); counted as a retry (:attr:`Planner.retries`, the plan's
            ``retried``). None: a failed QP is a failure at once.
        full_solve_near_target: in :class:`RTIOvertakingPlanner`, solve the full NLP
            (the parent's IPOPT, warm-started) while Algorithm 1 has a target, i.e.
            while the plan comes within T_d of an opponent. Directly behind a car the
            plan sits on a saddle: passing on either side is cheaper, but the
            convexified model has lost the negative curvature that says so and one
            step per control step does not leave the saddle (on the road course the
            RTI alone followed the opponent for a whole straight).
        convexify: how a stage block's negative eigenvalues are made positive: "clip"
            (to ``eigen_floor``) or "mirror" (their magnitude).
        iterations: SQP steps per control step (1: the real-time iteration).
        eigen_floor: smallest eigenvalue kept in each stage block of the Hessian [-]
            (in the units of the cost per unit of the variables squared); a floor above
            zero makes the QP strictly convex.
        max_violation: largest violation of the linearised constraints accepted from
            the QP's solution [-] (residuals in the constraints' own units: m, m/s, rad);
            beyond it the step counts as failed even if the solver says it solved.
    """

    qpsol: str = "qrqp"
    qpsol_options: dict[str, Any] = field(default_factory=dict)
    backup_qpsol: str | None = "proxqp"
    convexify: str = "clip"
    full_solve_near_target: bool = True
    iterations: int = 1
    eigen_floor: float = 1e-4
    max_violation: float = 1e-3

    def __post_init__(self) -> None:
        for name in (self.qpsol, self.backup_qpsol or self.qpsol):
            if name not in QP_SOLVERS:
                raise ValueError(f"RTIOptions: QP solvers are {QP_SOLVERS}, got {name!r}")
        if self.convexify not in ("clip", "mirror"):
            raise ValueError(f"RTIOptions.convexify: 'clip' or 'mirror', got {self.convexify!r}")
        if self.iterations < 1 or self.eigen_floor <= 0 or self.max_violation <= 0:
            raise ValueError("RTIOptions: iterations >= 1, eigen_floor > 0 and "
                             "max_violation > 0 needed")


class _Buffers:
    """A CasADi Function evaluated in place on numpy arrays (no conversions).

    Converting numpy arrays to CasADi matrices and back costs about 0.1 us per number,
    more than the compiled derivatives themselves; a Function buffer reads and writes
    the arrays :attr:`arg` and :attr:`res` directly (by name, nonzeros only).
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.buffer, self._eval = fn.buffer()
        self.arg = {n: np.zeros(fn.nnz_in(i)) for i, n in enumerate(fn.name_in())}
        self.res = {n: np.zeros(fn.nnz_out(i)) for i, n in enumerate(fn.name_out())}
        for i, n in enumerate(fn.name_in()):
            self.buffer.set_arg(i, memoryview(self.arg[n]))
        for i, n in enumerate(fn.name_out()):
            self.buffer.set_res(i, memoryview(self.res[n]))

    def share(self, name: str, array: np.ndarray) -> None:
        """Read input ``name`` from ``array`` (e.g. another buffer's output)."""
        self.arg[name] = array
        self.buffer.set_arg(self.fn.name_in().index(name), memoryview(array))

    def __call__(self) -> None:
        self._eval()

    def stats(self) -> dict[str, Any]:
        """This evaluation's statistics (not those of an earlier call)."""
        return dict(self.buffer.stats())


@dataclass
class _QP:
    """One NLP's derivatives and the QP solver of its SQP step, as buffers."""

    derivs: _Buffers  # (x, p, lam_g) -> f, grad, g, jac, hess (upper triangle)
    qp: _Buffers  # the conic solver
    backup: _Buffers | None  # the second solver, reading the same arrays
    ds: _Buffers  # (x, p) -> the projection steps of the plan
    jac: sparse.csc_matrix  # shares its data with derivs.res["jac"]
    convexify: _Convexify
    build_s: float


def _stage_blocks(n_x: int, n_u: int, horizon: int) -> list[np.ndarray]:
    """Indices of z of each stage: (x_k, u_k) for k < N, x_N, and one per slack."""
    blocks = [np.r_[N_STATES * k + np.arange(N_STATES), n_x + N_CONTROLS * k
                    + np.arange(N_CONTROLS)] for k in range(horizon)]
    blocks.append(N_STATES * horizon + np.arange(N_STATES))
    blocks += [np.array([n_x + n_u + i]) for i in range(2 * (horizon + 1))]
    return blocks


class RTIPlanner(Planner):
    """The NMPC with one QP per control step; a drop-in for :class:`Planner`.

    Args:
        line, track, car, options, share: as for :class:`~racing_lib.nmpc.Planner`
            (``share`` may be an IPOPT planner or another RTI planner).
        rti: settings of the real-time iteration.
    """

    def __init__(self, line: Raceline, track: Track, car: VehicleParams,
                 options: NMPCOptions | None = None, share: Planner | None = None,
                 rti: RTIOptions | None = None):
        super().__init__(line, track, car, options, share)
        self.rti = rti or RTIOptions()
        self.qp_solves = 0  # SQP steps taken (the rest of .solves were IPOPT solves)
        self.full_solve = False  # set by the caller: the next solves are IPOPT's
        shared = getattr(share, "_qps", None) if isinstance(share, RTIPlanner) else None
        if shared is not None and share is not None and share.rti != self.rti:
            raise ValueError("an RTI planner can share the QPs of one with the same "
                             "RTIOptions only")
        self._qps: dict[int, _QP] = {} if shared is None else shared
        self._s_prev: np.ndarray | None = None
        self._s_for: np.ndarray | None = None  # the plan _s_prev belongs to
        self._step_buffer: _Buffers | None = None
        self._retried = False
        # Periodic grids of _reference, built once.
        line = self.line
        self._grid = np.r_[line.s, line.length]
        self._speed_ext = np.r_[line.speed, line.speed[0]]
        self._room_left_ext = np.r_[self._room_left, self._room_left[0]]
        self._room_right_ext = np.r_[self._room_right, self._room_right[0]]
        # The parent's shifts of a plan and its multipliers are permutations: found once
        # by shifting the indices themselves, then applied by indexing.
        n_z = self._n_x + self._n_u + 2 * (self.options.horizon + 1)
        self._perm_x = Planner._shifted_lam_x(self, np.arange(n_z, dtype=float)).astype(int)
        self._perm_g = Planner._shifted_lam_g(self, np.arange(self.lbg.size,
                                                             dtype=float)).astype(int)
        self._qp(0)

    @property
    def build_s(self) -> float:
        """Seconds spent building the NLPs and the QPs so far."""
        return super().build_s + sum(q.build_s for q in self._qps.values())

    def build_all(self) -> float:
        """Build the NLPs (for the IPOPT solves) and the QPs for every opponent count."""
        t0 = time.perf_counter()
        super().build_all()
        for m in range(self.options.max_opponents + 1):
            self._qp(m)
        return time.perf_counter() - t0

    # ----------------------------------------------------------------------------------
    def _qp(self, n_opponents: int) -> _QP:
        if n_opponents not in self._qps:
            self._qps[n_opponents] = self._build_qp(self._problem(n_opponents))
        return self._qps[n_opponents]

    def _build_qp(self, problem: _Problem) -> _QP:
        t0 = time.perf_counter()
        nlp = problem.nlp
        z, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
        lam_g = ca.SX.sym("lam_g", g.numel())
        hess = problem.hess_euler
        if hess is None:  # hessian="exact"
            lam_f = ca.SX.sym("lam_f")
            hess = ca.Function("nlp_hess_l", [z, p, lam_f, lam_g],
                               [ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), z)[0])],
                               ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        compiled = (compiled_derivatives(nlp, hess, f"nmpc{problem.n_opponents}")
                    if self.options.codegen else {})
        names_in, names_out = ["x", "p", "lam_g"], ["f", "grad", "g", "jac", "hess"]
        if compiled:
            # One Function around the compiled library: one call per step.
            zm, pm, lm = (ca.MX.sym(n, e.sparsity()) for n, e in (("x", z), ("p", p),
                                                               ("lam_g", lam_g)))
            fv, gr = compiled["grad_f"](zm, pm)
            gv, jv = compiled["jac_g"](zm, pm)
            hv = compiled["hess_lag"](zm, pm, 1.0, lm)
            derivs = ca.Function("rti_derivs", [zm, pm, lm], [fv, gr, gv, jv, hv],
                                 names_in, names_out)
        else:
            derivs = ca.Function("rti_derivs", [z, p, lam_g],
                                 [f, ca.gradient(f, z), g, ca.jacobian(g, z),
                                  hess(z, p, 1.0, lam_g)], names_in, names_out)
        convexify = _Convexify(derivs.sparsity_out(4), self.options.horizon, self._n_x,
                               self._n_u, self.rti.eigen_floor, self.rti.convexify == "mirror")
        a_sparsity = derivs.sparsity_out(3)

        def conic(name: str, extra: dict[str, Any]) -> ca.Function:
            options = {**_QUIET.get(name, {}), "error_on_fail": False, **extra}
            return ca.conic(f"rti{problem.n_opponents}_{name}", name,
                            {"h": convexify.sparsity, "a": a_sparsity}, options)

        d, q = _Buffers(derivs), _Buffers(conic(self.rti.qpsol, self.rti.qpsol_options))
        q.share("g", d.res["grad"])  # the QP reads the gradient and Jacobian in place
        q.share("a", d.res["jac"])
        backup = None
        if self.rti.backup_qpsol is not None:
            backup = _Buffers(conic(self.rti.backup_qpsol, {}))
            for name, array in q.arg.items():
                backup.share(name, array)
        jac = sparse.csc_matrix((d.res["jac"], np.asarray(a_sparsity.row()),
                                 np.asarray(a_sparsity.colind())), shape=a_sparsity.shape)
        jac.data = d.res["jac"]  # a view: updated by every evaluation
        return _QP(d, q, backup, _Buffers(problem.ds_of), jac, convexify, time.perf_counter() - t0)

    # ----------------------------------------------------------------------------------
    def solve(self, state: Any, s0: float, u_prev: Any = (0.0, 0.0),
              opponents: list[Opponent] | None = None, alpha_cd: Any = None,
              guess: np.ndarray | None = None) -> Plan:
        """One SQP step from the shifted previous plan (see :meth:`Planner.solve` for
        the arguments); the parent's IPOPT solve when there is no previous plan with
        multipliers to iterate from, or when ``guess`` is given."""
        if (self.full_solve or guess is not None or self._z_prev is None
                or self._lam_prev is None):
            plan = super().solve(state, s0, u_prev, opponents, alpha_cd, guess)
            self._s_prev, self._s_for = plan.s, self._z_prev
            return plan
        t0 = time.perf_counter()
        opt = self.options
        N = opt.horizon
        state, u_prev, opponents, alpha_cd = self._arguments(state, u_prev, opponents,
                                                             alpha_cd)
        qp = self._qp(len(opponents))
        z_prev = self._z_prev
        z0 = self._shifted(z_prev, state)
        if self._s_for is z_prev and self._s_prev is not None:
            # The previous plan's own projections, one stage on: no new projection needed.
            s_prev = self._s_prev
            s_guess = np.concatenate(([s0], s_prev[2:], [2 * s_prev[-1] - s_prev[-2]]))
        else:  # the warm start was set from outside (Algorithm 1's winning candidate)
            s_guess = self._s_guess(z0, s0)
        p = self._parameters(state, u_prev, s_guess, alpha_cd, opponents)
        lam_x = self._shifted_lam_x(self._lam_prev[0])
        lam_g = self._shifted_lam_g(self._lam_prev[1])
        z = z0
        self._retried = False
        status, ok, cost = "", True, float("nan")
        for _ in range(self.rti.iterations):
            z, lam_x, lam_g, status, ok, cost = self._sqp_step(qp, z, p, lam_x, lam_g)
            if not ok:
                break
        if not ok:
            z = self._shifted(z_prev, state)
        qp.ds.arg["i0"][:] = z
        qp.ds.arg["i1"][:] = p
        qp.ds()
        s = s_guess + qp.ds.res["o0"]
        X = z[:self._n_x].reshape(N + 1, N_STATES)
        U = z[self._n_x:self._n_x + self._n_u].reshape(N, N_CONTROLS)
        self.solves += 1
        self.qp_solves += 1
        if ok:
            self.adopt(z, (lam_x, lam_g))
        else:
            self.failures += 1
            self.failed_in_row += 1
            self._z_prev, self._lam_prev = z, None  # the shifted plan; next: IPOPT
        self._s_prev, self._s_for = s, self._z_prev
        return Plan(u=U[0].copy(), states=X, inputs=U, s=s, success=ok, status=status,
                    solve_s=time.perf_counter() - t0, iterations=self.rti.iterations,
                    cost=cost, retried=self._retried)

    def _sqp_step(self, qp: _QP, z0: np.ndarray, p: np.ndarray, lam_x: np.ndarray,
                  lam_g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, str,
                                              bool, float]:
        """One QP at z0: (z, lam_x, lam_g, status, ok, the QP model's cost)."""
        d, q = qp.derivs, qp.qp
        d.arg["x"][:] = z0
        d.arg["p"][:] = p
        d.arg["lam_g"][:] = lam_g
        d()
        g0 = d.res["g"]
        qp.convexify(d.res["hess"], out=q.arg["h"])
        a = q.arg
        np.subtract(self.lbg, g0, out=a["lba"])
        np.subtract(self.ubg, g0, out=a["uba"])
        lbx, ubx = self.bounds(z0[:N_STATES])  # stage 0 of z0 is the measured state
        np.subtract(lbx, z0, out=a["lbx"])
        np.subtract(ubx, z0, out=a["ubx"])
        a["x0"][:] = 0.0
        a["lam_x0"][:] = lam_x
        a["lam_a0"][:] = lam_g
        result = self._solve_qp(qp, q)
        if not result[3] and qp.backup is not None:
            # The same QP (the same arrays) with the second solver; counted as a retry.
            self.retries += 1
            self._retried = True
            again = self._solve_qp(qp, qp.backup)
            result = (*again[:2], f"{result[2]} -> {again[2]}", again[3])
        dz, q_out, status, ok = result
        cost = float(d.res["f"][0] + q_out["cost"][0]) if ok else float("nan")
        return (z0 + dz, q_out["lam_x"].copy(), q_out["lam_a"].copy(), f"RTI_{status}", ok,
                cost)

    def _solve_qp(self, qp: _QP, q: _Buffers) -> tuple[np.ndarray, dict[str, np.ndarray],
                                                     str, bool]:
        """Solve the QP in q's arrays: (dz, the outputs, status, ok)."""
        a = q.arg
        q()
        stats = q.stats()  # this solve's own status, never a previous one's
        status = str(stats.get("return_status", "unknown"))
        dz = q.res["x"].copy()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(dz)))
        if ok:
            # The solver's word is checked: the step must satisfy the linearised rows.
            row = qp.jac @ dz
            violation = max(float(np.max(a["lba"] - row)), float(np.max(row - a["uba"])),
                            float(np.max(a["lbx"] - dz)), float(np.max(dz - a["ubx"])), 0.0)
            if violation > self.rti.max_violation:
                ok, status = False, f"{status} but the linearised rows are violated"
        return dz, q.res, status, ok

    def _shifted(self, z: np.ndarray, state: np.ndarray) -> np.ndarray:
        """:meth:`Planner._shifted` by indexing (the same numbers)."""
        out = z[self._perm_x]
        N, nx = self.options.horizon, self._n_x
        u_last = out[nx + N_CONTROLS * (N - 1):nx + N_CONTROLS * N]
        out[N_STATES * N:nx] = self._step_numeric(z[N_STATES * N:nx], u_last)
        out[:N_STATES] = state
        return out

    def _shifted_lam_x(self, lam: np.ndarray) -> np.ndarray:
        return lam[self._perm_x]

    def _shifted_lam_g(self, lam: np.ndarray) -> np.ndarray:
        return lam[self._perm_g]

    def _step_numeric(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        # The parent's RK4 step, through a buffer (it is in every shift of the plan).
        if self._step_buffer is None:
            self._step_buffer = _Buffers(model(self.car).step_function(
                self.options.dt, self.options.substeps))
        b = self._step_buffer
        b.arg["x"][:] = x
        b.arg["u"][:] = u
        b.arg["alpha_cd"][:] = 1.0
        b()
        return b.res["x_next"].copy()

    def _reference(self, s: np.ndarray) -> np.ndarray:
        """:meth:`Planner._reference` with the spline evaluated once per derivative
        order for all points (the same numbers; a third of the time)."""
        line, n, h = self.line, len(s), 1.0
        ss = np.mod(s, line.length)
        at = np.concatenate((ss, np.mod(ss + h, line.length), np.mod(ss - h, line.length)))
        c0, c1, c2 = line._spline(ss), line._spline(at, 1), line._spline(at, 2)
        kappa = (c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0]) / np.hypot(c1[:, 0], c1[:, 1]) ** 3
        grid = self._grid
        v = np.interp(at, grid, self._speed_ext)
        rl = np.interp(at, grid, self._room_left_ext)
        rr = np.interp(at, grid, self._room_right_ext)

        def slope(values: np.ndarray) -> np.ndarray:
            return (values[n:2 * n] - values[2 * n:]) / (2 * h)

        return np.vstack([c0.T, c1[:n].T, c2[:n].T, np.arctan2(c1[:n, 1], c1[:n, 0]),
                          kappa[:n], slope(kappa), v[:n], slope(v), rl[:n], slope(rl),
                          rr[:n], slope(rr)])

    def reset(self) -> None:
        """Forget the warm start (the next solve is the full IPOPT one)."""
        super().reset()
        self._s_prev = self._s_for = None


class _Convexify:
    """The Lagrangian Hessian (its upper triangle, as the NLP gives it) made positive
    definite, as the values of the QP's Hessian pattern.

    The Hessian of Eq. 10 couples the variables of one stage, (x_k, u_k), and links
    stages only through the input-rate terms (u_{k-1}, u_k). Those links go into a
    diagonally dominant part (positive semi-definite by Gershgorin's theorem); what is
    left is block diagonal, and each block gets its eigenvalues clipped from below. A
    Hessian whose blocks are convex already is returned unchanged. Everything is
    gathered through index arrays built once, so a call costs a batched 8 x 8 eigh.
    """

    def __init__(self, upper: ca.Sparsity, horizon: int, n_x: int, n_u: int, floor: float,
                 mirror: bool = False):
        n = upper.size1()
        self.floor, self.mirror = floor, mirror
        blocks = _stage_blocks(n_x, n_u, horizon)
        block_of = np.empty(n, dtype=int)
        for b, idx in enumerate(blocks):
            block_of[idx] = b
        hr, hc = (np.asarray(a) for a in upper.get_triplet())
        nnz = len(hr)
        at_upper = np.full((n, n), nnz)  # nnz: a slot that reads as zero
        at_upper[hr, hc] = np.arange(nnz)
        at_upper[hc, hr] = np.arange(nnz)
        off = block_of[hr] != block_of[hc]
        self.off, self.off_r, self.off_c = np.nonzero(off)[0], hr[off], hc[off]
        # The QP's pattern: full stage blocks, the couplings (both triangles), diagonal.
        pairs = [(i, j) for idx in blocks for i in idx for j in idx]
        pairs += list(zip(self.off_r, self.off_c, strict=True))
        pairs += list(zip(self.off_c, self.off_r, strict=True))
        rows, cols = (np.array(a) for a in zip(*pairs, strict=True))
        self.sparsity = ca.Sparsity.triplet(n, n, rows.tolist(), cols.tolist())
        qr, qc = (np.asarray(a) for a in self.sparsity.get_triplet())
        self.nnz = len(qr)
        at = np.full((n, n), -1)
        at[qr, qc] = np.arange(self.nnz)
        self.n = n
        # Stage blocks (x_k, u_k), 8 x 8, and x_N padded to 8 with two dummies (a 1 on
        # their diagonal): one batched eigh for all of them.
        stage = np.array(blocks[:horizon] + [np.r_[blocks[horizon], -1, -1]])
        self.stage = stage
        self.slack = np.concatenate(blocks[horizon + 1:])
        one = nnz + 1  # the slot of v that reads as one
        get = at_upper[stage[:, :, None], stage[:, None, :]]
        put = at[stage[:, :, None], stage[:, None, :]]
        pad = (stage[:, :, None] < 0) | (stage[:, None, :] < 0)
        get[pad] = nnz
        put[pad] = self.nnz  # a scratch slot after the real ones
        pad_diag = (stage < 0)[:, :, None] & np.eye(8, dtype=bool)[None]
        get[pad_diag] = one
        self.get_stage, self.put_stage = get, put.ravel()
        self.get_slack, self.put_slack = at_upper[self.slack, self.slack], at[self.slack,
                                                                             self.slack]
        self.put_off_u, self.put_off_l = at[self.off_r, self.off_c], at[self.off_c, self.off_r]
        self.put_diag = at[np.arange(n), np.arange(n)]
        self._v = np.zeros(nnz + 2)
        self._v[one] = 1.0
        self._out = np.zeros(self.nnz + 1)
        self._diag = np.arange(8)

    def _eig(self, w: np.ndarray) -> np.ndarray:
        # Clipped: a negative curvature becomes the floor; mirrored: its magnitude.
        return np.maximum(np.abs(w) if self.mirror else w, self.floor)

    def __call__(self, upper: np.ndarray, out: np.ndarray) -> None:
        """The convexified Hessian's nonzeros into ``out``, for the upper-triangle
        nonzeros ``upper``."""
        v = self._v
        v[:-2] = upper
        coupling = v[self.off]
        # n + 1 entries: index -1 (a dummy) reads as no coupling.
        dominant = (np.bincount(self.off_r, np.abs(coupling), self.n + 1)
                    + np.bincount(self.off_c, np.abs(coupling), self.n + 1))
        full = self._out
        full[:] = 0.0
        full[self.put_off_u] = coupling
        full[self.put_off_l] = coupling
        full[self.put_diag] = dominant[:-1]
        B = v[self.get_stage]
        d = self._diag
        B[:, d, d] -= dominant[self.stage]
        w, q = np.linalg.eigh(B)
        full[self.put_stage] += ((q * self._eig(w)[:, None, :])
                                 @ np.swapaxes(q, 1, 2)).ravel()
        full[self.put_slack] += np.maximum(v[self.get_slack] - dominant[self.slack],
                                           self.floor)
        out[:] = full[:-1]


class RTIOvertakingPlanner(OvertakingPlanner):
    """Algorithm 1 (:class:`racing_lib.overtaking.OvertakingPlanner`) on RTI planners.

    The two candidates of a decision are the full IPOPT solves of their initial
    trajectories (an RTI step from a pure-pursuit guess would be one QP from far away);
    every other step, the stored side and the straight one, is one QP.
    """

    def __init__(self, line: Raceline, track: Track, car: VehicleParams,
                 options: NMPCOptions | None = None,
                 overtaking: OvertakingOptions | None = None, rti: RTIOptions | None = None):
        if overtaking is not None and overtaking.parallel:
            raise ValueError("the RTI planner runs Algorithm 1's candidates in-process only")
        super().__init__(line, track, car, options, overtaking)
        self.rti = rti or RTIOptions()
        ipopt_main = self.main
        self.main = RTIPlanner(line, track, car, self.options, share=ipopt_main, rti=self.rti)

    def step(self, state: Any, s0: float, u_prev: Any, opponents: list[Opponent],
             ids: list[int] | None = None, alpha_cd: Any = None,
             verify: Callable[[np.ndarray], bool] | None = None) -> Decision:
        """Algorithm 1's step (see :meth:`OvertakingPlanner.step`), with the main
        planner's full solve while a target is in the vicinity (if the RTI options
        ask for it)."""
        main = self.main
        assert isinstance(main, RTIPlanner)
        main.full_solve = False
        x = np.asarray(state, dtype=float).ravel()
        planned = main.planned_states(x) if self.rti.full_solve_near_target else None
        if planned is not None:
            # The same test as Algorithm 1's, on the same shifted plan.
            in_view = [opponents[i] for i in self.in_view(x, opponents)]
            if in_view:
                main.full_solve = closest_in_vicinity(
                    planned[:self.options.horizon, :2], in_view, self.options.dt,
                    self.overtaking.vicinity) is not None
        return super().step(state, s0, u_prev, opponents, ids, alpha_cd, verify)

    def _candidate_planner(self, side: str) -> Planner:
        if side not in self._candidates:
            self._candidates[side] = RTIPlanner(self.line, self.track, self.car,
                                                self.options, share=self.main, rti=self.rti)
        return self._candidates[side]


def race(line: Raceline, track: Track, car: VehicleParams, opponents: list[OpponentSpec],
         laps: int = 1, options: NMPCOptions | None = None,
         overtaking: OvertakingOptions | None = None, rti: RTIOptions | None = None,
         **kwargs: Any) -> RaceLog:
    """:func:`racing_lib.simulation.race` with Algorithm 1 on RTI planners
    (:class:`RTIOvertakingPlanner`); the same scenario, physics and bookkeeping.
    ``kwargs`` go to ``simulation.race``."""
    options = options or NMPCOptions()
    planner = RTIOvertakingPlanner(line, track, car, options, overtaking, rti)
    return simulation.race(line, track, car, opponents, laps, options, overtaking,
                           planner=planner, **kwargs)
