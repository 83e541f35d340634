"""The planned reference of a rest-to-rest move: a smooth, near minimum-time profile within the
slide's limits. Pure (numpy/scipy).

The slide carrying the arm as a rigid load obeys ``X'' = g V_b - X' / tau``
(:func:`mmam_plant_sim.model.rigid_slide`: ``g`` the acceleration per volt, ``tau`` the time
constant of the back-EMF and viscous damping; on the rig g = 0.031 m/s^2/V, tau = 0.26 s, so
10 V holds at most 0.080 m/s). Its minimum-time move is bang-bang in ``V_b``. The plan is that
move with smooth corners: the voltage rises from 0 to ``+U`` along a raised cosine of
``corner_s``, holds, turns to ``-U`` along a raised cosine of ``2 corner_s``, holds, and returns
to 0 along one of ``corner_s``; the two hold times are solved so that the slide ends at rest at
the distance (two nested root finds). The reference is that slide's position and velocity
(``mmam/setpoint``'s position and rate; the controller adds the rate's feed-forward,
``mmam_controller.reference``), sampled every control period.

* ``U`` is ``voltage_fraction`` of the base amplifier's limit (default 0.8): the rest is the
  feedback's, for the beam, the friction and the tracking error;
* a move too short for the smallest profile at ``U`` (no down-hold; the up-hold that just brings
  the slide to rest) runs that profile at a lower ``U`` (the model is linear: the profile scales
  with ``U``);
* the corners keep the planned acceleration continuous (its jerk bounded); the default
  ``corner_s`` is 0.1 s, a fifth of the first mode's period (2.25 Hz), so the plan excites the
  mode less than a bang-bang while adding about 0.1 s to the move.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from scipy.signal import lfilter

from mmam_common.rig.arrays import FloatArray
from mmam_experiments.errors import ExperimentError

__all__ = ["MovePlan", "plan_move", "DEFAULT_VOLTAGE_FRACTION", "DEFAULT_CORNER_S"]

DEFAULT_VOLTAGE_FRACTION = 0.8
"""The plan's share of the base amplifier's limit (module docstring)."""

DEFAULT_CORNER_S = 0.1
"""The raised-cosine corners' duration [s] (module docstring)."""

_SUBSTEPS = 20
"""Integration substeps per control period (exact for the piecewise-constant voltage of a substep)."""


@dataclasses.dataclass(frozen=True)
class MovePlan:
    """A planned move, sampled every ``period_s`` from its start to its end (at rest).

    Attributes
    ----------
    distance_m, period_s, duration_s, peak_voltage_v : float
    position_m, rate_mps, voltage_v : ndarray, shape (k,)
        The slide's planned position [m], velocity [m/s] and the rigid model's voltage [V].
    """

    distance_m: float
    period_s: float
    duration_s: float
    peak_voltage_v: float
    position_m: FloatArray
    rate_mps: FloatArray
    voltage_v: FloatArray


def _corner(t: NDArray[Any], start: float, length: float, v0: float, v1: float) -> FloatArray:
    """A raised cosine from ``v0`` to ``v1`` over ``[start, start + length]``, 0 outside (a piece)."""
    u = np.clip((t - start) / length, 0.0, 1.0)
    return v0 + (v1 - v0) * 0.5 * (1.0 - np.cos(math.pi * u))


def _voltage(t: NDArray[Any], hold_up: float, hold_down: float, corner: float) -> FloatArray:
    """The unit-amplitude voltage profile (module docstring) at times ``t``."""
    t1 = corner + hold_up
    t2 = t1 + 2.0 * corner + hold_down
    v = np.where(t < t1, _corner(t, 0.0, corner, 0.0, 1.0), 0.0)
    v = np.where((t >= t1) & (t < t2), _corner(t, t1, 2.0 * corner, 1.0, -1.0), v)
    return np.where(t >= t2, _corner(t, t2, corner, -1.0, 0.0), v)


def _simulate(hold_up: float, hold_down: float, corner: float, accel_per_volt: float, time_constant_s: float,
              dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Position, velocity and voltage of the unit profile, on the grid ``dt``, to the profile's end."""
    total = 4.0 * corner + hold_up + hold_down
    n = int(math.ceil(total / dt - 1e-9)) + 1
    t = np.arange(n * _SUBSTEPS + 1) * (dt / _SUBSTEPS)
    volts = _voltage(t[:-1] + 0.5 * dt / _SUBSTEPS, hold_up, hold_down, corner)
    h = dt / _SUBSTEPS
    if math.isfinite(time_constant_s):  # exact for a constant voltage over the substep
        decay = math.exp(-h / time_constant_s)
        v_inf = accel_per_volt * time_constant_s * volts
        v = np.zeros(t.size)
        v[1:] = lfilter([1.0 - decay], [1.0, -decay], v_inf)
        p = np.zeros(t.size)
        p[1:] = np.cumsum(v_inf * h + (v[:-1] - v_inf) * time_constant_s * (1.0 - decay))
    else:
        a = accel_per_volt * volts
        v = np.concatenate([[0.0], np.cumsum(a * h)])
        p = np.concatenate([[0.0], np.cumsum(v[:-1] * h + 0.5 * a * h * h)])
    sampled = slice(0, None, _SUBSTEPS)
    return p[sampled], v[sampled], _voltage(t[sampled], hold_up, hold_down, corner)


def plan_move(distance_m: float, *, accel_per_volt: float, time_constant_s: float, voltage_limit_v: float,
              period_s: float = 0.002, voltage_fraction: float = DEFAULT_VOLTAGE_FRACTION,
              corner_s: float = DEFAULT_CORNER_S) -> MovePlan:
    """The planned move of ``distance_m`` (module docstring).

    Parameters
    ----------
    distance_m : float
        The move [m], non-zero (negative: backwards).
    accel_per_volt, time_constant_s : float
        The rigid slide (:func:`mmam_plant_sim.model.rigid_slide`) [m/s^2/V], [s] (inf: no damping).
    voltage_limit_v : float
        The base amplifier's limit [V].
    period_s, voltage_fraction, corner_s : float
        The sampling period [s], the share of the limit, the corners' duration [s].

    Raises
    ------
    ExperimentError
        For a parameter out of range.
    """
    for name, value in (("distance_m", abs(distance_m)), ("accel_per_volt", accel_per_volt),
                        ("time_constant_s", time_constant_s), ("voltage_limit_v", voltage_limit_v),
                        ("period_s", period_s), ("corner_s", corner_s)):
        if not (isinstance(value, (int, float)) and not math.isnan(value) and value > 0
                and (math.isfinite(value) or name == "time_constant_s")):
            raise ExperimentError(f"{name}: must be a number > 0, got {value!r}")
    if not 0.0 < voltage_fraction <= 1.0:
        raise ExperimentError(f"voltage_fraction: must be in (0, 1], got {voltage_fraction!r}")
    u_max = voltage_fraction * voltage_limit_v
    fine = period_s / 10.0

    def end_state(hold_up: float, hold_down: float) -> tuple[float, float]:
        p, v, _ = _simulate(hold_up, hold_down, corner_s, accel_per_volt, time_constant_s, fine)
        return float(p[-1]), float(v[-1])

    def hold_down_for(hold_up: float) -> float:
        """The down-hold that brings the slide to rest (monotone: a longer hold ends slower)."""
        if end_state(hold_up, 0.0)[1] <= 0.0:
            return 0.0
        hi = corner_s
        while end_state(hold_up, hi)[1] > 0.0:
            hi *= 2.0
        return float(brentq(lambda h: end_state(hold_up, h)[1], 0.0, hi, xtol=1e-9))

    def expand(f: Callable[[float], float]) -> float:
        """An upper end of a bracket of the increasing ``f``'s root above 0."""
        hi = corner_s
        while f(hi) < 0.0:
            hi *= 2.0
        return hi

    # The smallest rest-to-rest profile: without holds the damping leaves the slide moving
    # backwards at the end (the late negative voltage weighs more), so the up-hold grows until
    # it ends at rest.
    least_up = 0.0
    if end_state(0.0, 0.0)[1] < 0.0:
        def end_rate(h: float) -> float:
            return end_state(h, 0.0)[1]
        least_up = float(brentq(end_rate, 0.0, expand(end_rate), xtol=1e-9))
    distance = abs(distance_m)

    def reach(h: float) -> float:
        return end_state(h, hold_down_for(h))[0] * u_max - distance
    if reach(least_up) >= 0.0:
        hold_up, amplitude = least_up, u_max * distance / (reach(least_up) + distance)
    else:
        hold_up = float(brentq(reach, least_up, least_up + expand(lambda h: reach(least_up + h)), xtol=1e-9))
        amplitude = u_max
    hold_down = hold_down_for(hold_up)
    p, v, volts = _simulate(hold_up, hold_down, corner_s, accel_per_volt, time_constant_s, period_s)
    sign = math.copysign(1.0, distance_m)
    scale = distance / (p[-1] * amplitude) if p[-1] > 0 else 0.0  # the last sample exactly at the distance
    position = sign * amplitude * scale * p
    rate = sign * amplitude * scale * v
    rate[-1] = 0.0
    return MovePlan(float(distance_m), float(period_s), float((p.size - 1) * period_s), float(amplitude * scale),
                    position, rate, sign * amplitude * scale * volts)
