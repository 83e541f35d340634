"""The disturbance-rejection experiment of Section 6 (Figs. 18-20), end to end.

``impulse_experiment --mode base|base_integral|mmam`` runs the whole graph (plant,
accelerometer, vision, estimator, controller) in sim-time lockstep in one process on one
executor (isolated context and ROS domain: ``mmam_common.ros.in_process.InProcessGraph``), strikes the
tip with the plant node's scheduled strike, and prints the metrics of
:mod:`mmam_experiments.analysis` (``--json``: exactly one JSON object on stdout).

Other entries:

* ``--from-bag DIR``: the same metrics (and ``--plot``) from a recorded bag (the demo, where
  the nodes run as separate processes).
* ``--core``: the node cores in one loop without ROS (:mod:`mmam_experiments.closed_loop`):
  the same numbers as the graph, about 20 times faster.
* ``--ideal-sensors``: the tuning model (:mod:`mmam_experiments.simulation`): plant core and
  controller on the plant's true outputs, no sensor noise, no estimator.
* ``--tune``: pick weights by optimisation (:mod:`mmam_experiments.tuning`), then run them.

Bad arguments or files: one ``error: ...`` line on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from mmam_bag.graph_types import GRAPH_TOPIC_TYPES, message_class
from mmam_bag.writer import BagWriter
from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, range_text, run_tool, spec_type
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.plausibility import FRAMES
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.rig.units import INCH_M
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import qos, topics
from mmam_common.ros.in_process import InProcessGraph
from mmam_controller.controller_node import ControllerNode
from mmam_controller.design import WEIGHT_NAMES, WEIGHT_UNITS, DesignError, LqrWeights
from mmam_controller.designs import DESIGN_NAMES, default_weights
from mmam_controller.node_params import CONTROLLER_PARAMS
from mmam_controller.reference import Reference
from mmam_estimator.estimator_node import EstimatorNode
from mmam_experiments.analysis import AnalysisError, analyze_bag, compute_metrics, plot_run, series_from_messages
from mmam_experiments.case import ImpulseCase, add_case_arguments, node_parameters
from mmam_experiments.closed_loop import run_case
from mmam_experiments.errors import ExperimentError
from mmam_experiments.simulation import simulate_impulse
from mmam_experiments.tuning import tune_weights
from mmam_msgs.msg import Setpoint
from mmam_plant_sim.accelerometer_node import AccelerometerNode
from mmam_plant_sim.plant_node import PlantNode
from mmam_plant_sim.vision_node import VisionNode

if TYPE_CHECKING:
    from rclpy.node import Node

    from mmam_bag.writer import BagWriter

__all__ = ["REPORT_KEYS", "run_graph_experiment", "main", "build_parser"]

MAX_TUNE_EVALUATIONS = 10_000
"""Most simulations of --tune (each of them a seconds-long simulation)."""
_CONTROLLER_SPECS = {spec.name: spec for spec in CONTROLLER_PARAMS}

REPORT_KEYS = (
    "mode", "peak_y_m", "rms_y_m", "settling_s", "steady_state_error_m", "peak_stroke_m",
    "peak_vm_v", "peak_vb_v",
)
"""The keys every report starts with (docs/controller.md, "Metrics")."""

RECORDED_TOPICS = (
    topics.TRUTH, topics.SENSOR_LVDT, topics.SENSOR_ENCODER, topics.SENSOR_ACCEL, topics.SENSOR_VISION,
    topics.ESTIMATE, topics.COMMAND, topics.CONTROLLER_STATUS,
)
"""What the in-process run records (the multi-process recorder takes these and more)."""


def run_graph_experiment(
    case: ImpulseCase,
    *,
    bag_dir: str | None = None,
    overrides: dict[str, dict[str, Any]] | None = None,
    kill_estimator_at_s: float | None = None,
    wall_timeout_s: float = 600.0,
    setpoints: Sequence[tuple[int, Reference]] = (),
) -> dict[str, Any]:
    """Run ``case`` through the whole graph in one process, lockstep; return series + metrics.

    The nodes get :func:`mmam_experiments.case.node_parameters` (as the multi-process graph
    and the closed loop do), then ``overrides``.

    Parameters
    ----------
    case : ImpulseCase
    bag_dir : str, optional
        Record truth, sensors, estimate, command and status there (mmam_bag.writer).
    overrides : dict, optional
        ``{node: {parameter: value}}`` on top (tests: a short watchdog timeout, quiet sensors).
    kill_estimator_at_s : float, optional
        Remove the estimator node once the plant reaches this time (watchdog tests).
    wall_timeout_s : float
        Give up when the plant has not finished after this much wall time [s].
    setpoints : sequence of (int, Reference)
        End-point setpoints [ns stamp, reference] published on ``mmam/setpoint`` by a
        ``setpoint_source`` node before the first step (received by the controller before it
        starts: a condition, not a wait); as :func:`mmam_experiments.closed_loop.run_case`.

    Returns
    -------
    dict
        ``{"series": analysis series, "metrics": ..., "messages": {topic: [msgs]},
        "watchdog_steps": int, "steps": int, "stepping_wall_s": wall time from step 0 to the stop [s]}``.
    """


    params = node_parameters(case, separate_processes=False)
    for node_name, values in (overrides or {}).items():
        if node_name not in params:
            raise ExperimentError(f"overrides: unknown node {node_name!r} ({', '.join(sorted(params))})")
        params[node_name].update(values)

    def parameters(node_name: str) -> list[Parameter]:
        return [Parameter(name, value=value) for name, value in params[node_name].items()]

    writer: BagWriter | None = None
    if bag_dir is not None:
        writer = BagWriter(bag_dir, storage="mcap")
        for topic in RECORDED_TOPICS:
            writer.add_topic("/" + topic, GRAPH_TOPIC_TYPES[topic])
    received: dict[str, list[Any]] = {topic: [] for topic in RECORDED_TOPICS}
    graph = InProcessGraph()
    # No parameter services: nobody sets parameters in this run, and six services per node
    # would be in every wait set of the one executor (most of its cost).
    kwargs = {**graph.node_kwargs, "start_parameter_services": False}
    try:
        controller = cast(ControllerNode, graph.add(ControllerNode(**kwargs, parameter_overrides=parameters("controller"))))
        estimator = graph.add(EstimatorNode(**kwargs, parameter_overrides=parameters("estimator")))
        graph.add(AccelerometerNode(**kwargs, parameter_overrides=parameters("accelerometer")))
        graph.add(VisionNode(**kwargs, parameter_overrides=parameters("vision")))
        graph.add(_make_recorder(kwargs, received, writer, serialize_message))
        plant = PlantNode(**kwargs, parameter_overrides=parameters("plant"))
        # Every graph publisher must be matched before the plant's first step goes out, or
        # the first samples are lost and the lockstep waits for a re-publish.
        graph_topics = {"/" + t for t in RECORDED_TOPICS}
        source = graph.add(Node("setpoint_source", **kwargs)) if setpoints else None
        setpoint_pub = source.create_publisher(Setpoint, topics.SETPOINT, qos.SETPOINT_QOS) if source else None
        publishers = [pub for node in (*graph.nodes, plant) for pub in node.publishers
                      if pub.topic_name in graph_topics or pub is setpoint_pub]
        if not graph.spin_until(lambda: all(pub.get_subscription_count() > 0 for pub in publishers),
                                wall_timeout_s=30.0):
            raise ExperimentError("graph discovery: not every publisher matched within 30 s")
        if setpoint_pub is not None:
            for stamp_ns, reference in setpoints:
                msg = Setpoint(position=reference.position_m, velocity=reference.rate_mps)
                msg.header.frame_id = FRAMES["truth"]
                set_stamp(msg.header.stamp, stamp_ns)
                setpoint_pub.publish(msg)
            if not graph.spin_until(lambda: controller.setpoints.pending + controller.rejected_setpoints
                                    >= len(setpoints), wall_timeout_s=30.0):
                raise ExperimentError("setpoints: the controller did not receive them within 30 s")
        graph.add(plant)
        stepping_started = time.perf_counter()
        estimator_alive = True

        def done() -> bool:
            nonlocal estimator_alive
            if (estimator_alive and kill_estimator_at_s is not None
                    and plant.stepper.t_ns >= kill_estimator_at_s * 1e9):
                graph.remove(estimator)
                estimator_alive = False
            return plant.stepper.stopped

        if not graph.spin_until(done, wall_timeout_s=wall_timeout_s):
            raise ExperimentError(
                f"graph stalled at t = {plant.stepper.t_ns / 1e9:.3f} s (wall timeout {wall_timeout_s} s)"
            )
        stepping_wall_s = time.perf_counter() - stepping_started
        # The controller answers every published state, the last one (t = duration) too.
        n_answers = plant.stepper.k + 1
        graph.spin_until(lambda: len(received[topics.CONTROLLER_STATUS]) >= n_answers
                         and len(received[topics.COMMAND]) >= n_answers, wall_timeout_s=5.0)
        series = series_from_messages(
            received[topics.TRUTH], received[topics.COMMAND],
            vision=received[topics.SENSOR_VISION], statuses=received[topics.CONTROLLER_STATUS],
            estimates=received[topics.ESTIMATE],
        )
        metrics = compute_metrics(series["t"], series["y"], series["stroke"], series["coil_voltage"],
                                  series["base_voltage"], case.strike_time_s)
        return {
            "series": series,
            "metrics": metrics,
            "messages": received,
            "watchdog_steps": controller.watchdog_steps,
            "steps": controller.steps,
            "stepping_wall_s": stepping_wall_s,
        }
    finally:
        graph.close()
        if writer is not None:
            writer.close()


def controller_notes(statuses: list[Any]) -> dict[str, Any]:
    """What the controller's status said beyond its state (``stroke_aware``): the last solve-time
    line (p50/p99/max of the QP solves, every 500 steps) and the steps that fell back to the LQR."""
    timing = [s.reason[s.reason.index("stroke_aware: "):] for s in statuses if "stroke_aware: " in s.reason]
    fallbacks = [s.reason for s in statuses if s.reason.startswith("fallback to LQR")]
    out: dict[str, Any] = {}
    if timing:
        out["solve_timing"] = timing[-1]
    if timing or fallbacks:
        out["fallback_steps"] = len(fallbacks)
        out["first_fallback"] = fallbacks[0].split("; ")[0] if fallbacks else ""
    return out


def _make_recorder(kwargs: dict[str, Any], received: dict[str, list[Any]], writer: BagWriter | None,
                   serialize_message: Callable[[Any], bytes]) -> Node:

    profiles = {topics.CONTROLLER_STATUS: qos.STATUS_QOS, topics.COMMAND: qos.COMMAND_QOS}
    node = Node("impulse_recorder", **kwargs)
    for topic in RECORDED_TOPICS:
        def callback(msg: Any, topic: str = topic) -> None:
            received[topic].append(msg)
            if writer is not None:
                writer.write("/" + topic, stamp_to_ns(msg.header.stamp), serialize_message(msg))

        node.create_subscription(message_class(GRAPH_TOPIC_TYPES[topic]), topic, callback,
                                 profiles.get(topic, qos.SENSOR_QOS))
    return node


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="impulse_experiment",
        description="Impulse disturbance-rejection experiment (Section 6, Figs. 18-20).",
    )
    parser.add_argument("--mode", choices=DESIGN_NAMES, help="control mode (required unless --from-bag)")
    add_case_arguments(parser)  # --impulse, --strike-time, --duration with their ranges
    for name in ("q1", "q2", "q3", "q4", "r1", "r2"):
        spec = _CONTROLLER_SPECS[name]
        parser.add_argument(f"--{name}", type=spec_type(spec),
                            help=f"weight {name}; {range_text(spec.low, spec.high, spec.unit)} "
                            "(default: the paper's for the mode)")
    parser.add_argument("--weight-units", choices=WEIGHT_UNITS, default="paper",
                        help="units the weights apply to: paper (in, in/s, in*s) or si (default paper)")
    parser.add_argument("--plant", choices=("nonlinear", "linear"), default="nonlinear",
                        help="plant non-linearities all on (default) or all off")
    parser.add_argument("--bag", metavar="DIR", help="record the run to this rosbag2 bag (must not exist)")
    parser.add_argument("--plot", metavar="DIR", help="write Figs. 18-20 style figures here")
    parser.add_argument("--from-bag", metavar="DIR", help="analyse a recorded bag instead of running")
    parser.add_argument("--core", action="store_true",
                        help="run the node cores in one loop, no ROS (closed_loop: the graph's numbers, fast)")
    parser.add_argument("--ideal-sensors", action="store_true",
                        help="the tuning model: plant core and controller, ideal sensors, no estimator")
    parser.add_argument("--tune", action="store_true",
                        help="optimise the weights on the plant core first (stroke <= 0.18 in, |V| <= 10 V)")
    parser.add_argument("--tune-evaluations", type=number_in(1, MAX_TUNE_EVALUATIONS, integer=True), default=60,
                        metavar="N", help=f"simulations for --tune; [1, {MAX_TUNE_EVALUATIONS}] (60)")
    add_standard_options(parser, "json")
    return parser


def _weights_from_args(args: argparse.Namespace) -> LqrWeights:
    base = default_weights(args.mode)
    changes = {k: getattr(args, k) for k in WEIGHT_NAMES if getattr(args, k) is not None}
    return base.replace(**changes, units=args.weight_units)


def _check_args(args: argparse.Namespace) -> None:
    if args.from_bag is None and args.mode is None:
        raise ParameterError("--mode: required (base, base_integral, mmam or stroke_aware) unless --from-bag")
    for name in ("impulse", "strike_time", "duration"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise ParameterError(f"--{name.replace('_', '-')}: {value!r} is not finite")
    if not (args.duration > args.strike_time >= 0):
        raise ParameterError(
            f"--duration: must exceed --strike-time >= 0 (got {args.duration} and {args.strike_time})"
        )
    if args.bag is not None and Path(args.bag).exists():
        raise ParameterError(f"--bag: {args.bag} exists already")
    if args.bag is not None and (args.core or args.ideal_sensors or args.from_bag):
        raise ParameterError("--bag: only with a graph run (not with --core, --ideal-sensors or --from-bag)")
    if args.core and args.ideal_sensors:
        raise ParameterError("--core: not together with --ideal-sensors")


def _report(mode: str, metrics: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    report: dict[str, Any] = {"mode": mode}
    report.update({k: metrics[k] for k in REPORT_KEYS if k != "mode"})
    report.update({k: v for k, v in metrics.items() if k not in report})
    report.update(extra)
    return report


def _print_report(report: dict[str, Any], as_json: bool) -> int:
    """Print the report; the exit code (1: not representable as JSON, nothing on stdout)."""
    if as_json:
        return print_json(report, "impulse_experiment")
    inch = 1.0 / INCH_M
    print(f"mode {report['mode']} ({report.get('source', '')})")
    for key in REPORT_KEYS[1:]:
        value = report[key]
        if key.endswith("_m"):
            print(f"  {key:22s} {value:.6g} m  ({value * inch:.4g} in)")
        else:
            print(f"  {key:22s} {value:.6g}")
    for key in ("settled", "stroke_ok", "watchdog_steps", "figures", "bag", "weights"):
        if key in report:
            print(f"  {key:22s} {report[key]}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point ``impulse_experiment``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv if argv is not None else _strip_ros_args(sys.argv[1:]))

    def work() -> int:
        _check_args(args)
        if args.from_bag is not None:
            result = analyze_bag(args.from_bag, plot_dir=args.plot, mode=args.mode)
            metrics = {k: v for k, v in result.items() if k != "mode"}
            report = _report(result["mode"], metrics, {"source": "bag", "bag": str(args.from_bag)})
            return _print_report(report, args.json)
        weights = _weights_from_args(args)
        extra: dict[str, Any] = {}

        rig = load_rig_parameters()
        if args.tune:
            tuned = tune_weights(rig, args.mode, initial=weights,
                                 impulse_Ns=args.impulse, max_evaluations=args.tune_evaluations)
            weights = tuned.weights
            extra["tuning"] = {"evaluations": tuned.evaluations, "feasible": tuned.feasible,
                               "objective_rms_y_m": tuned.objective}
        extra["weights"] = weights.as_dict()
        extra["weight_units"] = weights.units
        case = ImpulseCase(mode=args.mode, weights=weights,
                           impulse_Ns=args.impulse, strike_time_s=args.strike_time, duration_s=args.duration,
                           linear_plant=args.plant == "linear")
        if args.ideal_sensors:
            run = simulate_impulse(rig, args.mode, weights,
                                   impulse_Ns=args.impulse, strike_time_s=args.strike_time,
                                   duration_s=args.duration, plant=args.plant)
            series, metrics = run.series, run.metrics
            extra["source"] = "ideal_sensors"
        elif args.core:
            closed = run_case(case, controller_rig=rig)
            series, metrics = closed.series, closed.metrics
            extra["source"] = "core"
        else:
            graph_run = run_graph_experiment(case, bag_dir=args.bag)
            series, metrics = graph_run["series"], graph_run["metrics"]
            extra["source"] = "graph"
            extra["watchdog_steps"] = graph_run["watchdog_steps"]
            extra.update(controller_notes(graph_run["messages"][topics.CONTROLLER_STATUS]))
            if args.bag:
                extra["bag"] = str(args.bag)
        if args.plot:
            extra["figures"] = plot_run(series, args.plot, title=f"mode {args.mode}", strike_time_s=args.strike_time)
        return _print_report(_report(args.mode, metrics, extra), args.json)
    return run_tool("impulse_experiment", work, config_errors=(DesignError, AnalysisError, ExperimentError, ValueError, OSError))


def _strip_ros_args(argv: list[str]) -> list[str]:
    # ros2 run appends --ros-args ...; this tool takes none.
    if "--ros-args" in argv:
        return argv[: argv.index("--ros-args")]
    return argv


if __name__ == "__main__":
    raise SystemExit(main())
