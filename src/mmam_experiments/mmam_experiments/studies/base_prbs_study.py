"""``base_prbs_study``: the base identification over PRBS bit lengths and sequences.

::
    base_prbs_study [--bit-steps N ...] [--states S ...] [--linear] [--jobs J] [--cluster ADDRESS] [--resume]
                    [--json] [--quiet]

Section 4.2's experiment (PRBS +/-5 V on V_b, 8 s, slide free, X from the 2000-count encoder)
simulated in process with the plant core (:class:`~mmam_plant_sim.simulator.PlantSimulator`,
non-linearities on unless ``--linear``; the same samples as ``scripts/identify_base.sh``'s
graph to 0.6 % of fit, which differs by the recorder's alignment only), for each bit length
and LFSR start state, identified by :func:`mmam_ident.workflow.identify_record` (ARX, ARMAX,
OE; 2 s estimation, 6 s validation; the rig-model refinement). One row per bit length:
which model had the best validation simulation fit how often, each model's fit (median and
range over the sequences), the rig-model fit, how many records ``identify`` would refuse (no
structure within its margin), and J and B2 against Table 2. Default bit
lengths: the old default (5 steps) and the designed one
(:func:`mmam_experiments.studies.identify_experiment.default_prbs_clock`). docs/identification.md.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from mmam_common.cli import ArgumentParser, add_standard_options, int_in_range, print_json, run_tool
from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.execution import in_engine, run_tasks
from mmam_experiments.studies.identify_experiment import default_prbs_clock
from mmam_ident.prbs import PrbsSignal
from mmam_ident.workflow import STRUCTURE_MARGIN_PERCENT, identify_record
from mmam_plant_sim.sensors import Encoder
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

__all__ = ["StudyRun", "run_one", "study", "markdown", "main"]

AMPLITUDE_V = 5.0
DURATION_S = 8.0
SAMPLE_TIME_S = 2e-3
DEFAULT_STATES = (1, 2, 3, 5, 8, 13, 21, 34)
"""LFSR start states: eight different sequences of the same register."""

KINDS = ("arx", "armax", "oe")


@dataclasses.dataclass(frozen=True)
class StudyRun:
    """One identification of the simulated base experiment.

    Attributes
    ----------
    bit_steps, order, state : int
        PRBS clock [steps of 2 ms], LFSR order (0: automatic), start state.
    fits : dict of str to float
        Validation simulation fit [%] per model kind.
    best : str
        The kind with the best validation simulation fit.
    rig_fit : float or None
        The rig-model refinement's validation simulation fit [%].
    j_ratio, b2_ratio : float or None
        Refined J and B2 over the rig's (Table 2) [-].
    peak_position_m : float
        Largest |X| of the run [m] (the slide travel the experiment needs).
    """

    bit_steps: int
    order: int
    state: int
    fits: dict[str, float]
    best: str
    rig_fit: float | None
    j_ratio: float | None
    b2_ratio: float | None
    peak_position_m: float

    @property
    def refused(self) -> bool:
        """``identify`` would write no parameters: the rig model's fit is more than
        :data:`~mmam_ident.workflow.STRUCTURE_MARGIN_PERCENT` below the best black-box fit."""

        return self.rig_fit is None or self.rig_fit < max(self.fits.values()) - STRUCTURE_MARGIN_PERCENT


def run_one(bit_steps: int, order: int, state: int, linear: bool = False) -> StudyRun:
    """Simulate and identify one base experiment (see the module docstring)."""
    rig = load_rig_parameters()
    n = int(round(DURATION_S / SAMPLE_TIME_S))
    u = PrbsSignal(AMPLITUDE_V, n, bit_steps, order, state).samples()
    plant = PlantSimulator(rig, 3, NonlinearOptions.linear() if linear else NonlinearOptions())
    encoder = Encoder(2000)
    y = np.empty(n)
    outputs = plant.outputs()
    for k in range(n):
        y[k] = encoder.read(outputs.motor_angle)[1] * rig.meters_per_motor_rad
        outputs = plant.step(SAMPLE_TIME_S, 0.0, float(u[k]))
    result = identify_record(u, y, SAMPLE_TIME_S, "base", KINDS, 2, 2, 1, rig=rig, refine=True)
    fits = {kind: float(ev.simulation_fit) for kind, ev in result.evaluations.items()}
    fitted = result.structures.get("rig")
    values = fitted.estimate.values if fitted is not None and fitted.estimate is not None else None
    return StudyRun(
        bit_steps, order, state, fits, max(fits, key=lambda k: fits[k]),
        fitted.fit if fitted is not None else None,
        values["J"] / rig.J if values else None, values["B2"] / rig.B2 if values else None,
        float(np.max(np.abs(y))),
    )


def _run(args: tuple[int, int, int, bool]) -> StudyRun:
    return run_one(*args)


def study(clocks: Sequence[tuple[int, int]], states: Sequence[int] = DEFAULT_STATES, linear: bool = False,
          jobs: int | None = None, progress: bool = False) -> list[StudyRun]:
    """:func:`run_one` for every (bit steps, order) of ``clocks`` and every state, on ``jobs``
    processes or the tool's cluster (:func:`mmam_experiments.execution.run_tasks`), in that order."""
    work = [(bits, order, state, linear) for bits, order in clocks for state in states]
    # The execution layer (local pool or --cluster); spawned workers, as this study always had.
    return run_tasks(_run, work, jobs=jobs, label="base_prbs_study", progress=progress, start_method="spawn")


def _band(values: Sequence[float | None], fmt: str) -> str:
    kept = [v for v in values if v is not None]
    if not kept:
        return "-"
    return f"{format(float(np.median(kept)), fmt)} [{format(min(kept), fmt)}, {format(max(kept), fmt)}]"


def markdown(runs: Sequence[StudyRun]) -> str:
    """One table row per bit length: medians [min, max] over the sequences."""
    lines = [
        "| bit [ms] (order) | sequences | best simulation fit: ARX / ARMAX / OE | ARX fit [%] | ARMAX fit [%] "
        "| OE fit [%] | rig-model fit [%] | refused | J / Table 2 | B2 / Table 2 | peak X [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for clock in dict.fromkeys((r.bit_steps, r.order) for r in runs):
        rows = [r for r in runs if (r.bit_steps, r.order) == clock]
        counts = " / ".join(str(sum(r.best == k for r in rows)) for k in KINDS)
        order = f"{clock[1]}" if clock[1] else "auto"
        lines.append(
            f"| {clock[0] * SAMPLE_TIME_S * 1e3:g} ({order}) | {len(rows)} | {counts} | "
            + " | ".join(_band([r.fits[k] for r in rows], ".1f") for k in KINDS)
            + f" | {_band([r.rig_fit for r in rows], '.1f')} | {sum(r.refused for r in rows)} | "
            f"{_band([r.j_ratio for r in rows], '.3f')} | "
            f"{_band([r.b2_ratio for r in rows], '.2f')} | {_band([r.peak_position_m * 1e3 for r in rows], '.1f')} |"
        )
    return "\n".join(lines) + "\n"


def default_clocks() -> list[tuple[int, int]]:
    """The old default (5 steps, automatic order) and the designed clock."""
    return [(5, 0), default_prbs_clock("base", DURATION_S)]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="base_prbs_study", description=__doc__.splitlines()[0])
    parser.add_argument("--bit-steps", type=int_in_range(1, 1000), nargs="+",
                        help="bit lengths in 2 ms steps, automatic order (default: 5 and the designed clock)")
    parser.add_argument("--states", type=int_in_range(1, 4095), nargs="+", default=list(DEFAULT_STATES),
                        help="LFSR start states (default: 8 of them)")
    parser.add_argument("--linear", action="store_true", help="the plant's non-linearities off")
    add_standard_options(parser, "jobs", "cluster", "resume", "json", "quiet")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``base_prbs_study``."""
    args = build_parser().parse_args(argv)
    clocks = [(b, 0) for b in args.bit_steps] if args.bit_steps else default_clocks()

    def work() -> int:
        runs = study(clocks, args.states, args.linear, args.jobs, progress=not args.quiet)
        if args.json:
            payload: list[dict[str, Any]] = [dataclasses.asdict(r) for r in runs]
            return print_json(payload, "base_prbs_study")
        else:
            print(markdown(runs), end="")
        return 0
    return run_tool("base_prbs_study", in_engine(args, work), config_errors=(ValueError,))


if __name__ == "__main__":
    raise SystemExit(main())
