"""One run of the impulse experiment, defined once, and the node parameters it gives.

Pure module (no rclpy). An :class:`ImpulseCase` says everything that makes one run of the
Section 6 experiment what it is: the control mode and weights, the strike, the duration, the
rig (friction varied by the ensemble), the sensor seeds. :func:`node_parameters` turns it into
the ROS parameters of each node. The three ways of running a case all start from it, so they
run the same experiment:

* :mod:`mmam_experiments.closed_loop`: the node cores in one loop, no ROS (fast, the ensemble);
* :func:`mmam_experiments.runners.impulse_experiment.run_graph_experiment`: the nodes in one process;
* :mod:`mmam_experiments.runners.processes`: the nodes as separate processes (``scripts/run_graph.sh``).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from mmam_common.cli import number_in, range_text, spec_type
from mmam_common.rig.params import AMPLIFIERS, FAST_SAFE_LOADER, cached_rig_parameters, default_rig_file
from mmam_common.rig.time_rule import WALL_CLOCK_MAX_AHEAD_PERIODS
from mmam_common.rig.validation import ParameterError, check_number
from mmam_common.ros import topics
from mmam_common.ros.qos import WALL_CLOCK_INPUT_DEPTH
from mmam_controller.design import WEIGHT_UNITS, LqrWeights, with_units
from mmam_controller.designs import DESIGN_NAMES, FREE_PROOF_MASS_DESIGNS, default_weights
from mmam_experiments.execution import write_atomic
from mmam_plant_sim.node_params import PLANT_PARAMS

__all__ = [
    "MAX_DURATION_S",
    "add_case_arguments",
    "GRAPH_NODES",
    "WAITED_NODES",
    "ImpulseCase",
    "node_parameters",
    "paper_case",
    "rig_variant_text",
    "write_rig_variant",
    "write_text_atomic",
]

MAX_DURATION_S = 600.0
"""Longest simulated run of a case [s]: 300,000 steps of 2 ms, the series held in memory."""

GRAPH_NODES = ("recorder", "estimator", "controller", "accelerometer", "vision", "beam_view", "plant")
"""The nodes of the experiment graph, in start order (the plant, which owns time, last)."""

WAITED_NODES = ("recorder", "estimator", "controller", "accelerometer", "vision", "beam_view")
"""Nodes the plant waits for (start-up handshake) in a multi-process run."""

GRAPH_INPUT_TIMEOUT_S = 2.0
"""The controller's steady-clock input timeout in experiment runs [s]: separate processes on a
loaded 2-core machine lagged up to about 1 s; a lag must not look like a dead input."""

GRAPH_VISION_WAIT_S = 1.5
"""The estimator's longest wait for a due vision sample [s], below ``GRAPH_INPUT_TIMEOUT_S`` so
that a slow camera process never trips the controller's watchdog first."""


@dataclasses.dataclass(frozen=True)
class ImpulseCase:
    """One run of the impulse experiment (Section 6, Figs. 18-20).

    Attributes
    ----------
    mode : {"base", "base_integral", "mmam"}
        Control mode (the base modes clamp the proof mass).
    weights : LqrWeights
        Eq. 33/34 weights, with their units (``weights.units``). The keyword ``weight_units``
        is still accepted (deprecated: it sets ``weights.units``, with a DeprecationWarning).
    impulse_Ns : float
        Strike impulse [N s] (one 2 ms force pulse).
    strike_time_s : float
        Simulated time of the strike [s].
    duration_s : float
        Simulated time of the run [s].
    rig_file : str
        The plant's rig YAML ("" = config/rig.yaml). The controller always designs on the
        nominal rig: an ensemble varies the plant, not the model.
    lvdt_seed, accel_seed, vision_seed : int
        Seeds of the sensor noise (the nodes' ``seed`` parameters).
    linear_plant : bool
        Every plant non-linearity off.
    """

    mode: str
    weights: LqrWeights
    weight_units: dataclasses.InitVar[str | None] = None
    impulse_Ns: float = 0.05
    strike_time_s: float = 0.5
    duration_s: float = 5.0
    rig_file: str = ""
    lvdt_seed: int = 1
    accel_seed: int = 2
    vision_seed: int = 3
    linear_plant: bool = False

    def __post_init__(self, weight_units: str | None) -> None:
        if self.mode not in DESIGN_NAMES:
            raise ParameterError(f"mode: {self.mode!r} is not one of {', '.join(DESIGN_NAMES)}")
        if weight_units is not None:
            if weight_units not in WEIGHT_UNITS:
                raise ParameterError(f"weight_units: {weight_units!r} is not one of {', '.join(WEIGHT_UNITS)}")
            object.__setattr__(self, "weights", with_units(self.weights, weight_units, "ImpulseCase"))
        # The plant's own ranges (its strike_impulse_Ns parameter; at most 600 s of a run).
        check_number("impulse_Ns", self.impulse_Ns, minimum=-10.0, maximum=10.0, unit="N s")
        check_number("strike_time_s", self.strike_time_s, minimum=0.0, unit="s")
        check_number("duration_s", self.duration_s, maximum=MAX_DURATION_S, unit="s")
        if not self.duration_s > self.strike_time_s:
            raise ParameterError(
                f"duration_s: must exceed strike_time_s >= 0 (got {self.duration_s} and {self.strike_time_s})"
            )

    def replace(self, **changes: Any) -> ImpulseCase:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready description (weights as a dict)."""
        out = dataclasses.asdict(self)
        out["weights"] = self.weights.as_dict()
        out["weight_units"] = self.weights.units
        return out


def paper_case(mode: str, **changes: Any) -> ImpulseCase:
    """The case of the paper's figure for ``mode`` (its weights, 0.05 N s at 0.5 s, 5 s)."""
    return ImpulseCase(mode=mode, weights=default_weights(mode), **changes)


def add_case_arguments(parser: argparse.ArgumentParser) -> None:
    """``--impulse``, ``--strike-time``, ``--duration`` of a command line, with the case's ranges.

    The ranges are the case's own (:class:`ImpulseCase` checks them again): the plant's
    ``strike_impulse_Ns`` (+-10 N s, 200 times the paper's 0.05 N s ball), a run of at most
    :data:`MAX_DURATION_S`, a strike inside it (checked after parsing).
    """
    impulse = next(spec for spec in PLANT_PARAMS if spec.name == "strike_impulse_Ns")
    parser.add_argument("--impulse", type=spec_type(impulse), default=0.05, metavar="N_s",
                        help=f"strike impulse; {range_text(impulse.low, impulse.high, impulse.unit)} (0.05)")
    parser.add_argument("--strike-time", type=number_in(0.0, MAX_DURATION_S, "s"), default=0.5, metavar="S",
                        help=f"strike time; {range_text(0.0, MAX_DURATION_S, 's')}, before --duration (0.5)")
    parser.add_argument("--duration", type=number_in(0.0, MAX_DURATION_S, "s", low_open=True), default=5.0,
                        metavar="S", help=f"simulated time; {range_text(0.0, MAX_DURATION_S, 's', low_open=True)} (5)")


def node_parameters(case: ImpulseCase, *, separate_processes: bool, bag_dir: str | None = None,
                    wall_clock: bool = False, record_beam: bool = False) -> dict[str, dict[str, Any]]:
    """The ROS parameters of each node for ``case`` (on top of the nodes' defaults).

    Parameters
    ----------
    case : ImpulseCase
    separate_processes : bool
        True: the multi-process graph (sim time from ``/clock``, the plant waits for the
        start-up handshake and exits at the end, a recorder node writes ``bag_dir``).
    bag_dir : str, optional
        The recorder's output directory (separate processes only).
    wall_clock : bool
        Separate processes on the wall clock, as against a rig: the plant in ``wall_clock``
        mode (its own 2 ms steady timer, stamps from the system clock), ``use_sim_time``
        false everywhere; the controller still answers each stamped step as it comes
        (``sync_mode: lockstep`` means "per stamped step", the lowest latency), with its
        steady-clock watchdog; the loop's subscriptions are
        :data:`~mmam_common.ros.qos.WALL_CLOCK_INPUT_DEPTH` deep.
    record_beam : bool
        The recorder also records ``mmam/beam`` (the ``beam_view`` node's markers; separate
        processes with ``bag_dir`` only).

    Returns
    -------
    dict
        ``{node name: {parameter: value}}`` for the nodes of :data:`GRAPH_NODES` (the
        recorder only with ``bag_dir``).
    """
    plant: dict[str, Any] = {
        "mode": "lockstep",
        "clamp_proof_mass": case.mode not in FREE_PROOF_MASS_DESIGNS,
        "stop_after_s": float(case.duration_s),
        "strike_time_s": float(case.strike_time_s),
        "strike_impulse_Ns": float(case.impulse_Ns),
        "rig_file": case.rig_file,
        "seed": int(case.lvdt_seed),
    }
    if case.linear_plant:
        plant.update(dict.fromkeys(("saturation", "dead_zone", "friction", "backlash", "end_stops"), False))
    params: dict[str, dict[str, Any]] = {
        "estimator": {"vision_wait_timeout_s": GRAPH_VISION_WAIT_S},
        "controller": {
            "mode": case.mode,
            "weight_units": case.weights.units,
            "sync_mode": "lockstep",
            "input_timeout_s": GRAPH_INPUT_TIMEOUT_S,
            **{k: float(v) for k, v in case.weights.as_dict().items()},
        },
        "accelerometer": {"seed": int(case.accel_seed)},
        "vision": {"seed": int(case.vision_seed)},
        "plant": plant,
    }
    if separate_processes:
        plant["exit_on_stop"] = True
        plant["wait_for_nodes"] = ",".join(WAITED_NODES if bag_dir is not None else WAITED_NODES[1:])
        params["beam_view"] = {}
        if bag_dir is not None:
            params["recorder"] = {"output": str(bag_dir)}
            if record_beam:
                params["recorder"]["topics"] = ",".join((*topics.ALL_GRAPH_TOPICS, topics.BEAM))
        for values in params.values():
            values["use_sim_time"] = not wall_clock
        if wall_clock:
            plant["mode"] = "wall_clock"
            # Never hold the 2 ms path for a camera frame: fuse it when it comes (retroactively).
            params["estimator"]["input_order"] = "arrival"
            # Shed a backlog rather than hold its lag (qos.WALL_CLOCK_INPUT_DEPTH); a gap is
            # then lost or shed samples, not a protocol error (WALL_CLOCK_MAX_AHEAD_PERIODS).
            for name in ("estimator", "controller"):
                params[name]["input_depth"] = WALL_CLOCK_INPUT_DEPTH
                params[name]["max_ahead_periods"] = WALL_CLOCK_MAX_AHEAD_PERIODS
    elif wall_clock:
        raise ParameterError("wall_clock: only for separate processes")
    if record_beam and "recorder" not in params:
        raise ParameterError("record_beam: only for separate processes with a bag")
    return params


def rig_variant_text(*, stiction_factor: float = 1.0, coulomb_factor: float = 1.0,
                     source: str | Path | None = None, amplifier: str | None = None) -> str:
    """The YAML text of a rig variant: ``source`` (default config/rig.yaml) with the slide
    friction scaled and, if given, the ``amplifier`` kind
    (:data:`mmam_common.rig.params.AMPLIFIERS`) set. The values stay in the file's (paper) units."""
    source = Path(source) if source is not None else default_rig_file()
    document = _source_document(source)
    for key, factor in (("stiction", stiction_factor), ("coulomb_friction", coulomb_factor)):
        if not (math.isfinite(factor) and factor >= 0):
            raise ParameterError(f"{key} factor: {factor!r} must be finite and >= 0")
        entry = document["choices"][key]
        entry["value"] = float(entry["value"]) * float(factor)
        entry["source"] = f"{entry['source']}; scaled by {factor!r} (ensemble variant)"
    if amplifier is not None:
        if amplifier not in AMPLIFIERS:
            raise ParameterError(f"amplifier: {amplifier!r} is not one of {', '.join(AMPLIFIERS)}")
        entry = document["choices"].setdefault("amplifier", {"unit": "1", "source": ""})
        entry["value"] = amplifier
        entry["source"] = f"{entry.get('source', '')}; set to {amplifier} (ensemble variant)"
    text: str = yaml.dump(document, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), sort_keys=False, width=200)
    return "# Rig variant written by mmam_experiments (slide friction scaled, amplifier set).\n" + text


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename
    (:func:`mmam_experiments.execution.write_atomic`): a reader (another worker process of the
    sweep) sees no file or the whole file, never a part."""
    write_atomic(Path(path), text.encode("utf-8"))
    return Path(path)


def write_rig_variant(path: str | Path, *, stiction_factor: float = 1.0, coulomb_factor: float = 1.0,
                      source: str | Path | None = None, amplifier: str | None = None) -> Path:
    """Write :func:`rig_variant_text` to ``path`` (atomically, :func:`write_text_atomic`); the
    file loads back with :func:`mmam_common.rig.params.load_rig_parameters` (checked here).

    Returns
    -------
    Path
        ``path``.
    """
    text = rig_variant_text(stiction_factor=stiction_factor, coulomb_factor=coulomb_factor, source=source,
                            amplifier=amplifier)
    path = write_text_atomic(path, text)
    cached_rig_parameters(path)  # the check; a sweep's fast loop then reads the variant from this cache
    return path


def _source_document(source: Path) -> Any:
    """The parsed ``source`` rig file, a fresh copy per call (parsed once per text)."""
    return copy.deepcopy(_parsed_rig_text(source.read_text(encoding="utf-8")))


@functools.lru_cache(maxsize=8)
def _parsed_rig_text(text: str) -> Any:
    return yaml.load(text, Loader=FAST_SAFE_LOADER)  # noqa: S506 - safe


def merged_parameters(overrides: Mapping[str, Mapping[str, Any]], defaults_file: str | Path) -> dict[str, Any]:
    """A params-file document: ``defaults_file`` (config/nodes.yaml) with ``overrides`` applied."""
    document = yaml.safe_load(Path(defaults_file).read_text(encoding="utf-8")) or {}
    for node, values in overrides.items():
        section = document.setdefault(node, {}).setdefault("ros__parameters", {})
        section.update(values)
    return document
