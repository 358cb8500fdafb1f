"""Eq. 2, the load-dependent Magic Formula, on values that can be checked by hand."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from racing_lib.params import av21
from racing_lib.tire import (
    axle_lateral_force,
    cornering_stiffness,
    friction_coefficient,
    lateral_force,
)

TIRE = av21().front_tire


@pytest.mark.parametrize("fz", [1500.0, 4668.0, 8000.0])
def test_force_at_minus_horizontal_shift_is_the_vertical_shift(fz):
    dfz = (fz - TIRE.fz0) / TIRE.fz0
    s_hy = TIRE.phy1 + TIRE.phy2 * dfz
    s_vy = fz * (TIRE.pvy1 + TIRE.pvy2 * dfz)
    assert lateral_force(-s_hy, fz, TIRE) == pytest.approx(s_vy, abs=1e-9)


@pytest.mark.parametrize("fz", [2000.0, 4668.0, 7000.0])
def test_peak_is_close_to_d_y_plus_s_vy(fz):
    alpha = np.linspace(-0.3, 0.3, 20001)
    peak = lateral_force(alpha, fz, TIRE).max()
    dfz = (fz - TIRE.fz0) / TIRE.fz0
    expected = friction_coefficient(fz, TIRE) * fz + fz * (TIRE.pvy1 + TIRE.pvy2 * dfz)
    assert peak == pytest.approx(expected, rel=1e-3)


def test_odd_symmetry_without_offsets_and_asymmetry():
    sym = dataclasses.replace(TIRE, phy1=0.0, phy2=0.0, pvy1=0.0, pvy2=0.0, pey4=0.0)
    alpha = np.linspace(0.0, 0.25, 51)
    np.testing.assert_allclose(lateral_force(-alpha, 3000.0, sym),
                               -lateral_force(alpha, 3000.0, sym), atol=1e-9)


def test_positive_slip_gives_positive_force_in_the_papers_convention():
    assert lateral_force(0.05, 3000.0, TIRE) > 0
    assert lateral_force(-0.05, 3000.0, TIRE) < 0


def test_small_slip_slope_is_the_cornering_stiffness():
    sym = dataclasses.replace(TIRE, phy1=0.0, phy2=0.0, pvy1=0.0, pvy2=0.0)
    h = 1e-6
    slope = (lateral_force(h, 4000.0, sym) - lateral_force(-h, 4000.0, sym)) / (2 * h)
    # B C D = K_ya C D / (C D + eps): equal to K_ya up to the tiny epsilon_y.
    assert slope == pytest.approx(cornering_stiffness(4000.0, sym), rel=1e-4)


def test_numpy_broadcast_and_casadi_give_the_same_numbers():
    alpha = np.array([[-0.1], [0.02], [0.08]])
    fz = np.array([1000.0, 3000.0, 6000.0])
    numeric = lateral_force(alpha, fz, TIRE)
    assert numeric.shape == (3, 3)
    a, f = ca.SX.sym("a"), ca.SX.sym("f")
    fn = ca.Function("fy", [a, f], [lateral_force(a, f, TIRE)])
    for i in range(3):
        for j in range(3):
            assert float(fn(alpha[i, 0], fz[j])) == pytest.approx(numeric[i, j], rel=1e-12)


def test_friction_falls_with_load_but_force_still_grows():
    assert friction_coefficient(2000.0, TIRE) > friction_coefficient(6000.0, TIRE)
    assert lateral_force(0.08, 6000.0, TIRE) > lateral_force(0.08, 2000.0, TIRE)


def test_two_tyres_at_half_load_beat_one_tyre_at_full_load():
    # Load sensitivity: mu falls with load, so splitting the axle load gains grip.
    two = axle_lateral_force(0.1, 6000.0, TIRE, tyres=2)
    one = lateral_force(0.1, 6000.0, TIRE)
    assert two > one


def test_a_mirrored_pair_cancels_the_offsets_at_zero_slip():
    assert axle_lateral_force(0.0, 6000.0, TIRE, tyres=2) == pytest.approx(0.0, abs=1e-9)
    assert axle_lateral_force(0.05, 6000.0, TIRE) == pytest.approx(
        -axle_lateral_force(-0.05, 6000.0, TIRE))
    # A single tyre keeps Eq. 2 as it is, offsets included.
    assert axle_lateral_force(0.0, 3000.0, TIRE, tyres=1) == lateral_force(0.0, 3000.0, TIRE)
