"""The near-time-optimal feed-forward of a rest-to-rest move: a two-degree-of-freedom tracker's
trajectory. Pure module (numpy/scipy/clarabel, no rclpy).

The bound (:mod:`mmam_experiments.studies.move_bound`) finds the shortest move any controller
could make within the limits; its feasible input sequence is a move no feedback can follow,
since it uses the whole of every limit. This module asks the same question with margins, on the
controller's own design model (``DesignPlant``: the 2 beam modes of Eq. 29, ZOH at 2 ms, the
proof mass free), and keeps the answer as a trajectory to track:

* the inputs within ``voltage_fraction`` of each amplifier's limit, the stroke within
  ``stroke_fraction`` of its limit, the tip inside ``band_fraction`` of the move's arrival band
  (``move_tolerance_m``) from the arrival sample on, and the state at rest at the distance
  (``x_N = D e_X``) at the end of the horizon;
* the earliest arrival under those limits is bisected over Clarabel feasibility LPs exactly as
  the bound is (:func:`mmam_experiments.studies.move_bound.earliest_arrival`, with the terminal
  rest as equality rows);
* the feasible inputs ``u*(k)`` of that arrival are re-simulated on the design model, which gives
  the state ``x*(k)``; both are checked against the margins (:class:`OptimalMove` is refused
  otherwise).

The controller then applies ``u(k) = u*(k) - K (x(k|k) - x*(k)) - K_I x_I(k)`` with its own LQR
gain and observer (``mmam_controller.reference``: a planned :class:`~mmam_controller.reference.Reference`
per step carries ``x*(k)`` and ``u*(k)``): the feed-forward does the move, the feedback corrects
what the model does not have (the third mode, friction, noise). The margins are the feedback's
share: the voltage left for the correction, the stroke left before the stops, the band left for
the tracking error.

The slide's travel (+/-12 in on the rig) is not a row of the LP: the longest move is 4 in, and
the planned slide is checked after the solve to stay within ``travel_fraction`` of it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from mmam_common.rig.validation import check_number
from mmam_controller.design import DesignPlant
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.bound import BoundProblem
from mmam_experiments.studies.move_bound import earliest_arrival, move_tolerance_m

__all__ = ["TrajectoryMargins", "OptimalMove", "DEFAULT_MARGINS", "design_problem", "plan_optimal_move"]

FloatArray = NDArray[np.float64]

CHECK_SLACK = 1e-6
"""Relative slack of the re-simulated trajectory's checks against its margins (Clarabel solves to
1e-9; the re-simulation adds rounding only)."""


@dataclasses.dataclass(frozen=True)
class TrajectoryMargins:
    """The share of each limit the trajectory may use (the rest is the feedback's).

    Attributes
    ----------
    voltage_fraction : float
        Of each amplifier's limit (10 V).
    stroke_fraction : float
        Of the stroke limit (0.18 in).
    band_fraction : float
        Of the arrival band's half-width: the planned tip arrives this far inside it.
    travel_fraction : float
        Of the slide's half-travel, checked after the solve.
    slew_s : float
        The shortest time [s] in which an input may swing over its whole margin range
        (``-voltage_fraction`` to ``+voltage_fraction`` of its limit); 0: no slew limit.
    horizon_s : float
        The trajectory's length [s]: at rest at the distance at its end.
    """

    voltage_fraction: float = 0.85
    stroke_fraction: float = 0.85
    band_fraction: float = 0.5
    travel_fraction: float = 0.9
    slew_s: float = 0.1
    horizon_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("voltage_fraction", "stroke_fraction", "band_fraction", "travel_fraction"):
            check_number(name, getattr(self, name), above=0.0, maximum=1.0, error=ExperimentError)
        check_number("slew_s", self.slew_s, minimum=0.0, unit="s", error=ExperimentError)
        check_number("horizon_s", self.horizon_s, above=0.0, unit="s", error=ExperimentError)


DEFAULT_MARGINS = TrajectoryMargins()
"""The move experiment's margins: 85 % of the voltages (1.5 V of feedback on each amplifier), 85 %
of the stroke, arrival inside half the band, 90 % of the travel, a full swing of an input in no less
than 0.1 s (docs/beyond_paper.md: why), a 3 s horizon (twice the slowest planned arrival, 4 in)."""


@dataclasses.dataclass(frozen=True)
class OptimalMove:
    """A planned move of the design model.

    Attributes
    ----------
    distance_m, period_s : float
    arrive_index : int
        The planned tip's arrival sample ``K`` (inside ``band_fraction`` of the band from ``K`` on).
    move_time_s : float
        ``K T``.
    inputs : ndarray, shape (N, m)
        ``u*(k)`` [V] in the design model's input order.
    states : ndarray, shape (N + 1, n)
        ``x*(k)``, the design model's state (``x*(0) = 0``, ``x*(N)`` at rest at the distance).
    y_m, y_dot_mps, stroke_m : ndarray, shape (N + 1,)
        The planned tip position, its velocity and the stroke.
    margins : TrajectoryMargins
    solves : int
        LPs solved.
    """

    distance_m: float
    period_s: float
    arrive_index: int
    move_time_s: float
    inputs: FloatArray
    states: FloatArray
    y_m: FloatArray
    y_dot_mps: FloatArray
    stroke_m: FloatArray
    margins: TrajectoryMargins
    solves: int


def design_problem(plant: DesignPlant, *, coil_limit_v: float, base_limit_v: float, stroke_limit_m: float,
                   margins: TrajectoryMargins = DEFAULT_MARGINS) -> BoundProblem:
    """The bound's problem on a design model, with the margins' limits (module docstring).

    Raises
    ------
    ExperimentError
        If the design model has no tip output ``y`` or no stroke ``s`` while it drives the proof mass.
    """
    if "y" not in plant.output_names:
        raise ExperimentError("trajectory: the design model has no tip output y")
    if "V_m" in plant.input_names and "s" not in plant.output_names:
        raise ExperimentError("trajectory: the design model drives the proof mass but has no stroke output s")
    limits = {"V_m": margins.voltage_fraction * coil_limit_v, "V_b": margins.voltage_fraction * base_limit_v}
    c_stroke = plant.output_row("s") if "s" in plant.output_names else np.zeros(plant.n_states)
    force = plant.disturbance if plant.disturbance is not None else np.zeros(plant.n_states)
    return BoundProblem(
        A=np.asarray(plant.A, float), B=np.asarray(plant.B, float), b_force=np.asarray(force, float),
        c_y=np.asarray(plant.output_row("y"), float), c_stroke=np.asarray(c_stroke, float),
        period_s=float(plant.dt), stroke_limit_m=margins.stroke_fraction * float(stroke_limit_m),
        voltage_limits_v=tuple(float(limits[name]) for name in plant.input_names),
        input_names=tuple(plant.input_names), plant="design",
    )


def plan_optimal_move(plant: DesignPlant, distance_m: float, *, coil_limit_v: float, base_limit_v: float,
                      stroke_limit_m: float, travel_m: float, margins: TrajectoryMargins = DEFAULT_MARGINS
                      ) -> OptimalMove:
    """The earliest rest-to-rest move of ``distance_m`` within ``margins`` on ``plant`` (module docstring).

    Parameters
    ----------
    plant : DesignPlant
        The controller's design model (states ``X`` and outputs ``y``, ``y_dot``, and ``s`` with
        the proof mass free).
    distance_m : float
        The move [m], finite and non-zero.
    coil_limit_v, base_limit_v, stroke_limit_m, travel_m : float
        The rig's limits: amplifiers [V], stroke [m], the slide's half-travel [m].
    margins : TrajectoryMargins

    Raises
    ------
    ExperimentError
        For a distance out of range, a move that cannot arrive within the horizon, or a
        re-simulated trajectory that breaks a margin.
    """
    if check_number("distance_m", distance_m, unit="m", error=ExperimentError) == 0.0:
        raise ExperimentError("distance_m: must be non-zero, got 0.0")
    for name in ("X", "X_dot"):
        if name not in plant.state_names:
            raise ExperimentError(f"trajectory: the design model has no state {name!r} (the slide is held)")
    problem = design_problem(plant, coil_limit_v=coil_limit_v, base_limit_v=base_limit_v,
                             stroke_limit_m=stroke_limit_m, margins=margins)
    n_steps = int(round(margins.horizon_s / problem.period_s))
    rest = np.zeros(plant.n_states)
    rest[plant.state_names.index("X")] = float(distance_m)
    tolerance = margins.band_fraction * move_tolerance_m(distance_m)
    limits = np.asarray(problem.voltage_limits_v)
    slew = None if margins.slew_s == 0 else 2.0 * limits * problem.period_s / margins.slew_s
    arrive, inputs, _, solves = earliest_arrival(problem, float(distance_m), n_steps, tolerance, terminal=rest,
                                                 slew_v=slew)
    states = np.zeros((n_steps + 1, plant.n_states))
    for k in range(n_steps):
        states[k + 1] = problem.A @ states[k] + problem.B @ inputs[k]
    y = states @ problem.c_y
    stroke = states @ problem.c_stroke
    y_dot = states @ plant.output_row("y_dot") if "y_dot" in plant.output_names else np.gradient(y, problem.period_s)
    slide = states[:, plant.state_names.index("X")]
    scale = abs(float(distance_m))
    broken = []
    if np.any(np.abs(inputs) > limits * (1 + CHECK_SLACK)):
        broken.append("voltage")
    if slew is not None and np.any(np.abs(np.diff(inputs, axis=0, prepend=0.0, append=0.0)) > slew * (1 + CHECK_SLACK)):
        broken.append("slew")
    if np.max(np.abs(stroke)) > problem.stroke_limit_m * (1 + CHECK_SLACK) + CHECK_SLACK * scale:
        broken.append("stroke")
    if np.max(np.abs(y[max(arrive, 1):] - distance_m)) > tolerance + CHECK_SLACK * scale:
        broken.append("band")
    if np.max(np.abs(slide)) > margins.travel_fraction * travel_m:
        broken.append("travel")
    if np.max(np.abs(states[-1] - rest)) > CHECK_SLACK * scale * 10.0:
        broken.append("rest at the end")
    if broken:
        raise ExperimentError(f"trajectory: the planned move of {distance_m} m breaks its margins when "
                              f"re-simulated ({', '.join(broken)})")
    return OptimalMove(float(distance_m), problem.period_s, int(arrive), arrive * problem.period_s, inputs, states,
                       y, np.asarray(y_dot, float), stroke, margins, solves)
