"""Parameter dataclasses: the AV-21 preset and the checks on non-physical values."""

import dataclasses

import pytest

from racing_lib.params import (
    AV21_MF62_FRONT,
    AV21_MF62_PEY4_CAMBER,
    DraftingParams,
    TireParams,
    av21,
)


def test_av21_uses_the_published_figures():
    car = av21()
    assert car.m == pytest.approx(815.11)
    assert car.iz == pytest.approx(800.0)
    assert (car.lf, car.lr) == (pytest.approx(1.6785), pytest.approx(1.2933))
    assert car.cd == pytest.approx(0.8581)
    assert (car.cl_f, car.cl_r) == (0.65, 1.18)
    assert car.front_tire.fz0 == 4668.0


def test_static_axle_loads_add_up_to_the_weight():
    car = av21()
    assert car.static_front_load + car.static_rear_load == pytest.approx(car.m * car.g)
    # The centre of gravity is behind the middle (l_F > l_R), so the rear carries more.
    assert car.static_rear_load > car.static_front_load


def test_mf62_conversion_flips_the_slip_sign_terms():
    tire = TireParams.from_mf62(**AV21_MF62_FRONT)
    assert tire.pky1 == pytest.approx(-AV21_MF62_FRONT["PKY1"]) and tire.pky1 > 0
    assert tire.phy1 == pytest.approx(-AV21_MF62_FRONT["PHY1"])
    assert tire.phy2 == pytest.approx(-AV21_MF62_FRONT["PHY2"])
    assert tire.pvy1 == AV21_MF62_FRONT["PVY1"]  # same force axis: vertical shift kept
    assert tire.pey3 == 0.0 and tire.pey4 == pytest.approx(-AV21_MF62_FRONT["PEY3"])


def test_mf62_coefficients_taken_literally_are_rejected_as_non_physical():
    tire = TireParams.from_mf62(**AV21_MF62_FRONT)
    with pytest.raises(ValueError, match="E_y"):
        dataclasses.replace(tire, pey3=AV21_MF62_FRONT["PEY3"], pey4=AV21_MF62_PEY4_CAMBER)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [("m", -815.0, "VehicleParams.m"), ("iz", 0.0, "VehicleParams.iz"),
     ("lf", float("nan"), "VehicleParams.lf"), ("cd", -0.1, "VehicleParams.cd"),
     ("delta_max", 2.0, "VehicleParams.delta_max")],
)
def test_non_physical_vehicle_values_name_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        av21().with_(**{field: value})


@pytest.mark.parametrize(
    ("field", "value"), [("fz0", 0.0), ("fz0", -10.0), ("pky1", -42.0), ("pdy1", 0.0)]
)
def test_non_physical_tyre_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"TireParams.{field}"):
        dataclasses.replace(av21().front_tire, **{field: value})


def test_drafting_defaults_are_the_papers():
    p = DraftingParams()
    assert (p.k_c, p.k_x, p.k_y) == (0.805, 0.003, 0.0825)
    assert p.reach_m == pytest.approx(65.0)
    with pytest.raises(ValueError, match="DraftingParams.k_c"):
        DraftingParams(k_c=1.2)
