"""Dynamic bicycle model with aerodynamic downforce and drag, paper Eq. 1 (Sec. III-A).

State  theta = [X, Y, phi, v_x, v_y, r]  (m, m, rad, m/s, m/s, rad/s)
Input  u     = [delta, D]                (rad, -; D = 1 full throttle, -1 full braking)

    X'   = v_x cos(phi) - v_y sin(phi)
    Y'   = v_x sin(phi) + v_y cos(phi)
    phi' = r
    v_x' = (F_Rx - F_Fy sin(delta) + m v_y r) / m
    v_y' = (F_Ry + F_Fy cos(delta) - m v_x r) / m
    r'   = (F_Fy l_F cos(delta) - F_Ry l_R) / I_z

with F_Fy = f_F(alpha_F, F_Fz), F_Ry = f_R(alpha_R, F_Rz) from Eq. 2 (:mod:`racing_lib.tire`),
the axle loads F_Fz = F_sFz + 1/2 C_lF rho S v_x^2 (likewise rear), and
F_Rx = (C_m1 - C_m2 v_x) D - C_R - F_d with F_d = 1/2 rho C_d S v_x^2 alpha_cd.

That is ``braking="paper"``. The default, ``braking="tyres"`` (ours, see the errata), gives
the car brakes and combined slip, because at 80 m/s the drivetrain term alone brakes at
about 1 g where the tyres could give 2.7 g:

    F_Rx,cmd = (C_m1 - C_m2 v_x) D h(D) + (1 - b) F_b D (1 - h(D)) tanh(v_x / V_ROLL)
    F_Fx,cmd =                            b  F_b D (1 - h(D)) tanh(v_x / V_ROLL)
    (F_Fx, F_Fy), (F_Rx,t, F_Ry) = friction ellipse of each axle (racing_lib.tire)
    F_Rx = F_Rx,t - C_R - F_d

with h(D) = (1 + tanh(D / D_BLEND)) / 2 the smooth switch from brakes to drive, F_b the
brake force at D = -1 and b the brake balance. The front axle's longitudinal force acts
along the front wheel:

    v_x' = (F_Rx + F_Fx cos(delta) - F_Fy sin(delta) + m v_y r) / m
    v_y' = (F_Ry + F_Fy cos(delta) + F_Fx sin(delta) - m v_x r) / m
    r'   = ((F_Fy cos(delta) + F_Fx sin(delta)) l_F - F_Ry l_R) / I_z

Two slips of the paper are mended (see the book's errata): it prints ``m v_s r`` where the
kinematics need ``m v_x r``, and ``omega`` in the slip angles where it means the yaw rate r.

Guards, because the slip angles divide by v_x: they use sqrt(v_x^2 + V_GUARD^2) in place
of v_x (a 0.008 % change at 80 m/s), and the rolling resistance fades in as
tanh(v_x / 0.5 m/s) so that a car at rest does not roll backwards.

The equations are written once (:func:`dynamics`), on CasADi symbols or numbers;
:class:`VehicleModel` wraps them as CasADi Functions with an RK4 step and numpy helpers.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from racing_lib._ops import is_casadi, ops_for
from racing_lib.params import VehicleParams
from racing_lib.tire import axle_lateral_force, combined_axle_forces

STATE_NAMES = ("X", "Y", "phi", "vx", "vy", "r")
CONTROL_NAMES = ("delta", "D")
N_STATES, N_CONTROLS = len(STATE_NAMES), len(CONTROL_NAMES)
V_GUARD = 1.0  # m/s, keeps the slip angles finite at standstill
V_ROLL = 0.5  # m/s, speed over which rolling resistance and the brakes fade in
D_BLEND = 0.02  # width of the smooth switch between brakes (D < 0) and drive (D > 0)

FORCE_NAMES = ("alpha_F", "alpha_R", "F_Fz", "F_Rz", "F_Fy", "F_Ry", "F_Rx", "F_d", "F_Fx")


def axle_loads(vx: Any, car: VehicleParams) -> tuple[Any, Any]:
    """F_Fz, F_Rz: static axle loads plus downforce, Eq. 1.4 and 1.5 [N]."""
    q = 0.5 * car.rho * car.area * vx**2  # dynamic pressure times area
    return car.static_front_load + car.cl_f * q, car.static_rear_load + car.cl_r * q


def longitudinal_commands(vx: Any, D: Any, car: VehicleParams) -> tuple[Any, Any]:
    """(front, rear) longitudinal tyre forces that D asks for, before the grip limit [N].

    ``braking="tyres"`` only: drive on the rear axle for D > 0, brakes split by the
    balance for D < 0, blended over D_BLEND so that the force is smooth in D.
    """
    op = ops_for(vx, D)
    drive_share = 0.5 * (1 + op.tanh(D / D_BLEND))
    brake = car.brake_force_max * D * (1 - drive_share) * op.tanh(vx / V_ROLL)
    drive = (car.cm1 - car.cm2 * vx) * D * drive_share
    return car.brake_balance * brake, drive + (1 - car.brake_balance) * brake


def forces(vx: Any, vy: Any, r: Any, delta: Any, D: Any, car: VehicleParams,
           alpha_cd: Any = 1.0) -> dict[str, Any]:
    """Slip angles [rad] and forces [N] of Eq. 1, keyed by :data:`FORCE_NAMES`.

    F_Rx is the rear longitudinal force net of rolling resistance and drag, as in the
    paper; F_Fx the front axle's longitudinal force along its wheel (0 with
    ``braking="paper"``).
    """
    op = ops_for(vx, vy, r, delta, D, alpha_cd)
    vx_safe = op.sqrt(vx**2 + V_GUARD**2)
    alpha_F = -op.atan((r * car.lf + vy) / vx_safe) + delta
    alpha_R = op.atan((r * car.lr - vy) / vx_safe)
    F_Fz, F_Rz = axle_loads(vx, car)
    F_d = 0.5 * vx**2 * car.rho * car.cd * car.area * alpha_cd
    resistance = car.cr * op.tanh(vx / V_ROLL) + F_d
    n = car.tyres_per_axle
    if car.braking == "paper":
        F_Fx = 0.0 * vx
        F_Fy = axle_lateral_force(alpha_F, F_Fz, car.front_tire, n)
        F_Ry = axle_lateral_force(alpha_R, F_Rz, car.rear_tire, n)
        F_Rx = (car.cm1 - car.cm2 * vx) * D - resistance
    else:
        front, rear = longitudinal_commands(vx, D, car)
        F_Fx, F_Fy = combined_axle_forces(alpha_F, front, F_Fz, car.front_tire, n)
        F_Rt, F_Ry = combined_axle_forces(alpha_R, rear, F_Rz, car.rear_tire, n)
        F_Rx = F_Rt - resistance
    return dict(alpha_F=alpha_F, alpha_R=alpha_R, F_Fz=F_Fz, F_Rz=F_Rz,
                F_Fy=F_Fy, F_Ry=F_Ry, F_Rx=F_Rx, F_d=F_d, F_Fx=F_Fx)


def velocity_derivatives(vx: Any, vy: Any, r: Any, delta: Any, D: Any, car: VehicleParams,
                         alpha_cd: Any = 1.0) -> tuple[Any, Any, Any]:
    """(v_x', v_y', r') of Eq. 1: the part of the model that does not depend on the frame.

    The raceline optimiser uses it with curvilinear kinematics, the simulator and the
    NMPC with the Cartesian ones of :func:`dynamics`.
    """
    op = ops_for(vx, vy, r, delta, D, alpha_cd)
    f = forces(vx, vy, r, delta, D, car, alpha_cd)
    F_Fx, F_Fy, F_Ry, F_Rx = f["F_Fx"], f["F_Fy"], f["F_Ry"], f["F_Rx"]
    sin_d, cos_d = op.sin(delta), op.cos(delta)
    front_lateral = F_Fy * cos_d + F_Fx * sin_d  # the front force across the car
    vx_dot = (F_Rx + F_Fx * cos_d - F_Fy * sin_d + car.m * vy * r) / car.m
    vy_dot = (F_Ry + front_lateral - car.m * vx * r) / car.m  # paper: m v_s r
    r_dot = (front_lateral * car.lf - F_Ry * car.lr) / car.iz
    return vx_dot, vy_dot, r_dot


def dynamics(state: Any, control: Any, car: VehicleParams, alpha_cd: Any = 1.0) -> Any:
    """theta' = f(theta, u), paper Eq. 1.

    Args:
        state: [X, Y, phi, v_x, v_y, r], a CasADi column or a sequence / numpy array
            whose first axis is the state (further axes broadcast).
        control: [delta, D], likewise.
        car: vehicle parameters.
        alpha_cd: drafting factor on the drag (1 without drafting).

    Returns:
        The time derivative, a CasADi column for CasADi input, else a numpy array.
    """
    _, _, phi, vx, vy, r = (state[i] for i in range(N_STATES))
    delta, D = control[0], control[1]
    op = ops_for(phi, vx, vy, r, delta, D, alpha_cd)
    vx_dot, vy_dot, r_dot = velocity_derivatives(vx, vy, r, delta, D, car, alpha_cd)
    rows = [vx * op.cos(phi) - vy * op.sin(phi), vx * op.sin(phi) + vy * op.cos(phi),
            r, vx_dot, vy_dot, r_dot]
    if any(is_casadi(v) for v in rows):
        return ca.vertcat(*rows)
    return np.stack(np.broadcast_arrays(*rows))


def rk4(f: Callable[[Any, Any, Any], Any], x: Any, u: Any, p: Any, dt: float,
        substeps: int = 1) -> Any:
    """Classic fourth-order Runge-Kutta over dt, in ``substeps`` equal steps, u held."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = f(x, u, p)
        k2 = f(x + h / 2 * k1, u, p)
        k3 = f(x + h / 2 * k2, u, p)
        k4 = f(x + h * k3, u, p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


class VehicleModel:
    """Eq. 1 as CasADi Functions, with numpy helpers for simulation and plots.

    Attributes:
        car: the parameters.
        ode: CasADi Function (x[6], u[2], alpha_cd) -> x'[6].
        force_function: CasADi Function (x, u, alpha_cd) -> the :data:`FORCE_NAMES`.
    """

    def __init__(self, car: VehicleParams):
        self.car = car
        x = ca.SX.sym("x", N_STATES)
        u = ca.SX.sym("u", N_CONTROLS)
        a = ca.SX.sym("alpha_cd")
        self.ode = ca.Function("ode", [x, u, a], [dynamics(x, u, car, a)],
                               ["x", "u", "alpha_cd"], ["xdot"])
        f = forces(x[3], x[4], x[5], u[0], u[1], car, a)
        self.force_function = ca.Function("forces", [x, u, a], [f[k] for k in FORCE_NAMES],
                                          ["x", "u", "alpha_cd"], list(FORCE_NAMES))
        self._steps: dict[tuple[float, int], ca.Function] = {}

    def step_function(self, dt: float, substeps: int = 1) -> ca.Function:
        """CasADi Function (x, u, alpha_cd) -> x after dt seconds of RK4 (cached)."""
        key = (float(dt), int(substeps))
        if key not in self._steps:
            x = ca.SX.sym("x", N_STATES)
            u = ca.SX.sym("u", N_CONTROLS)
            a = ca.SX.sym("alpha_cd")
            x_next = rk4(self.ode, x, u, a, dt, substeps)
            self._steps[key] = ca.Function("rk4_step", [x, u, a], [x_next],
                                           ["x", "u", "alpha_cd"], ["x_next"])
        return self._steps[key]

    def derivative(self, state: Any, control: Any, alpha_cd: float = 1.0) -> np.ndarray:
        """theta' for one state as a numpy vector."""
        return np.asarray(self.ode(state, control, alpha_cd)).ravel()

    def step(self, state: Any, control: Any, dt: float, substeps: int = 1,
             alpha_cd: float = 1.0) -> np.ndarray:
        """The state after dt seconds of RK4 with the input held."""
        return np.asarray(self.step_function(dt, substeps)(state, control, alpha_cd)).ravel()

    def forces(self, state: Any, control: Any, alpha_cd: float = 1.0) -> dict[str, float]:
        """Slip angles and forces at one state, as floats (see :func:`forces`)."""
        out = self.force_function(state, control, alpha_cd)
        return {k: float(v) for k, v in zip(FORCE_NAMES, out, strict=True)}

    def simulate(self, x0: Any, controls: Callable[[float, np.ndarray], Any] | Any,
                 dt: float, steps: int | None = None, substeps: int = 1,
                 alpha_cd: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate from x0 with RK4.

        Args:
            x0: initial state.
            controls: an (n, 2) array of inputs, one per step, or a function
                (t, x) -> [delta, D] called at every step.
            dt: step [s].
            steps: number of steps (default: the length of the input array).
            substeps: RK4 sub-steps per step.
            alpha_cd: drafting factor held during the run.

        Returns:
            (t [n+1], states [n+1, 6], inputs [n, 2]).
        """
        if callable(controls):
            if steps is None:
                raise ValueError("steps is needed when controls is a function")
            policy = controls
        else:
            table = np.atleast_2d(np.asarray(controls, dtype=float))
            if table.shape[1] != N_CONTROLS:
                raise ValueError(f"controls must have {N_CONTROLS} columns, got {table.shape}")
            steps = len(table) if steps is None else steps
            if steps > len(table):
                raise ValueError(f"steps={steps} but only {len(table)} inputs were given")

            def policy(_t: float, _x: np.ndarray, _table: np.ndarray = table) -> np.ndarray:
                return _table[int(round(_t / dt))]

        step = self.step_function(dt, substeps)
        xs = np.empty((steps + 1, N_STATES))
        us = np.empty((steps, N_CONTROLS))
        xs[0] = np.asarray(x0, dtype=float).ravel()
        for k in range(steps):
            us[k] = np.asarray(policy(k * dt, xs[k]), dtype=float).ravel()
            xs[k + 1] = np.asarray(step(xs[k], us[k], alpha_cd)).ravel()
        return np.arange(steps + 1) * dt, xs, us


@lru_cache(maxsize=8)
def model(car: VehicleParams) -> VehicleModel:
    """A shared :class:`VehicleModel` per parameter set (building one costs a few ms)."""
    return VehicleModel(car)


def top_speed(car: VehicleParams, alpha_cd: float = 1.0) -> float:
    """Speed at which full throttle only balances drag and rolling resistance [m/s].

    Found as the root of v_x'(v) of Eq. 1 driving straight with D = 1.
    """
    from scipy.optimize import brentq

    def accel(v: float) -> float:
        return float(velocity_derivatives(v, 0.0, 0.0, 0.0, 1.0, car, alpha_cd)[0])

    hi = 10.0
    while accel(hi) > 0:
        hi *= 1.5
        if hi > 1e4:
            raise ValueError("the car accelerates at any speed: check C_d, C_m2 and C_R")
    return float(brentq(accel, 1.0, hi, xtol=1e-9))


def acceleration_time(car: VehicleParams, v_from: float, v_to: float, dt: float = 0.01,
                      alpha_cd: float = 1.0) -> float:
    """Time to accelerate straight at full throttle from v_from to v_to [s] (RK4 of Eq. 1)."""
    if not 0 <= v_from < v_to:
        raise ValueError(f"need 0 <= v_from < v_to, got {v_from} and {v_to}")
    if v_to >= top_speed(car, alpha_cd):
        raise ValueError(f"v_to = {v_to} m/s is at or above the top speed")
    step = model(car).step_function(dt)
    x = np.array([0, 0, 0, v_from, 0, 0], dtype=float)
    t = 0.0
    while True:
        x_next = np.asarray(step(x, [0.0, 1.0], alpha_cd)).ravel()
        if x_next[3] >= v_to:  # interpolate inside the last step
            return t + dt * (v_to - x[3]) / (x_next[3] - x[3])
        x, t = x_next, t + dt


SAFE_SLIP_FRACTION = 0.75  # the safe slip as a share of the tyre's peak slip angle


@lru_cache(maxsize=8)
def peak_slip_angle(car: VehicleParams) -> float:
    """Slip angle of the largest lateral force of the front axle at its static load [rad].

    The root of dF_y/dalpha, found numerically on Eq. 2 (about 0.093 rad for the AV-21).
    """
    from scipy.optimize import brentq

    load, tire, tyres = car.static_front_load, car.front_tire, car.tyres_per_axle
    h = 1e-6

    def slope(alpha: float) -> float:
        return float(axle_lateral_force(alpha + h, load, tire, tyres)
                     - axle_lateral_force(alpha - h, load, tire, tyres)) / (2 * h)

    return float(brentq(slope, 1e-3, 0.5, xtol=1e-8))


def safe_slip_angle(car: VehicleParams) -> float:
    """alpha_safe: the one safe slip of the book [rad], SAFE_SLIP_FRACTION of the peak.

    C_st (Eq. 9) penalises slip beyond it and the raceline is bounded by it, so the line
    the NMPC follows lies where C_st is zero. On Eq. 2's flat top the axle still gives
    about 97 % of its peak force there (about 0.070 rad for the AV-21).
    """
    return SAFE_SLIP_FRACTION * peak_slip_angle(car)


def braking_run(car: VehicleParams, v_from: float, v_to: float,
                dt: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full braking (D = -1) in a straight line from v_from down to v_to (RK4 of Eq. 1).

    Args:
        car: the car; its ``braking`` picks the brakes or the paper's drivetrain term.
        v_from: initial speed [m/s].
        v_to: final speed [m/s], 0 < v_to < v_from.
        dt: integration step [s] (default 0.01).

    Returns:
        (t [s], speed [m/s], distance [m]) at every step, the last row at v_to exactly.

    Example:
        >>> from racing_lib.params import av21
        >>> t, v, x = braking_run(av21(), 80.0, 30.0)
        >>> round(float(t[-1]), 2), round(float(x[-1]))  # seconds and metres
        (2.31, 123)
    """
    if not 0 < v_to < v_from:
        raise ValueError(f"need 0 < v_to < v_from, got v_from={v_from} and v_to={v_to}")
    step = model(car).step_function(dt)
    rows = [np.array([0.0, 0.0, 0.0, v_from, 0.0, 0.0])]
    while rows[-1][3] > v_to:
        rows.append(np.asarray(step(rows[-1], [0.0, -1.0], 1.0)).ravel())
        if len(rows) > 1e6:
            raise ValueError("the car does not slow down: check brake_force_max")
    xs = np.array(rows)
    t = np.arange(len(xs)) * dt
    last = (xs[-2, 3] - v_to) / (xs[-2, 3] - xs[-1, 3])  # where v_to falls in the last step
    t[-1] = t[-2] + last * dt
    xs[-1] = xs[-2] + last * (xs[-1] - xs[-2])
    return t, xs[:, 3], xs[:, 0]


@lru_cache(maxsize=8)
def _steady_solver(car: VehicleParams) -> tuple[ca.Function, ca.Function]:
    """Residual and Newton solver of the steady turn, unknowns (delta, D, beta)."""
    z, p = ca.SX.sym("z", 3), ca.SX.sym("p", 2)  # (delta, D, body slip beta), (speed, R)
    vx, vy = p[0] * ca.cos(z[2]), p[0] * ca.sin(z[2])
    residual = ca.Function("g", [z, p], [ca.vertcat(*velocity_derivatives(
        vx, vy, p[0] / p[1], z[0], z[1], car))])
    solver = ca.rootfinder("steady", "newton", residual,
                           {"abstol": 1e-9, "max_iter": 100, "error_on_fail": False,
                            "show_eval_warnings": False})
    return residual, solver


def _steady_newton(car: VehicleParams, solver: ca.Function, residual: ca.Function,
                   speed: float, radius: float,
                   guess: tuple[float, float, float]) -> np.ndarray | None:
    """Newton's (delta, D, beta) of a steady turn from ``guess``, or None if it fails."""
    start = [guess[0], guess[1], float(np.arcsin(np.clip(guess[2] / speed, -0.5, 0.5)))]
    sol = np.asarray(solver(ca.DM(start), ca.DM([speed, radius]))).ravel()
    if not np.all(np.isfinite(sol)):
        return None
    res = np.abs(np.asarray(residual(sol, [speed, radius])).ravel())
    if res.max() > 1e-5 or abs(sol[0]) > car.delta_max or abs(sol[2]) > 0.5:
        return None
    return sol


def steady_cornering(car: VehicleParams, speed: float, radius: float,
                     guess: tuple[float, float, float] | None = None,
                     drive_limit: bool = True) -> dict[str, float]:
    """Steady turn of constant radius at constant speed (a skidpad test of Eq. 1).

    Solves v_x' = v_y' = r' = 0 with r = speed / radius for (delta, D, v_y), speed being
    |v|. Returns the inputs, slip angles and forces, and raises ValueError when no steady
    state exists (the tyres cannot give the lateral force, or, with ``drive_limit``, the
    drive cannot give the thrust within |D| <= 1). ``guess`` is (delta, D, v_y) to start
    Newton from; by default the kinematic steering L / R.
    """
    if speed <= 0 or radius <= 0:
        raise ValueError(f"speed and radius must be positive, got {speed} and {radius}")
    residual, solver = _steady_solver(car)
    steer = min(car.wheelbase / radius, car.delta_max)
    # Newton from the kinematic steering; a second start (no drive, the kinematic body
    # slip) catches the turns near the steering limit where the first one diverges.
    guesses = [guess] if guess is not None else [(steer, 0.1, 0.0),
                                                 (steer, 0.0, car.lr * speed / radius)]
    for start_guess in guesses:
        sol = _steady_newton(car, solver, residual, speed, radius, start_guess)
        if sol is not None and not (drive_limit and abs(sol[1]) > 1):
            break
    else:
        raise ValueError(f"no steady turn of radius {radius} m at {speed} m/s")
    r = speed / radius
    x = [0.0, 0.0, 0.0, speed * float(np.cos(sol[2])), speed * float(np.sin(sol[2])), r]
    out = dict(delta=float(sol[0]), D=float(sol[1]), vy=x[4], vx=x[3], r=r,
               lateral_acceleration=speed**2 / radius)
    out.update(model(car).forces(x, [sol[0], sol[1]]))
    return out


def lateral_limit(car: VehicleParams, speed: float, radius_guess: float = 100.0) -> float:
    """Largest steady lateral acceleration the tyres give at ``speed`` [m/s^2].

    The smallest radius with a steady turn (:func:`steady_cornering`, drive unlimited so
    that only grip counts), found by bisection on the radius: the model's own limit.
    """
    lo = hi = max(radius_guess, speed**2 / (5 * car.g))
    try:  # find a radius that works, then one that does not
        steady_cornering(car, speed, hi, drive_limit=False)
    except ValueError:
        while True:
            hi *= 1.5
            if hi > 1e5:
                raise ValueError(f"no steady turn at {speed} m/s") from None
            try:
                steady_cornering(car, speed, hi, drive_limit=False)
                break
            except ValueError:
                lo = hi
    else:
        while lo > 1.0:
            lo /= 1.5
            try:
                steady_cornering(car, speed, lo, drive_limit=False)
                hi = lo
            except ValueError:
                break
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        try:
            steady_cornering(car, speed, mid, drive_limit=False)
            hi = mid
        except ValueError:
            lo = mid
        if hi - lo < 1e-3 * hi:
            break
    return speed**2 / hi


def steady_lateral_speed(car: VehicleParams, speed: Any, curvature: Any) -> np.ndarray:
    """Body lateral speed v_y of the steady turn at each (speed, curvature) [m/s].

    The reference against which a line's sliding is measured: even without any slide a
    car at its lateral limit has v_y of a few m/s at 80 m/s, because the rear tyres need
    their slip angle. Curvature in 1/m (positive: left turn); |curvature| < 1e-4 counts
    as straight (0); NaN where no steady turn exists (the drive is not limited).

    Example:
        >>> from racing_lib.params import av21
        >>> round(float(steady_lateral_speed(av21(), [80.0], [1 / 400])[0]), 2)
        -1.97
    """
    speeds = np.atleast_1d(np.asarray(speed, dtype=float))
    kappas = np.broadcast_to(np.asarray(curvature, dtype=float), speeds.shape)
    out = np.zeros_like(speeds)
    for i, (v, k) in enumerate(zip(speeds, kappas, strict=True)):
        if abs(k) < 1e-4:
            continue
        try:
            out[i] = np.sign(k) * steady_cornering(car, v, 1 / abs(k), drive_limit=False)["vy"]
        except ValueError:
            out[i] = np.nan
    return out


def braking_deceleration(speed: Any, car: VehicleParams) -> Any:
    """The car's deceleration at D = -1 driving straight at ``speed`` [m/s] (a float or
    an array) [m/s^2]: -(F_Rx + F_Fx) / m of Eq. 1 (:func:`racing_lib.vehicle.forces`:
    the brakes or, with ``braking="paper"``, the drivetrain, with rolling resistance
    and drag, no tow)."""
    speed = np.asarray(speed, dtype=float)
    zero = np.zeros_like(speed)
    f = forces(speed, zero, zero, zero, zero - 1.0, car)
    return -(f["F_Rx"] + f["F_Fx"]) / car.m
