"""Command-line tool: steady-state figures of the periodic multirate Kalman filter.

Solves the periodic Riccati equation exactly, as the DARE of the N-step lifted system
(Eq. 25), and prints the position/velocity standard deviations just before ("prior") and
just after ("post") a vision update, and the steady gain (Eq. 27)::

    kalman_design --period 0.002 --vision-every 15 --accel-std 0.05 --vision-std 0.0005 --json
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from mmam_common.cli import ArgumentParser, int_in_range, positive_float
from mmam_estimator.equations import periodic_steady_state


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="kalman_design", description=__doc__.splitlines()[0])
    parser.add_argument("--period", type=positive_float, default=0.002,
                        help="accelerometer period T [s] (default 0.002)")
    parser.add_argument("--vision-every", type=int_in_range(1), default=15,
                        help="N: vision every N accelerometer samples (default 15)")
    parser.add_argument("--accel-std", type=positive_float, default=0.05,
                        help="std of each accelerometer sample's error [m/s^2] (R_w = std^2)")
    parser.add_argument("--vision-std", type=positive_float, default=0.0005,
                        help="std of one vision sample's error [m] (R_v = std^2)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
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
