"""``identify_experiment``: the Section 4 identification experiment, end to end.

::
    identify_experiment [--experiment actuator|base] [--out DIR] [--amplitude V] [--bit-steps N]
                        [--duration S] [--linear] [--lvdt-noise M] [--real-rig] [--record-all]
                        [--domain ID] [-- IDENTIFY_ARGS...]

Runs, as separate processes on a claimed ROS domain (:class:`mmam_experiments.runners.processes.ProcessGraph`,
the one launcher of the project): the recorder, the PRBS node (the lockstep command source,
``mmam_ident prbs``) and the plant (slide held for the actuator experiment, Fig. 8), which
starts stepping once every endpoint of the three has matched (the start-up handshake); with
``--real-rig`` the plant is not started (a hardware bridge, already running on the same domain,
replaces it, and the PRBS node waits for the recorder itself). When the PRBS and the plant are
done the recorder is stopped and ``identify`` fits ARX, ARMAX and OE and the physical
parameters (``identify --bag DIR/bag --model all --plot DIR/plots --write-params
DIR/rig_identified.yaml --json``); its JSON is printed and saved as ``DIR/identify.json``.
``scripts/identify_actuator.sh`` and ``scripts/identify_base.sh`` are this tool.

Exit code 0 on success, 2 for bad options, 1 when a step failed (its log is printed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import (
    ArgumentParser,
    add_standard_options,
    number_in,
    print_json,
    range_text,
    run_tool,
    spec_type,
    split_passthrough,
)
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import shutdown, topics
from mmam_common.ros.domains import MAX_DOMAIN_ID
from mmam_experiments.errors import ExperimentError
from mmam_experiments.runners.processes import STOP_BOUND_S, ProcessGraph, repo_root
from mmam_ident.physical import base_time_constant
from mmam_ident.prbs import RISE_TIME_PER_TIME_CONSTANT, design_for_rise_time
from mmam_plant_sim.node_params import PLANT_PARAMS

__all__ = ["EXPERIMENTS", "IdentificationCase", "default_prbs_clock", "node_parameters", "run_identification", "main"]

EXPERIMENTS = {
    # experiment: (PRBS channel, hold the slide, the step topic the PRBS answers, amplitude [V],
    # bit steps: None = designed from the slide's rise time, default_prbs_clock)
    "actuator": ("coil", True, "lvdt", 1.0, 1),
    "base": ("base", False, "encoder", 5.0, None),
}
"""The two experiments of Section 4 (4.1 the MMAM actuator with the slide held, 4.2 the slide)."""

SAMPLE_TIME_S = 2e-3
"""The PRBS and sensor period of Section 4 [s]."""


def default_prbs_clock(experiment: str, duration_s: float) -> tuple[int, int]:
    """(bit steps, LFSR order; 0 = automatic) of an experiment's PRBS by default.

    The actuator: the paper's one bit per 2 ms step. The base: Landau's rule
    (:func:`mmam_ident.prbs.design_for_rise_time`) on the slide's 10-90 % velocity rise time,
    ``ln 9 * J_tot / (B2 + K_t2 K_e2 / R2)`` from Table 2 (0.57 s: 48 steps of 2 ms, order 6,
    for 8 s). docs/identification.md "PRBS bit length of the base".
    """
    bits = EXPERIMENTS[experiment][4]
    if bits is not None:
        return bits, 0

    rise = RISE_TIME_PER_TIME_CONSTANT * base_time_constant(load_rig_parameters())
    try:
        design = design_for_rise_time(rise, int(round(duration_s / SAMPLE_TIME_S)), SAMPLE_TIME_S)
    except ValueError as exc:
        raise ParameterError(f"--duration: {exc}; give --bit-steps") from exc
    return design.bit_steps, design.order

TRIGGER_TOPICS = {"lvdt": topics.SENSOR_LVDT, "encoder": topics.SENSOR_ENCODER, "truth": topics.TRUTH}
"""The topic of each PRBS trigger (the PRBS node's ``trigger`` parameter)."""

MOUNTS = ("slide", "housing")
"""How the actuator experiment is held (:class:`IdentificationCase`)."""

_WAIT_LIMIT_S = float(os.environ.get("MMAM_IDENT_WAIT_S", "300"))


@dataclasses.dataclass(frozen=True)
class IdentificationCase:
    """One identification run.

    Attributes
    ----------
    experiment : {"actuator", "base"}
    amplitude_v : float
        PRBS level +/- [V].
    bit_steps : int
        PRBS clock in 2 ms steps.
    prbs_order : int
        LFSR order (0: the smallest whose period covers the excitation).
    duration_s : float
        Excitation length [s] (paper: 8 s).
    linear : bool
        Every plant non-linearity off.
    lvdt_noise_std : float or None
        The plant's LVDT noise [m] (None: its default).
    record_all : bool
        Also record the other sensor topics and the truth (the recorder then carries more
        load; identification needs only the command and one sensor topic).
    real_rig : bool
        No plant: a hardware bridge on the same domain answers.
    mount : {"slide", "housing"}
        Actuator experiment: only the slide held, the beam tip (the housing) free to bend
        (``slide``, the default: Section 2 says Fig. 8 shows the actuator on the beam's end);
        or the housing on a fixed mount, Eq. 20 exactly (``housing``). docs/identification.md.
    """

    experiment: str
    amplitude_v: float
    bit_steps: int
    duration_s: float = 8.0
    linear: bool = False
    lvdt_noise_std: float | None = None
    record_all: bool = False
    real_rig: bool = False
    mount: str = "slide"
    prbs_order: int = 0

    def __post_init__(self) -> None:
        if self.experiment not in EXPERIMENTS:
            raise ParameterError(f"experiment: {self.experiment!r} is not one of {', '.join(EXPERIMENTS)}")
        if self.mount not in MOUNTS:
            raise ParameterError(f"mount: {self.mount!r} is not one of {', '.join(MOUNTS)}")
        if self.mount == "housing" and self.experiment != "actuator":
            raise ParameterError("mount: 'housing' is the actuator bench (Eq. 20); the base experiment has none")

    @property
    def trigger(self) -> str:
        return EXPERIMENTS[self.experiment][2]


def node_parameters(case: IdentificationCase, bag_dir: str) -> dict[str, dict[str, Any]]:
    """The ROS parameters of the recorder, PRBS and plant nodes for ``case``."""
    channel, hold_base, trigger, _amplitude, _bits = EXPERIMENTS[case.experiment]
    recorded = ([topics.COMMAND, topics.SENSOR_LVDT, topics.SENSOR_ENCODER, topics.TRUTH] if case.record_all
                else [topics.COMMAND, TRIGGER_TOPICS[trigger]])
    params: dict[str, dict[str, Any]] = {
        "recorder": {"output": bag_dir, "overwrite": True, "topics": ",".join(recorded)},
        "prbs": {
            "channel": channel, "amplitude": float(case.amplitude_v), "bit_steps": int(case.bit_steps),
            "order": int(case.prbs_order),
            "duration_s": float(case.duration_s), "trigger": trigger, "exit_on_done": True,
            # With a simulated plant, the plant's start-up handshake covers the recorder.
            "wait_for_recorder": case.real_rig,
        },
    }
    if not case.real_rig:
        plant: dict[str, Any] = {
            "mode": "lockstep", "stop_after_s": float(case.duration_s) + 0.2, "exit_on_stop": True,
            "hold_base": hold_base, "hold_housing": case.mount == "housing", "wait_for_nodes": "recorder,prbs",
        }
        if case.linear:
            plant.update(dict.fromkeys(("saturation", "dead_zone", "friction", "backlash", "end_stops"), False))
        if case.lvdt_noise_std is not None:
            plant["lvdt_noise_std"] = float(case.lvdt_noise_std)
        params["plant"] = plant
    return params


class StepFailed(ExperimentError):
    """A process of the run failed (the message names it and its log)."""

def _tail(path: Path, lines: int = 20) -> str:
    try:
        return "\n".join(path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


RECORDER_ATTEMPTS = 3
"""Runs of a simulated experiment whose recorder fell behind and dropped samples, before giving up.

The recorder is not part of the lockstep handshake: on a very busy machine it can fall more
than the publishers' history (``SENSOR_QOS`` depth, 0.4 s) behind, and those samples are lost
to it. The run is deterministic, so running it again gives the same data when the recorder
keeps up; the bag is checked each time (``identify`` refuses a bag with samples missing from
its grid)."""


def run_identification(case: IdentificationCase, out: str | Path, *, domain_id: int | None = None,
                       identify_args: Sequence[str] = ()) -> dict[str, Any]:
    """Record the PRBS experiment into ``out/bag`` and identify it; the identify JSON.

    A simulated run whose recorder dropped samples is run again, up to
    :data:`RECORDER_ATTEMPTS` times in all.

    Raises
    ------
    StepFailed
        When a node or ``identify`` fails, or a wait passes ``MMAM_IDENT_WAIT_S`` (300 s).
    """
    attempts = 1 if case.real_rig else RECORDER_ATTEMPTS
    for attempt in range(1, attempts):
        try:
            return _run_identification_once(case, out, domain_id=domain_id, identify_args=identify_args)
        except _RecorderBehind:
            print(f"identify: the recorder fell behind (attempt {attempt} of {attempts}); running again",
                  file=sys.stderr)
    return _run_identification_once(case, out, domain_id=domain_id, identify_args=identify_args)


class _RecorderBehind(StepFailed):
    """``identify`` found samples missing from the grid: the recorder fell behind."""

def _run_identification_once(case: IdentificationCase, out: str | Path, *, domain_id: int | None,
                             identify_args: Sequence[str]) -> dict[str, Any]:
    out = Path(out)
    for stale in ("bag", "plots"):
        if (out / stale).exists():
            shutil.rmtree(out / stale)
    graph = ProcessGraph(out, node_parameters(case, str(out / "bag")), domain_id=domain_id)
    print(f"identify: experiment {case.experiment}, ROS_DOMAIN_ID={graph.domain_id}, output in {out}", file=sys.stderr)
    try:
        graph.start_all(["recorder", "prbs"] + ([] if case.real_rig else ["plant"]))
        for name in ["prbs"] + ([] if case.real_rig else ["plant"]):
            code = graph.wait_exit(name, _WAIT_LIMIT_S)
            if code is None:
                raise StepFailed(f"the {name} node did not finish within {_WAIT_LIMIT_S:g} s "
                                 f"(log: {graph.logs / (name + '.log')})\n{_tail(graph.logs / (name + '.log'))}")
            if code != 0:
                raise StepFailed(f"the {name} node failed with exit code {code} "
                                 f"(log: {graph.logs / (name + '.log')})\n{_tail(graph.logs / (name + '.log'))}")
        recorder = graph.stop(["recorder"])["recorder"]
        if not recorder.clean:
            raise StepFailed(f"the recorder did not stop cleanly (exit {recorder.returncode}, {recorder.seconds:.2f} s) "
                             f"(log: {graph.logs / 'recorder.log'})\n{_tail(graph.logs / 'recorder.log')}")
    finally:
        if any(graph.alive(name) for name in graph.processes):
            graph.stop(bound_s=STOP_BOUND_S)
        graph.close()
    root = repo_root()
    log = graph.logs / "identify.log"
    argv = [str(root / "scripts" / "ros2run"), "mmam_ident", "identify", "--bag", str(out / "bag"),
            "--experiment", case.experiment, "--model", "all", "--duration", repr(float(case.duration_s)),
            "--plot", str(out / "plots"), "--write-params", str(out / "rig_identified.yaml"), "--json",
            *identify_args]
    with open(log, "w", encoding="utf-8") as stderr:
        completed = subprocess.run(argv, stdout=subprocess.PIPE, stderr=stderr, text=True, check=False)
    if completed.returncode != 0:
        text = log.read_text(encoding="utf-8", errors="replace")
        message = f"identify failed with exit code {completed.returncode} (log: {log})\n{text.strip()}"
        if "samples on the grid" in text:
            raise _RecorderBehind(
                f"{message}\nhint: the recorder fell behind the lockstep graph and dropped samples (machine busy); "
                "run again when it is quieter (a lockstep run is deterministic: same data)")
        raise StepFailed(message)
    (out / "identify.json").write_text(completed.stdout, encoding="utf-8")
    result: dict[str, Any] = json.loads(completed.stdout)
    return result

_LVDT_NOISE = next(spec for spec in PLANT_PARAMS if spec.name == "lvdt_noise_std")


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="identify_experiment", description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", choices=tuple(EXPERIMENTS), default="actuator",
                        help="actuator (coil PRBS, slide held) or base (motor PRBS) (default actuator)")
    add_standard_options(parser, "out",
                         out_holds="the bag, logs and identification report; default output/identify_<experiment>")
    # Ranges: the PRBS node's (mmam_ident.prbs_node PRBS_PARAMS: +-10 V amplifiers, at most an
    # hour of excitation) and the plant's lvdt_noise_std.
    parser.add_argument("--amplitude", type=number_in(1e-6, 10.0, "V"),
                        help="PRBS level; [1e-06, 10] V, the amplifier limit (default 1 actuator, 5 base)")
    parser.add_argument("--bit-steps", type=number_in(1, 10000, integer=True),
                        help="PRBS clock in 2 ms steps; [1, 10000] (default: 1 actuator; base: designed from the "
                        "slide's rise time, 48 for 8 s)")
    parser.add_argument("--duration", type=number_in(0.002, 3600.0, "s"), default=8.0,
                        help="excitation length; [0.002, 3600] s (default 8)")
    parser.add_argument("--linear", action="store_true", help="switch the plant's non-linearities off")
    parser.add_argument("--lvdt-noise", type=spec_type(_LVDT_NOISE), metavar="M",
                        help=f"the plant's LVDT noise std; {range_text(_LVDT_NOISE.low, _LVDT_NOISE.high, 'm')}")
    parser.add_argument("--real-rig", action="store_true", help="do not start the plant (a hardware bridge is running)")
    parser.add_argument("--record-all", action="store_true",
                        help="also record mmam/lvdt, mmam/encoder and mmam/truth (default: the command and the "
                        "experiment's sensor topic)")
    parser.add_argument("--mount", choices=MOUNTS, default="slide",
                        help="actuator experiment: slide held, beam free (default), or housing on a fixed mount "
                        "(Eq. 20's bench)")
    parser.add_argument("--domain", type=number_in(0, MAX_DOMAIN_ID, integer=True),
                        help=f"ROS_DOMAIN_ID; [0, {MAX_DOMAIN_ID}], Fast DDS's ids on Linux (default: a free one of 215-232)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``identify_experiment``."""
    argv, identify_args = split_passthrough(argv)
    args = build_parser().parse_args(argv)
    shutdown.install(raise_interrupt=True, deadline_s=STOP_BOUND_S + 3.0)
    amplitude = EXPERIMENTS[args.experiment][3]

    def work() -> int:
        bits, order = default_prbs_clock(args.experiment, args.duration) if args.bit_steps is None \
            else (args.bit_steps, 0)
        if args.lvdt_noise is not None and not (0.0 <= args.lvdt_noise <= 1e-2):
            raise ParameterError(f"--lvdt-noise: must be in [0, 0.01] m, got {args.lvdt_noise!r}")
        case = IdentificationCase(
            args.experiment, args.amplitude if args.amplitude is not None else amplitude,
            bits, args.duration, args.linear, args.lvdt_noise, args.record_all, args.real_rig, args.mount, order,
        )
        out = Path(args.out) if args.out else repo_root() / "output" / f"identify_{args.experiment}"
        result = run_identification(case, out, domain_id=args.domain, identify_args=identify_args)
        if print_json(result, "identify_experiment"):
            return 1
        for label, path in (("bag", out / "bag"), ("plots", out / "plots"), ("parameters", out / "rig_identified.yaml"),
                            ("json", out / "identify.json")):
            print(f"{label + ':':12s}{path}", file=sys.stderr)
        return 0
    return run_tool("identify_experiment", work, config_errors=(ExperimentError, RuntimeError), failures=(StepFailed,))


if __name__ == "__main__":
    raise SystemExit(main())
