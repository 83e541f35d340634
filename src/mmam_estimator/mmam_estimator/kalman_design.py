"""Command-line tool: steady-state figures of the periodic multirate Kalman filter.

Solves the periodic Riccati equation exactly, as the DARE of the N-step lifted system
(Eq. 25), and prints the position/velocity standard deviations just before ("prior") and
just after ("post") a vision update, and the steady gain (Eq. 27)::

    kalman_design --period 0.002 --vision-every 15 --accel-std 0.05 --vision-std 0.0005 --json
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from mmam_common.cli import ArgumentParser as _Parser
from mmam_estimator.kalman import periodic_steady_state


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="kalman_design", description=__doc__.splitlines()[0])
    parser.add_argument("--period", type=_positive_float, default=0.002,
                        help="accelerometer period T [s] (default 0.002)")
    parser.add_argument("--vision-every", type=_positive_int, default=15,
                        help="N: vision every N accelerometer samples (default 15)")
    parser.add_argument("--accel-std", type=_positive_float, default=0.05,
                        help="std of each accelerometer sample's error [m/s^2] (R_w = std^2)")
    parser.add_argument("--vision-std", type=_positive_float, default=0.0005,
                        help="std of one vision sample's error [m] (R_v = std^2)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def main(argv=None) -> int:
    """Console script ``kalman_design``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        result = periodic_steady_state(args.vision_every, args.period, args.accel_std**2, args.vision_std**2)
    except (ValueError, ArithmeticError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    figures = result.as_dict()
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"N = {args.vision_every}, T = {args.period} s, T_v = {args.vision_every * args.period:g} s")
        print(f"std y     prior {figures['std_y_prior_m']:.6g} m    post {figures['std_y_post_m']:.6g} m")
        print(f"std y_dot prior {figures['std_ydot_prior_mps']:.6g} m/s  post {figures['std_ydot_post_mps']:.6g} m/s")
        print(f"gain L = [{figures['gain'][0]:.6g}, {figures['gain'][1]:.6g} 1/s]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
