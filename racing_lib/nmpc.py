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
an exception from the solver. From the second failure in a row on
(``NMPCOptions.recovery_after``) the input is the plain raceline driver's of
:mod:`racing_lib.tracking` instead of the stale plan's (counted in
:attr:`Planner.recoveries`), and the next solve starts afresh from the raceline.

Speed (interpreted CasADi, IPOPT with MUMPS). The exact Hessian of 25 RK4 steps is
about 340k SX instructions, 3 ms per IPOPT iteration. Three things bring a warm solve to
2 to 4 iterations of about 4 ms:

- ``hessian="euler"``: the Hessian of the Lagrangian takes each RK4 step's curvature
  from one Euler step of Eq. 1 (the same to O(dt^2); gradients and Jacobians stay
  exact, so the solution is the same). About a fifth of the exact Hessian's cost. Near
  the tyres' limit it can make IPOPT cycle: a warm Euler solve stops after 20
  iterations and is retried once, from the same start, with the exact Hessian; retries
  are counted (:attr:`Planner.retries`) and their time is in the solve time.
- The warm start carries the shifted primal solution *and* the shifted multipliers, and
  IPOPT starts from a small fixed barrier (``IPOPT_TUNED``); the first solve, and the
  one after a failure, use IPOPT's adaptive barrier instead (``IPOPT_COLD``).
- One NLP per number of opponents in view, so the opponent terms (about 50k Hessian
  instructions each) are paid only while there are opponents.

``benchmarks/lap_matrix.py`` prints the laps and solve times of every track, cost and
start; ``racing-lib bench`` the solve-time figures of the configurations.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from racing_lib import cornering, costs, sides
from racing_lib.grip import MIN_BRAKE_SHARE, BrakingAhead, braking_share
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline, cache_dir
from racing_lib.track import Track
from racing_lib.tracking import LineFollower, TrackingGains, rollout
from racing_lib.vehicle import N_CONTROLS, N_STATES, braking_deceleration, forces, model, rk4

log = logging.getLogger(__name__)

COSTS = ("paper", "contouring")
HESSIANS = ("euler", "exact")

# IPOPT for warm-started real-time solves: a small fixed barrier (the warm start is
# already near the solution, adaptive mu re-opens it), tight bound pushes so the warm
# start is kept, no gradient scaling (it costs a Jacobian per solve and changes little).
IPOPT_TUNED: dict[str, Any] = {
    "mu_strategy": "monotone", "mu_init": 1e-4,
    "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
    "warm_start_mult_bound_push": 1e-9, "warm_start_slack_bound_push": 1e-9,
    "nlp_scaling_method": "none", "acceptable_tol": 1e-2, "acceptable_iter": 3,
    "linear_solver": "mumps",
}
# From a cold start (the first solve, after a failure or a reset) IPOPT's own barrier
# strategy is the robust choice.
EULER_MAX_ITER = 20  # warm solves with the Euler Hessian; then the exact one takes over
IPOPT_COLD: dict[str, Any] = {"mu_strategy": "adaptive", "mu_init": 0.1,
                              "warm_start_init_point": "no"}


@dataclass(frozen=True)
class NMPCOptions:
    """Settings of the planner (paper Sec. IV-B and V; "ours" marks an addition).

    Attributes:
        horizon: number of steps N (default 25: with dt, the paper's 1 s horizon).
        dt: step [s] (default 0.04: the paper's 25 Hz).
        cost: "paper" (C_pt, default) or "contouring" (Liniger et al.'s baseline).
        weights: cost weights (default :class:`racing_lib.costs.CostWeights`).
        projection_iterations: r of the projection P, Eq. 5 (default 3, the paper's).
        max_opponents: opponents the problem has room for (default 3).
        substeps: RK4 sub-steps per step of the prediction model (default 1).
        speed_margin: target speed as a fraction of the raceline's [-] (default 0.97; ours:
            a margin for braking zones within the one-second horizon).
        rate_weight: weight of (d delta / dt)^2 [s^2/rad^2] and of (dD)^2 (default 2).
        slack_weight: linear and quadratic weight of track-limit slack (default 1000).
        max_iter: IPOPT iteration limit per solve (default 80).
        tol: IPOPT tolerance (default 1e-4).
        ipopt: further IPOPT options, overriding the defaults (default none).
        hessian: "euler" (default: each RK4 step's curvature from one Euler step, a fifth
            of the cost, the same solution) or "exact".
        edge_margin: room kept between the car's edge and the track's [m] (default 0.2).
        edge_lookahead: how far past the horizon the room to each edge is extrapolated
            and kept >= 0 [s] (default 0.5; ours; 0: off).
        body_edges: keep the car's body inside the edges, not only its centre plus half
            its width: at a heading error e to the raceline the body reaches
            (l / 2) |sin e| further across (default False; ours).
        keep_out_weight: weight of :func:`racing_lib.costs.keep_out` per opponent [1/s]
            (default 1e4; ours: the wall that Eq. 7 lacks at equal speeds; 0: off).
        keep_out_clearance: room the wall keeps beside the two cars' rectangles [m]
            (default 0.5).
        keep_out_exponent: p of :func:`racing_lib.costs.keep_out` (default 2, an ellipse;
            4 is a superellipse that hugs the rectangle).
        codegen: evaluate the derivatives in C generated by CasADi, compiled once with
            gcc and cached (default False; without gcc the planner says so once and stays
            interpreted).
        tuned: IPOPT warm-started with multipliers and a small fixed barrier (default
            True); False is the paper's setting, IPOPT's defaults at every step.
        deadline: wall-clock limit of one solve [s] (default None: no limit); a miss
            counts as a failure and applies the shifted previous plan.
        recovery_after: failed solves in a row after which the raceline driver of
            :mod:`racing_lib.tracking` steers (default 2; ours; 0: never).
        recovery_speed: that driver's speed target as a fraction of the speed ceiling [-]
            (default 0.9).
        max_lateral_speed: bound on |v_y| at stages 1..N [m/s] (default 8; ours; None: no
            bound): a guard against slides (errata 24).

    Example:
        >>> NMPCOptions(horizon=38).horizon * NMPCOptions().dt
        1.52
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
    hessian: str = "euler"
    edge_margin: float = 0.2
    edge_lookahead: float = 0.5
    body_edges: bool = False
    keep_out_weight: float = 1e4
    keep_out_clearance: float = 0.5
    keep_out_exponent: int = 2
    codegen: bool = False
    tuned: bool = True
    deadline: float | None = None
    recovery_after: int = 2
    recovery_speed: float = 0.9
    max_lateral_speed: float | None = 8.0

    def __post_init__(self) -> None:
        if self.cost not in COSTS:
            raise ValueError(f"NMPCOptions.cost must be one of {COSTS}, got {self.cost!r}")
        if self.hessian not in HESSIANS:
            raise ValueError(f"NMPCOptions.hessian must be one of {HESSIANS}, "
                             f"got {self.hessian!r}")
        if self.deadline is not None and self.deadline <= 0:
            raise ValueError(f"NMPCOptions.deadline must be positive, got {self.deadline}")
        if self.horizon < 2 or self.dt <= 0 or self.substeps < 1:
            raise ValueError("NMPCOptions: horizon >= 2, dt > 0 and substeps >= 1 needed")
        if self.edge_lookahead < 0:
            raise ValueError(f"NMPCOptions.edge_lookahead must be >= 0, got {self.edge_lookahead}")
        if self.projection_iterations < 1 or self.max_opponents < 0:
            raise ValueError("NMPCOptions: projection_iterations >= 1, max_opponents >= 0")
        if self.max_lateral_speed is not None and self.max_lateral_speed <= 0:
            raise ValueError(f"NMPCOptions.max_lateral_speed must be positive or None, "
                             f"got {self.max_lateral_speed}")
        if self.recovery_after < 0:
            raise ValueError(f"NMPCOptions.recovery_after must be >= 0, got {self.recovery_after}")
        if self.keep_out_exponent not in costs.KEEP_OUT_EXPONENTS:
            raise ValueError(f"NMPCOptions.keep_out_exponent must be one of "
                             f"{costs.KEEP_OUT_EXPONENTS}, got {self.keep_out_exponent}")
        if not 0.0 < self.recovery_speed <= 1.0:
            raise ValueError(f"NMPCOptions.recovery_speed must be in (0, 1], "
                             f"got {self.recovery_speed}")


@dataclass
class Opponent:
    """An opponent as the planner sees it: pose, speed, size and its predicted motion.

    Without a ``prediction`` it is forecast driving straight on at constant speed; the
    race simulator passes a prediction along the raceline instead (see
    :func:`predict_along`), which in a turn is metres closer to the truth.
    """

    x: float
    y: float
    phi: float
    speed: float
    length: float = 4.9
    width: float = 1.93
    prediction: np.ndarray | None = None  # (>= horizon + 1, 4) x, y, phi, speed
    s: float | None = None  # its arc length on the raceline now [m], if known

    def forecast(self, horizon: int, dt: float) -> np.ndarray:
        """(horizon + 1, 4) predicted x, y, phi, speed, one row per step of dt [s]."""
        if self.prediction is not None and len(self.prediction) >= horizon + 1:
            return np.asarray(self.prediction[:horizon + 1], dtype=float)
        t = np.arange(horizon + 1) * dt
        return np.column_stack([self.x + self.speed * t * np.cos(self.phi),
                                self.y + self.speed * t * np.sin(self.phi),
                                np.full_like(t, self.phi), np.full_like(t, self.speed)])


def predict_along(line: Raceline, s: float, offset: float, speed: float, horizon: int,
                  dt: float, keep: str = "fraction") -> np.ndarray:
    """A car at raceline arc length s [m], ``offset`` to its left [m], predicted along the
    raceline at that offset: (horizon + 1, 4) rows of x, y, phi, speed.

    ``keep="fraction"`` (the default, ours): it keeps its fraction of the raceline's speed,
    so it brakes where the raceline brakes. ``keep="speed"``: it keeps its speed [m/s], the
    plainest guess; into a hairpin that guess has the car ahead go on at 34 m/s while it
    brakes to 17, and a car planning behind it at 1 s of horizon runs into it.
    """
    if keep not in ("fraction", "speed"):
        raise ValueError(f"predict_along: keep must be 'fraction' or 'speed', got {keep!r}")
    if keep == "speed":
        ss = s + speed * dt * np.arange(horizon + 1)
        speeds = np.full(horizon + 1, float(speed))
    else:
        fraction = speed / max(float(line.speed_at(s)), 1e-6)
        ss, speeds = np.empty(horizon + 1), np.empty(horizon + 1)
        # Plain floats in the loop: it runs for every opponent at every control step.
        s_k, v_k = float(s), float(speed)
        ss[0], speeds[0] = s_k, v_k
        for k in range(horizon):  # midpoint steps of ds/dt = fraction * v_line(s)
            mid = s_k + 0.5 * dt * v_k
            s_k = s_k + dt * fraction * float(line.speed_at(mid))
            v_k = fraction * float(line.speed_at(s_k))
            ss[k + 1], speeds[k + 1] = s_k, v_k
    pos = line.position(ss)
    t = line.tangent(ss)
    xy = pos + offset * np.column_stack([-t[:, 1], t[:, 0]])
    return np.column_stack([xy, np.arctan2(t[:, 1], t[:, 0]), speeds])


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
    retried: bool = False  # the first attempt failed and the exact Hessian was tried
    recovery: bool = False  # failed again: u is the tracking driver's, not the plan's
    mode: str | None = None  # the racecraft rows it was solved with (sides.MODES), if any
    violation: float = 0.0  # the largest slack of those rows [m] (0: met exactly)
    edge_slack: float = 0.0  # the largest track-limit slack from stage 2 on [m]


@dataclass(frozen=True)
class SideTarget:
    """The racecraft rows of one solve (:mod:`racing_lib.sides`): ``mode`` (left, right
    or follow) of the opponent at ``index`` in the list passed to :meth:`Planner.solve`."""

    mode: str
    index: int = 0

    def __post_init__(self) -> None:
        if self.mode not in sides.MODES:
            raise ValueError(f"SideTarget.mode must be one of {sides.MODES}, got {self.mode!r}")


_N_REF = 15  # rows of the local raceline model per stage
CREEP_SPEED = 1e-3  # m/s, the speed a car at rest is planned from (see Planner._arguments)
SLIDE_DECAY = 0.5  # m/s per stage by which a slide beyond max_lateral_speed must shrink
TERMINAL_STAGES = 5  # the last stages of a plan whose grip the terminal braking counts on


def _fit(v: np.ndarray, n: int) -> np.ndarray:
    """A copy of ``v`` cut or padded with zeros to ``n`` entries: the NLPs with the
    racecraft rows have their slacks and rows at the end, after the others'."""
    v = np.asarray(v, dtype=float)
    return v[:n].copy() if v.size >= n else np.r_[v, np.zeros(n - v.size)]


def _shift_rows(a: np.ndarray) -> np.ndarray:
    """Rows (one per stage) moved one stage on, the last one repeated."""
    return np.vstack([a[1:], a[-1:]])


def _room(line: Raceline, track: Track, car: VehicleParams,
          margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Room left and right of the raceline to the track edges, less half the car [m].

    ``margin`` more is kept free for what the local model of the edges misses (the
    raceline is not parallel to them) and for the plant's finer integration. A raceline
    that itself runs closer than that to an edge gets a negative room there: the
    planner then keeps a little inside the raceline.
    """
    left, right = track.room(line.x, line.y, keep=0.5 * car.width)
    if np.any(left < -0.05) or np.any(right < -0.05):
        raise ValueError("the raceline leaves less than half a car width to the edge")
    return left - margin, right - margin


def _compiler() -> str | None:
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None and not _WARNED["compiler"]:
        log.warning("no C compiler found: the NMPC stays interpreted")
        _WARNED["compiler"] = True
    return compiler


def derivative_library(nlp: dict[str, ca.SX], hess_lag: ca.Function,
                       name: str) -> tuple[Path, Path | None]:
    """Generate the C source of the NLP (f and g), its gradient, constraint Jacobian and
    ``hess_lag``: (the shared library it compiles to, in the cache folder of
    :func:`racing_lib.raceline.cache_dir` under a hash of the source; the C file to
    compile, or None when that library exists already)."""
    x, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
    grad_f = ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"],
                         ["f", "grad_f_x"])
    jac_g = ca.Function("nlp_jac_g", [x, p], [g, ca.jacobian(g, x)], ["x", "p"],
                        ["g", "jac_g_x"])
    # f and g themselves too: IPOPT evaluates them at every trial point.
    fg = ca.Function("nlp_fg", [x, p], [f, g], ["x", "p"], ["f", "g"])
    folder = cache_dir() / "nmpc"
    folder.mkdir(parents=True, exist_ok=True)
    generator = ca.CodeGenerator(f"{name}.c")
    for fn in (fg, grad_f, jac_g, hess_lag):
        generator.add(fn)
    source = generator.dump()
    key = hashlib.sha256(source.encode()).hexdigest()[:16]
    library = folder / f"{name}_{key}.so"
    if library.exists():
        return library, None
    c_file = folder / f"{name}_{key}.c"
    c_file.write_text(source)
    return library, c_file


def compile_libraries(jobs: list[tuple[Path, Path]], workers: int = 1) -> None:
    """Compile each (library, C file) with ``gcc -O1``, at most ``workers`` at a time.
    A library is renamed into place only when complete, so a half-written one is never
    loaded; a compiler error is raised with the end of its message."""
    compiler = _compiler()
    if compiler is None or not jobs:
        return
    pending, running = list(jobs), []
    t0 = time.perf_counter()
    log.info("compiling %d NMPC derivative libraries (gcc -O1, %d at a time, once) ...",
             len(jobs), workers)
    while pending or running:
        while pending and len(running) < max(workers, 1):
            library, c_file = pending.pop(0)
            partial = library.with_suffix(".so.part")
            command = [compiler, "-O1", "-fPIC", "-shared", str(c_file), "-o", str(partial)]
            running.append((library, partial, subprocess.Popen(
                command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)))
        library, partial, process = running.pop(0)
        _, err = process.communicate()
        if process.returncode != 0:
            raise RuntimeError(f"gcc failed on {library.name}: {err.decode()[-400:]}")
        partial.replace(library)
    log.info("compiled in %.0f s", time.perf_counter() - t0)


def _externals(library: Path, hess_name: str) -> dict[str, ca.Function]:
    return {"problem": ca.external("nlp_fg", str(library)),
            "grad_f": ca.external("nlp_grad_f", str(library)),
            "jac_g": ca.external("nlp_jac_g", str(library)),
            "hess_lag": ca.external(hess_name, str(library))}


def compiled_derivatives(nlp: dict[str, ca.SX], hess_lag: ca.Function,
                         name: str) -> dict[str, ca.Function]:
    """The NLP (f and g), its gradient, constraint Jacobian and ``hess_lag`` as compiled C
    functions: ``problem`` for ``nlpsol`` and the rest as its options; {} (interpreted)
    when no C compiler is found.

    The C source is generated by CasADi (:func:`derivative_library`), compiled with
    ``gcc -O1`` (:func:`compile_libraries`) and loaded back; a second run with the same
    problem loads the cached library at once.
    """
    if _compiler() is None:
        return {}
    library, c_file = derivative_library(nlp, hess_lag, name)
    if c_file is not None:
        compile_libraries([(library, c_file)])
    return _externals(library, hess_lag.name())


_WARNED = {"compiler": False}


@dataclass
class _Problem:
    """One NLP of the planner (for a given number of opponents) and its IPOPT solvers."""

    nlp: dict[str, ca.SX]
    options: dict[str, Any]
    ds_of: ca.Function  # (z, p) -> the projection steps ds_k of the plan
    n_opponents: int
    hess_euler: ca.Function | None  # the Euler-curvature Hessian, or None for exact
    codegen: bool = False
    tuned: bool = True
    build_s: float = 0.0
    library: Path | None = None  # the compiled derivatives, once generated
    _solvers: dict[tuple[bool, bool, int | None], ca.Function] = field(default_factory=dict)

    def solver(self, warm: bool, exact: bool = False, max_iter: int | None = None
               ) -> ca.Function:
        """IPOPT tuned for warm starts or with its own strategy for a cold start, with
        the planner's Hessian or the exact one, and ``max_iter`` iterations at most
        (default None: the planner's, three times that from a cold start); each built on
        first use."""
        exact = exact or self.hess_euler is None
        key = (warm, exact, max_iter)
        if key not in self._solvers:
            t0 = time.perf_counter()
            options = dict(self.options)
            if not warm and self.tuned:
                cold_iter = 3 * options["ipopt"]["max_iter"]
                options["ipopt"] = {**options["ipopt"], **IPOPT_COLD, "max_iter": cold_iter}
            if max_iter is not None:
                options["ipopt"] = {**options["ipopt"], "max_iter": max_iter}
            problem: dict[str, ca.SX] | ca.Function = self.nlp
            if self.codegen and not exact:
                if self.library is None and _compiler() is not None:
                    self.library, c_file = derivative_library(
                        self.nlp, self.hess_euler, f"nmpc{self.n_opponents}")
                    if c_file is not None:
                        compile_libraries([(self.library, c_file)])
                compiled = ({} if self.library is None
                            else _externals(self.library, self.hess_euler.name()))
                problem = compiled.pop("problem", self.nlp)
                # A compiled problem has no derivatives of its own; the multipliers of
                # the parameters (which would need them) are not used.
                options.update(compiled, calc_lam_p=False, no_nlp_grad=True)
            if not exact:
                options.setdefault("hess_lag", self.hess_euler)
                if warm and max_iter is None:  # it converges in a few or cycles: hand over
                    options["ipopt"] = {**options["ipopt"], "max_iter": min(
                        options["ipopt"]["max_iter"], EULER_MAX_ITER)}
            self._solvers[key] = ca.nlpsol(f"nmpc{self.n_opponents}", "ipopt", problem,
                                           options)
            self.build_s += time.perf_counter() - t0
        return self._solvers[key]


class Planner:
    """The NMPC, built once for a raceline, a track and a car; :meth:`solve` each step.

    There is one NLP per number of opponents in view (0 to ``max_opponents``), built on
    first use: all of them share the variables and constraints, so a warm start carries
    over when an opponent comes into view, and the cost of the opponent terms is paid
    only while there are opponents.
    """

    def __init__(self, line: Raceline, track: Track, car: VehicleParams,
                 options: NMPCOptions | None = None, share: Planner | None = None,
                 racecraft: sides.RacecraftOptions | None = None):
        """``share``: another planner of the same configuration whose NLPs this one uses
        (each planner keeps its own warm start; e.g. Algorithm 1's two candidates).
        ``racecraft``: give the NLPs with opponents the rows of :mod:`racing_lib.sides`
        (default None: without them), used by :meth:`solve` with ``side``."""
        self.line, self.track, self.car = line, track, car
        self.racecraft = racecraft
        self.options = opt = options or NMPCOptions()
        self.failures = 0
        self.solves = 0
        self.retries = 0
        self.recoveries = 0  # steps on which the tracking driver steered (see solve)
        self.failed_in_row = 0
        self._driver = LineFollower(line, car, speed_fraction=opt.recovery_speed
                                    * opt.speed_margin)
        self._cold_from_driver = False
        self._rollout_step: Any = None
        N = opt.horizon
        room_left, room_right = _room(line, track, car, opt.edge_margin)
        self._room_left, self._room_right = room_left, room_right
        # The outside edges' curvature along the line, for the terminal cornering rows,
        # and the bends and the target's braking past the horizon, for the terminal set.
        self._outside, self._ahead = self._racecraft_tables(share)
        # Constraint rows: x0 (6), then per stage k = 0..N the path rows (left edge, right
        # edge, speed), then per step k = 0..N-1 the shooting gap (6) and the steering rate,
        # then the room to the left and right edges extrapolated past the horizon.
        self._n_x = N_STATES * (N + 1)
        self._n_u = N_CONTROLS * N
        rate = car.delta_rate_max * opt.dt
        self.lbg = np.r_[np.zeros(N_STATES), np.tile([-np.inf, 0.0, -np.inf], N + 1),
                         np.tile(np.r_[np.zeros(N_STATES), -rate], N), [-np.inf, 0.0]]
        self.ubg = np.r_[np.zeros(N_STATES), np.tile([0.0, np.inf, 0.0], N + 1),
                         np.tile(np.r_[np.zeros(N_STATES), rate], N), [0.0, np.inf]]
        big = 1e3
        lb_state = np.tile([-1e6, -1e6, -1e6, 0.0, -big, -big], (N + 1, 1))
        ub_state = np.tile([1e6, 1e6, 1e6, 150.0, big, big], (N + 1, 1))
        # Stage 0 is the measured state (a constraint row): no bound may contradict it,
        # or a car that has slid or stopped would make every problem infeasible.
        lb_state[0, 3:], ub_state[0, 3:] = -big, big
        self.lbx = np.r_[lb_state.ravel(), np.tile([-car.delta_max, -1.0], N),
                         np.zeros(2 * (N + 1))]
        self.ubx = np.r_[ub_state.ravel(), np.tile([car.delta_max, 1.0], N),
                         np.full(2 * (N + 1), np.inf)]
        # The car's straight-line braking on a speed grid, for the terminal safe set.
        self._brake_speeds = np.arange(0.0, 121.0, 1.0)
        self._brake_decel = np.maximum(braking_deceleration(self._brake_speeds, car), 1.0)
        if share is not None and (share.options != opt or share.line is not line
                                  or share.car != car or share.racecraft != racecraft):
            raise ValueError("a planner can share the NLPs of one with the same raceline, "
                             "car and options only")
        self._problems: dict[int, _Problem] = {} if share is None else share._problems
        if 0 not in self._problems:
            # With codegen the solver (and its compile) waits for build_all or first use.
            self._problems[0] = self._build(0, make_solver=not opt.codegen)
        self._z_prev: np.ndarray | None = None
        self._shift_cache: tuple[np.ndarray, bytes, np.ndarray] | None = None
        self._lam_prev: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def build_s(self) -> float:
        """Seconds spent building the NLPs so far."""
        return sum(p.build_s for p in self._problems.values())

    def build_all(self) -> float:
        """Build the warm-start NLP for every opponent count now (not at first use);
        returns the seconds it took."""
        t0 = time.perf_counter()
        counts = range(self.options.max_opponents + 1)
        if self.options.codegen and _compiler() is not None:
            # Generate every NLP's C code first, then compile them side by side.
            jobs = []
            for m in counts:
                if m not in self._problems:
                    self._problems[m] = self._build(m, make_solver=False)
                problem = self._problems[m]
                if problem.codegen and problem.library is None:
                    problem.library, c_file = derivative_library(
                        problem.nlp, problem.hess_euler, f"nmpc{m}")
                    if c_file is not None:
                        jobs.append((problem.library, c_file))
            compile_libraries(jobs, workers=os.cpu_count() or 1)
        for m in counts:
            for warm in (True, False):
                self._problem(m).solver(warm)
        return time.perf_counter() - t0

    def _problem(self, n_opponents: int) -> _Problem:
        if n_opponents not in self._problems:
            self._problems[n_opponents] = self._build(n_opponents)
        return self._problems[n_opponents]

    def _build(self, M: int, make_solver: bool = True) -> _Problem:
        t0 = time.perf_counter()
        opt, car = self.options, self.car
        N, w = opt.horizon, opt.weights.for_car(car)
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
        ode = model(car).ode
        step = ca.Function("F", [xs, us, a_cd], [rk4(ode, xs, us, a_cd, opt.dt, opt.substeps)])

        path_rows, shooting_rows, euler_rows = [], [], []
        J = 0
        s_proj, margins = [], []  # margins: room to the left and right edge per stage
        laterals, speeds = [], []  # per stage, for the racecraft rows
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
            speed = ca.sqrt(vx**2 + vy**2)
            laterals.append(lateral)
            speeds.append(speed)
            if opt.body_edges:  # the body's reach across the line, |sin e| rounded
                lean = half_l * (ca.sqrt(ca.sin(phi - line_heading) ** 2 + 1e-4) - 1e-2)
                room_l, room_r = room_l - lean, room_r - lean
            # X_l: between the boundaries, softened; and the raceline's speed as a ceiling.
            path_rows += [lateral - room_l - slack[k], lateral + room_r + slack[k],
                          speed - opt.speed_margin * line_speed - vslack[k]]
            margins.append(ca.vertcat(room_l - lateral, lateral + room_r))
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
                J += opt.keep_out_weight * costs.keep_out(
                    dx, dy, length, width, car.length, car.width,
                    opt.keep_out_clearance, opt.keep_out_exponent) * opt.dt
        for k in range(N):
            uk = U[:, k]
            du = uk - (u_prev if k == 0 else U[:, k - 1])
            shooting_rows += [X[:, k + 1] - step(X[:, k], uk, alpha_cd[k]), du[0]]
            euler_rows += [X[:, k + 1] - X[:, k] - opt.dt * ode(X[:, k], uk, alpha_cd[k]),
                           du[0]]
            fo = forces(X[3, k], X[4, k], X[5, k], uk[0], uk[1], car, alpha_cd[k])
            J += w.k_st * costs.slip_cost(fo["alpha_F"], fo["alpha_R"], w) * opt.dt
            J += opt.rate_weight * ((du[0] / opt.dt) ** 2 * 0.01 + du[1] ** 2)

        # The room to each edge tau past the horizon, by a second-order extrapolation of
        # the last three stages: a car closing on an edge faster than it can turn away is
        # seen tau earlier (a parabola that only touches the edge at an apex stays >= 0).
        tau = opt.edge_lookahead / opt.dt
        m2, m1, m0 = margins[-1], margins[-2], margins[-3]
        ahead = m2 + tau * (m2 - m1) + 0.5 * tau**2 * (m2 - 2 * m1 + m0)
        edge_rows = [-ahead[0] - slack[N], ahead[1] + slack[N]]

        z = ca.vertcat(ca.vec(X), ca.vec(U), slack, vslack)
        p = ca.vertcat(x0, u_prev, ca.vec(ref), alpha_cd, ca.vec(opp), opp_size)
        side_rows: list[ca.SX] = []
        if self._has_rows(M):
            # The racecraft rows of the target (racing_lib.sides), one per stage 1..N and
            # the terminal one, each with its L1-penalised slack.
            rc = self.racecraft
            scalars = ca.SX.sym("side", sides.N_TARGET_SCALARS)
            ds0 = ca.SX.sym("side_ds0", N + 1)  # warm-start s_k less the target's s_k
            n_o = ca.SX.sym("side_n", N + 1)  # the target's lateral position
            v_o = ca.SX.sym("side_v", N + 1)  # the target's speed
            sigma = ca.SX.sym("side_slack", N + 1)
            corner = ca.SX.sym("corner", cornering.N_PARAMETERS)
            # The terminal cornering rows (racing_lib.cornering) share the track slack.
            side_rows += [row + slack[N] for row in cornering.rows(
                (margins[N - 1][0], margins[N - 1][1]), (margins[N][0], margins[N][1]),
                speeds[N], corner, rc.corner_time, opt.dt)]
            for k in range(1, N + 1):
                side_rows.append(sides.row(ds0[k] + s_proj[k], laterals[k] - n_o[k],
                                           speeds[k] - v_o[k], scalars, rc) + sigma[k - 1])
            side_rows.append(sides.terminal_row(ds0[N] + s_proj[N], laterals[N] - n_o[N],
                                                speeds[N], scalars, rc) + sigma[N])
            J += rc.penalty * ca.sum1(sigma)
            z = ca.vertcat(z, sigma)
            p = ca.vertcat(p, scalars, ds0, n_o, v_o, corner)
        g = ca.vertcat(X[:, 0] - x0, *path_rows, *shooting_rows, *edge_rows, *side_rows)
        assert g.numel() == self.lbg.size + len(side_rows)
        deadline = {} if opt.deadline is None else {"max_wall_time": float(opt.deadline)}
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": opt.max_iter, "tol": opt.tol,
                 **deadline,
                 **(IPOPT_TUNED if opt.tuned else {"linear_solver": "mumps"}), **opt.ipopt}
        nlp_options: dict[str, Any] = {"print_time": False, "ipopt": ipopt}
        hess_euler = None
        if opt.hessian == "euler":
            # The Hessian of the Lagrangian with each RK4 step's curvature replaced by that
            # of one Euler step (the same to O(dt^2)): about a fifth of the exact Hessian's
            # cost. Gradients and Jacobians stay exact, so the solution is the same.
            g_euler = ca.vertcat(X[:, 0] - x0, *path_rows, *euler_rows, *edge_rows,
                                 *side_rows)
            lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
            hess = ca.triu(ca.hessian(lam_f * J + ca.dot(lam_g, g_euler), z)[0])
            hess_euler = ca.Function(
                "nlp_hess_l", [z, p, lam_f, lam_g], [hess],
                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        problem = _Problem({"x": z, "p": p, "f": J, "g": g}, nlp_options,
                           ca.Function("ds_of", [z, p], [ca.vertcat(*s_proj)]), M, hess_euler,
                           opt.codegen and hess_euler is not None, opt.tuned)
        problem.build_s = time.perf_counter() - t0
        if make_solver:
            problem.solver(warm=True)  # adds its own time to build_s
        return problem

    # ----------------------------------------------------------------------------------
    def _parameters(self, state: np.ndarray, u_prev: np.ndarray, s_guess: np.ndarray,
                    alpha_cd: np.ndarray, opponents: list[Opponent]) -> np.ndarray:
        opt = self.options
        N = opt.horizon
        # Rows x, y, phi, speed of each opponent in turn, one column per stage.
        opp = np.vstack([o.forecast(N, opt.dt).T for o in opponents] or [np.zeros((0, N + 1))])
        sizes = np.array([(o.length, o.width) for o in opponents], dtype=float).ravel()
        return np.r_[state, u_prev, self._reference(s_guess).ravel("F"), alpha_cd,
                     opp.ravel("F"), sizes]

    def _reference(self, s: np.ndarray) -> np.ndarray:
        """The local Taylor model of the raceline at the arc lengths s: (_N_REF, len(s))."""
        line = self.line
        ss = np.mod(s, line.length)
        c0, c1, c2 = line._spline(ss), line._spline(ss, 1), line._spline(ss, 2)
        heading = np.arctan2(c1[:, 1], c1[:, 0])
        # line.curvature_at(ss), from the derivatives already at hand
        kappa = (c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0]) / np.hypot(c1[:, 0], c1[:, 1]) ** 3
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

    def recover_with(self, gains: TrackingGains, cold_start: bool = True) -> None:
        """Let a driver with ``gains`` steer the recovery steps (see :meth:`solve`), and
        with ``cold_start`` begin a solve that has no warm start from its rollout
        (:meth:`driver_guess`) instead of the raceline (:meth:`initial_guess`)."""
        opt = self.options
        self._driver = LineFollower(self.line, self.car, gains=gains,
                                    speed_fraction=opt.recovery_speed * opt.speed_margin)
        self._cold_from_driver = bool(cold_start)

    def driver_guess(self, state: np.ndarray, s0: float, u_prev: np.ndarray) -> np.ndarray:
        """The recovery driver's rollout from the car's state (``z`` layout): a start
        the dynamics agree with, where the raceline guess puts an off-line car on the
        line at once."""
        opt = self.options
        if self._rollout_step is None:
            self._rollout_step = model(self.car).step_function(opt.dt, opt.substeps)
        X, U = rollout(self._driver, self._rollout_step, state, s0, float(u_prev[0]),
                       opt.horizon, opt.dt)
        return np.r_[X.ravel(), U.ravel(), np.zeros(2 * (opt.horizon + 1))]

    def _s_guess(self, z: np.ndarray, s0: float) -> np.ndarray:
        N = self.options.horizon
        X = z[:self._n_x].reshape(N + 1, N_STATES)
        # Start every stage from the distance driven along the plan (never a jump to
        # another part of the track), then Newton steps on all stages at once.
        driven = np.r_[0.0, np.cumsum(np.hypot(np.diff(X[:, 0]), np.diff(X[:, 1])))]
        s = np.asarray(self.line.project(X[:, 0], X[:, 1], iterations=4, s_guess=s0 + driven),
                       dtype=float)
        s[0] = s0
        return s

    def _racecraft_tables(self, share: Planner | None
                          ) -> tuple[np.ndarray | None, BrakingAhead | None]:
        """The outside edges' curvature (:func:`racing_lib.cornering.outside_curvatures`)
        and the braking past the horizon (:class:`racing_lib.grip.BrakingAhead`), those of
        ``share`` when it has them; None without racecraft rows."""
        rc = self.racecraft
        if rc is None:
            return None, None
        if share is not None and share._outside is not None:
            return share._outside, share._ahead
        ahead = (BrakingAhead(self.line, self.car, rc.braking_ahead)
                 if rc.braking_ahead > 0 else None)
        return cornering.outside_curvatures(self.line, self.track), ahead

    def _has_rows(self, n_opponents: int) -> bool:
        """Whether the NLP for ``n_opponents`` carries the racecraft rows."""
        return self.racecraft is not None and n_opponents >= 1

    def _side_parameters(self, side: SideTarget | None, opponents: list[Opponent],
                         s_guess: np.ndarray, states: np.ndarray) -> np.ndarray:
        """The racecraft rows' parameters: the mode's scalars, then per stage the warm
        start's arc length less the target's, the target's lateral position and its speed
        (all zero without ``side``: the rows are then 0 + slack >= 0, inert), then the
        cornering rows' (for the warm start's end); ``states`` are the warm start's
        (N + 1, 6)."""
        N, dt, line, rc = self.options.horizon, self.options.dt, self.line, self.racecraft
        end_speed = float(np.hypot(states[N, 3], states[N, 4]))
        corner = cornering.parameters(self._outside, line, float(s_guess[N]), end_speed,
                                      self.car, rc.corner_time, rc.corner_share)
        if side is None:  # inert rows: all zero, with a braking of 1 (no 0 / 0)
            inert = np.zeros(sides.N_TARGET_SCALARS + 3 * (N + 1))
            inert[sides.N_TARGET_SCALARS - 1] = 1.0
            return np.r_[inert, corner]
        if not 0 <= side.index < len(opponents):
            raise ValueError(f"Planner.solve: side.index {side.index} is not one of the "
                             f"{len(opponents)} opponents")
        o = opponents[side.index]
        f = o.forecast(N, dt)
        start = (float(o.s) if o.s is not None
                 else float(line.project(np.array([o.x]), np.array([o.y]))[0]))
        along = np.r_[0.0, np.cumsum(np.hypot(np.diff(f[:, 0]), np.diff(f[:, 1])))]
        s_o = np.asarray(line.project(f[:, 0], f[:, 1], iterations=3, s_guess=start + along),
                         dtype=float)
        n_o = np.asarray(line.lateral_error(f[:, 0], f[:, 1], s_o), dtype=float)
        v_target, decel = self.terminal_scalars(float(s_guess[N]), states[-TERMINAL_STAGES:],
                                                float(s_o[N]), float(f[N, 3]))
        scalars = sides.mode_scalars(side.mode, (self.car.length, self.car.width),
                                     (o.length, o.width), v_target, decel, self.racecraft)
        return np.r_[scalars, sides.wrapped(s_guess - s_o, line.length), n_o, f[:, 3], corner]

    def braking(self, speed: float) -> float:
        """The car's straight-line braking deceleration at ``speed`` [m/s] [m/s^2]."""
        return float(np.interp(speed, self._brake_speeds, self._brake_decel))

    def terminal_braking(self, states: np.ndarray, fraction: float | None = None) -> float:
        """a_b of the terminal safe set from the last states of a plan (rows of
        [X, Y, phi, v_x, v_y, r]) [m/s^2]: ``fraction`` (default the racecraft rows'
        ``brake_fraction``, or 1) of the straight-line braking at the last speed, times the
        least share the friction ellipse leaves along them (at least
        ``MIN_BRAKE_SHARE``: the brakes are never counted as gone)."""
        states = np.atleast_2d(np.asarray(states, dtype=float))
        speeds = np.hypot(states[:, 3], states[:, 4])
        share = float(np.min(braking_share(speeds, states[:, 3] * states[:, 5], self.car)))
        if fraction is None:
            fraction = 1.0 if self.racecraft is None else self.racecraft.brake_fraction
        return fraction * self.braking(float(speeds[-1])) * max(share, MIN_BRAKE_SHARE)

    def closing_distance(self, s_ego: float, states: np.ndarray, s_target: float,
                         v_target: float) -> float:
        """How much closer [m] the car, at arc length ``s_ego`` [m] with its last states
        ``states`` (rows of [X, Y, phi, v_x, v_y, r]), comes to a target at ``s_target``
        and ``v_target`` [m/s] while it brakes in behind it: d* of
        :class:`racing_lib.grip.BrakingAhead` along the bends ahead with the target's
        slowing (``RacecraftOptions.braking_ahead`` > 0), else straight-line braking of
        :meth:`terminal_braking` to a target that holds its speed."""
        states = np.atleast_2d(np.asarray(states, dtype=float))
        speed = float(np.hypot(states[-1, 3], states[-1, 4]))
        if self._ahead is None:
            return max(speed - v_target, 0.0) ** 2 / (2.0 * self.terminal_braking(states))
        fraction = 1.0 if self.racecraft is None else self.racecraft.brake_fraction
        return self._ahead.closing(s_ego, speed, s_target, v_target, fraction)

    def terminal_scalars(self, s_ego: float, states: np.ndarray, s_target: float,
                         v_target: float) -> tuple[float, float]:
        """(v_eff [m/s], a_eff [m/s^2]) of the terminal row
        (:func:`racing_lib.sides.terminal_row`) for a plan ending at ``s_ego`` [m] with
        last states ``states``, its target's forecast ending at ``s_target``,
        ``v_target`` [m/s]: :meth:`racing_lib.grip.BrakingAhead.row_scalars`, or the
        target's speed and :meth:`terminal_braking` with ``braking_ahead`` 0."""
        states = np.atleast_2d(np.asarray(states, dtype=float))
        if self._ahead is None:
            return v_target, self.terminal_braking(states)
        speed = float(np.hypot(states[-1, 3], states[-1, 4]))
        fraction = 1.0 if self.racecraft is None else self.racecraft.brake_fraction
        return self._ahead.row_scalars(s_ego, speed, s_target, v_target, fraction)

    def solve(self, state: Any, s0: float, u_prev: Any = (0.0, 0.0),
              opponents: list[Opponent] | None = None, alpha_cd: Any = None,
              guess: np.ndarray | None = None, side: SideTarget | None = None,
              max_iter: int | None = None) -> Plan:
        """Plan from ``state`` whose projection on the raceline is about ``s0`` [m].

        Args:
            state: [X, Y, phi, v_x, v_y, r] now.
            s0: the car's arc length on the raceline (warm start of P), in [0, L).
            u_prev: the input applied last (for the rate limit).
            opponents: detected opponents (at most ``max_opponents``, the first ones).
            alpha_cd: drafting factor per stage (default 1: no tow).
            guess: an initial trajectory (``z`` layout) instead of the shifted last plan.
            side: the racecraft rows to meet (a planner built with ``racecraft`` and at
                least one opponent; :mod:`racing_lib.sides`).
            max_iter: IPOPT's iteration limit for this solve, with no exact-Hessian retry
                (default None: the planner's limit, three times it from a cold start,
                and the retry).
        """
        opt = self.options
        state, u_prev, opponents, alpha_cd = self._arguments(state, u_prev, opponents,
                                                             alpha_cd)
        rows = self._has_rows(len(opponents))
        if side is not None and not rows:
            raise ValueError("Planner.solve: side needs a planner built with racecraft "
                             "and at least one opponent")
        problem = self._problem(len(opponents))
        n_z = self._n_x + self._n_u + (3 if rows else 2) * (opt.horizon + 1)
        n_g = self.lbg.size + (opt.horizon + 1 + cornering.N_ROWS if rows else 0)
        if guess is not None:
            z0 = np.asarray(guess, dtype=float)
        elif self._z_prev is not None:
            z0 = self._shifted(self._z_prev, state)
        elif self._cold_from_driver:
            z0 = self.driver_guess(state, s0, u_prev)
        else:
            z0 = self.initial_guess(state, s0, u_prev)
        z0 = _fit(z0, n_z)  # a plan of an NLP with or without the racecraft slacks
        z0[:N_STATES] = state
        s_guess = self._s_guess(z0, s0)
        p = self._parameters(state, u_prev, s_guess, alpha_cd, opponents)
        if rows:
            p = np.r_[p, self._side_parameters(side, opponents, s_guess,
                                               self.states_of(z0))]
        kwargs: dict[str, Any] = {}
        warm = self._lam_prev is not None and guess is None and opt.tuned
        if warm:
            kwargs = {"lam_x0": _fit(self._shifted_lam_x(self._lam_prev[0]), n_z),
                      "lam_g0": _fit(self._shifted_lam_g(self._lam_prev[1]), n_g)}
        lbx, ubx = self.bounds(state)
        lbg, ubg = self.lbg, self.ubg
        if rows:
            lbx, ubx = np.r_[lbx, np.zeros(opt.horizon + 1)], np.r_[ubx, np.full(
                opt.horizon + 1, np.inf)]
            n_rows = opt.horizon + 1 + cornering.N_ROWS
            lbg, ubg = np.r_[lbg, np.zeros(n_rows)], np.r_[ubg, np.full(n_rows, np.inf)]
        t0 = time.perf_counter()
        solver = problem.solver(warm, max_iter=max_iter)
        sol = solver(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **kwargs)
        stats = solver.stats()
        status = str(stats["return_status"])
        success = bool(stats["success"]) or status == "Solved_To_Acceptable_Level"
        retried = False
        if (not success and problem.hess_euler is not None and "Time" not in status
                and max_iter is None):
            # Near the tyres' limit the Euler curvature can make IPOPT cycle: try once
            # more from the same start with the exact Hessian (counted in .retries and
            # in the solve time).
            self.retries += 1
            retried = True
            log.debug("Euler-Hessian solve: %s after %s iterations; exact retry", status,
                      stats.get("iter_count"))
            solver = problem.solver(warm, exact=True)
            sol = solver(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **kwargs)
            stats = solver.stats()
            status = str(stats["return_status"])
            success = bool(stats["success"]) or status == "Solved_To_Acceptable_Level"
        elapsed = time.perf_counter() - t0
        self.solves += 1
        z = np.asarray(sol["x"]).ravel()
        iterations = int(stats.get("iter_count", -1))
        if not success or not np.all(np.isfinite(z)):
            self.failures += 1
            self.failed_in_row += 1
            fallback = self._shifted(self._z_prev, state) if self._z_prev is not None else z0
            # Keep shifting the last good plan as the warm start; drop its multipliers.
            self._z_prev = fallback if self._z_prev is not None else None
            self._lam_prev = None
            plan = self._plan(problem, fallback, p, s_guess, False, status, elapsed,
                              iterations, float("nan"))
            if opt.recovery_after and self.failed_in_row >= opt.recovery_after:
                # A shifted plan replayed step after step ends at its last input (often
                # full lock, where the solver gave up): drive back to the raceline
                # instead, and let the next solve start afresh from it.
                plan.u = self._driver.control(state, s0, float(u_prev[0]), opt.dt)
                plan.recovery = True
                self.recoveries += 1
                self._z_prev = None
        else:
            self.adopt(z, (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()))
            plan = self._plan(problem, z, p, s_guess, True, status, elapsed, iterations,
                              float(sol["f"]))
            if rows:
                plan.violation = float(np.max(z[n_z - opt.horizon - 1:]))
            # Stages 0 and 1 follow from the measured state: no plan can change them.
            start = self._n_x + self._n_u
            plan.edge_slack = float(np.max(z[start + 2:start + opt.horizon + 1]))
        plan.retried = retried
        plan.mode = None if side is None else side.mode
        if not plan.success and side is not None:
            plan.violation = float("inf")  # not solved: its rows are not known to hold
        return plan

    def planned_states(self, state: Any) -> np.ndarray | None:
        """The last accepted plan moved one step on to start at ``state``: (N + 1, 6)
        states [X, Y, phi, v_x, v_y, r]; None before the first plan or after the warm
        start was dropped (a reset, or the recovery driver)."""
        if self._z_prev is None:
            return None
        return self.states_of(self._shifted(self._z_prev,
                                            np.asarray(state, dtype=float).ravel())).copy()

    def states_of(self, z: np.ndarray) -> np.ndarray:
        """The (N + 1, 6) states of a vector in the NLP's ``z`` layout."""
        return z[:self._n_x].reshape(-1, N_STATES)

    def warm_start(self) -> tuple[np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]:
        """(z, multipliers) of the last accepted plan, for :meth:`adopt` on a planner of
        the same configuration (e.g. Algorithm 1's candidate planners)."""
        return self._z_prev, self._lam_prev

    def adopt(self, z: np.ndarray | None, lam: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Take a converged solution (``z`` layout, and its multipliers) as the warm start
        of the next solve, e.g. one of Algorithm 1's candidates; it ends a run of failures."""
        self._z_prev, self._lam_prev = z, lam
        self.failed_in_row = 0

    def bounds(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx) of the NLP's variables for a solve from ``state``: with
        ``max_lateral_speed`` the bound on |v_y| at stage k is the larger of it and the
        measured |v_y| less ``SLIDE_DECAY`` per stage, so a car already sliding faster
        still has a feasible plan that slows the slide."""
        vy_max = self.options.max_lateral_speed
        if vy_max is None:
            return self.lbx, self.ubx
        N = self.options.horizon
        k = np.arange(1, N + 1)
        bound = np.maximum(vy_max, abs(float(state[4])) - SLIDE_DECAY * k)
        rows = N_STATES * k + 4  # v_y of stages 1..N
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        lbx[rows], ubx[rows] = -bound, bound
        return lbx, ubx

    def _arguments(self, state: Any, u_prev: Any, opponents: list[Opponent] | None,
                   alpha_cd: Any) -> tuple[np.ndarray, np.ndarray, list[Opponent],
                                           np.ndarray]:
        """:meth:`solve`'s arguments as arrays: the opponents cut to ``max_opponents``,
        alpha_cd 1 (no tow) at every stage when not given.

        A car at rest is planned from a creep of :data:`CREEP_SPEED` along its heading:
        the speed sqrt(v_x^2 + v_y^2) in the path rows has no derivative at 0, and IPOPT
        stops at once with Invalid_Number_Detected. A moving car's state is untouched.
        """
        opt = self.options
        state = np.array(state, dtype=float).ravel()
        if state.size != N_STATES or not np.all(np.isfinite(state)):
            raise ValueError(f"Planner.solve: the state must be {N_STATES} finite numbers "
                             f"[X, Y, phi, v_x, v_y, r], got {state.tolist()}")
        if np.hypot(state[3], state[4]) < CREEP_SPEED:
            state[3] = CREEP_SPEED
        u_prev = np.asarray(u_prev, dtype=float).ravel()
        opponents = list(opponents or [])[:opt.max_opponents]
        alpha_cd = (np.ones(opt.horizon) if alpha_cd is None
                    else np.asarray(alpha_cd, float).ravel())
        return state, u_prev, opponents, alpha_cd

    def _plan(self, problem: _Problem, z: np.ndarray, p: np.ndarray, s_guess: np.ndarray,
              success: bool, status: str, elapsed: float, iterations: int,
              cost: float) -> Plan:
        N = self.options.horizon
        z = _fit(z, problem.nlp["x"].numel())  # a fallback may come from another NLP
        X = z[:self._n_x].reshape(N + 1, N_STATES)
        U = z[self._n_x:self._n_x + self._n_u].reshape(N, N_CONTROLS)
        s = s_guess + np.asarray(problem.ds_of(z, p)).ravel()
        return Plan(u=U[0].copy(), states=X, inputs=U, s=s, success=success, status=status,
                    solve_s=elapsed, iterations=iterations, cost=cost)

    def _shifted(self, z: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The last plan moved one step on: the warm start and the fallback.

        Kept for the last (plan, state) pair: a race step asks for it up to three times
        (the drafting forecast, Algorithm 1's vicinity check and the warm start). The
        result is shared, so callers copy before they write.
        """
        key = np.asarray(state, dtype=float).tobytes()
        cached = self._shift_cache
        if cached is not None and cached[0] is z and cached[1] == key:
            return cached[2]
        shifted = self._shift(z, state)
        self._shift_cache = (z, key, shifted)
        return shifted

    def _shift(self, z: np.ndarray, state: np.ndarray) -> np.ndarray:
        N = self.options.horizon
        X = z[:self._n_x].reshape(N + 1, N_STATES).copy()
        U = z[self._n_x:self._n_x + self._n_u].reshape(N, N_CONTROLS).copy()
        X = np.vstack([X[1:], X[-1:]])
        X[-1] = np.asarray(self._step_numeric(X[-2], U[-1])).ravel()
        U = np.vstack([U[1:], U[-1:]])
        X[0] = state
        slacks = z[self._n_x + self._n_u:].reshape(-1, N + 1)  # 2 rows, 3 with racecraft
        return np.r_[X.ravel(), U.ravel(), _shift_rows(slacks.T).T.ravel()]

    def _shifted_lam_x(self, lam: np.ndarray) -> np.ndarray:
        N = self.options.horizon
        X = _shift_rows(lam[:self._n_x].reshape(N + 1, N_STATES))
        U = _shift_rows(lam[self._n_x:self._n_x + self._n_u].reshape(N, N_CONTROLS))
        slacks = _shift_rows(lam[self._n_x + self._n_u:].reshape(-1, N + 1).T).T
        return np.r_[X.ravel(), U.ravel(), slacks.ravel()]

    def _shifted_lam_g(self, lam: np.ndarray) -> np.ndarray:
        N = self.options.horizon
        n_path = 3 * (N + 1)
        path = _shift_rows(lam[N_STATES:N_STATES + n_path].reshape(N + 1, 3))
        n_shooting = N * (N_STATES + 1)
        shooting = _shift_rows(lam[N_STATES + n_path:N_STATES + n_path + n_shooting]
                               .reshape(N, N_STATES + 1))
        # The edge rows, then racecraft's: cornering, per stage, terminal. The stage rows
        # move on; the others stay.
        rest = lam[N_STATES + n_path + n_shooting:]
        if rest.size > 2:
            fixed = 2 + cornering.N_ROWS
            rest = np.r_[rest[:fixed], _shift_rows(rest[fixed:-1, None]).ravel(), rest[-1:]]
        return np.r_[lam[:N_STATES], path.ravel(), shooting.ravel(), rest]

    def _step_numeric(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return model(self.car).step(x, u, self.options.dt, self.options.substeps)

    def reset(self) -> None:
        """Forget the warm start (e.g. after the car was moved)."""
        self._z_prev, self._lam_prev = None, None
        self.failed_in_row = 0
