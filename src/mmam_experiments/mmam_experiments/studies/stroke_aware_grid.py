"""``stroke_aware_grid``: the weight grid behind ``stroke_aware``'s weights.

Pure module (numpy/scipy, no rclpy). ``stroke_aware`` is the LQR with a constrained MPC
correction (:mod:`mmam_controller.mpc`); once the MPC keeps the proof mass off the stops, the
LQR weights that did that job (the stroke weight q2, the input weights r1 and r2) can come
down. This tool runs the grid that tests that, in two stages, on the tuning model of
``--tune`` (:func:`mmam_experiments.simulation.simulate_impulse`: the linear plant core, ideal
sensors, the strike at 0.5 s and a window of ``--window`` after it; 0.05 N s, 5 s):

1. :data:`GRID_1`: q2, q3, r1 and r2 each at ``--tune``'s value or cut (to 0.01, 0.001, 0.01,
   3e-5: two to three and a half decades), q4 at ``--tune``'s: 16 sets.
2. :data:`GRID_2_FACTORS` and :data:`GRID_2_Q4`: around the first grid's best, q2, q3, r1 and r2 each at a tenth, once and
   ten times that value, and q4 at 0.1, 0.5 and 2: 243 sets.

The original grid (docs/beyond_paper.md: "two grids, 44 sets", run by a script that was not
kept) did not record its values; these grids are a reconstruction from what that page says it
did (``--tune``'s weights with the stroke weight, the rate weight and the input weights cut),
wide enough to be a search rather than a replay.

A set is *feasible* when its design exists, the peak stroke stays within 0.18 in and the MPC
never fell back to the LQR (its budget is in iterations here, ``fast_loop.SWEEP_MPC_ITERATIONS``,
not in time: a grid's outcome must not depend on how loaded the machine is; the graph measures
the time). The runs are on the compiled loop (:func:`mmam_experiments.fast_loop.simulate_impulse_fast`)
unless ``--reference-loop``.
The best set is the feasible one of lowest rms y. Weights in paper units (q1 on y [1/in^2],
q2 on the stroke [1/in^2], q3 on y_dot [1/(in/s)^2], q4 on the integral of y [1/(in s)^2],
r1 on V_m and r2 on V_b [1/V^2]); q1 = 1.
"""

from __future__ import annotations

import argparse
import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, run_tool
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_controller.design import DesignError, LqrWeights
from mmam_controller.designs import build_controller
from mmam_controller.mpc import STROKE_AWARE_WEIGHTS
from mmam_experiments.errors import ExperimentError
from mmam_experiments.execution import in_engine
from mmam_experiments.fast_loop import SWEEP_MPC_ITERATIONS, simulate_impulse_fast, warm_up
from mmam_experiments.simulation import simulate_impulse
from mmam_experiments.studies.ensemble import parallel_map
from mmam_experiments.studies.pareto import TUNED_MMAM_WEIGHTS

__all__ = ["GRID_1", "GRID_2_FACTORS", "GRID_2_Q4", "STRIKE_TIME_S", "grid_sets", "evaluate_set", "run_grid", "main"]

STRIKE_TIME_S = 0.5
"""Strike time of the grid's runs [s] (the bound's and ``rejection_bound --compare``'s)."""

_T = TUNED_MMAM_WEIGHTS

GRID_1: dict[str, tuple[float, ...]] = {
    "q2": (_T.q2, 0.01),
    "q3": (_T.q3, 0.001),
    "r1": (_T.r1, 0.01),
    "r2": (_T.r2, 3e-5),
}
"""First grid: ``--tune``'s stroke, rate and input weights, or cut (q4 at ``--tune``'s)."""

GRID_2_FACTORS: dict[str, tuple[float, ...]] = {name: (0.1, 1.0, 10.0) for name in ("q2", "q3", "r1", "r2")}
"""Second grid: factors on the first grid's best value of these weights."""

GRID_2_Q4 = (0.1, 0.5, 2.0)
"""Second grid: the integral weight q4 [1/(in s)^2]."""


def grid_sets(base: LqrWeights, grid: Mapping[str, Sequence[float]]) -> list[LqrWeights]:
    """Every combination of ``grid``'s values (the product, in the order given), the other
    weights from ``base``."""
    names = list(grid)
    for name in names:
        if name not in ("q2", "q3", "q4", "r1", "r2") or not grid[name]:
            raise ExperimentError(f"stroke_aware_grid: a grid axis must be one of q2, q3, q4, r1, r2 with values, "
                                  f"got {name!r}: {grid[name]!r}")
    return [LqrWeights.of({**base.as_dict(), **dict(zip(names, values))}, base.units)
            for values in itertools.product(*(grid[name] for name in names))]


def evaluate_set(task: tuple[Any, ...]) -> dict[str, Any]:
    """One set: ``stroke_aware`` with these weights after a strike of ``impulse_Ns`` (task:
    index, weights, impulse [N s], window [s], plant[, reference loop: default False, the fast
    loop]). Module-level for the worker pool."""

    index, weights, impulse_Ns, window_s, plant, *rest = task
    reference_loop = bool(rest[0]) if rest else False
    rig = load_rig_parameters()
    row: dict[str, Any] = {"index": index, "weights": weights.as_dict()}
    try:
        ctrl = build_controller(rig, "stroke_aware", weights)
    except DesignError as exc:
        return {**row, "feasible": False, "reason": f"design: {exc}"}
    mpc = ctrl.mpc  # type: ignore[attr-defined]
    simulate = simulate_impulse if reference_loop else simulate_impulse_fast
    run = simulate(rig, "stroke_aware", weights, impulse_Ns=impulse_Ns, strike_time_s=STRIKE_TIME_S,
                   duration_s=STRIKE_TIME_S + window_s, plant=plant, controller=ctrl,
                   mpc_budget_iterations=SWEEP_MPC_ITERATIONS)  # the budget in iterations (module docstring)
    m = run.metrics
    stats = mpc.stats
    row.update({key: float(m[key]) for key in ("rms_y_m", "peak_y_m", "peak_stroke_m", "peak_vm_v", "peak_vb_v",
                                                "peak_vm_demand_v", "peak_vb_demand_v")})
    row.update({"solves": int(stats.solves), "fallbacks": int(stats.fallbacks), "last_fallback": stats.last_fallback})
    reasons = []
    if m["peak_stroke_m"] > rig.stroke_limit:
        reasons.append(f"peak stroke {m['peak_stroke_m'] / INCH_M:.3f} in > 0.18 in")
    if stats.fallbacks:
        reasons.append(f"{stats.fallbacks} fallbacks to the LQR ({stats.last_fallback})")
    return {**row, "feasible": not reasons, "reason": "; ".join(reasons)}


def _best(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    ok = [r for r in rows if r["feasible"]]
    return min(ok, key=lambda r: r["rms_y_m"]) if ok else None


def _run_stage(sets: Sequence[LqrWeights], first_index: int, *, impulse_Ns: float, window_s: float, plant: str,
               jobs: int | None, progress: bool, label: str, reference_loop: bool = False) -> list[dict[str, Any]]:
    tasks = [(first_index + i, w, impulse_Ns, window_s, plant, reference_loop) for i, w in enumerate(sets)]
    if not reference_loop:
        warm_up()  # compile (or load) the kernel once, before the workers fork
    rows = parallel_map(evaluate_set, tasks, jobs=jobs, label=label, progress=progress)
    return sorted(rows, key=lambda r: r["index"])


def run_grid(*, impulse_Ns: float = 0.05, window_s: float = 5.0, plant: str = "linear", jobs: int | None = None,
             progress: bool = True, grid_1: Mapping[str, Sequence[float]] = GRID_1,
             factors: Mapping[str, Sequence[float]] = GRID_2_FACTORS, q4_values: Sequence[float] = GRID_2_Q4,
             base: LqrWeights = TUNED_MMAM_WEIGHTS, reference_loop: bool = False) -> dict[str, Any]:
    """Both grids (module docstring); ``{"grid_1", "grid_2", "best_1", "best", ...}``, rows with
    the weights, rms / peak y, peak stroke [m], peak voltages [V] (after and before the clip),
    QP solves, fallbacks and the verdict. The second grid is ``factors`` on the first grid's
    best, and ``q4_values``.

    Raises
    ------
    ExperimentError
        No feasible set in the first grid (the second has no centre then).
    """
    kwargs: dict[str, Any] = {"impulse_Ns": impulse_Ns, "window_s": window_s, "plant": plant, "jobs": jobs,
                              "progress": progress, "reference_loop": reference_loop}
    rows_1 = _run_stage(grid_sets(base, grid_1), 0, label="stroke_aware_grid 1", **kwargs)
    best_1 = _best(rows_1)
    if best_1 is None:
        raise ExperimentError(f"stroke_aware_grid: no feasible set in the first grid ({len(rows_1)} sets)")
    centre = LqrWeights(**best_1["weights"])
    axes: dict[str, tuple[float, ...]] = {name: tuple(getattr(centre, name) * f for f in fs)
                                          for name, fs in factors.items()}
    if q4_values:
        axes["q4"] = tuple(q4_values)
    rows_2 = _run_stage(grid_sets(centre, axes), len(rows_1), label="stroke_aware_grid 2", **kwargs)
    best = _best(rows_1 + rows_2)
    return {"grid_1": rows_1, "grid_2": rows_2, "best_1": best_1, "best": best, "impulse_Ns": impulse_Ns,
            "window_s": window_s, "strike_time_s": STRIKE_TIME_S, "plant": plant,
            "n_sets": len(rows_1) + len(rows_2), "n_feasible": sum(r["feasible"] for r in rows_1 + rows_2)}


def _rank_of(rows: Sequence[dict[str, Any]], weights: LqrWeights) -> int | None:
    """1-based rank by rms of the feasible row with these weights (to 1e-9 relative), or None."""
    ok = sorted((r for r in rows if r["feasible"]), key=lambda r: r["rms_y_m"])
    for rank, r in enumerate(ok, 1):
        if all(math.isclose(r["weights"][k], v, rel_tol=1e-9) for k, v in weights.as_dict().items()):
            return rank
    return None


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="stroke_aware_grid", description=__doc__.split("\n\n")[0])
    parser.add_argument("--impulse", type=number_in(0.001, 0.2, "N*s"), default=0.05,
                        help="strike [N s]; [0.001, 0.2] N*s (0.05: the nominal strike)")
    parser.add_argument("--window", type=number_in(0.5, 20.0, "s"), default=5.0,
                        help="window after the strike (at 0.5 s) the rms covers [s]; [0.5, 20] s (5)")
    parser.add_argument("--plant", choices=("linear", "nonlinear"), default="linear",
                        help="plant core: linear (the tuning model, default) or every non-linearity on")
    add_standard_options(parser, "jobs", "cluster", "resume", "json", "quiet", "reference_loop")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``stroke_aware_grid``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        result = run_grid(impulse_Ns=args.impulse, window_s=args.window, plant=args.plant, jobs=args.jobs,
                          progress=not args.quiet, reference_loop=args.reference_loop)
        rows = result["grid_1"] + result["grid_2"]
        rank = _rank_of(rows, STROKE_AWARE_WEIGHTS)
        result["committed"] = {"weights": STROKE_AWARE_WEIGHTS.as_dict(), "rank": rank,
                               "is_best": rank == 1}
        if args.json:
            return print_json(result, "stroke_aware_grid")
        inch = 1.0 / INCH_M
        print(f"stroke_aware_grid: {result['n_sets']} sets ({len(result['grid_1'])} + {len(result['grid_2'])}), "
              f"{result['n_feasible']} feasible; {args.plant} plant, {args.impulse:g} N s, {args.window:g} s window")
        print("| set | q2 | q3 | q4 | r1 | r2 | rms y [in] | peak stroke [in] | peak V_m | peak V_b | QP solves | verdict |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            w = r["weights"]
            if "rms_y_m" in r:
                nums = (f"{r['rms_y_m'] * inch:.4f} | {r['peak_stroke_m'] * inch:.4f} | {r['peak_vm_v']:.2f} | "
                        f"{r['peak_vb_v']:.2f} | {r['solves']}")
            else:
                nums = "– | – | – | – | –"
            print(f"| {r['index']} | {w['q2']:.3g} | {w['q3']:.3g} | {w['q4']:.3g} | {w['r1']:.3g} | {w['r2']:.3g} | {nums} | "
                  f"{'ok' if r['feasible'] else r['reason']} |")
        for key, text in (("best_1", "best of grid 1"), ("best", "best of both")):
            b = result[key]
            print(f"{text}: set {b['index']}, rms {b['rms_y_m'] * inch:.4f} in, {b['weights']}")
        where = ("the best of the grid" if rank == 1 else f"rank {rank} of {result['n_feasible']} feasible sets" if rank
                 else "not in the grid (or infeasible)")
        print(f"committed STROKE_AWARE_WEIGHTS {STROKE_AWARE_WEIGHTS.as_dict()}: {where}")
        return 0
    return run_tool("stroke_aware_grid", in_engine(args, work), config_errors=(ExperimentError, DesignError, OSError))
