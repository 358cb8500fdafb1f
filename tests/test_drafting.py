"""The drafting drag factor alpha_cd of Sec. III-C."""

import casadi as ca
import numpy as np
import pytest

from racing_lib.drafting import beta_factor, drag_factor
from racing_lib.params import DraftingParams

P = DraftingParams()


def test_right_behind_the_leader_at_v_max_the_factor_is_k_c():
    assert drag_factor(0.0, 0.0, P.v_max, P) == pytest.approx(P.k_c)


def test_the_tow_scales_with_the_followers_speed():
    assert drag_factor(0.0, 0.0, P.v_max / 2, P) == pytest.approx(1 - (1 - P.k_c) / 2)
    assert drag_factor(0.0, 0.0, 0.0, P) == pytest.approx(1.0)


def test_no_tow_ahead_of_the_leader_far_behind_or_far_to_the_side():
    assert drag_factor(-1.0, 0.0, 80.0, P) == 1.0
    assert drag_factor(P.reach_m + 1, 0.0, 80.0, P) == pytest.approx(1.0)
    assert drag_factor(5.0, 3.0, 80.0, P) == pytest.approx(1.0)


def test_symmetric_in_the_lateral_offset():
    assert drag_factor(10.0, 1.0, 80.0, P) == pytest.approx(drag_factor(10.0, -1.0, 80.0, P))


def test_beta_grows_linearly_with_gap_and_offset():
    assert beta_factor(10.0, 0.5, P) == pytest.approx(0.805 + 0.03 + 0.04125)


def test_numpy_and_casadi_agree():
    dx = np.array([-5.0, 0.0, 20.0, 80.0])
    dy = np.array([0.0, 0.5, 1.0, 0.0])
    numeric = drag_factor(dx, dy, 70.0, P)
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    fn = ca.Function("a", [x, y], [drag_factor(x, y, 70.0, P)])
    np.testing.assert_allclose([float(fn(a, b)) for a, b in zip(dx, dy, strict=True)], numeric)
