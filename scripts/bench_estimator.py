#!/usr/bin/env python3
"""Benchmark: one 2 ms update of mmam_estimator's MultirateKalman against filterpy's KalmanFilter.

Both filters run the same synthetic data (vision every N = 15 samples) in the same process;
their estimates are checked to agree to 1e-12 (relative) before any timing is reported.
The figure that matters is the ratio filterpy / mmam (same machine, same run).

    source scripts/env.sh && python scripts/bench_estimator.py [--steps 3000] [--repeats 40] [--json]
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def _parse(argv):
    from mmam_common.cli import ArgumentParser, add_standard_options  # usage errors as one "error: ..." line, exit 2

    parser = ArgumentParser(prog="bench_estimator", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="accelerometer samples per timed pass")
    parser.add_argument("--repeats", type=int, default=40, help="interleaved timed passes of each filter")
    add_standard_options(parser, "json")
    args = parser.parse_args(argv)
    if args.steps < 100 or args.repeats < 1:
        parser.error("--steps must be >= 100 and --repeats >= 1")
    return args


def main(argv=None) -> int:
    args = _parse(argv)
    from filterpy.kalman import KalmanFilter

    from mmam_estimator.config import KalmanConfig
    from mmam_estimator.kalman import MultirateKalman
    from mmam_estimator.synthetic import simulate

    T, N, accel_std, vision_std = 0.002, 15, 0.05, 0.0005
    run = simulate(np.random.default_rng(0), args.steps, accel_std=accel_std, vision_std=vision_std)
    t_ns = run.t_ns.tolist()
    accel = run.acceleration.tolist()
    vision = dict(zip(run.vision_steps.tolist(), run.vision.tolist()))
    P0 = ((1e-4, 0.0), (0.0, 1e-2))
    config = KalmanConfig.from_std(accel_std, vision_std, initial_covariance=P0, gate_threshold=1e12)

    def run_mmam(late_by=0):
        """One timed pass; ``late_by`` > 0 delivers each vision sample that many steps late."""
        kalman = MultirateKalman(config)
        out = np.empty((args.steps, 5))
        start = time.perf_counter()
        for k in range(args.steps):
            if not late_by and k in vision:
                kalman.vision_update(t_ns[k], vision[k])
            e = kalman.accel_update(t_ns[k], accel[k])
            if late_by and (k - late_by) in vision:
                kalman.vision_update(t_ns[k - late_by], vision[k - late_by])
            out[k, 0], out[k, 1] = e.position, e.velocity
            c = e.covariance
            out[k, 2], out[k, 3], out[k, 4] = c[0, 0], c[0, 1], c[1, 1]
        elapsed = time.perf_counter() - start
        return elapsed, out

    def run_filterpy():
        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.F = np.array([[1.0, T], [0.0, 1.0]])
        G = np.array([[0.5 * T * T], [T]])
        kf.B = G
        kf.Q = accel_std**2 * (G @ G.T)
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[vision_std**2]])
        kf.x = np.zeros((2, 1))
        kf.P = np.array(P0)
        out = np.empty((args.steps, 5))
        start = time.perf_counter()
        for k in range(args.steps):
            if k:
                kf.predict(u=accel[k - 1])  # Eq. 22: u_{k-1} acts over [t_{k-1}, t_k)
            if k in vision:
                kf.update(vision[k])
            out[k, 0], out[k, 1] = kf.x[0, 0], kf.x[1, 0]
            c = kf.P
            out[k, 2], out[k, 3], out[k, 4] = c[0, 0], c[0, 1], c[1, 1]
        elapsed = time.perf_counter() - start
        return elapsed, out

    # Agreement first: state and covariance at every step.
    _, ours = run_mmam()
    _, theirs = run_filterpy()
    # Relative to each column's largest magnitude (positions cross zero).
    max_rel = float(np.max(np.abs(ours - theirs) / np.abs(theirs).max(axis=0)))
    if not max_rel < 1e-12:
        print(f"error: estimates differ by {max_rel:.3g} (relative) from filterpy's", file=sys.stderr)
        return 1
    late_by = 5  # every vision sample 5 steps late: re-propagation of 6 steps per sample
    mmam_times, filterpy_times, late_times = [], [], []
    for _ in range(args.repeats):  # interleaved so that machine load hits all alike
        mmam_times.append(run_mmam()[0])
        filterpy_times.append(run_filterpy()[0])
        late_times.append(run_mmam(late_by)[0])
    # The machine is shared: the best pass of each is the least disturbed one, and the
    # median of the paired (back-to-back) ratios is a second, load-robust view.
    mmam_us = min(mmam_times) / args.steps * 1e6
    filterpy_us = min(filterpy_times) / args.steps * 1e6
    late_total_us = min(late_times) / args.steps * 1e6
    paired_ratio = float(np.median(np.array(filterpy_times) / np.array(mmam_times)))
    late_paired_ratio = float(np.median(np.array(late_times) / np.array(mmam_times)))
    late_count = sum(1 for k in vision if k + late_by < args.steps)

    result = {
        "steps": args.steps,
        "vision_every": N,
        "mmam_us_per_update": mmam_us,
        "filterpy_us_per_update": filterpy_us,
        "speedup_vs_filterpy": filterpy_us / mmam_us,
        "speedup_vs_filterpy_median_paired": paired_ratio,
        "max_relative_difference": max_rel,
        "mmam_us_per_update_with_5_step_late_vision": late_total_us,
        "late_vision_cost_ratio": late_total_us / mmam_us,
        "late_vision_cost_ratio_median_paired": late_paired_ratio,
        "late_vision_samples": late_count,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"one 2 ms update (vision every {N}), best of {args.repeats} x {args.steps} steps:")
        print(f"  mmam MultirateKalman : {mmam_us:8.2f} us")
        print(f"  filterpy KalmanFilter: {filterpy_us:8.2f} us")
        print(f"  ratio filterpy / mmam: {filterpy_us / mmam_us:8.2f} best-of, {paired_ratio:.2f} median of pairs"
              f"   (estimates agree to {max_rel:.1e})")
        print(f"  mmam with every vision 5 steps late (re-propagation): {late_total_us:.2f} us per update"
              f" ({late_total_us / mmam_us:.2f} x the in-order update best-of, {late_paired_ratio:.2f} median of pairs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
