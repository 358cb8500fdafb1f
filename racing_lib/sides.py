"""Racecraft as constraints: the side of a pass, following, and a terminal safe set (ours).

Algorithm 1 (paper Sec. IV-B.1) chooses a side of the target and hands the NMPC an
initial trajectory on it; nothing in the NLP keeps the plan there, and the soft keep-out
wall of :func:`racing_lib.costs.keep_out` has zero slope at its edge, so a converged plan
may cross behind the target's tail or accept a little contact. Here each candidate of
Algorithm 1 gets rows of its own, in the raceline's Frenet frame (s along it, n to its
left), with the ego car at (s_e, n_e) and the target's forecast at (s_o, n_o) per stage:

    Delta s = s_e - s_o,   Delta n = n_e - n_o,
    beta(Delta s) = c max(|Delta s| - L_o, 0)^2                   (the gate)

    left:    Delta n + beta(Delta s)           >= w_side
    right:  -Delta n + beta(Delta s)           >= w_side
    follow: -Delta s - tau_f max(v_e - v_o, 0) >= L_o + g_f

with L_o = (l_e + l_o) / 2 + ``length_margin`` the overlap length along the track and
w_side = (w_e + w_o) / 2 + ``side_clearance`` the side-by-side distance. The gate opens
the side rows only while the cars overlap along the track: 3 m further apart the lateral
freedom is c 9 m. max(., 0) and |.| are rounded, so every row is smooth. The follow gap
grows with the closing speed, a reaction time tau_f of it (as the safe distance of
Shalev-Shwartz et al., "On a Formal Model of Safe and Scalable Self-driving Cars", 2017):
a car as fast as its target may follow it at L_o + g_f, one closing on it needs more. The
standing gap g_f (``follow_gap``) keeps a follower out of the overlap, where the gate of
the side rows is shut: from L_o + g_f behind, a side candidate has c g_f^2 of lateral
room at once and can move across while it closes (at exactly L_o it would have to be
beside the target already, one step later).

The terminal safe set asks the same of the plan's last state after a brake to the
target's speed: with closing speed c_N = max(v_e,N - v_o,N, 0) and the car's braking
deceleration a_b, the ego car closes d_b = c_N^2 / (2 a_b) more, and the row of its mode
must hold at Delta s_N + d_b too (a car beside the target is safe where it is; a car
behind it in its lane must be able to stay behind). A brake at the plan's end alone is
not enough: past the horizon the bend takes grip from the brakes
(:func:`racing_lib.grip.braking_share`) and the target slows for it, so a set met on one
step could be out of reach on the next. d_b is therefore the distance
:class:`racing_lib.grip.BrakingAhead` closes along the bends ahead (with
``brake_fraction`` of the grip left, the target slowing with the line), written in the
form above with an effective v_o and a_b fitted at the warm start's last speed and
``spread`` above it (``braking_ahead`` 0: the target's last speed, and a_b the braking
the friction ellipse leaves at the plan's end).

Every row has a slack sigma_k >= 0 with the exact (L1) penalty ``penalty`` sigma_k in the
cost: above the rows' largest multiplier, a plan that meets the rows costs less than any
plan that does not (Nocedal and Wright, Numerical Optimization, Thm. 17.3). A candidate
whose slack exceeds ``feasibility_tol`` did not meet its rows and is dropped, and so is
one that leaves the track (a track-limit slack above that tolerance from its third stage
on): a side too narrow for the car is no side. Past the horizon, the terminal cornering
rows of :mod:`racing_lib.cornering` ask that the bend ahead leaves the car on the track.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from racing_lib._ops import ops_for

MODES = ("left", "right", "follow")
"""Algorithm 1's candidates with racecraft rows: pass on either side, or stay behind."""

# Row coefficients per mode: (c_side, sign of Delta n, c_follow).
_MODE_COEFFICIENTS = {"left": (1.0, 1.0, 0.0), "right": (1.0, -1.0, 0.0),
                      "follow": (0.0, 0.0, 1.0)}
SMOOTH = 0.05  # m, rounding of |.| and max(., 0) in the rows
N_TARGET_SCALARS = 7  # c_side, sign, c_follow, w_side, L_o, v_o at N, a_b


@dataclass(frozen=True)
class RacecraftOptions:
    """Settings of the racecraft rows (ours, not the paper's).

    Attributes:
        side_clearance: room kept between the two cars' sides when alongside [m]
            (default 0.5).
        length_margin: the overlap length is the two half lengths plus this [m]
            (default 1.0).
        gate_rate: c of the gate beta [1/m] (default 2: 3 m clear of the overlap the
            row leaves 18 m of lateral room).
        follow_time_gap: tau_f, the follow gap's growth with the closing speed [s]
            (default 0.2).
        follow_gap: g_f, the follow row's standing gap beyond the overlap length [m]
            (default 2).
        brake_fraction: the share of the braking left by the friction ellipse that the
            terminal set counts on [-] (default 0.8).
        braking_ahead: how long past the plan's end the terminal set follows the brake
            in behind the target along the raceline's bends, the target slowing with its
            share of the line's speed (:class:`racing_lib.grip.BrakingAhead`) [s]
            (default 5; 0: the plan's last braking, the target holding its speed).
        penalty: weight of the L1 slack of every row, per metre (default 1e4).
        feasibility_tol: a candidate whose largest slack exceeds this did not meet its
            rows [m] (default 0.02).
        reconsider: steps after which a stored mode is decided afresh (default 5).
        switch_margin: a fresh decision keeps the stored mode unless another is cheaper
            by more than this (default 0.5, in cost units: about 0.5 m of progress).
        side_lookahead: a side is closed when, before the ego car would be past the
            target at today's closing speed and ``pass_margin`` after, the room between
            the target's flank and that edge is less than the ego car's width plus
            ``side_room_margin``; the look at the target's forecast reaches that far, at
            least the NMPC's horizon and at most this time [s] (default 5; the forecast
            must reach this far). A closed side is no candidate while the ego car is
            still behind the target.
        side_room_margin: see ``side_lookahead`` [m] (default 0.5).
        pass_margin: see ``side_lookahead`` [s] (default 1).
        relaxed_edge: when every candidate is dropped, the one that meets its rows and
            leaves the track by least is applied still if that is at most this [m]
            (default 1; 0: never), before the guard: a plan clear of the target a little
            over the edge does less harm than the guard's driver braking in a bend.
        short_follow: when no candidate can be applied, apply the follow candidate that
            converged short of its rows if its plan keeps the car's nose
            ``side_clearance`` behind the target's tail at every stage and after braking
            to its speed (default True): its exact penalty brakes as hard as the model
            allows, where the guard's driver brakes only with the grip the turn leaves.
        guard_steps: steps in a row the last applied plan goes on when every candidate is
            dropped, before the follow driver steers (default 5).
        solo_straight: with no target engaged and no planned position within T_d of
            an opponent's, the main planner plans without the opponents (default True:
            none can be reached within the horizon, and their soft keep-out only slows
            the solve; False: with them, as the soft planner).
        grip_recovery: the main planner's recovery driver drives and brakes only with
            the grip the turn leaves (``TrackingGains.grip_limited``), and its solves
            without a warm start begin from that driver's rollout (default True; False:
            the plain driver and the raceline start of the soft planner).
        keep_committed_sides: no side closes for a car that can no longer brake in behind
            the target (the follow row after braking fails now) (default False).
        engage_time: the rows of an opponent ahead start when the car would reach it
            within this time even after braking to its speed, or when a plan comes within
            T_d of it (Algorithm 1's vicinity) [s] (default 2).
        corner_time: T of the terminal cornering rows (:mod:`racing_lib.cornering`): how
            far past the horizon the bend ahead is looked at [s] (default 1.5).
        corner_share: the share of the tyres' lateral limit those rows count on [-]
            (default 1).
        candidate_max_iter: IPOPT's iteration limit for the candidates (default 30; three
            times that from a cold start): a candidate that needs more is dropped, where
            the planner's own limit would let a hopeless one run for seconds.
        alternative_max_iter: IPOPT's iteration limit for a candidate started afresh on
            a step on which another one already met its rows, with no exact-Hessian
            retry (default 30; 0: as the other candidates): an alternative to a plan in
            hand is not worth a second of solving.

    Example:
        >>> RacecraftOptions().side_width(1.93, 1.93)
        2.43
    """

    side_clearance: float = 0.5
    length_margin: float = 1.0
    gate_rate: float = 2.0
    follow_time_gap: float = 0.2
    follow_gap: float = 2.0
    brake_fraction: float = 0.8
    braking_ahead: float = 5.0
    penalty: float = 1e4
    feasibility_tol: float = 0.02
    reconsider: int = 5
    switch_margin: float = 0.5
    side_lookahead: float = 5.0
    side_room_margin: float = 0.5
    pass_margin: float = 1.0
    engage_time: float = 2.0
    corner_time: float = 1.5
    corner_share: float = 1.0
    candidate_max_iter: int = 30
    alternative_max_iter: int = 30
    relaxed_edge: float = 1.0
    short_follow: bool = True
    guard_steps: int = 5
    keep_committed_sides: bool = False
    grip_recovery: bool = True
    solo_straight: bool = True

    def __post_init__(self) -> None:
        for name in ("side_clearance", "length_margin", "follow_time_gap", "follow_gap",
                     "side_lookahead", "side_room_margin", "engage_time", "corner_time",
                     "pass_margin", "relaxed_edge", "braking_ahead"):
            if getattr(self, name) < 0:
                raise ValueError(f"RacecraftOptions.{name} must be >= 0, "
                                 f"got {getattr(self, name)}")
        for name in ("gate_rate", "penalty", "feasibility_tol"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RacecraftOptions.{name} must be positive, "
                                 f"got {getattr(self, name)}")
        for name in ("brake_fraction", "corner_share"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"RacecraftOptions.{name} must be in (0, 1], "
                                 f"got {getattr(self, name)}")
        if self.switch_margin < 0:
            raise ValueError(f"RacecraftOptions.switch_margin must be >= 0, "
                             f"got {self.switch_margin}")
        if self.candidate_max_iter < 1:
            raise ValueError(f"RacecraftOptions.candidate_max_iter must be >= 1, "
                             f"got {self.candidate_max_iter}")
        if self.alternative_max_iter < 0:
            raise ValueError(f"RacecraftOptions.alternative_max_iter must be >= 0, "
                             f"got {self.alternative_max_iter}")
        if self.guard_steps < 0:
            raise ValueError(f"RacecraftOptions.guard_steps must be >= 0, got {self.guard_steps}")
        if self.reconsider < 1:
            raise ValueError(f"RacecraftOptions.reconsider must be >= 1, got {self.reconsider}")

    def side_width(self, ego_width: float, width: float) -> float:
        """w_side: centre-to-centre distance across the track when alongside [m]."""
        return round(0.5 * (ego_width + width) + self.side_clearance, 12)

    def overlap_length(self, ego_length: float, length: float) -> float:
        """L_o: centre-to-centre distance along the track below which the cars overlap [m]."""
        return round(0.5 * (ego_length + length) + self.length_margin, 12)


def _soft_plus(z: Any) -> Any:
    op = ops_for(z)
    return 0.5 * (z + op.sqrt(z**2 + SMOOTH**2))


def gate(delta_s: Any, overlap: Any, rate: float) -> Any:
    """beta(Delta s): 0 while the cars overlap along the track, growing quadratically
    beyond [m]."""
    op = ops_for(delta_s, overlap)
    return rate * _soft_plus(op.sqrt(delta_s**2 + SMOOTH**2) - overlap) ** 2


def row(delta_s: Any, delta_n: Any, closing: Any, scalars: Any, options: RacecraftOptions
        ) -> Any:
    """The value of one stage's row (>= 0 when met) for the mode coded in ``scalars``
    (:func:`mode_scalars`): Delta s, Delta n [m], the closing speed v_e - v_o [m/s]."""
    c_side, sign, c_follow, w_side, overlap = (scalars[i] for i in range(5))
    side = sign * delta_n + gate(delta_s, overlap, options.gate_rate) - w_side
    follow = (-delta_s - options.follow_time_gap * _soft_plus(closing) - overlap
              - options.follow_gap)
    return c_side * side + c_follow * follow


def terminal_row(delta_s: Any, delta_n: Any, speed: Any, scalars: Any,
                 options: RacecraftOptions) -> Any:
    """The row at the plan's last stage after a brake to the target's speed: the mode's
    row at Delta s + d_b, d_b = max(v_e - v_o, 0)^2 / (2 a_b), closing no more; ``speed``
    is the ego car's there [m/s]."""
    v_target, decel = scalars[5], scalars[6]
    closing = _soft_plus(speed - v_target)
    braked = delta_s + closing**2 / (2.0 * decel)
    return row(braked, delta_n, 0.0 * closing, scalars, options)


def mode_scalars(mode: str, ego_size: tuple[float, float], size: tuple[float, float],
                 v_target: float, decel: float, options: RacecraftOptions) -> np.ndarray:
    """The row parameters of ``mode`` for an ego car and a target of (length, width) [m],
    the target's speed at the last stage [m/s] and the braking deceleration [m/s^2]."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if not decel > 0:
        raise ValueError(f"the braking deceleration must be positive, got {decel}")
    c_side, sign, c_follow = _MODE_COEFFICIENTS[mode]
    return np.array([c_side, sign, c_follow,
                     options.side_width(ego_size[1], size[1]),
                     options.overlap_length(ego_size[0], size[0]), float(v_target),
                     float(decel)])


def wrapped(delta: Any, length: float) -> Any:
    """An arc-length difference on a closed line of ``length`` [m], in [-L/2, L/2)."""
    return np.mod(np.asarray(delta, dtype=float) + 0.5 * length, length) - 0.5 * length


def row_values(mode: str, delta_s: np.ndarray, delta_n: np.ndarray, closing: np.ndarray,
               ego_size: tuple[float, float], size: tuple[float, float],
               options: RacecraftOptions) -> np.ndarray:
    """The stage rows of ``mode`` evaluated on numbers (e.g. a plan after the fact) [m];
    negative where the plan breaks them. ``closing``: v_e - v_o per stage [m/s]."""
    scalars = mode_scalars(mode, ego_size, size, 0.0, 1.0, options)
    return np.asarray(row(np.asarray(delta_s, float), np.asarray(delta_n, float),
                          np.asarray(closing, float), scalars, options), dtype=float)
