"""Command-line tool: run the multirate Kalman filter over a recorded bag, write the estimates
(the library: :mod:`mmam_estimator.bag_estimation`).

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
from collections.abc import Sequence
from typing import Any

from mmam_bag.reader import BagError
from mmam_bag.writer import BagWriteError
from mmam_common.cli import ArgumentParser, add_standard_options, print_json, run_tool, spec_help, spec_type
from mmam_common.rig.validation import validate_values
from mmam_common.ros import topics
from mmam_estimator.bag_estimation import filter_bag
from mmam_estimator.core import ESTIMATOR_PARAMS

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


def run(args: argparse.Namespace) -> dict[str, Any]:
    """:func:`~mmam_estimator.bag_estimation.filter_bag` with the command line's options."""
    return filter_bag(args.bag, args.out, estimator_values(args), storage=args.storage, overwrite=args.overwrite,
                      accel_topic=args.accel_topic, vision_topic=args.vision_topic,
                      estimate_topic=args.estimate_topic, recover=args.recover, compare_topic=args.compare_topic)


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
