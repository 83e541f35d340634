"""Command-line tool: steady-state figures of the periodic multirate Kalman filter.

Solves the periodic Riccati equation exactly, as the DARE of the N-step lifted system
(Eq. 25), and prints the position/velocity standard deviations just before ("prior") and
just after ("post") a vision update, and the steady gain (Eq. 27)::

    kalman_design --period 0.002 --vision-every 15 --accel-std 0.05 --vision-std 0.0005 --json
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from mmam_common.cli import ArgumentParser, add_standard_options, print_json, run_tool, spec_help, spec_type
from mmam_estimator.core import ESTIMATOR_PARAMS
from mmam_estimator.equations import periodic_steady_state

_SPECS = {spec.name: spec for spec in ESTIMATOR_PARAMS}


def build_parser() -> argparse.ArgumentParser:
    # The estimator node's own ranges (ESTIMATOR_PARAMS): a design is asked for what the node accepts.
    parser = ArgumentParser(prog="kalman_design", description=__doc__.splitlines()[0])
    parser.add_argument("--period", type=spec_type(_SPECS["period_s"]), default=0.002,
                        help=spec_help(_SPECS["period_s"], "accelerometer period T"))
    parser.add_argument("--vision-every", type=spec_type(_SPECS["vision_every"]), default=15,
                        help=spec_help(_SPECS["vision_every"], "N: vision every N accelerometer samples"))
    parser.add_argument("--accel-std", type=spec_type(_SPECS["accel_noise_std"]), default=0.05,
                        help=spec_help(_SPECS["accel_noise_std"], "std of each accelerometer sample's error (R_w = std^2)"))
    parser.add_argument("--vision-std", type=spec_type(_SPECS["vision_noise_std"]), default=0.0005,
                        help=spec_help(_SPECS["vision_noise_std"], "std of one vision sample's error (R_v = std^2)"))
    add_standard_options(parser, "json")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``kalman_design``; returns the exit code."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        result = periodic_steady_state(args.vision_every, args.period, args.accel_std**2, args.vision_std**2)
        figures = result.as_dict()
        if args.json:
            return print_json(figures, "kalman_design")
        else:
            print(f"N = {args.vision_every}, T = {args.period} s, T_v = {args.vision_every * args.period:g} s")
            print(f"std y     prior {figures['std_y_prior_m']:.6g} m    post {figures['std_y_post_m']:.6g} m")
            print(f"std y_dot prior {figures['std_ydot_prior_mps']:.6g} m/s  post {figures['std_ydot_post_mps']:.6g} m/s")
            print(f"gain L = [{figures['gain'][0]:.6g}, {figures['gain'][1]:.6g} 1/s]")
        return 0
    return run_tool("kalman_design", work, config_errors=(ValueError, ArithmeticError))


if __name__ == "__main__":
    raise SystemExit(main())
