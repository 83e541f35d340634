"""Every unit conversion of the project, in one place.

The paper (Tables 1 and 2) uses US customary units. All code inside mmam works in SI;
values enter SI only through :data:`UNIT_TO_SI` (multiply a value in the named unit by its
factor to get SI).

The base factors are exact by definition (inch = 0.0254 m, pound-mass = 0.45359237 kg,
standard gravity = 9.80665 m/s^2, so pound-force = 4.4482216152605 N, ounce-force =
pound-force / 16). The paper's C1 = 386.4 (in/s^2)/g and C3 = 16 lbf/ozf are these same
factors; in SI they are 1 and disappear from the equations.
"""

from __future__ import annotations

__all__ = [
    "INCH_M",
    "POUND_MASS_KG",
    "STANDARD_GRAVITY_MPS2",
    "POUND_FORCE_N",
    "OUNCE_FORCE_N",
    "UNIT_TO_SI",
    "to_si",
    "from_si",
]

INCH_M = 0.0254
"""One inch in metres (exact)."""

POUND_MASS_KG = 0.45359237
"""One pound-mass in kilograms (exact)."""

STANDARD_GRAVITY_MPS2 = 9.80665
"""Standard gravity in m/s^2 (exact)."""

POUND_FORCE_N = POUND_MASS_KG * STANDARD_GRAVITY_MPS2
"""One pound-force in newtons: 4.4482216152605 N."""

OUNCE_FORCE_N = POUND_FORCE_N / 16.0
"""One ounce-force in newtons (the paper's C3 = 16 lbf/ozf)."""

UNIT_TO_SI: dict[str, float] = {
    "1": 1.0,
    "ohm": 1.0,
    "V": 1.0,
    "A": 1.0,
    "A/V": 1.0,
    "s": 1.0,
    "kg": 1.0,
    "m": 1.0,
    "N": 1.0,
    "N/m": 1.0,
    "N*m/(rad/s)": 1.0,
    "N*m/A": 1.0,
    "V/(m/s)": 1.0,
    "V/(rad/s)": 1.0,
    "N/(m/s)": 1.0,
    "kg/m": 1.0,
    "kg*m^2": 1.0,
    "Pa": 1.0,
    "m^4": 1.0,
    "g": STANDARD_GRAVITY_MPS2,
    "in": INCH_M,
    "in^4": INCH_M**4,
    "lbm": POUND_MASS_KG,
    "lbm/in": POUND_MASS_KG / INCH_M,
    "lbf": POUND_FORCE_N,
    "lbf/A": POUND_FORCE_N,
    "lbf/in": POUND_FORCE_N / INCH_M,
    "lbf/in^2": POUND_FORCE_N / INCH_M**2,
    "lbf/(in/s)": POUND_FORCE_N / INCH_M,
    "V/(in/s)": 1.0 / INCH_M,
    "ozf*in/A": OUNCE_FORCE_N * INCH_M,
    "ozf*in*s^2": OUNCE_FORCE_N * INCH_M,
}
"""Factor from the named unit to SI: ``value_si = value * UNIT_TO_SI[unit]``.

``ozf*in*s^2`` is a moment of inertia (ozf*in per rad/s^2) and converts to kg*m^2.
"""


def to_si(value: float, unit: str) -> float:
    """Convert ``value`` expressed in ``unit`` to SI.

    Parameters
    ----------
    value : float
        The number in the given unit.
    unit : str
        A key of :data:`UNIT_TO_SI`.

    Returns
    -------
    float
        The value in SI.

    Raises
    ------
    ValueError
        If ``unit`` is not known.
    """
    try:
        factor = UNIT_TO_SI[unit]
    except KeyError:
        known = ", ".join(sorted(UNIT_TO_SI))
        raise ValueError(f"unknown unit {unit!r}; known units: {known}") from None
    return float(value) * factor


def from_si(value_si: float, unit: str) -> float:
    """Convert an SI value back to ``unit`` (the inverse of :func:`to_si`)."""
    return float(value_si) / to_si(1.0, unit)
