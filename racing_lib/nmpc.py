"""The local NMPC of paper Sec. IV-B (Eq. 10): one problem that plans and controls.

    min  sum_k  -k_pt C_pt + k_ot C_ot + k_dt C_dt + k_st C_st  (+ input-rate and slack terms)
    s.t. theta_0 = theta_start, theta_{k+1} = F(theta_k, u_k) (RK4 of Eq. 1), theta_k in X_l

Built once per configuration with CasADi (multiple shooting, N = 25 steps of 0.04 s, a
one-second horizon as in the paper) and solved warm-started with IPOPT at every step.

- The raceline of :mod:`racing_lib.raceline` is the reference: its B-spline interpolants
  and the projection P (Eq. 5, r Newton steps from a warm start given as a parameter)
  are part of the CasADi graph.
- Track limits (the admissible set X_l) are bounds on the signed distance from the
  raceline between the left and right boundaries, softened by a penalised slack so that
  a start outside them does not make the problem infeasible.
- The raceline's speed is the car's "target velocity" (the paper's V_x, V_y columns): a
  soft upper bound, so that the one-second horizon never runs into a corner faster than
  the car can brake for it.
- The drafting factor alpha_cd is a parameter per stage (the simulator computes it from
  the predicted gaps), so the planner's model feels the tow it will get.
- ``cost="contouring"`` replaces C_pt by the contouring formulation of Liniger et al.,
  with the same solver and constraints.

When IPOPT fails or misses its iteration limit the planner returns the shifted previous
plan, marks the result, and counts it (:attr:`Planner.failures`); the caller never sees
an exception from the solver.

Status (work in progress, issue 4). Measured with the defaults, one flying lap from the
raceline at s = 0, plant with 4 RK4 sub-steps, on a 2-core machine:

    track cost       lap [s] raceline [s] distance [m] violations failures solve [ms]
    ims   paper        47.88   46.43       3996.4          0         0    38 / 101
    ims   contouring   47.91   46.43       3999.7          0         0    38 / 44
    road  paper        71.69   69.50       4192.0          0         0    44 / 75
    road  contouring   72.91   69.50       4197.4         20         0    49 / 92

(solve: median / p95; violations: control steps with the car's edge beyond the track's)

Not yet done: the 15 ms median (the Hessian of 25 RK4 stages costs about 3 ms per IPOPT
iteration interpreted), starts off the raceline, a CSV track, and the chapter. Hence
``racing-lib lap`` stays disabled.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from racing_lib import costs
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline
from racing_lib.track import Track
from racing_lib.vehicle import N_CONTROLS, N_STATES, forces, model, rk4

COSTS = ("paper", "contouring")


@dataclass(frozen=True)
class NMPCOptions:
    """Settings of the planner.

    Attributes:
        horizon: number of steps N.
        dt: step [s] (the paper: 25 Hz, a 1 s horizon).
        cost: "paper" (C_pt) or "contouring" (Liniger et al.).
        weights: cost weights.
        projection_iterations: r of the projection P (the paper: 3).
        max_opponents: opponents the problem has room for.
        substeps: RK4 sub-steps per step in the prediction model.
        speed_margin: the target speed as a fraction of the raceline's [-]; 3 % below
            leaves the one-second horizon a margin for braking zones (with 1.0 IPOPT
            stalls there now and then).
        rate_weight: weight of (d delta / dt)^2 [s^2/rad^2] and of (dD)^2.
        slack_weight: linear and quadratic weight of track-limit slack.
        max_iter: IPOPT iteration limit per solve.
        tol: IPOPT tolerance.
        ipopt: further IPOPT options, overriding the defaults.
    """

    horizon: int = 25
    dt: float = 0.04
    cost: str = "paper"
    weights: costs.CostWeights = field(default_factory=costs.CostWeights)
    projection_iterations: int = 3
    max_opponents: int = 3
    substeps: int = 1
    speed_margin: float = 0.97
    rate_weight: float = 2.0
    slack_weight: float = 1e3
    max_iter: int = 80
    tol: float = 1e-4
    ipopt: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.cost not in COSTS:
            raise ValueError(f"NMPCOptions.cost must be one of {COSTS}, got {self.cost!r}")
        if self.horizon < 2 or self.dt <= 0 or self.substeps < 1:
            raise ValueError("NMPCOptions: horizon >= 2, dt > 0 and substeps >= 1 needed")
        if self.projection_iterations < 1 or self.max_opponents < 0:
            raise ValueError("NMPCOptions: projection_iterations >= 1, max_opponents >= 0")


@dataclass
class Opponent:
    """An opponent as the planner sees it: pose, speed and size (constant-speed forecast)."""

    x: float
    y: float
    phi: float
    speed: float
    length: float = 4.9
    width: float = 1.93

    def forecast(self, horizon: int, dt: float) -> np.ndarray:
        """(horizon + 1, 4) predicted x, y, phi, speed, driving straight at its speed."""
        t = np.arange(horizon + 1) * dt
        return np.column_stack([self.x + self.speed * t * np.cos(self.phi),
                                self.y + self.speed * t * np.sin(self.phi),
                                np.full_like(t, self.phi), np.full_like(t, self.speed)])


@dataclass
class Plan:
    """One solve: the first input to apply and the planned trajectory."""

    u: np.ndarray  # (2,) first input
    states: np.ndarray  # (N + 1, 6)
    inputs: np.ndarray  # (N, 2)
    s: np.ndarray  # (N + 1,) projections of the planned states on the raceline [m]
    success: bool
    status: str
    solve_s: float
    iterations: int
    cost: float


_FAR = 1e5  # where an absent opponent is parked [m]
_N_REF = 15  # rows of the local raceline model per stage


def _room(line: Raceline, track: Track, car: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Room left and right of the raceline to the track edges, less half the car [m]."""
    s_track, n_line = track.project(line.x, line.y)
    pt = track.interpolate(s_track)
    half = 0.5 * car.width
    return pt.w_left - n_line - half, pt.w_right + n_line - half


class Planner:
    """The NMPC, built once for a raceline, a track and a car; :meth:`solve` each step."""

    def __init__(self, line: Raceline, track: Track, car: VehicleParams,
                 options: NMPCOptions | None = None):
        self.line, self.track, self.car = line, track, car
        self.options = opt = options or NMPCOptions()
        self.failures = 0
        self.solves = 0
        self._previous: Plan | None = None
        N, M, w = opt.horizon, opt.max_opponents, opt.weights
        room_left, room_right = _room(line, track, car)
        if np.any(room_left < 0) or np.any(room_right < 0):
            raise ValueError("the raceline leaves less than half a car width to the edge")
        self._room_left, self._room_right = room_left, room_right

        X = ca.SX.sym("X", N_STATES, N + 1)
        U = ca.SX.sym("U", N_CONTROLS, N)
        slack = ca.SX.sym("slack", N + 1)  # track limits
        vslack = ca.SX.sym("vslack", N + 1)  # speed over the raceline's
        x0 = ca.SX.sym("x0", N_STATES)
        u_prev = ca.SX.sym("u_prev", N_CONTROLS)
        # The raceline near each stage's warm start s_k, as a local Taylor model (numbers
        # filled in by solve()): position and its two s-derivatives, heading, curvature and
        # its slope, speed and its slope, room to the edges and their slopes.
        ref = ca.SX.sym("ref", _N_REF, N + 1)
        alpha_cd = ca.SX.sym("alpha_cd", N)
        opp = ca.SX.sym("opp", 4 * M, N + 1)  # per opponent: x, y, phi, speed
        opp_size = ca.SX.sym("opp_size", 2 * M)  # length, width

        xs, us, a_cd = ca.SX.sym("x", N_STATES), ca.SX.sym("u", N_CONTROLS), ca.SX.sym("a")
        step = ca.Function("F", [xs, us, a_cd],
                           [rk4(model(car).ode, xs, us, a_cd, opt.dt, opt.substeps)])

        g, lbg, ubg = [X[:, 0] - x0], [0.0] * N_STATES, [0.0] * N_STATES
        J = 0
        s_proj = []
        half_l, half_w = 0.5 * car.length, 0.5 * car.width
        sensors = [(half_l, 0.0), (half_l, half_w), (half_l, -half_w), (0.0, half_w),
                   (0.0, -half_w), (-half_l, half_w), (-half_l, -half_w)]
        for k in range(N + 1):
            xk = X[:, k]
            px, py, phi, vx, vy = xk[0], xk[1], xk[2], xk[3], xk[4]
            r_ = ref[:, k]
            c0, c1, c2 = r_[0:2], r_[2:4], r_[4:6]
            # P of Eq. 5: r Newton steps on the local model, from the warm start (ds = 0).
            ds = 0
            for _ in range(opt.projection_iterations):
                c = c0 + c1 * ds + 0.5 * c2 * ds**2
                d1 = c1 + c2 * ds
                e = c - ca.vertcat(px, py)
                ds = ds - ca.dot(e, d1) / (ca.dot(d1, d1) + ca.dot(e, c2))
            s_proj.append(ds)
            c = c0 + c1 * ds + 0.5 * c2 * ds**2
            t = c1 + c2 * ds
            tn = ca.sqrt(ca.dot(t, t))
            cx, cy, tx, ty = c[0], c[1], t[0], t[1]
            lateral = (tx * (py - cy) - ty * (px - cx)) / tn  # signed D_k, left positive
            lag = (tx * (px - cx) + ty * (py - cy)) / tn
            line_heading = r_[6] + r_[7] * ds
            line_curv = r_[7] + r_[8] * ds
            line_speed = r_[9] + r_[10] * ds
            room_l, room_r = r_[11] + r_[12] * ds, r_[13] + r_[14] * ds
            # X_l: between the boundaries, softened.
            g += [lateral - room_l - slack[k], lateral + room_r + slack[k]]
            lbg += [-ca.inf, 0.0]
            ubg += [0.0, ca.inf]
            speed = ca.sqrt(vx**2 + vy**2)
            g.append(speed - opt.speed_margin * line_speed - vslack[k])
            lbg.append(-ca.inf)
            ubg.append(0.0)
            J += opt.slack_weight * (slack[k] + slack[k] ** 2) + 10.0 * (vslack[k] ** 2)
            if k == 0:
                continue
            progress = costs.progress_reward(speed, phi, line_heading, line_curv, lateral)
            if opt.cost == "paper":
                J += -w.k_pt * progress * opt.dt
            else:
                plain = speed * ca.cos(phi - line_heading)
                J += costs.contouring_cost(lateral, lag, plain, w) * opt.dt
            for i in range(M):
                ox, oy, ophi, ov = (opp[4 * i + j, k] for j in range(4))
                length, width = opp_size[2 * i], opp_size[2 * i + 1]
                v_rel = ca.sqrt((vx * ca.cos(phi) - ov * ca.cos(ophi)) ** 2
                                + (vx * ca.sin(phi) - ov * ca.sin(ophi)) ** 2 + 1e-2)
                for sx, sy in sensors:
                    wx = px + sx * ca.cos(phi) - sy * ca.sin(phi)
                    wy = py + sx * ca.sin(phi) + sy * ca.cos(phi)
                    dx, dy = costs.to_frame(wx, wy, ox, oy, ophi)
                    J += w.k_ot * costs.opponent_cost(dx, dy, v_rel, length, width, w) * opt.dt
                dx, dy = costs.to_frame(px, py, ox, oy, ophi)
                J += w.k_dt * costs.drafting_cost(dx, dy, w) * opt.dt
        for k in range(N):
            uk = U[:, k]
            g.append(X[:, k + 1] - step(X[:, k], uk, alpha_cd[k]))
            lbg += [0.0] * N_STATES
            ubg += [0.0] * N_STATES
            fo = forces(X[3, k], X[4, k], X[5, k], uk[0], uk[1], car, alpha_cd[k])
            J += w.k_st * costs.slip_cost(fo["alpha_F"], fo["alpha_R"], w) * opt.dt
            du = uk - (u_prev if k == 0 else U[:, k - 1])
            g.append(du[0])
            lbg.append(-car.delta_rate_max * opt.dt)
            ubg.append(car.delta_rate_max * opt.dt)
            J += opt.rate_weight * ((du[0] / opt.dt) ** 2 * 0.01 + du[1] ** 2)

        self._n_g = len(lbg)
        z = ca.vertcat(ca.vec(X), ca.vec(U), slack, vslack)
        p = ca.vertcat(x0, u_prev, ca.vec(ref), alpha_cd, ca.vec(opp), opp_size)
        nlp = {"x": z, "p": p, "f": J, "g": ca.vertcat(*g)}
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": opt.max_iter, "tol": opt.tol,
                 "acceptable_tol": 1e-2, "acceptable_iter": 3, "mu_strategy": "adaptive",
                 "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                 "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-3,
                 "linear_solver": "mumps", **opt.ipopt}
        t0 = time.perf_counter()
        self.solver = ca.nlpsol("nmpc", "ipopt", nlp, {"print_time": False, "ipopt": ipopt})
        self.build_s = time.perf_counter() - t0
        self._ds_of = ca.Function("ds_of", [z, p], [ca.vertcat(*s_proj)])
        self.lbg, self.ubg = np.array(lbg, dtype=float), np.array(ubg, dtype=float)
        big = 1e3
        lbx = np.r_[np.tile([-1e6, -1e6, -1e6, 1.0, -big, -big], N + 1),
                    np.tile([-car.delta_max, -1.0], N), np.zeros(2 * (N + 1))]
        ubx = np.r_[np.tile([1e6, 1e6, 1e6, 150.0, big, big], N + 1),
                    np.tile([car.delta_max, 1.0], N), np.full(2 * (N + 1), np.inf)]
        self.lbx, self.ubx = lbx, ubx
        self._n_x = N_STATES * (N + 1)
        self._z_prev: np.ndarray | None = None
        self._lam_prev: tuple[np.ndarray, np.ndarray] | None = None

    # ----------------------------------------------------------------------------------
    def _parameters(self, state: np.ndarray, u_prev: np.ndarray, s_guess: np.ndarray,
                    alpha_cd: np.ndarray, opponents: list[Opponent]) -> np.ndarray:
        opt = self.options
        N, M = opt.horizon, opt.max_opponents
        opp = np.zeros((4 * M, N + 1))
        size = np.tile([self.car.length, self.car.width], M).astype(float)
        for i in range(M):
            if i < len(opponents):
                opp[4 * i:4 * i + 4] = opponents[i].forecast(N, opt.dt).T
                size[2 * i:2 * i + 2] = opponents[i].length, opponents[i].width
            else:
                opp[4 * i] = _FAR
                opp[4 * i + 1] = _FAR
        return np.r_[state, u_prev, self._reference(s_guess).ravel("F"), alpha_cd,
                     opp.ravel("F"), size]

    def _reference(self, s: np.ndarray) -> np.ndarray:
        """The local Taylor model of the raceline at the arc lengths s: (_N_REF, len(s))."""
        line = self.line
        ss = np.mod(s, line.length)
        c0, c1, c2 = line._spline(ss), line._spline(ss, 1), line._spline(ss, 2)
        heading = np.arctan2(c1[:, 1], c1[:, 0])
        kappa = line.curvature_at(ss)
        h = 1.0
        dkappa = (line.curvature_at(ss + h) - line.curvature_at(ss - h)) / (2 * h)
        v = line.speed_at(ss)
        dv = (line.speed_at(ss + h) - line.speed_at(ss - h)) / (2 * h)
        grid = np.r_[line.s, line.length]

        def periodic(values: np.ndarray, at: np.ndarray) -> np.ndarray:
            return np.interp(np.mod(at, line.length), grid, np.r_[values, values[0]])

        rl, rr = periodic(self._room_left, ss), periodic(self._room_right, ss)
        drl = (periodic(self._room_left, ss + h) - periodic(self._room_left, ss - h)) / (2 * h)
        drr = (periodic(self._room_right, ss + h) - periodic(self._room_right, ss - h)) / (2 * h)
        return np.vstack([c0.T, c1.T, c2.T, heading, kappa, dkappa, v, dv, rl, drl, rr, drr])

    def initial_guess(self, state: np.ndarray, s0: float, u_prev: np.ndarray) -> np.ndarray:
        """A trajectory along the raceline from the car's projection at its speed."""
        opt, line = self.options, self.line
        N = opt.horizon
        v = max(float(np.hypot(state[3], state[4])), 1.0)
        s = s0 + v * opt.dt * np.arange(N + 1)
        pos = line.position(s)
        heading = np.interp(np.mod(s, line.length), line.s, line.heading)
        # Keep the heading continuous with the car's.
        heading += 2 * np.pi * np.round((state[2] - heading[0]) / (2 * np.pi))
        X = np.column_stack([pos, heading, np.full(N + 1, v), np.zeros(N + 1),
                             v * line.curvature_at(s)])
        X[0] = state
        U = np.tile(u_prev, (N, 1))
        return np.r_[X.ravel(), U.ravel(), np.zeros(2 * (N + 1))]

    def _s_guess(self, z: np.ndarray, s0: float) -> np.ndarray:
        N = self.options.horizon
        X = z[:self._n_x].reshape(N + 1, N_STATES)
        s = np.empty(N + 1)
        s[0] = s0
        for k in range(1, N + 1):  # each from the one before, so the chain never jumps
            s[k] = float(self.line.project(X[k, 0], X[k, 1], iterations=4,
                                           s_guess=s[k - 1]))
        return s

    def solve(self, state: Any, s0: float, u_prev: Any = (0.0, 0.0),
              opponents: list[Opponent] | None = None, alpha_cd: Any = None,
              guess: np.ndarray | None = None) -> Plan:
        """Plan from ``state`` whose projection on the raceline is about ``s0`` [m].

        Args:
            state: [X, Y, phi, v_x, v_y, r] now.
            s0: the car's arc length on the raceline (warm start of P), in [0, L).
            u_prev: the input applied last (for the rate limit).
            opponents: detected opponents (at most ``max_opponents`` are used).
            alpha_cd: drafting factor per stage (default 1: no tow).
            guess: an initial trajectory (``z`` layout) instead of the shifted last plan.
        """
        opt = self.options
        N = opt.horizon
        state = np.asarray(state, dtype=float).ravel()
        u_prev = np.asarray(u_prev, dtype=float).ravel()
        opponents = list(opponents or [])[:opt.max_opponents]
        alpha_cd = np.ones(N) if alpha_cd is None else np.asarray(alpha_cd, float).ravel()
        if guess is not None:
            z0 = np.asarray(guess, dtype=float)
        elif self._z_prev is not None:
            z0 = self._shifted(self._z_prev, state)
        else:
            z0 = self.initial_guess(state, s0, u_prev)
        z0 = z0.copy()
        z0[:N_STATES] = state
        s_guess = self._s_guess(z0, s0)
        self._s_guess_last = s_guess
        p = self._parameters(state, u_prev, s_guess, alpha_cd, opponents)
        kwargs: dict[str, Any] = {}
        if self._lam_prev is not None and guess is None:
            kwargs = {"lam_x0": self._lam_prev[0], "lam_g0": self._lam_prev[1]}
        t0 = time.perf_counter()
        sol = self.solver(x0=z0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg,
                          ubg=self.ubg, **kwargs)
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        self.solves += 1
        status = str(stats["return_status"])
        success = bool(stats["success"]) or status == "Solved_To_Acceptable_Level"
        z = np.asarray(sol["x"]).ravel()
        if not success or not np.all(np.isfinite(z)):
            self.failures += 1
            fallback = self._shifted(self._z_prev, state) if self._z_prev is not None else z0
            # Keep shifting the last good plan as the warm start; drop its multipliers.
            self._z_prev = fallback if self._z_prev is not None else None
            self._lam_prev = None
            return self._plan(fallback, p, False, status, elapsed, stats, float("nan"))
        self._z_prev = z
        self._lam_prev = (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        return self._plan(z, p, True, status, elapsed, stats, float(sol["f"]))

    def _plan(self, z: np.ndarray, p: np.ndarray, success: bool, status: str, elapsed: float,
              stats: dict[str, Any], cost: float) -> Plan:
        N = self.options.horizon
        X = z[:self._n_x].reshape(N + 1, N_STATES)
        U = z[self._n_x:self._n_x + N_CONTROLS * N].reshape(N, N_CONTROLS)
        s = self._s_guess_last + np.asarray(self._ds_of(z, p)).ravel()
        return Plan(u=U[0].copy(), states=X, inputs=U, s=s, success=success, status=status,
                    solve_s=elapsed, iterations=int(stats.get("iter_count", -1)), cost=cost)

    def _shifted(self, z: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The last plan moved one step on: the warm start and the fallback."""
        N = self.options.horizon
        X = z[:self._n_x].reshape(N + 1, N_STATES).copy()
        U = z[self._n_x:self._n_x + N_CONTROLS * N].reshape(N, N_CONTROLS).copy()
        X = np.vstack([X[1:], X[-1:]])
        X[-1] = np.asarray(self._step_numeric(X[-2], U[-1])).ravel()
        U = np.vstack([U[1:], U[-1:]])
        X[0] = state
        rest = z[self._n_x + N_CONTROLS * N:]
        return np.r_[X.ravel(), U.ravel(), np.zeros_like(rest)]

    def _step_numeric(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return model(self.car).step(x, u, self.options.dt, self.options.substeps)

    def reset(self) -> None:
        """Forget the warm start (e.g. after the car was moved)."""
        self._z_prev, self._lam_prev = None, None
