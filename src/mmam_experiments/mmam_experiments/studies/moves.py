"""Rest-to-rest moves of the end point: the designs, the metrics, the sweep, the tables. Pure (no rclpy).

A *move* of distance ``D`` starts at rest at ``y = 0`` at the case's start time (the ensemble's
strike time, 0.4-1.0 s, with no strike) and is measured over the next :data:`RUN_S` (10 s):

* **move time**: from the start until the tip enters ``+/-max(2 % D, 0.5 mm)``
  (:func:`mmam_experiments.studies.move_bound.move_tolerance_m`, the bound's band) and stays there
  to the end of the 10 s; the entry is interpolated linearly between the last sample outside and
  the first inside, so that it moves continuously with the run (a sample time would jump by a
  period when a sample crosses the edge). A run that is outside the band at its end reports 10 s and counts as
  not arrived;
* **residual**: the tip's peak-to-peak over the :data:`RESIDUAL_S` (2 s) after the arrival (a
  run that did not arrive: over its last 2 s; an arrival later than 8 s: to the run's end);
* peak stroke, peak voltages (over the whole run), end-stop contacts (steps with the proof mass
  on a stop).

A *design* (:class:`MoveDesign`) is a control mode with its weights (a controller of
:mod:`mmam_controller.designs`) and what it is asked on ``mmam/setpoint`` (a stream of
setpoints, one per control step from the start, each with its rate, so the controller adds the
rate's feed-forward; then the last one held):

* ``plan``: the planned reference (:func:`mmam_experiments.studies.move_plan.plan_move`);
* ``step``: a plain step to ``D`` (rate 0);
* ``optimal``: the two-degree-of-freedom tracker's trajectory, the near-time-optimal move of the
  design model within margins (:func:`mmam_experiments.studies.move_trajectory.plan_optimal_move`):
  each step's setpoint carries the planned design state ``x*(k)`` and inputs ``u*(k)`` (a planned
  :class:`~mmam_controller.reference.Reference`), so the controller applies
  ``u*(k) - K (x(k|k) - x*(k)) - K_I x_I``; then the distance held;
* ``plan`` or ``step`` convolved with a ZV, ZVD or EI shaper (:mod:`mmam_experiments.studies.input_shaping`)
  designed for the first beam mode of the design's model (:func:`shaper_mode`), optionally with a
  frequency error (the robustness table).

Every run goes through :func:`mmam_experiments.fast_loop.run_sweep_case` (the compiled fast loop,
the reference :func:`mmam_experiments.closed_loop.run_case`'s numbers to 1e-12, test_fast_loop; with
``reference_loop`` the reference itself, ``--reference-loop``) and
:func:`mmam_experiments.studies.ensemble.parallel_map`, the common sweep entry points.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mmam_common.rig.params import RigParameters, load_rig_parameters
from mmam_common.rig.plausibility import load_input_limits
from mmam_common.rig.stamps import s_to_ns
from mmam_common.rig.units import INCH_M
from mmam_controller.design import LqrWeights, paper_weights
from mmam_controller.designs import MOVE_WEIGHTS, build_controller, default_weights
from mmam_controller.reference import Reference, check_setpoint
from mmam_experiments.analysis import band_cell, effort_cells, median_band
from mmam_experiments.case import ImpulseCase
from mmam_experiments.errors import ExperimentError
from mmam_experiments.fast_loop import run_sweep_case, warm_up
from mmam_experiments.studies.bound import bound_problem
from mmam_experiments.studies.ensemble import CaseSample, Variant, parallel_map, sample_cases
from mmam_experiments.studies.input_shaping import Shaper, design_shaper, residual_vibration, shape
from mmam_experiments.studies.move_bound import move_tolerance_m, solve_move_bound
from mmam_experiments.studies.move_plan import MovePlan, plan_move
from mmam_experiments.studies.move_trajectory import OptimalMove, plan_optimal_move
from mmam_experiments.studies.pareto import design_checks, perturbed_weights, sampled_weights
from mmam_plant_sim.model import rigid_slide

__all__ = ["DISTANCES_IN", "RUN_S", "RESIDUAL_S", "MoveDesign", "DESIGNS", "ROBUSTNESS_ERRORS", "move_metrics",
           "loop_modes", "shaper_mode", "setpoints_for", "run_moves", "summarize", "move_table", "linear_table",
           "robustness_table", "goals"]

DISTANCES_IN = ("0.5", "2", "4")
"""The moves [in], as the option and the JSON write them. 6 in would pass the bridge's 0.15 m soft limit."""

RUN_S = 10.0
"""The run after the start [s]: the move time's window."""

RESIDUAL_S = 2.0
"""The residual's window after the arrival [s]."""

LINEAR_START_S = 0.5
"""The linear plant's one case: the move starts here (the estimator has converged; the ensemble's
starts are 0.4-1.0 s)."""

ROBUSTNESS_ERRORS = (-0.1, 0.1)
"""Errors of the shaper's design frequency in the robustness table (+/-10 %)."""

ROBUSTNESS_DISTANCE_IN = "2"
"""The move of the robustness table."""


REFERENCES = ("plan", "step", "optimal")
"""What a design asks on ``mmam/setpoint`` (module docstring)."""


@dataclasses.dataclass(frozen=True)
class MoveDesign:
    """One row of the move tables.

    Attributes
    ----------
    label : str
    mode : str
        The controller's design (:data:`mmam_controller.designs.DESIGN_NAMES`).
    weights : LqrWeights
    reference : {"plan", "step", "optimal"}
    shaper : {None, "zv", "zvd", "ei"}
    frequency_error : float
        Relative error of the shaper's design frequency (0: designed on the mode).
    """

    label: str
    mode: str
    weights: LqrWeights
    reference: str = "plan"
    shaper: str | None = None
    frequency_error: float = 0.0

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise ExperimentError(f"reference: {self.reference!r} is not one of {', '.join(REFERENCES)}")
        if self.reference == "optimal" and self.shaper is not None:
            raise ExperimentError("reference: the optimal trajectory is not shaped (it is planned on the modes)")


def _designs() -> dict[str, MoveDesign]:
    base = paper_weights("base_integral")
    rows = [
        MoveDesign("base_integral_plan", "base_integral", base),
        MoveDesign("mmam_plan", "mmam", paper_weights("mmam")),
        MoveDesign("lqr_zv", "base_integral", base, "plan", "zv"),
        MoveDesign("lqr_zvd", "base_integral", base, "plan", "zvd"),
        MoveDesign("lqr_ei", "base_integral", base, "plan", "ei"),
        MoveDesign("lqr_zvd_step", "base_integral", base, "step", "zvd"),
        MoveDesign("lqr_move", "lqr_move", default_weights("lqr_move")),
        MoveDesign("lqr_move_zvd", "lqr_move", default_weights("lqr_move"), "plan", "zvd"),
        MoveDesign("stroke_aware", "stroke_aware", default_weights("stroke_aware")),
        MoveDesign("lqr_move_optimal", "lqr_move", default_weights("lqr_move"), "optimal"),
    ]
    return {d.label: d for d in rows}


DESIGNS = _designs()
"""Every design of the move tables, by label (module docstring; docs/beyond_paper.md)."""


def robustness_designs() -> list[MoveDesign]:
    """The shaped designs with their shaper's frequency off by each of :data:`ROBUSTNESS_ERRORS`."""
    out = []
    for design in DESIGNS.values():
        if design.shaper is None:
            continue
        for error in ROBUSTNESS_ERRORS:
            out.append(dataclasses.replace(design, label=f"{design.label} ({100 * error:+.0f} %)", frequency_error=error))
    return out


# ----------------------------------------------------------------------------- metrics
def move_metrics(t: np.ndarray, y: np.ndarray, start_s: float, distance_m: float) -> dict[str, Any]:
    """Move time, arrival and residual of one run (module docstring).

    Parameters
    ----------
    t, y : ndarray, shape (k,)
        Sample times [s] and tip position [m], covering ``[start_s, start_s + RUN_S]``.
    start_s, distance_m : float
        The move's start [s] and distance [m] (non-zero).

    Raises
    ------
    ExperimentError
        If the distance is 0 or the samples do not cover the run.
    """
    if not (math.isfinite(distance_m) and distance_m != 0.0):
        raise ExperimentError(f"distance: {distance_m!r} m must be finite and non-zero")
    end_s = start_s + RUN_S
    window = (t >= start_s - 1e-9) & (t <= end_s + 1e-9)
    if np.count_nonzero(window) < 2 or t[window][-1] < end_s - 1e-6:
        raise ExperimentError(f"the run must cover {start_s} to {end_s} s")
    tw, yw = t[window], y[window]
    tol = move_tolerance_m(distance_m)
    margin = np.abs(yw - distance_m) - tol  # > 0: outside the band
    outside = np.nonzero(margin > 0.0)[0]
    arrived = outside.size == 0 or outside[-1] < tw.size - 1
    if not arrived:
        move_time = RUN_S
        residual_from = end_s - RESIDUAL_S
    elif outside.size == 0:
        move_time = 0.0
        residual_from = start_s
    else:
        # The last entry, interpolated between the last sample outside and the first inside: the
        # time moves continuously with the run (a sample just inside or outside the edge moves it
        # by a fraction of a period, not by one).
        i = outside[-1]
        frac = margin[i] / (margin[i] - margin[i + 1])
        move_time = float(tw[i] + frac * (tw[i + 1] - tw[i]) - start_s)
        residual_from = start_s + move_time
    after = (t >= residual_from - 1e-9) & (t <= residual_from + RESIDUAL_S + 1e-9)
    return {"move_time_s": move_time, "arrived": bool(arrived), "residual_m": float(np.ptp(y[after])),
            "start_s": float(start_s), "tolerance_m": tol}


# ----------------------------------------------------------------------------- references
def loop_modes(rig: RigParameters, mode: str, weights: LqrWeights) -> list[tuple[float, float]]:
    """(natural frequency [Hz], damping ratio) of every oscillatory pole pair of ``mode``'s design
    model (the plant's linear model as the controller designs on it), open loop; lowest first."""
    plant = build_controller(rig, mode, weights).plant
    poles = np.log(np.linalg.eigvals(plant.A).astype(complex)) / plant.dt
    return sorted((float(abs(s) / (2 * math.pi)), float(-s.real / abs(s))) for s in poles if s.imag > 1e-9)


def shaper_mode(rig: RigParameters, design: MoveDesign) -> tuple[float, float]:
    """The mode a design's shaper is designed for: the first beam mode of its design model (the
    plant's model, whose parameters the identification confirms; docs/identification.md), (Hz, damping)."""
    modes = loop_modes(rig, design.mode, design.weights)
    if not modes:
        raise ExperimentError(f"{design.label}: its design model has no oscillatory mode")
    return modes[0]


def design_plan(rig: RigParameters, distance_m: float) -> MovePlan:
    """The planned reference of a move on ``rig`` (its rigid slide and base amplifier limit)."""
    accel_per_volt, time_constant_s = rigid_slide(rig)
    return _plan(float(distance_m), accel_per_volt, time_constant_s, float(rig.base_command_limit))


@functools.lru_cache(maxsize=16)
def _plan(distance_m: float, accel_per_volt: float, time_constant_s: float, voltage_limit_v: float) -> MovePlan:
    # Up to a second of root finding per plan: once per worker process and distance.
    return plan_move(distance_m, accel_per_volt=accel_per_volt, time_constant_s=time_constant_s,
                     voltage_limit_v=voltage_limit_v)


_TRAJECTORIES: dict[str, OptimalMove] = {}


def design_trajectory(rig: RigParameters, design: MoveDesign, distance_m: float, *,
                      travel_m: float | None = None) -> OptimalMove:
    """The ``optimal`` reference's trajectory of a move: planned on the design's own model with
    the rig's limits and :data:`move_trajectory.DEFAULT_MARGINS` (a few LPs: once per process,
    design model and distance; :func:`run_moves` plans them before its workers fork)."""
    travel = load_input_limits(None).slide_travel if travel_m is None else travel_m
    plant = build_controller(rig, design.mode, design.weights).plant
    key = repr((rig, plant.state_names, plant.input_names, float(distance_m), travel))
    hit = _TRAJECTORIES.get(key)
    if hit is None:
        hit = _TRAJECTORIES[key] = plan_optimal_move(
            plant, float(distance_m), coil_limit_v=rig.coil_command_limit, base_limit_v=rig.base_command_limit,
            stroke_limit_m=rig.stroke_limit, travel_m=travel)
    return hit


def design_shaper_for(rig: RigParameters, design: MoveDesign) -> Shaper | None:
    """The design's shaper (None without one), at its frequency error."""
    if design.shaper is None:
        return None
    frequency_hz, damping = shaper_mode(rig, design)
    return design_shaper(design.shaper, frequency_hz * (1.0 + design.frequency_error), damping)


def setpoints_for(rig: RigParameters, design: MoveDesign, distance_m: float, start_s: float, *,
                  travel_m: float | None = None, period_s: float = 0.002) -> list[tuple[int, Reference]]:
    """The ``mmam/setpoint`` stream of a move: one setpoint per step from ``start_s`` until the
    reference is at rest at the distance, each checked as the node checks it (``travel_m``: the
    slide's half-travel [m], default config/rig.yaml's)."""
    travel = load_input_limits(None).slide_travel if travel_m is None else travel_m
    start_ns = s_to_ns(start_s)
    period_ns = s_to_ns(period_s)
    if design.reference == "optimal":
        move = design_trajectory(rig, design, distance_m, travel_m=travel)
        if abs(move.period_s - period_s) > 1e-12:
            raise ExperimentError(f"{design.label}: its trajectory is planned at {move.period_s} s, not {period_s} s")
        out = [(start_ns + k * period_ns, check_setpoint(float(move.y_m[k]), float(move.y_dot_mps[k]), travel_m=travel,
                                                         state=move.states[k], feed_forward_v=move.inputs[k]))
               for k in range(move.inputs.shape[0])]
        return out + [(start_ns + move.inputs.shape[0] * period_ns, check_setpoint(float(distance_m), 0.0, travel_m=travel))]
    shaper = design_shaper_for(rig, design)
    if design.reference == "plan":
        plan = design_plan(rig, distance_m)
        position, rate = plan.position_m, plan.rate_mps
    else:
        position, rate = np.full(2, float(distance_m)), np.zeros(2)
    if shaper is not None:
        n = position.size + int(math.ceil(shaper.duration_s / period_s)) + 2
        position = shape(np.concatenate([position, np.full(n - position.size, position[-1])]), period_s, shaper)
        rate = shape(np.concatenate([rate, np.zeros(n - rate.size)]), period_s, shaper)
    return [(start_ns + k * period_ns, check_setpoint(float(p), float(v), travel_m=travel))
            for k, (p, v) in enumerate(zip(position, rate))]


# ----------------------------------------------------------------------------- the sweep
Task = tuple[MoveDesign, str, CaseSample | None, str | None, bool] | tuple[MoveDesign, str, CaseSample | None,
                                                                           str | None, bool, bool]
"""One move: (design, distance [in], the case (None: the linear plant), rig folder (None: the
worker's own, CaseSample.case), on the reference loop[, the case's sensor seeds on the linear plant])."""


def run_move_task(task: Task) -> tuple[str, str, int, dict[str, Any]]:
    """One move (``parallel_map``'s function): (label, distance, case index (-1: linear; -2 - i: case
    i's sensor seeds on the linear plant), metrics).

    The run is :func:`mmam_experiments.fast_loop.run_sweep_case`: the compiled fast loop, or with
    the task's ``reference_loop`` flag ``closed_loop.run_case``; both with ``stroke_aware``'s QP on
    the sweeps' iteration budget (never a wall-clock one: a loaded machine must not move the table)."""
    design, distance_in, sample, rig_dir, reference_loop = task[:5]
    seeds_only = len(task) > 5 and bool(task[5])
    rig = load_rig_parameters()
    distance_m = float(distance_in) * INCH_M
    if sample is None:
        case = ImpulseCase(mode=design.mode, weights=design.weights, impulse_Ns=0.0, strike_time_s=LINEAR_START_S,
                           duration_s=LINEAR_START_S + RUN_S, linear_plant=True)
        index = -1
    else:
        variant = Variant(design.label, design.mode, design.weights)
        case = sample.case(variant, rig_dir, sample.strike_time_s + RUN_S).replace(impulse_Ns=0.0)
        index = sample.index
        if seeds_only:  # the friction variant is not stepped: the linear plant has no friction
            case, index = case.replace(linear_plant=True), -2 - sample.index
    run = run_sweep_case(case, reference_loop=reference_loop, controller_rig=rig,
                         setpoints=setpoints_for(rig, design, distance_m, case.strike_time_s))
    series = run.series
    metrics = move_metrics(series["t"], series["y"], case.strike_time_s, distance_m)
    metrics.update(peak_stroke_m=float(np.max(np.abs(series["stroke"]))),
                   peak_vm_v=float(np.max(np.abs(series["coil_voltage"]))),
                   peak_vb_v=float(np.max(np.abs(series["base_voltage"]))),
                   end_stop_steps=int(run.metrics["end_stop_steps"]))
    if index in (-1, 0):
        keep = series["t"] >= case.strike_time_s - 1e-9
        metrics["trace"] = {"t": (series["t"][keep][::5] - case.strike_time_s).tolist(), "y": series["y"][keep][::5].tolist()}
    return design.label, distance_in, index, metrics


@dataclasses.dataclass
class MoveRuns:
    """Per-case metrics: ``ensemble[label][distance] = [metrics of case i]``, ``linear[label][distance] = metrics``."""

    n: int
    ensemble: dict[str, dict[str, list[dict[str, Any]]]]
    linear: dict[str, dict[str, dict[str, Any]]]
    robustness: dict[str, list[dict[str, Any]]]
    linear_seeds: dict[str, list[dict[str, Any]]] = dataclasses.field(default_factory=dict)
    """The fastest linear 2 in design's move over the ``n`` cases' sensor seeds on the linear plant
    (the goal's spread; :func:`run_moves`)."""


def run_moves(n: int, *, seed: int = 0, jobs: int | None = None, designs: Sequence[MoveDesign] | None = None,
              distances: Sequence[str] = DISTANCES_IN, robustness: bool = True, progress: bool = True,
              reference_loop: bool = False) -> MoveRuns:
    """Every design over ``n`` cases of the ensemble's family and on the linear plant, at every
    distance; the shaped designs with their frequency errors at :data:`ROBUSTNESS_DISTANCE_IN`;
    on the fast loop, or on the reference loop with ``reference_loop`` (:func:`run_move_task`)."""
    if n < 1:
        raise ExperimentError(f"--n: must be >= 1, got {n}")
    designs = list(designs or DESIGNS.values())
    samples = sample_cases(n, seed)
    extra = robustness_designs() if robustness and ROBUSTNESS_DISTANCE_IN in distances else []
    # Each task writes its rig variant on its worker (CaseSample.case): no file of this process.
    tasks: list[Task] = [(d, dist, s, None, reference_loop) for d in designs for dist in distances for s in [*samples, None]]
    tasks += [(d, ROBUSTNESS_DISTANCE_IN, s, None, reference_loop) for d in extra for s in samples]
    rig = load_rig_parameters()
    for d in designs:  # the LPs of the optimal trajectories once, before the workers fork
        if d.reference == "optimal":
            for dist in distances:
                design_trajectory(rig, d, float(dist) * INCH_M)
    if not reference_loop:
        warm_up()  # compile (or load) the kernel once, before the workers fork
    rows = parallel_map(run_move_task, tasks, jobs=jobs, label="move_experiment", progress=progress)
    extra_labels = {d.label for d in extra}
    ensemble: dict[str, dict[str, list[Any]]] = {d.label: {dist: [None] * n for dist in distances} for d in designs}
    linear: dict[str, dict[str, dict[str, Any]]] = {d.label: {} for d in designs}
    robust: dict[str, list[Any]] = {label: [None] * n for label in extra_labels}
    for label, dist, index, metrics in rows:
        if label in extra_labels:
            robust[label][index] = metrics
        elif index < 0:
            linear[label][dist] = metrics
        else:
            ensemble[label][dist][index] = metrics
    robust = {d.label: robust[d.label] for d in extra}
    seeds: dict[str, list[Any]] = {}
    arrived_2 = {label: per["2"]["move_time_s"] for label, per in linear.items() if "2" in per and per["2"]["arrived"]}
    if arrived_2:  # the goal's design, over the cases' sensor seeds: its spread is what the goal measures
        best = {d.label: d for d in designs}[min(arrived_2, key=lambda label: arrived_2[label])]
        seed_rows = parallel_map(run_move_task, [(best, "2", s, None, reference_loop, True) for s in samples],
                                 jobs=jobs, label="move_experiment linear seeds", progress=progress)
        seeds[best.label] = [None] * n
        for _label, _dist, index, metrics in seed_rows:
            seeds[best.label][-2 - index] = metrics
    return MoveRuns(n, ensemble, linear, robust, seeds)


# ----------------------------------------------------------------------------- reports
BAND_KEYS = ("move_time_s", "residual_m", "peak_stroke_m", "peak_vm_v", "peak_vb_v", "end_stop_steps")


def summarize(runs: MoveRuns, bound_s: Mapping[str, float]) -> dict[str, Any]:
    """The JSON document: ``bound_move_time_s``, ``designs`` (bands), ``linear``, ``robustness``, ``goals``."""
    def bands(metrics: Sequence[dict[str, Any]]) -> dict[str, Any]:
        entry: dict[str, Any] = {}
        for key in BAND_KEYS:
            med, lo, hi = median_band([float(m[key]) for m in metrics])
            entry[key] = {"median": med, "p10": lo, "p90": hi}
        entry["arrived"] = sum(bool(m["arrived"]) for m in metrics)
        entry["end_stop_cases"] = sum(int(m["end_stop_steps"]) > 0 for m in metrics)
        return entry

    return {
        "n": runs.n,
        "bound_move_time_s": dict(bound_s),
        "designs": {label: {d: bands(m) for d, m in per.items()} for label, per in runs.ensemble.items()},
        "linear": {label: {d: {"move_time_s": m["move_time_s"], "residual_m": m["residual_m"], "arrived": m["arrived"]}
                           for d, m in per.items()} for label, per in runs.linear.items()},
        "robustness": {label: {ROBUSTNESS_DISTANCE_IN: bands(m)} for label, m in runs.robustness.items()},
        "goals": goals(runs, bound_s),
    }


def goals(runs: MoveRuns, bound_s: Mapping[str, float]) -> dict[str, Any]:
    """The issue's goals, measured: the best linear 2 in move against the bound; every design's
    ensemble medians against ``lqr_zvd`` (faster by 1.5x at equal or lower residual, no contact)."""
    out: dict[str, Any] = {}
    linear_2 = {label: per["2"] for label, per in runs.linear.items() if "2" in per and per["2"]["arrived"]}
    if linear_2 and "2" in bound_s:
        best = min(linear_2, key=lambda label: linear_2[label]["move_time_s"])
        ratio = linear_2[best]["move_time_s"] / bound_s["2"]
        out["linear_2in"] = {"best": best, "move_time_s": linear_2[best]["move_time_s"], "bound_s": bound_s["2"],
                             "ratio": ratio, "met": bool(ratio <= 1.3)}
        seeded = runs.linear_seeds.get(best)
        if seeded:
            ratios = [m["move_time_s"] / bound_s["2"] for m in seeded]
            med, lo, hi = median_band(ratios)
            out["linear_2in"]["seeds"] = {"n": len(ratios), "ratio": {"median": med, "p10": lo, "p90": hi},
                                          "ratio_max": float(max(ratios)), "met_cases": sum(r <= 1.3 for r in ratios)}
    if "lqr_zvd" in runs.ensemble:
        ref = runs.ensemble["lqr_zvd"]
        rows: dict[str, Any] = {}
        for label, per in runs.ensemble.items():
            if label == "lqr_zvd":
                continue
            entry = {}
            for dist, metrics in per.items():
                speedup = np.median([m["move_time_s"] for m in ref[dist]]) / np.median([m["move_time_s"] for m in metrics])
                residual_ok = np.median([m["residual_m"] for m in metrics]) <= np.median([m["residual_m"] for m in ref[dist]])
                contacts = sum(int(m["end_stop_steps"]) > 0 for m in metrics)
                entry[dist] = {"speedup": float(speedup), "residual_not_above": bool(residual_ok), "end_stop_cases": contacts,
                               "met": bool(speedup >= 1.5 and residual_ok and contacts == 0)}
            rows[label] = entry
        out["ensemble_vs_lqr_zvd"] = rows
    return out


def move_table(runs: MoveRuns, bound_s: Mapping[str, float]) -> str:
    """The ensemble's table: one row per design and distance, medians and 10-90 % bands."""
    inch = 1.0 / INCH_M
    lines = [f"N = {runs.n} cases per design and distance; median [10 %, 90 %]; lengths in inches; move time to "
             f"+/-max(2 %, 0.5 mm) for good within {RUN_S:g} s ({RUN_S:g} s if never); residual p-p over "
             f"{RESIDUAL_S:g} s after it.", "",
             "| design | move [in] | move time [s] | arrived | / bound | residual p-p | peak stroke | peak V_m [V] | "
             "peak V_b [V] | end-stop contacts (cases, steps) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for dist in DISTANCES_IN:
        if dist in bound_s:
            lines.append(f"| bound (linear plant) | {dist} | {bound_s[dist]:.3f} | – | 1.00 | – | – | – | – | – |")
    for label, per in runs.ensemble.items():
        for dist, metrics in per.items():
            times = [m["move_time_s"] for m in metrics]
            ratio = f"{np.median(times) / bound_s[dist]:.2f}" if dist in bound_s else "–"
            lines.append(
                f"| {label} | {dist} | {band_cell(times, digits=2)} | "
                f"{sum(bool(m['arrived']) for m in metrics)}/{len(metrics)} | "
                f"{ratio} | {band_cell([m['residual_m'] for m in metrics], inch, 4)} | {effort_cells(metrics)} |")
    return "\n".join(lines) + "\n"


def linear_table(runs: MoveRuns, bound_s: Mapping[str, float]) -> str:
    """The linear plant's table: move time (and its ratio to the bound) and residual per distance."""
    inch = 1.0 / INCH_M
    head = " | ".join(f"{d} in: move time [s] (/ bound), residual p-p [in]" for d in DISTANCES_IN)
    lines = ["Linear plant (no friction, no end stops), one case (sensor noise of the default seeds).", "",
             f"| design | {head} |", "|---|" + "---|" * len(DISTANCES_IN)]
    lines.append("| bound | " + " | ".join(f"{bound_s[d]:.3f} (1.00), –" if d in bound_s else "–" for d in DISTANCES_IN) + " |")
    for label, per in runs.linear.items():
        cells = []
        for dist in DISTANCES_IN:
            if dist not in per:
                cells.append("–")
                continue
            m = per[dist]
            ratio = f" ({m['move_time_s'] / bound_s[dist]:.2f})" if dist in bound_s else ""
            late = "" if m["arrived"] else " not arrived"
            cells.append(f"{m['move_time_s']:.3f}{ratio}{late}, {m['residual_m'] * inch:.4f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def robustness_table(runs: MoveRuns, rig: RigParameters | None = None) -> str:
    """The shapers with their frequency off by +/-10 %: closed-form residual vibration on the mode,
    and the ensemble's 2 in move (medians and bands)."""
    rig = rig or load_rig_parameters()
    inch = 1.0 / INCH_M
    lines = [f"The {ROBUSTNESS_DISTANCE_IN} in move over the same N = {runs.n} cases, each shaper designed "
             "for the first beam mode of its design model and then with that frequency off by -10 % and +10 %; "
             "V: the shaper's residual vibration on that mode in closed form (1 = an unshaped step's).", "",
             "| design | shaper mode [Hz], ζ | V at the mode | V at -10 % / +10 % | move time [s] | arrived | "
             "residual p-p [in] |", "|---|---|---|---|---|---|---|"]
    for design in DESIGNS.values():
        if design.shaper is None:
            continue
        f, z = shaper_mode(rig, design)
        shaper = design_shaper(design.shaper, f, z)
        off = " / ".join(f"{residual_vibration(design_shaper(design.shaper, f * (1 + e), z), f, z):.3f}"
                         for e in ROBUSTNESS_ERRORS)
        rows = [(design.label, runs.ensemble.get(design.label, {}).get(ROBUSTNESS_DISTANCE_IN))]
        rows += [(label, runs.robustness[label]) for label in runs.robustness if label.startswith(design.label + " ")]
        for i, (label, metrics) in enumerate(rows):
            if not metrics:
                continue
            head = (f"{f:.3f}, {z:.3f} | {residual_vibration(shaper, f, z):.3f} | {off}" if i == 0 else "| |")
            lines.append(f"| {label} | {head} | {band_cell([m['move_time_s'] for m in metrics], digits=2)} | "
                         f"{sum(bool(m['arrived']) for m in metrics)}/{len(metrics)} | "
                         f"{band_cell([m['residual_m'] for m in metrics], inch, 4)} |")
    return "\n".join(lines) + "\n"


def goals_text(summary: Mapping[str, Any]) -> str:
    """The goals, measured, as markdown bullets."""
    g = summary["goals"]
    lines = []
    if "linear_2in" in g:
        lin = g["linear_2in"]
        lines.append(f"* Linear plant, 2 in: the fastest design is `{lin['best']}`, {lin['move_time_s']:.3f} s, "
                     f"{lin['ratio']:.2f} × the bound's {lin['bound_s']:.3f} s (goal ≤ 1.3 ×: "
                     f"{'met' if lin['met'] else 'not met'}).")
        if "seeds" in lin:
            sd = lin["seeds"]
            lines.append(f"  * Over the {sd['n']} cases' sensor seeds on the linear plant: "
                         f"{sd['ratio']['median']:.2f} × [{sd['ratio']['p10']:.2f}, {sd['ratio']['p90']:.2f}], "
                         f"at most {sd['ratio_max']:.2f} ×; within 1.3 × in {sd['met_cases']} of {sd['n']}.")
    rows = g.get("ensemble_vs_lqr_zvd", {})
    met = [f"`{label}` ({', '.join(d for d, e in per.items() if e['met'])} in)"
           for label, per in rows.items() if any(e["met"] for e in per.values())]
    lines.append("* Ensemble medians ≥ 1.5 × faster than `lqr_zvd` at equal or lower residual and no end-stop "
                 f"contact, at some distance: {', '.join(met) if met else 'none'}.")
    for label, per in rows.items():
        parts = []
        for d, e in per.items():
            text = f"{d} in {e['speedup']:.2f} ×" + ("" if e["residual_not_above"] else " (more residual)")
            if e["end_stop_cases"]:
                text += f" ({e['end_stop_cases']} cases on a stop)"
            parts.append(text)
        cells = ", ".join(parts)
        lines.append(f"  * `{label}`: {cells}.")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- bound, report, tuning
DEFAULT_N = 6
"""Cases per design and distance by default (and in scripts/reproduce.sh): docs/beyond_paper.md
gives the run time it makes."""

BOUND_HORIZON_S = 4.0
"""The bound's horizon [s]: three times the slowest bound (4 in, 1.3 s), so the tip must stay
inside the band for 2.7 s or more after arriving, and each LP stays ~2000 steps long."""


def _bound_task(task: tuple[str, str]) -> tuple[str, str, float]:
    distance_in, plant = task
    bound = solve_move_bound(bound_problem(load_rig_parameters(), plant), float(distance_in) * INCH_M, BOUND_HORIZON_S)
    return plant, distance_in, bound.move_time_s


def move_bounds(distances: Sequence[str] = DISTANCES_IN, *, jobs: int | None = None,
                progress: bool = True) -> dict[str, dict[str, float]]:
    """The certified time-optimal bound of each move (``move_bound.solve_move_bound``) on the linear
    plant (``"mmam"``: both actuators) and with the proof mass clamped (``"clamped"``: the slide
    alone), ``{plant: {distance: s}}``."""
    tasks = [(d, plant) for plant in ("mmam", "clamped") for d in distances]
    rows = parallel_map(_bound_task, tasks, jobs=jobs, label="move bounds", progress=progress)
    out: dict[str, dict[str, float]] = {"mmam": {}, "clamped": {}}
    for plant, d, t in rows:
        out[plant][d] = t
    return {plant: {d: out[plant][d] for d in distances} for plant in out}


def report_markdown(runs: MoveRuns, bounds: Mapping[str, Mapping[str, float]]) -> str:
    """The tables and the measured goals (the reproduce block of docs/beyond_paper.md);
    ``bounds`` as :func:`move_bounds` returns them."""
    bound_s = bounds["mmam"]
    summary = summarize(runs, bound_s)
    clamped = ", ".join(f"{d} in {t:.3f} s ({t / bound_s[d]:.2f} ×)" for d, t in bounds.get("clamped", {}).items()
                        if d in bound_s)
    slide = (f"\nThe bound with the proof mass clamped (the slide alone, `bound_problem(rig, \"clamped\")`): "
             f"{clamped}.\n" if clamped else "")
    rig = load_rig_parameters()
    for label in runs.linear:
        design = DESIGNS.get(label)
        if design is not None and design.reference == "optimal":
            times = {d: design_trajectory(rig, design, float(d) * INCH_M).move_time_s
                     for d in runs.linear[label] if d in bound_s}
            planned = ", ".join(f"{d} in {t:.3f} s ({t / bound_s[d]:.2f} ×)" for d, t in times.items())
            slide += (f"\n`{label}`'s planned arrival (its margined trajectory on the design model, "
                      f"`move_trajectory.plan_optimal_move`): {planned}.\n")
    return (move_table(runs, bound_s) + slide + "\n" + linear_table(runs, bound_s) + "\n" + robustness_table(runs)
            + "\n" + goals_text(summary))


def reproduce_block(jobs: int | None) -> str:
    """``scripts/reproduce.sh move_experiment``: :data:`DEFAULT_N` cases, seed 0, on the fast loop."""
    return report_markdown(run_moves(DEFAULT_N, jobs=jobs, progress=False), move_bounds(jobs=jobs, progress=False))


TUNE_DISTANCE_IN = "2"
"""The move the tuning runs."""


@dataclasses.dataclass
class MoveCandidate:
    """A weight set of the move tuning and its medians (NaN: not simulated, ``reason``: infeasible)."""

    label: str
    weights: LqrWeights
    move_time_s: float = math.nan
    residual_m: float = math.nan
    reason: str = ""


def move_front(candidates: Sequence[MoveCandidate]) -> list[MoveCandidate]:
    """The feasible candidates no other feasible one beats in both median move time and residual."""
    ok = [c for c in candidates if not c.reason]
    return sorted((c for c in ok if not any(o.move_time_s <= c.move_time_s and o.residual_m <= c.residual_m
                                            and (o.move_time_s < c.move_time_s or o.residual_m < c.residual_m)
                                            for o in ok)), key=lambda c: c.move_time_s)


def tune_move(n_candidates: int, n_cases: int, *, generations: int = 1, seed: int = 0, jobs: int | None = None,
              progress: bool = True, reference_loop: bool = False, reference: str = "plan") -> dict[str, Any]:
    """Tune ``lqr_move``'s weights for moving: the Pareto tuner's search (``pareto.sample_candidates``'
    kind: log-uniform and log-normal samples, then perturbations of the front), with the move's
    objectives: the median move time and the median residual of the 2 in move over ``n_cases``
    cases of the family on the planned reference (``reference``: or on another of :data:`REFERENCES`,
    ``"optimal"`` for the two-degree-of-freedom tracker). Feasible: the design checks of the Pareto tuner
    (``pareto.design_checks``: spectral radius and gain margins), every case arrived, no end-stop
    contact. The pick: the fastest front point whose median residual is at most the move's band
    half-width (it rings inside the band)."""
    rig = load_rig_parameters()
    if reference not in REFERENCES:
        raise ExperimentError(f"reference: {reference!r} is not one of {', '.join(REFERENCES)}")
    rng = np.random.default_rng([seed, 26])
    ranges = {"q2": (-3.0, 1.0), "q3": (-4.0, 0.0), "q4": (-2.0, 1.0), "r1": (-3.0, 1.5), "r2": (-6.0, -3.0)}
    pool = [MoveCandidate("current", MOVE_WEIGHTS),
            *(MoveCandidate(f"c{i:03d}", w) for i, w in enumerate(sampled_weights(rng, n_candidates, ranges,
                                                                                 MOVE_WEIGHTS, 0.3)))]
    samples = sample_cases(n_cases, seed)
    distance_m = float(TUNE_DISTANCE_IN) * INCH_M
    evaluated: list[MoveCandidate] = []
    for generation in range(generations + 1):
        if generation:
            front = move_front(evaluated)
            children = perturbed_weights(rng, [c.weights for c in front], n_candidates, 0.2)
            pool = [MoveCandidate(f"g{generation}c{i:03d}", w) for i, w in enumerate(children)]
        runnable = []
        for c in pool:
            c.reason = design_checks(rig, c.weights)[2]
            if not c.reason:
                runnable.append(c)
        tasks: list[Task] = [(MoveDesign(c.label, "mmam", c.weights, reference), TUNE_DISTANCE_IN, s, None,
                              reference_loop) for c in runnable for s in samples]
        if reference == "optimal" and tasks:  # one design model for every candidate: planned once, before the fork
            design_trajectory(rig, tasks[0][0], distance_m)
        if not reference_loop:
            warm_up()
        rows = parallel_map(run_move_task, tasks, jobs=jobs, label=f"move tuning {generation}", progress=progress)
        by_label: dict[str, list[dict[str, Any]]] = {}
        for label, _dist, _index, metrics in rows:
            by_label.setdefault(label, []).append(metrics)
        for c in runnable:
            metrics = by_label[c.label]
            c.move_time_s = float(np.median([m["move_time_s"] for m in metrics]))
            c.residual_m = float(np.median([m["residual_m"] for m in metrics]))
            if not all(m["arrived"] for m in metrics):
                c.reason = "a case did not arrive"
            elif any(m["end_stop_steps"] for m in metrics):
                c.reason = "end-stop contact"
        evaluated += pool
    front = move_front(evaluated)
    limit = move_tolerance_m(distance_m)
    within = [c for c in front if c.residual_m <= limit]
    if not within:
        raise ExperimentError(f"move tuning: no front point has a median residual within {limit * 1e3:.3f} mm")
    picked = min(within, key=lambda c: c.move_time_s)

    def row(c: MoveCandidate) -> dict[str, Any]:
        return {"label": c.label, "weights": c.weights.as_dict(), "move_time_s": c.move_time_s,
                "residual_m": c.residual_m, "reason": c.reason}
    return {"n_candidates": n_candidates, "n_cases": n_cases, "generations": generations, "seed": seed,
            "reference": reference,
            "pick": row(picked), "front": [row(c) for c in front], "evaluated": len(evaluated)}
