#!/usr/bin/env python3
"""Benchmark of the mmam_plant_sim core (not a test): step cost and real-time factors.

Measures, in one run (so the ratios hold on any machine):

* baseline: the bare ZOH update ``A_d @ x + B_d @ u`` with numpy (the floor of any linear step);
* ``PlantSimulator.step`` on the linear path (all non-linearities off) and on the
  non-linear path (all on, sub-steps of 0.2 ms);
* ``BatchPlantSimulator.step`` for many plants at once.

Figures: microseconds per 2 ms plant step, real-time factor (2 ms / cost, times the number
of plants for the batch), and each cost as a ratio to the baseline.
Usage: ``python scripts/bench_plant.py [--json] [--plants P] [--steps N]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from mmam_common.cli import add_standard_options
from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim.model import build_linear_model, discretize
from mmam_plant_sim.simulator import BatchPlantSimulator, NonlinearOptions, PlantSimulator

PERIOD_S = 2e-3


def best_of(repeats: int, fn, steps: int) -> float:
    """Smallest mean time per call [s] over ``repeats`` runs of ``steps`` calls."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn(steps)
        best = min(best, (time.perf_counter() - start) / steps)
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_standard_options(parser, "json")
    parser.add_argument("--plants", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    if args.plants < 1 or args.steps < 10:
        sys.stderr.write("error: --plants must be >= 1 and --steps >= 10\n")
        return 2
    rig = load_rig_parameters()
    rng = np.random.default_rng(0)
    d = discretize(build_linear_model(rig, 3), PERIOD_S)
    ad, bd = d.A, d.B
    inputs = rng.normal(size=(args.steps, 3))

    def baseline(n):
        x = np.zeros(ad.shape[0])
        for k in range(n):
            x = ad @ x + bd @ inputs[k]

    linear = PlantSimulator(rig, 3, NonlinearOptions.linear())

    def linear_steps(n):
        for k in range(n):
            u = inputs[k]
            linear.step(PERIOD_S, u[0], u[1], u[2])

    nonlinear = PlantSimulator(rig, 3, NonlinearOptions())

    def nonlinear_steps(n):
        for k in range(n):
            u = inputs[k]
            nonlinear.step(PERIOD_S, u[0], 3.0 * u[1], u[2])

    batch = BatchPlantSimulator(rig, args.plants, 3, PERIOD_S)
    batch_inputs = rng.normal(size=(3, args.plants))

    def batch_steps(n):
        for _ in range(n):
            batch.step(batch_inputs)

    t_base = best_of(5, baseline, args.steps)
    t_lin = best_of(5, linear_steps, args.steps)
    t_nl = best_of(3, nonlinear_steps, max(10, args.steps // 10))
    t_batch = best_of(3, batch_steps, max(10, args.steps // 20))
    result = {
        "period_s": PERIOD_S,
        "baseline_us": t_base * 1e6,
        "linear_step_us": t_lin * 1e6,
        "linear_vs_baseline": t_lin / t_base,
        "linear_real_time_factor": PERIOD_S / t_lin,
        "nonlinear_step_us": t_nl * 1e6,
        "nonlinear_vs_baseline": t_nl / t_base,
        "nonlinear_real_time_factor": PERIOD_S / t_nl,
        "batch_plants": args.plants,
        "batch_step_us": t_batch * 1e6,
        "batch_per_plant_vs_baseline": t_batch / args.plants / t_base,
        "batch_real_time_factor": args.plants * PERIOD_S / t_batch,
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:32s} {value:12.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
