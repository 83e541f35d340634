"""Command-line tool: run the multirate Kalman filter over a recorded bag, write the estimates.

Reads the accelerometer and vision topics of a rosbag2 bag (MCAP or sqlite3) in record
order, runs the same core as the ``estimator`` node (:class:`mmam_estimator.core.EstimatorCore`,
which takes the inputs in stamp order by default, as the live node does), and writes every
estimate as ``mmam_msgs/msg/EndPointEstimate`` on ``/mmam/estimate`` into a new bag, with the
record timestamp of the accelerometer message it answers and its header stamp::
    estimate_bag --bag IN_DIR --out OUT_DIR [--accel-topic mmam/accel] [--vision-topic mmam/vision]
                 [--accel-std 0.05] [--vision-std 0.0005] ... [--compare-topic /mmam/estimate] [--json]
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmam_bag.reader import BagError, read_bag, select_messages
from mmam_bag.typestore import get_typestore
from mmam_bag.writer import BagWriteError, BagWriter
from mmam_common.cli import ArgumentParser, add_standard_options, finite_or_null, print_json, run_tool, spec_help, spec_type
from mmam_common.rig.stamps import NS_PER_S
from mmam_common.rig.validation import validate_values
from mmam_common.ros import topics
from mmam_estimator.core import ESTIMATOR_PARAMS, EstimatorCore
from mmam_estimator.kalman import Estimate

ESTIMATE_MSGTYPE = "mmam_msgs/msg/EndPointEstimate"
ACCEL_MSGTYPE = "mmam_msgs/msg/TipAcceleration"
VISION_MSGTYPE = "mmam_msgs/msg/VisionPosition"
_SPECS = {spec.name: spec for spec in ESTIMATOR_PARAMS}

# Command-line option -> estimator parameter (the node's ESTIMATOR_PARAMS, same ranges).
_OPTIONS = {
    "accel_std": "accel_noise_std",
    "vision_std": "vision_noise_std",
    "period": "period_s",
    "vision_every": "vision_every",
    "gate_threshold": "gate_threshold",
    "max_latency": "max_latency_s",
    "dropout_after": "dropout_after_s",
    "initial_position_std": "initial_position_std",
    "initial_velocity_std": "initial_velocity_std",
    "input_order": "input_order",
    "vision_latency": "vision_latency_s",
}


def _spec_option(parser: argparse.ArgumentParser, option: str, name: str, text: str) -> None:
    """An option with the range of the estimator parameter ``name`` (one place: ESTIMATOR_PARAMS)."""
    parser.add_argument(option, type=spec_type(_SPECS[name]), help=spec_help(_SPECS[name], text))


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="estimate_bag", description=__doc__.splitlines()[0])
    parser.add_argument("--bag", required=True, help="input bag directory")
    add_standard_options(parser, "out", "json", out_required=True, out_holds="the bag of the estimates (must not exist)")
    parser.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="output storage")
    parser.add_argument("--accel-topic", default=topics.SENSOR_ACCEL, help="TipAcceleration topic")
    parser.add_argument("--vision-topic", default=topics.SENSOR_VISION, help="VisionPosition topic")
    parser.add_argument("--estimate-topic", default="/" + topics.ESTIMATE, help="output topic")
    parser.add_argument("--recover", action="store_true", help="read what is intact of a damaged bag")
    parser.add_argument("--compare-topic", help="an EndPointEstimate topic of the input bag (e.g. the live "
                        "node's /mmam/estimate) to compare the offline estimates with, stamp by stamp")
    _spec_option(parser, "--accel-std", "accel_noise_std", "accelerometer sample error std [m/s^2]")
    _spec_option(parser, "--vision-std", "vision_noise_std", "vision sample error std [m]")
    _spec_option(parser, "--period", "period_s", "accelerometer period [s]")
    _spec_option(parser, "--vision-every", "vision_every", "nominal N")
    _spec_option(parser, "--gate-threshold", "gate_threshold", "chi-square gate on nu^2/S")
    _spec_option(parser, "--max-latency", "max_latency_s", "max vision latency fused retroactively [s]")
    _spec_option(parser, "--dropout-after", "dropout_after_s", "vision overdue after [s]")
    _spec_option(parser, "--initial-position-std", "initial_position_std", "initial position std [m]")
    _spec_option(parser, "--initial-velocity-std", "initial_velocity_std", "initial velocity std [m/s]")
    parser.add_argument("--input-order", choices=("stamp", "arrival"),
                        help="stamp (default, as the live node in simulation) or arrival (record order)")
    _spec_option(parser, "--vision-latency", "vision_latency_s", "nominal camera latency L [s] (input order stamp)")
    parser.add_argument("--moving-start", action="store_true",
                        help="the tip may move at start-up: no start at rest (initialise_at_rest false)")
    return parser


def estimator_values(args: argparse.Namespace) -> dict[str, Any]:
    """The estimator parameters from the options given (defaults for the rest), validated.

    Raises
    ------
    ParameterError
        Naming the parameter, for a value out of the node's range.
    """
    given = {name: getattr(args, option) for option, name in _OPTIONS.items() if getattr(args, option) is not None}
    if args.moving_start:
        given["initialise_at_rest"] = False
    return validate_values(ESTIMATOR_PARAMS, given)


def _stamp_ns(message: Any) -> int:
    return int(message.header.stamp.sec) * NS_PER_S + int(message.header.stamp.nanosec)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Filter the bag and write the output bag; returns the summary.

    Raises
    ------
    ParameterError, mmam_bag.reader.BagError, mmam_bag.writer.BagWriteError
        With a message naming what is wrong.
    """

    values = estimator_values(args)
    core = EstimatorCore(values)
    kalman = core.kalman
    # One read, checked; with --recover the reading of `bag_check --repair` (reader.inspect_bag):
    # a killed recorder's bag (no metadata.yaml, MCAP without footer, sqlite3 WAL) gives its
    # intact messages, and what was wrong is reported in the summary ("recovered_from").
    contents = read_bag(args.bag, recover=args.recover)
    available = contents.topics
    selected = {}
    for role, topic, msgtype in (("accel", args.accel_topic, ACCEL_MSGTYPE), ("vision", args.vision_topic, VISION_MSGTYPE)):
        name = topic if topic in available else "/" + topic.lstrip("/")
        if name not in available:
            have = ", ".join(f"{t} ({m})" for t, m in sorted(available.items())) or "none"
            raise BagError(f"{args.bag}: has no {role} topic {topic!r}; it has: {have}")
        if available[name] != msgtype:
            raise BagError(f"{args.bag}: topic {name} is {available[name]}, expected {msgtype}")
        selected[role] = name
    if args.compare_topic is not None:
        name = args.compare_topic if args.compare_topic in available else "/" + args.compare_topic.lstrip("/")
        if available.get(name) != ESTIMATE_MSGTYPE:
            raise BagError(f"{args.bag}: has no {ESTIMATE_MSGTYPE} topic {args.compare_topic!r} to compare with")
        selected["compare"] = name
    out = Path(args.out)
    if out.resolve() == Path(args.bag).resolve():
        raise BagError(f"{args.out}: the output bag must differ from the input bag")
    messages = select_messages(contents, [selected["accel"], selected["vision"]])
    offline: dict[int, tuple[float, float]] = {}
    store = get_typestore()
    estimate_type = store.types[ESTIMATE_MSGTYPE]
    header_type = store.types["std_msgs/msg/Header"]
    time_type = store.types["builtin_interfaces/msg/Time"]
    counts = {"accel_messages": 0, "vision_messages": 0, "estimates_written": 0}
    last: Estimate | None = None
    with BagWriter(out, storage=args.storage, overwrite=args.overwrite, fsync=False,
                   custom_data={"source_bag": str(Path(args.bag).resolve())}) as writer:
        writer.add_topic(args.estimate_topic, ESTIMATE_MSGTYPE)
        def write(estimates: list[Estimate], record_ns: int, frame_id: str) -> None:
            nonlocal last
            for estimate in estimates:
                sec, nanosec = divmod(estimate.t_ns, NS_PER_S)
                output = estimate_type(
                    header=header_type(stamp=time_type(sec=sec, nanosec=nanosec), frame_id=frame_id),
                    position=float(estimate.position),
                    velocity=float(estimate.velocity),
                    covariance=np.asarray(estimate.covariance, dtype=np.float64).reshape(4),
                    time_since_vision=float(estimate.time_since_vision_s),
                    vision_dropout=bool(estimate.vision_dropout),
                    vision_updated=bool(estimate.vision_updated),
                )
                writer.write_message(args.estimate_topic, record_ns, output)
                counts["estimates_written"] += 1
                offline[estimate.t_ns] = (estimate.position, estimate.velocity)
                last = estimate

        # Offline there is no wait: steady time stands still (0) while reading, so input order
        # "stamp" waits for every due vision sample, and what is still held at the end of the
        # bag is released by a poll far past any timeout.
        frame_id = ""
        record_ns = 0
        for record in messages:
            message = record.message
            record_ns = record.timestamp_ns
            if record.topic == selected["vision"]:
                counts["vision_messages"] += 1
                write(core.vision(_stamp_ns(message), float(message.position), bool(message.valid), 0),
                      record_ns, frame_id)
                continue
            counts["accel_messages"] += 1
            frame_id = message.header.frame_id
            write(core.accel(_stamp_ns(message), float(message.acceleration), 0), record_ns, frame_id)
        write(core.poll(2**62), record_ns, frame_id)
    gate = kalman.gate_statistics()
    comparison = None
    if "compare" in selected:
        live = {_stamp_ns(r.message): (float(r.message.position), float(r.message.velocity))
                for r in select_messages(contents, [selected["compare"]])}
        comparison = compare_estimates(live, offline)
        comparison["topic"] = selected["compare"]

    return {
        "bag": str(args.bag),
        "out": str(out),
        "storage": args.storage,
        "accel_topic": selected["accel"],
        "vision_topic": selected["vision"],
        "estimate_topic": args.estimate_topic,
        **counts,
        "rejected": dict(kalman.rejected),
        "events": dict(kalman.events),
        "order": {} if core.order is None else dict(core.order.counts),
        "gate": {"fused": gate.fused, "gated": gate.gated, "forced": gate.forced,
                 "mean_nis_fused": finite_or_null(gate.mean_nis_fused), "max_nis": finite_or_null(gate.max_nis)},
        "final": None if last is None else {
            "t_ns": last.t_ns, "position_m": last.position, "velocity_mps": last.velocity,
            "std_y_m": math.sqrt(last.covariance[0, 0]), "std_ydot_mps": math.sqrt(last.covariance[1, 1]),
        },
        "parameters": values,
        "recovered_from": list(contents.problems),
        **({} if comparison is None else {"comparison": comparison}),
    }


def compare_estimates(live: dict[int, tuple[float, float]], offline: dict[int, tuple[float, float]]) -> dict[str, Any]:
    """Stamp-by-stamp difference of two estimate series ``{t_ns: (position [m], velocity [m/s])}``.

    Returns
    -------
    dict
        ``stamps_compared`` (stamps in both), ``only_live``, ``only_offline`` (stamps in one),
        ``differing`` (stamps whose position or velocity differ at all), and
        ``max_abs_position_diff_m``, ``max_abs_velocity_diff_mps`` over the common stamps.
    """
    common = sorted(set(live) & set(offline))
    position = [abs(live[t][0] - offline[t][0]) for t in common]
    velocity = [abs(live[t][1] - offline[t][1]) for t in common]
    return {
        "stamps_compared": len(common),
        "only_live": len(set(live) - set(offline)),
        "only_offline": len(set(offline) - set(live)),
        "differing": sum(1 for t in common if live[t] != offline[t]),
        "max_abs_position_diff_m": max(position, default=0.0),
        "max_abs_velocity_diff_mps": max(velocity, default=0.0),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``estimate_bag``; returns the exit code."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        summary = run(args)
        if args.json:
            return print_json(summary, "estimate_bag")
        else:
            print(f"{summary['estimates_written']} estimates from {summary['accel_messages']} accelerometer and "
                  f"{summary['vision_messages']} vision messages -> {summary['out']} ({summary['estimate_topic']})")
            if summary["recovered_from"]:
                print(f"read with --recover despite: {'; '.join(summary['recovered_from'])}")
            rejected = {k: v for k, v in summary["rejected"].items() if v}
            print(f"rejected: {rejected or 'none'}; gate: {summary['gate']}")
            if "comparison" in summary:
                c = summary["comparison"]
                print(f"vs {c['topic']}: {c['differing']} of {c['stamps_compared']} stamps differ, max "
                      f"{c['max_abs_position_diff_m']:.3g} m, {c['max_abs_velocity_diff_mps']:.3g} m/s")
        return 0
    return run_tool("estimate_bag", work, config_errors=(BagError, BagWriteError, OSError))


if __name__ == "__main__":
    raise SystemExit(main())
