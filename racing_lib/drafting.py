"""Drafting drag model, paper Sec. III-C.

Behind a leader the follower feels less drag. The paper multiplies the drag force F_d of
Eq. 1 by

    alpha_cd = 1 + (v / v_max) (beta_cd - 1),  beta_cd = min(k_c + k_x dx + k_y |dy|, 1)

where (dx, dy) is where the follower is in the leader's frame. The paper writes
``k_y dy``; we use |dy| so that the tow is the same on both sides. Outside the area of
application (the follower is not behind the leader, dx < 0) alpha_cd is 1. In the area
beta_cd rises with the gap and the offset until it is 1 (no tow): with the paper's
coefficients at 65 m straight behind, or 2.36 m to the side right behind.
"""

from __future__ import annotations

from typing import Any

from racing_lib._ops import ops_for
from racing_lib.params import DraftingParams


def beta_factor(dx: Any, dy: Any, p: DraftingParams) -> Any:
    """beta_cd = min(k_c + k_x dx + k_y |dy|, 1) [-]; dx, dy in metres."""
    op = ops_for(dx, dy)
    return op.fmin(p.k_c + p.k_x * dx + p.k_y * op.abs(dy), 1.0)


def drag_factor(dx: Any, dy: Any, v: Any, p: DraftingParams) -> Any:
    """Drafting factor alpha_cd on the follower's drag [-].

    Args:
        dx: gap behind the car ahead, along its heading [m]; dx >= 0 is behind it.
            Callers measure it from the leader's rear to the follower's nose (centre
            distance less one car length), so dx = 0 is bumper to bumper.
        dy: lateral offset from the car ahead's axis [m].
        v: the follower's speed [m/s].
        p: drafting coefficients.

    Returns:
        alpha_cd, 1.0 outside the area of application. Floats, numpy arrays
        (broadcast) or CasADi values.
    """
    op = ops_for(dx, dy, v)
    inside = 1 + (v / p.v_max) * (beta_factor(dx, dy, p) - 1)
    return op.where(dx >= 0, inside, 1.0)
