"""A simple driver: pure pursuit for the steering and a proportional speed controller.

The opponents of the race follow the raceline (or a line beside it) with it, at a chosen
fraction of the raceline's speed; Algorithm 1 uses the same pure pursuit to build its two
initial trajectories towards either side of an opponent. It is deliberately plain: the
NMPC is the subject of the paper, the opponents only need to drive a clean line.

Pure pursuit (Coulter 1992) steers the bicycle onto the arc through a look-ahead point
at distance l_d:

    delta = atan(2 (l_f + l_r) sin(eta) / l_d)

where eta is the angle of the look-ahead point seen from the car's axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from racing_lib.grip import braking_share
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline


@dataclass(frozen=True)
class TrackingGains:
    """Settings of the driver.

    Attributes:
        lookahead_time: look-ahead distance per unit speed [s].
        min_lookahead: shortest look-ahead distance [m].
        speed_gain: driving command per m/s of speed error [s/m].
        preview_time: the speed target is the slowest of the next preview_time x speed
            metres of the line [s].
        time_gap: a car in the driver's lane ahead is followed at least this far behind,
            in seconds at the driver's speed, plus ``min_gap`` [s].
        min_gap: the shortest bumper-to-bumper gap kept to a car ahead [m].
        gap_gain: speed target per metre of gap error while following [1/s].
        grip_limited: drive and brake only with the grip the turn leaves (the friction
            ellipse of :func:`racing_lib.grip.braking_share`, at the car's v_x r):
            braking at least ``min_brake`` of full braking, and no throttle beyond the
            lateral limit, where the car slides and throttle would spin it (default
            False: drive and brake as the speed error asks).
        min_brake: see ``grip_limited`` [-] (default 0.1).
    """

    lookahead_time: float = 0.5
    min_lookahead: float = 10.0
    speed_gain: float = 0.3
    preview_time: float = 0.6
    time_gap: float = 0.3
    min_gap: float = 3.0
    gap_gain: float = 0.5
    grip_limited: bool = False
    min_brake: float = 0.1

    def __post_init__(self) -> None:
        if self.lookahead_time <= 0 or self.min_lookahead <= 0 or self.speed_gain <= 0:
            raise ValueError("TrackingGains: lookahead_time, min_lookahead and speed_gain "
                             "must be positive")


def pure_pursuit(state: Any, target_x: float, target_y: float, car: VehicleParams) -> float:
    """Steering angle [rad] that puts the car on the arc through (target_x, target_y)."""
    x, y, phi = float(state[0]), float(state[1]), float(state[2])
    dx, dy = target_x - x, target_y - y
    distance = max(np.hypot(dx, dy), 1e-3)
    eta = np.arctan2(dy, dx) - phi
    delta = np.arctan(2.0 * (car.lf + car.lr) * np.sin(eta) / distance)
    return float(np.clip(delta, -car.delta_max, car.delta_max))


def speed_command(speed: float, target: float, gains: TrackingGains) -> float:
    """Driving command D in [-1, 1] from the speed error [m/s]."""
    return float(np.clip(gains.speed_gain * (target - speed), -1.0, 1.0))


def rate_limited(delta: float, previous: float, car: VehicleParams, dt: float) -> float:
    """The steering angle moved at most delta_rate_max dt from the previous one [rad]."""
    step = car.delta_rate_max * dt
    return float(np.clip(delta, previous - step, previous + step))


class LineFollower:
    """Drives along a raceline, ``offset`` metres to its left, at ``speed_fraction`` of it.

    Args:
        line: the line to follow.
        car: the follower's parameters (for the wheelbase and the steering limits).
        offset: lateral offset from the line, positive to the left [m].
        speed_fraction: target speed as a fraction of the line's speed [-].
        gains: the driver's settings.
    """

    def __init__(self, line: Raceline, car: VehicleParams, offset: float = 0.0,
                 speed_fraction: float = 1.0, gains: TrackingGains | None = None):
        if not 0.0 < speed_fraction <= 1.2:
            raise ValueError(f"speed_fraction must be in (0, 1.2], got {speed_fraction}")
        self.line, self.car, self.offset = line, car, float(offset)
        self.speed_fraction = float(speed_fraction)
        self.gains = gains or TrackingGains()

    def point(self, s: float) -> np.ndarray:
        """The followed line's point at raceline arc length s [m]."""
        t = self.line.tangent(s)
        return self.line.position(s) + self.offset * np.array([-t[1], t[0]])

    def target_speed(self, s: float, preview: float = 0.0) -> float:
        """The speed the follower aims for at arc length s [m/s]: its fraction of the
        slowest raceline speed over the next ``preview`` metres (so it brakes in time)."""
        ahead = s + np.linspace(0.0, preview, 8)
        return self.speed_fraction * float(np.min(self.line.speed_at(ahead)))

    def control(self, state: Any, s: float, previous_delta: float, dt: float,
                ahead: tuple[float, float] | None = None,
                alongside: bool = False) -> np.ndarray:
        """Inputs [delta, D] at ``state`` whose raceline arc length is ``s``.

        ``ahead``: (gap [m], speed [m/s]) of the nearest car ahead in the driver's lane,
        gap bumper to bumper. The driver keeps its line and does not pass: it holds
        ``min_gap + time_gap * speed`` behind (a plain adaptive cruise control).
        ``alongside``: another car overlaps it along the track (this driver holds its
        line anyway; :class:`DefendingFollower` then makes no move).
        """
        g = self.gains
        speed = float(np.hypot(state[3], state[4]))
        lookahead = max(g.min_lookahead, g.lookahead_time * speed)
        target = self.point(s + lookahead)
        delta = rate_limited(pure_pursuit(state, target[0], target[1], self.car),
                             previous_delta, self.car, dt)
        v_target = self.target_speed(s, g.preview_time * speed)
        if ahead is not None:
            gap, v_ahead = ahead
            v_target = min(v_target, v_ahead + g.gap_gain * (gap - g.min_gap
                                                             - g.time_gap * speed))
        command = speed_command(speed, v_target, g)
        if g.grip_limited:
            share = float(braking_share(speed, float(state[3]) * float(state[5]), self.car))
            # A car turning beyond its lateral limit slides: throttle would spin it.
            command = float(np.clip(command, -max(share, g.min_brake),
                                    1.0 if share > 0.0 else 0.0))
        return np.array([delta, command])


def rollout(driver: LineFollower, step: Any, state: Any, s0: float, delta: float,
            horizon: int, dt: float, ahead: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """``driver`` driving the model for ``horizon`` steps from ``state``.

    Args:
        driver: the driver.
        step: the model's step, ``step(x, u, alpha_cd) -> x_next`` over ``dt``.
        state: [X, Y, phi, v_x, v_y, r] now; its raceline arc length is ``s0`` [m].
        delta: the steering angle applied last [rad] (for the rate limit).
        horizon: N, the number of steps.
        dt: the step [s].
        ahead: ``ahead(k, x)``: the driver's (gap [m], speed [m/s]) to a car ahead at
            step k and state x, or None (default: no car).

    Returns:
        The (N + 1, 6) states and the (N, 2) inputs [delta, D].
    """
    n_states = len(np.ravel(state))
    X = np.empty((horizon + 1, n_states))
    U = np.empty((horizon, 2))
    X[0] = np.ravel(state)
    s = float(s0)
    for k in range(horizon):
        x = X[k]
        U[k] = driver.control(x, s, delta, dt, ahead=None if ahead is None else ahead(k, x))
        delta = float(U[k, 0])
        X[k + 1] = np.asarray(step(x, U[k], 1.0)).ravel()
        s += float(np.hypot(x[3], x[4])) * dt
    return X, U


class DefendingFollower(LineFollower):
    """A :class:`LineFollower` that races: before a braking zone it moves to the inside of
    the corner, as a leader covers the inside line against a pass (ours).

    A braking zone is ahead when the raceline's speed within ``preview`` seconds at the
    driver's speed falls below ``1 - drop`` of its speed here; the inside is the side
    the raceline turns to at its slowest point there. The driver's offset then moves
    towards ``defend_offset`` metres to that side of its own line (kept ``edge_keep``
    metres plus half the car's width from the edge), at ``lateral_rate`` m/s, and back
    to its own line afterwards. It makes no move while another car is alongside.

    Args:
        line, car, offset, speed_fraction, gains: as for :class:`LineFollower`.
        track: the track, for the room to its edges.
        defend_offset: how far it moves to the inside [m] (default 2).
        preview: how far ahead it looks for a braking zone [s] (default 2).
        drop: the speed drop that makes a braking zone [-] (default 0.1).
        lateral_rate: how fast its offset moves [m/s] (default 1.5).
        edge_keep: room kept to the edge beyond half the car's width [m] (default 0.5).
    """

    def __init__(self, line: Raceline, car: VehicleParams, track: Any, offset: float = 0.0,
                 speed_fraction: float = 1.0, gains: TrackingGains | None = None,
                 defend_offset: float = 2.0, preview: float = 2.0, drop: float = 0.1,
                 lateral_rate: float = 1.5, edge_keep: float = 0.5):
        super().__init__(line, car, offset, speed_fraction, gains)
        if defend_offset < 0 or preview <= 0 or not 0 < drop < 1 or lateral_rate <= 0:
            raise ValueError("DefendingFollower: defend_offset >= 0, preview > 0, "
                             "0 < drop < 1 and lateral_rate > 0 needed")
        self.track, self.home = track, float(offset)
        self.defend_offset, self.preview, self.drop = defend_offset, preview, drop
        self.lateral_rate, self.edge_keep = lateral_rate, edge_keep

    def wanted_offset(self, s: float, speed: float) -> float:
        """The offset it moves towards at arc length s [m] and ``speed`` [m/s]."""
        ahead = s + np.linspace(0.0, max(self.preview * speed, 1.0), 16)
        v = self.line.speed_at(ahead)
        if float(np.min(v)) >= (1.0 - self.drop) * float(v[0]):
            return self.home
        apex = float(ahead[int(np.argmin(v))])
        inside = 1.0 if float(self.line.curvature_at(apex)) > 0 else -1.0
        want = self.home + inside * self.defend_offset
        point = self.line.position(s)
        left, right = self.track.room(float(point[0]), float(point[1]),
                                      keep=0.5 * self.car.width + self.edge_keep)
        return float(np.clip(want, -float(right), float(left)))

    def control(self, state: Any, s: float, previous_delta: float, dt: float,
                ahead: tuple[float, float] | None = None,
                alongside: bool = False) -> np.ndarray:
        """:meth:`LineFollower.control`, after the offset's move (none while a car is
        ``alongside``: a defender does not move into a car beside it)."""
        if not alongside:
            speed = float(np.hypot(state[3], state[4]))
            step = self.lateral_rate * dt
            move = self.wanted_offset(s, speed) - self.offset
            self.offset += float(np.clip(move, -step, step))
        return super().control(state, s, previous_delta, dt, ahead)
