"""``identify``: ARX/ARMAX/OE identification of a PRBS experiment recorded in a bag (Section 4).

Usage::
    scripts/ros2run mmam_ident identify --bag output/identify_actuator/bag \\
        --experiment actuator --model all --plot output/identify_actuator/plots \\
        --write-params output/identify_actuator/rig_identified.yaml --json

``--input`` / ``--output`` take ``TOPIC[:FIELD]`` (``mmam/command:coil_voltage``,
``mmam/lvdt:stroke``); the defaults follow ``--experiment`` (actuator: coil voltage ->
LVDT stroke; base: base voltage -> encoder slide position). Bad arguments, unreadable bags
or unusable data print one ``error: ...`` line on stderr and exit with code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from mmam_bag.reader import BagError, read_messages
from mmam_common.cli import ArgumentParser, add_standard_options, fail, finite_or_null, int_in_range, number_in, print_json
from mmam_common.rig.params import default_rig_file, load_rig_parameters
from mmam_common.rig.validation import ParameterError
from mmam_ident.models import MODEL_KINDS, IdentificationError
from mmam_ident.physical import write_rig_yaml
from mmam_ident.records import EXPERIMENT_DEFAULTS, TopicSpec, infer_experiment, load_record, parse_topic_spec
from mmam_ident.workflow import EXPERIMENTS, identify_record, plot_evaluations

__all__ = ["main", "run"]

_ORDER = int_in_range(0, 20)
"""Model orders na, nb, nk."""


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="identify",
        description="Identify ARX/ARMAX/OE models and the rig's physical parameters from a PRBS bag (Section 4).",
    )
    parser.add_argument("--bag", required=True, help="bag directory (rosbag2: metadata.yaml + .mcap/.db3)")
    parser.add_argument(
        "--experiment", choices=EXPERIMENTS, default=None,
        help="actuator (Eq. 20) or base (Eqs. 10-11); default: base if --output is mmam/encoder "
        "or a spec names a base_* field, else actuator",
    )
    parser.add_argument("--input", help="input TOPIC[:FIELD] (default: mmam/command:coil_voltage or :base_voltage)")
    parser.add_argument("--output", help="output TOPIC[:FIELD] (default: mmam/lvdt:stroke or mmam/encoder:position)")
    parser.add_argument("--model", choices=(*MODEL_KINDS, "all"), default="all", help="model structure (default all)")
    parser.add_argument("--na", type=_ORDER, default=2, help="order of A (ARX/ARMAX), C (ARMAX) and F (OE); [0, 20]; Eq. 21: 2")
    parser.add_argument("--nb", type=_ORDER, default=2, help="number of B coefficients; [0, 20]; Eq. 21: 2")
    parser.add_argument("--nk", type=_ORDER, default=1, help="input delay; [0, 20] samples; 1 in lockstep")
    # Ranges: the PRBS node's (prbs_node PRBS_PARAMS: period_s, duration_s).
    parser.add_argument("--sample-time", type=number_in(1e-4, 0.1, "s"), default=0.002,
                        help="grid period; [0.0001, 0.1] s (default 0.002)")
    parser.add_argument("--duration", type=number_in(0.002, 3600.0, "s"), default=8.0,
                        help="record length used from the first input; [0.002, 3600] s (default 8)")
    parser.add_argument("--estimation", type=number_in(0.002, 3600.0, "s"), default=2.0,
                        help="estimation part; [0.002, 3600] s (default 2; the rest validates)")
    parser.add_argument("--rig", help="rig parameter YAML with the known parameters (default config/rig.yaml)")
    parser.add_argument(
        "--physical",
        choices=("auto", "fixed-mount", "slide-held", "tf", "rig-model"),
        default="auto",
        help="parameters to write: 'auto' (default) = fitted through each physical structure the experiment "
        "can have run on (actuator: housing on a fixed mount, Eq. 20; slide held, beam free), the one the data "
        "support (none: exit 1, no parameters); 'fixed-mount' / 'slide-held' = that structure; 'tf' = the "
        "second-order match of the chosen black-box model (Eq. 20 / Eqs. 10-11); 'rig-model' = 'auto'",
    )
    parser.add_argument("--plot", metavar="DIR", help="write Figs. 9-14 style PNGs (measured vs simulated) here")
    parser.add_argument("--write-params", metavar="FILE", help="write a rig.yaml-format file with the identified values")
    add_standard_options(parser, "json")
    return parser


def _topic_spec(text: str, experiment: str, bag: str) -> TopicSpec:
    """:func:`parse_topic_spec`; for a topic with no default field, first check the bag has it,
    so ``--output mmam/accel`` on a bag without it names the topics the bag has."""
    try:
        return parse_topic_spec(text, experiment)
    except IdentificationError:
        topic = text.strip().partition(":")[0].strip()
        if topic.strip("/"):
            try:
                read_messages(bag, topics=[topic])
            except BagError as exc:
                raise IdentificationError(str(exc)) from None
        raise


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Do the identification described by parsed ``args``; return the JSON-ready report.

    Raises
    ------
    IdentificationError, ParameterError
        With a message fit for one ``error:`` line.
    """
    if args.experiment is None:
        args.experiment = infer_experiment(args.input, args.output)
    default_in, default_out = EXPERIMENT_DEFAULTS[args.experiment]
    input_spec = _topic_spec(args.input or default_in, args.experiment, args.bag)
    output_spec = _topic_spec(args.output or default_out, args.experiment, args.bag)
    if args.nb < 1:
        raise IdentificationError("--nb: must be >= 1")
    rig_file = Path(args.rig) if args.rig else default_rig_file()
    rig = load_rig_parameters(rig_file)
    rig_document = yaml.safe_load(rig_file.read_text(encoding="utf-8"))
    record = load_record(args.bag, input_spec, output_spec, args.sample_time, args.duration)
    kinds = MODEL_KINDS if args.model == "all" else (args.model,)
    forced = {"fixed-mount": ["fixed_mount"], "slide-held": ["slide_held"]}.get(args.physical)
    if forced and args.experiment != "actuator":
        raise IdentificationError(f"--physical {args.physical}: only for the actuator experiment")
    refine: bool | list[str] = forced if forced else args.physical in ("auto", "rig-model")
    result = identify_record(
        record.u, record.y, record.sample_time_s, args.experiment, kinds, args.na, args.nb, args.nk, args.estimation, rig,
        refine=refine,
    )
    if forced and result.chosen_structure is None and result.structures[forced[0]].estimate is not None:
        # A structure given by hand is used even outside the margin; the report says how well it fits.
        result = dataclasses.replace(result, chosen_structure=forced[0])
    report = {
        "bag": str(args.bag),
        "input": str(input_spec),
        "output": str(output_spec),
        "t0_ns": record.t0_ns,
        "late_output_s": record.late_output_samples * record.sample_time_s,
        "rig_file": str(rig_file),
    }
    report.update(result.to_dict(rig_document))
    if args.plot:
        report["plots"] = [str(p) for p in plot_evaluations(result, args.plot)]
    if args.write_params:
        chosen = result.evaluations[result.chosen]
        if args.physical != "tf":
            if result.rig_model is None:
                raise NoStructure(f"--write-params: no parameters written: {result.rig_model_error}", report)
            estimate = result.rig_model
            how = (f"plant-model fit ({result.chosen_structure}) started from the {result.chosen.upper()} model, "
                   f"validation simulation fit {result.rig_model_fit:.1f} %")
        else:
            if result.physical is None:
                raise IdentificationError(f"--write-params: no physical parameters to write: {result.physical_error}")
            estimate = result.physical
            how = f"{result.chosen.upper()} model, validation simulation fit {chosen.simulation_fit:.1f} %"
        write_rig_yaml(rig_file, args.write_params, estimate, how)
        report["params_file"] = str(args.write_params)
        report["params_written_from"] = args.physical
    if args.physical in ("auto", "rig-model") and result.chosen_structure is None:
        raise NoStructure(str(result.rig_model_error), report)
    return report


class NoStructure(IdentificationError):
    """No physical structure explains the record: nothing is written (exit code 1)."""
    def __init__(self, message: str, report: dict[str, Any]) -> None:
        super().__init__(message)
        self.report = report


def format_report(report: dict[str, Any]) -> str:
    """Human-readable summary of :func:`run`'s report."""
    lines = [
        f"bag:        {report['bag']}",
        f"experiment: {report['experiment']}  ({report['input']} -> {report['output']}, "
        f"{report['n_samples']} samples, estimation {report['estimation_samples']}, validation {report['validation_samples']})",
    ]
    if report.get("late_output_s"):
        lines.append(
            f"warning:    the output starts {report['late_output_s']:.3f} s after the first command; "
            "the model's rest initial condition is wrong (record the whole experiment)"
        )
    for kind, m in report["models"].items():
        fits = m["fit_percent"]
        coeffs = ", ".join(f"{n}={v:.6g}" for n, v in m["parameters"].items())
        lines.append(
            f"{kind.upper():6s} validation fit: simulation {fits['validation_simulation']:6.2f} %, "
            f"one-step prediction {fits['validation_one_step_prediction']:6.2f} %   [{coeffs}]"
        )
    lines.append(f"chosen:     {report['chosen_model'].upper()} ({report['chosen_by']})")
    physical = report.get("physical")
    if physical:
        for name, entry in physical["paper_units"].items():
            lines.append(f"  {name:4s} = {entry['value']:.6g} +/- {entry['std']:.2g} {entry['unit']}")
    elif report.get("physical_error"):
        lines.append(f"physical:   not matched: {report['physical_error']}")
    for name, entry in report.get("structures", {}).items():
        fit = entry.get("validation_simulation_fit")
        lines.append(f"structure:  {name:12s} " + (f"validation fit {fit:6.2f} %" if fit is not None
                                                   else f"failed: {entry.get('error')}")
                     + ("  (chosen)" if name == report.get("chosen_structure") else ""))
    refined = report.get("physical_rig_model")
    if refined:
        lines.append(f"through the plant model, {refined.get('structure')} "
                     f"(validation fit {refined['validation_simulation_fit']:.2f} %):")
        for name, entry in refined["paper_units"].items():
            lines.append(f"  {name:4s} = {entry['value']:.6g} +/- {entry['std']:.2g} {entry['unit']}")
    elif report.get("physical_rig_model_error"):
        lines.append(f"refinement: failed: {report['physical_rig_model_error']}")
    for path in report.get("plots", []):
        lines.append(f"plot:       {path}")
    if report.get("params_file"):
        lines.append(f"parameters: {report['params_file']}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        report = run(args)
    except NoStructure as exc:
        # The fits are the answer: print them, say why nothing was written, exit 1.
        if args.json:
            print_json(finite_or_null(exc.report), "identify")
        else:
            print(format_report(exc.report))
        print(f"error: {args.bag}: {exc}", file=sys.stderr)
        return 1
    except (IdentificationError, ParameterError) as exc:
        # Name the bag: a data error (a gap, a stamp off the grid) may come from a damaged bag.
        return fail(str(exc) if str(args.bag) in str(exc) else f"{args.bag}: {exc}")
    except OSError as exc:
        return fail(f"{exc.filename or ''}: {exc.strerror or exc}")
    if args.json:
        return print_json(finite_or_null(report), "identify")
    else:
        print(format_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
