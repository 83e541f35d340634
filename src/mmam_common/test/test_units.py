"""The conversion factors, written out and checked against independent definitions."""

import math

import pytest

from mmam_common.rig import units


def test_base_factors_are_the_exact_definitions():
    assert units.INCH_M == 0.0254
    assert units.POUND_MASS_KG == 0.45359237
    assert units.POUND_FORCE_N == pytest.approx(4.4482216152605, rel=1e-15)
    assert units.OUNCE_FORCE_N == pytest.approx(0.27801385095378125, rel=1e-15)


@pytest.mark.parametrize(
    ("value", "unit", "expected_si"),
    [
        (1.0, "in", 0.0254),
        (29.0, "in", 0.7366),
        (0.6614, "lbm", 0.300006),  # the proof mass is 300 g
        (1.0, "lbf/in", 175.126835),  # N/m
        (1.0, "lbf/(in/s)", 175.126835),
        (1.0, "V/(in/s)", 39.3700787),
        (1.0, "lbf/in^2", 6894.75729),  # psi -> Pa
        (1.0, "in^4", 4.16231426e-7),
        (1.0, "ozf*in/A", 7.06155195e-3),
        (1.0, "ozf*in*s^2", 7.06155195e-3),
        (1.0, "lbm/in", 17.8579673),
    ],
)
def test_to_si_against_hand_values(value, unit, expected_si):
    assert units.to_si(value, unit) == pytest.approx(expected_si, rel=1e-5)


def test_round_trip_every_unit():
    for unit in units.UNIT_TO_SI:
        assert units.from_si(units.to_si(3.7, unit), unit) == pytest.approx(3.7, rel=1e-14)


def test_paper_conversion_factors_are_consistent():
    # C1 = 386.4 (in/s^2)/g: standard gravity in in/s^2.
    assert units.STANDARD_GRAVITY_MPS2 / units.INCH_M == pytest.approx(386.09, rel=1e-4)
    assert math.isclose(units.POUND_FORCE_N / units.OUNCE_FORCE_N, 16.0)  # C3


def test_unknown_unit_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unknown unit 'furlong'"):
        units.to_si(1.0, "furlong")
