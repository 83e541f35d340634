"""``reproduce``: write (or check) every results table of docs/ from a fresh run.

::
    reproduce [NAME ...] [--check] [--fast | --slow] [--docs DIR] [--jobs J] [--json]

Each table lives in a doc between two markers that name it and the command that writes it::
    <!-- reproduce:NAME begin: scripts/reproduce.sh NAME -->
    ...generated markdown...
    <!-- reproduce:NAME end -->

Without ``--check`` the blocks are rewritten in place. With ``--check`` nothing is written:
each block is regenerated and its numbers compared with the committed ones, pairwise in
order, within the table's stated tolerance (:class:`Table`); a block whose text (numbers
aside) differs, or whose numbers differ beyond the tolerance, fails the check (exit 1) with the
first differences. ``--fast`` takes the tables that regenerate in seconds (the test suite
checks those); ``--slow`` the rest (the CI smoke checks those). ``scripts/reproduce.sh`` is this
tool.

Tolerances come from measurement, not from hope: the ensemble's per-case metrics differ by at
most 3.5e-4 (relative) between the default OpenBLAS kernel and ``OPENBLAS_CORETYPE=Sandybridge``
with ``NPY_DISABLE_CPU_FEATURES`` (AVX-512 off) on one machine, so a band edge over
50 cases moves less than that; the check allows 1 % (30 times more) plus a floor of one unit
in the last printed digit.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, print_json, run_tool
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import from_si
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import qos_table, shutdown
from mmam_controller.designs import build_controller, default_weights
from mmam_controller.margins import MAX_FACTOR, design_margins
from mmam_estimator.equations import periodic_steady_state
from mmam_experiments.reports import claims, shared_runs
from mmam_experiments.runners.processes import repo_root
from mmam_experiments.studies import base_prbs_study, moves, pareto_compare
from mmam_experiments.studies.ensemble import markdown_tables
from mmam_plant_sim.beam import solve_modes
from mmam_plant_sim.model import actuator_natural_frequency

__all__ = ["TABLES", "Table", "compare_blocks", "replace_block", "read_block", "main"]

_NUMBER = re.compile(r"[-+−]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


@dataclasses.dataclass(frozen=True)
class Table:
    """One generated table.

    Attributes
    ----------
    name : str
        Its marker name.
    doc : str
        The doc it lives in, relative to the repository.
    fast : bool
        Regenerates in seconds (checked by the test suite) or not (checked by the CI smoke).
    rel_tol : float
        Relative tolerance of every number in ``--check``.
    why : str
        The reason for the tolerance (printed by ``--check`` on failure).
    make : callable
        ``make(jobs) -> str``: the markdown of the block.
    unchecked : str
        Why ``--check`` does not hold this table yet ('' for every table that reproduces): it
        is still written by ``reproduce NAME``, and ``--check`` prints the reason instead.
    """

    name: str
    doc: str
    fast: bool
    rel_tol: float
    why: str
    make: Callable[[int | None], str]
    unchecked: str = ""


# ----------------------------------------------------------------------------- the tables
def _topic_qos(_jobs: int | None) -> str:
    return qos_table.markdown()


def _model_modes(_jobs: int | None) -> str:
    rig = load_rig_parameters()
    modes = solve_modes(rig, 3)
    lines = ["| mode | β_i L | frequency [Hz] | φ_i(L) [1/√kg] |", "|---|---|---|---|"]
    for i in range(3):
        lines.append(f"| {i + 1} | {modes.beta[i] * rig.L:.4f} | {modes.freq_hz[i]:.3f} | {modes.phi_L[i]:.4f} |")
    f_act, zeta = actuator_natural_frequency(rig)
    lines += ["", f"Actuator (proof mass on its flexure, housing held): {f_act:.3f} Hz, ζ = {zeta:.3f}."]
    return "\n".join(lines) + "\n"


def _estimator_design(_jobs: int | None) -> str:
    lines = ["| accel std [m/s²] | vision std [mm] | N | std y before / after vision [mm] | "
             "std ẏ before / after [mm/s] | gain L_y, L_ẏ [–, 1/s] |", "|---|---|---|---|---|---|"]
    for accel_std, vision_std, n in ((0.05, 0.0005, 15), (0.05, 0.0005, 5), (0.2, 0.0005, 15), (0.05, 0.002, 15)):
        ss = periodic_steady_state(n, 0.002, accel_std**2, vision_std**2)
        d = ss.as_dict()
        lines.append(
            f"| {accel_std:g} | {vision_std * 1e3:g} | {n} | {d['std_y_prior_m'] * 1e3:.4f} / {d['std_y_post_m'] * 1e3:.4f} | "
            f"{d['std_ydot_prior_mps'] * 1e3:.3f} / {d['std_ydot_post_mps'] * 1e3:.3f} | "
            f"{d['gain'][0]:.4f}, {d['gain'][1]:.4f} |"
        )
    return "\n".join(lines) + "\n"


def _controller_ensemble(jobs: int | None) -> str:
    result = shared_runs.paper_ensemble("voltage", jobs)
    return markdown_tables(result, [("base_integral", "mmam"), ("base_integral_tuned", "mmam_tuned"),
                                    ("mmam_tuned", "mmam"), ("base_integral_tuned", "base_integral")])


def _controller_tuned_weights(_jobs: int | None) -> str:
    tuned = shared_runs.tuned_weights()
    lines = ["| mode | tuned weights (paper units) | evaluations | feasible |", "|---|---|---|---|"]
    for mode, result in tuned.items():
        text = ", ".join(f"{k} = {v:.3g}" for k, v in result.weights.as_dict().items())
        lines.append(f"| `{mode}` | {text} | {result.evaluations} | {'yes' if result.feasible else 'no'} |")
    return "\n".join(lines) + "\n"


def _controller_margins(_jobs: int | None) -> str:
    rig = load_rig_parameters()
    tuned = shared_runs.tuned_weights()
    designs = [("`base` (Fig. 18)", "base", default_weights("base")),
               ("`base_integral` (Fig. 19)", "base_integral", default_weights("base_integral")),
               ("`mmam` (Fig. 20)", "mmam", default_weights("mmam")),
               ("`base_integral` tuned", "base_integral", tuned["base_integral"].weights),
               ("`mmam` tuned", "mmam", tuned["mmam"].weights),
               ("`lqr_pareto`", "lqr_pareto", default_weights("lqr_pareto")),
               ("`stroke_aware`: its LQR alone (no constraint active)", "mmam", default_weights("stroke_aware"))]
    cap = 20.0 * math.log10(MAX_FACTOR)

    def gain_text(db: float) -> str:
        return f"≥ {cap:.0f}" if db >= cap else f"{db:.1f}"

    lines = ["| design | loop broken at | gain margin down / up [dB] | phase margin [°] (crossover [Hz]) |",
             "|---|---|---|---|"]
    for label, mode, weights in designs:
        for m in design_margins(build_controller(rig, mode, weights).gain):
            phase = ("none: \\|L\\| < 1 at every frequency" if m.phase_margin_deg is None
                     else f"{m.phase_margin_deg:.1f} ({m.crossover_hz:.2f})")
            lines.append(f"| {label} | `{m.input_name}` | {gain_text(m.gain_down_db)} / {gain_text(m.gain_up_db)} | "
                         f"{phase} |")
    return "\n".join(lines) + "\n"


def _fits(result: dict[str, Any]) -> str:
    parts = []
    for kind in ("arx", "armax", "oe"):
        fit = result["models"][kind]["fit_percent"]
        parts.append(f"{kind.upper()} {fit['validation_simulation']:.1f} / {fit['validation_one_step_prediction']:.1f}")
    return ", ".join(parts)


def _identification_actuator(_jobs: int | None) -> str:
    result = shared_runs.identification("actuator")
    rig = load_rig_parameters()
    eq20, refined = result["physical"]["paper_units"], result["physical_rig_model"]["paper_units"]
    lines = [
        f"Validation fits [%] (simulation / one-step): {_fits(result)}; chosen: "
        f"{result['chosen_model'].upper()}. Plant-model refinement: validation simulation fit "
        f"{result['physical_rig_model']['validation_simulation_fit']:.2f} %.",
        "",
        "| parameter | Table 1 | Eq. 20 match of the chosen model | through the plant model (written) |",
        "|---|---|---|---|",
    ]
    for key, label in (("Kt1", "K_t1"), ("Ke1", "K_e1"), ("K1", "K_1"), ("B1", "B_1")):
        unit = eq20[key]["unit"]
        table1 = from_si(getattr(rig, key), unit)
        lines.append(f"| {label} [{unit}] | {table1:.5g} | {eq20[key]['value']:.4g} ± {eq20[key]['std']:.2g} | "
                     f"{refined[key]['value']:.6g} ± {refined[key]['std']:.2g} |")
    return "\n".join(lines) + "\n"


def _identification_structures(_jobs: int | None) -> str:
    rig = load_rig_parameters()
    truth = {"Kt1": rig.Kt1, "K1": rig.K1, "c": rig.Kt1 * rig.Ke1 / rig.R1 + rig.B1}
    lines = ["| bag | best black-box fit [%] | fixed_mount fit [%] | slide_held fit [%] | written from "
             "| K_t1 error | K_1 error | c error |", "|---|---|---|---|---|---|---|---|"]
    for name, label in (("actuator", "slide held (`identify_actuator.sh`)"),
                        ("bench", "housing held (`identify_actuator.sh --mount housing`)")):
        result = shared_runs.identification(name)
        best = max(m["fit_percent"]["validation_simulation"] for m in result["models"].values())
        fits = {k: v["validation_simulation_fit"] for k, v in result["structures"].items()}
        chosen = result["chosen_structure"]
        si = result["structures"][chosen]["si"]
        errors = " | ".join(f"{100 * (si[k]['value'] / truth[k] - 1):+.2f} %" for k in ("Kt1", "K1", "c"))
        lines.append(f"| {label} | {best:.2f} ({result['chosen_model'].upper()}) | {fits['fixed_mount']:.2f} | "
                     f"{fits['slide_held']:.2f} | {chosen} | {errors} |")
    return "\n".join(lines) + "\n"


def _identification_base(_jobs: int | None) -> str:
    lines = ["| plant | validation fits [%] (simulation / one-step) | chosen | J [ozf·in·s²], B_2 [N·m/(rad/s)] "
             "of the chosen model | through the plant model (validation fit) |", "|---|---|---|---|---|"]
    for name, label in (("base_linear", "linear (`--linear`)"), ("base", "non-linearities on")):
        result = shared_runs.identification(name)
        tf, rig_model = result["physical"]["paper_units"], result["physical_rig_model"]
        b2_unit = rig_model["paper_units"]["B2"]["unit"]
        lines.append(
            f"| {label} | {_fits(result)} | {result['chosen_model'].upper()} | "
            f"{tf['J']['value']:.4g} ± {tf['J']['std']:.2g}, {tf['B2']['value']:.3g} ± {tf['B2']['std']:.2g} | "
            f"{rig_model['paper_units']['J']['value']:.5g}, {rig_model['paper_units']['B2']['value']:.4g} {b2_unit} "
            f"({rig_model['validation_simulation_fit']:.2f} %) |"
        )
    return "\n".join(lines) + "\n"


def _identification_base_bits(jobs: int | None) -> str:
    return ("Plant non-linearities on (the default; `base_prbs_study`):\n\n"
            + base_prbs_study.markdown(shared_runs.base_study(False, jobs))
            + "\nLinear plant (`base_prbs_study --linear`):\n\n"
            + base_prbs_study.markdown(shared_runs.base_study(True, jobs)))


def _move_experiment(jobs: int | None) -> str:
    return moves.reproduce_block(jobs)


def _pareto_samplers(jobs: int | None) -> str:
    with tempfile.TemporaryDirectory(prefix="mmam_pareto_compare_") as out:  # every run fresh
        return pareto_compare.markdown(pareto_compare.compare_samplers(jobs=jobs, out=out, progress=False))


def _paper_claims(jobs: int | None) -> str:
    return claims.markdown(claims.evaluate(jobs=jobs))


TABLES: dict[str, Table] = {t.name: t for t in (
    Table("topic_qos", "docs/interfaces.md", True, 1e-9,
          "generated from the declarations in mmam_common.ros.qos_table (checked against the graph): no numbers move",
          _topic_qos),
    Table("model_modes", "docs/model.md", True, 1e-6,
          "closed-form beam modes (root finding to 1e-12): only the printed rounding can differ", _model_modes),
    Table("estimator_design", "docs/estimator.md", True, 1e-6,
          "a Riccati solution (scipy.linalg.solve_discrete_are): printed digits only", _estimator_design),
    Table("controller_ensemble", "docs/controller.md", False, 1e-2,
          "ensemble bands of the non-linear loop: per-case metrics move <= 3.5e-4 between CPU code paths",
          _controller_ensemble),
    Table("controller_tuned_weights", "docs/controller.md", False, 5e-2,
          "Nelder-Mead on the tuning model: its path can move with the last bits; 5 % of a log-weight search",
          _controller_tuned_weights),
    Table("controller_margins", "docs/controller.md", False, 5e-2,
          "eigenvalues and frequency responses of DARE designs (exact to printed digits) on the tuned weights, "
          "which move as controller_tuned_weights does: its 5 %", _controller_margins),
    Table("identification_actuator", "docs/identification.md", False, 1e-2,
          "deterministic lockstep PRBS runs and least-squares / Gauss-Newton fits; 1 % covers the optimiser's stop",
          _identification_actuator),
    Table("identification_structures", "docs/identification.md", False, 1e-2,
          "as the actuator table (the same runs and fits)", _identification_structures),
    Table("identification_base", "docs/identification.md", False, 2e-2,
          "as the actuator table; the non-linear base fit is poorly conditioned (its fits are low), so 2 %",
          _identification_base),
    Table("identification_base_bits", "docs/identification.md", False, 2e-2,
          "eight deterministic in-process runs per clock; medians and ranges of poorly conditioned fits, so 2 %",
          _identification_base_bits),
    Table("move_experiment", "docs/beyond_paper.md", False, 5e-2,
          "medians and bands of 6 cases on the fast loop, stroke_aware's QP on an iteration budget, arrivals "
          "interpolated between samples: measured 1.5 % at most with AVX-512 off and OpenBLAS's Sandybridge "
          "kernel (stroke_aware's residuals); a case grazing the band's edge can still move a band edge: 5 %",
          _move_experiment),
    Table("pareto_samplers", "docs/beyond_paper.md", False, 5e-2,
          "Pareto searches: a sampler's path hangs on the last bits of the objectives (one comparison in a "
          "front's sort or TPE's split flips a proposal), so another CPU can find another front", _pareto_samplers,
          unchecked="nine searches with their confirmations (about 12 min on 2 loaded cores: too long for the "
                    "CI smoke), and a sampler's path may differ on another CPU (its why); written by "
                    "scripts/reproduce.sh pareto_samplers or pareto_compare"),
    Table("paper_claims", "docs/paper_claims.md", False, 2e-2,
          "the numbers of the tables above (identification, base study, ensembles): their largest tolerance",
          _paper_claims),
)}
"""Every generated table of docs/."""


# ----------------------------------------------------------------------------- blocks
def _markers(name: str) -> tuple[re.Pattern[str], str]:
    begin = re.compile(rf"<!-- reproduce:{re.escape(name)} begin[^>]*-->\n")
    return begin, f"<!-- reproduce:{name} end -->"


def read_block(text: str, name: str) -> str | None:
    """The content of block ``name`` in ``text`` (None if the doc has no such block)."""
    begin, end = _markers(name)
    match = begin.search(text)
    if match is None:
        return None
    stop = text.find(end, match.end())
    if stop < 0:
        raise ParameterError(f"reproduce:{name}: begin marker without its end marker")
    return text[match.end():stop]


def replace_block(text: str, name: str, content: str) -> str:
    """``text`` with block ``name``'s content replaced."""
    begin, end = _markers(name)
    match = begin.search(text)
    if match is None:
        raise ParameterError(f"reproduce:{name}: no block in the doc (add the two markers)")
    stop = text.find(end, match.end())
    if stop < 0:
        raise ParameterError(f"reproduce:{name}: begin marker without its end marker")
    return text[:match.end()] + content + text[stop:]


def _to_float(token: str) -> float:
    return float(token.replace("−", "-"))


UNCERTAINTY_REL_TOL = 0.25
"""Relative tolerance of a number printed after ``±``: a standard error, itself an estimate.

A 1-σ from a fit's residual and its conditioning moves more between CPU paths than the value
it qualifies: the linear base fit's B2 uncertainty read 3.1e-08 on the default OpenBLAS
kernel and 2.9e-08 with ``OPENBLAS_CORETYPE=Sandybridge`` and AVX-512 off (7 %), while B2
itself agreed to 4 digits. A quarter is far below what would change its reading (the order of
the uncertainty) and 3.5 times the spread seen."""


def _last_digit(token: str) -> float:
    mantissa = token.lower().split("e")[0]
    exponent = int(token.lower().split("e")[1]) if "e" in token.lower() else 0
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 10.0 ** (exponent - decimals)


def compare_blocks(committed: str, fresh: str, rel_tol: float) -> list[str]:
    """Differences between two generated blocks: text outside numbers, and numbers beyond
    ``rel_tol`` relative plus one unit of the committed number's last printed digit."""
    if _NUMBER.sub("#", committed) != _NUMBER.sub("#", fresh):
        return ["the text (numbers aside) differs: regenerate the block"]
    problems = []
    for match, new in zip(_NUMBER.finditer(committed), _NUMBER.findall(fresh)):
        old = match.group(0)
        a, b = _to_float(old), _to_float(new)
        uncertainty = committed[:match.start()].rstrip().endswith("±")
        tol = max(rel_tol, UNCERTAINTY_REL_TOL) if uncertainty else rel_tol
        if abs(a - b) > tol * abs(a) + _last_digit(old) * 1.0000001:
            problems.append(f"{old} -> {new}" + (" (an uncertainty)" if uncertainty else ""))
    return problems


# ----------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="reproduce", description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME", help=f"tables ({', '.join(TABLES)}); default: all")
    parser.add_argument("--check", action="store_true", help="compare with the committed docs, write nothing")
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument("--fast", action="store_true", help="only the tables that regenerate in seconds")
    speed.add_argument("--slow", action="store_true", help="only the others")
    parser.add_argument("--docs", help="repository root holding docs/ (default: this checkout)")
    add_standard_options(parser, "jobs", "json")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``reproduce``."""
    args = build_parser().parse_args(argv)
    shutdown.install(raise_interrupt=True, deadline_s=5.0)
    root = Path(args.docs) if args.docs else repo_root()
    unknown = [n for n in args.names if n not in TABLES]
    if unknown:
        print(f"error: unknown table {unknown[0]!r}; known: {', '.join(TABLES)}", file=sys.stderr)
        return 2
    tables = [TABLES[n] for n in (args.names or TABLES)]
    if args.fast:
        tables = [t for t in tables if t.fast]
    if args.slow:
        tables = [t for t in tables if not t.fast]
    report: dict[str, Any] = {}

    def work() -> int:
        failed = False
        for table in tables:
            path = root / table.doc
            text = path.read_text(encoding="utf-8")
            committed = read_block(text, table.name)
            if committed is None:
                raise ParameterError(f"{table.doc}: has no reproduce:{table.name} block")
            if args.check and table.unchecked:
                report[table.name] = {"doc": table.doc, "ok": None, "unchecked": table.unchecked}
                print(f"reproduce: {table.name} ({table.doc}): not checked: {table.unchecked}", file=sys.stderr)
                continue
            fresh = table.make(args.jobs)
            if args.check:
                problems = compare_blocks(committed, fresh, table.rel_tol)
                report[table.name] = {"doc": table.doc, "ok": not problems, "differences": problems[:10],
                                      "rel_tol": table.rel_tol}
                if problems:
                    failed = True
                    print(f"reproduce: {table.name} ({table.doc}): {len(problems)} difference(s) beyond "
                          f"{table.rel_tol:g} relative ({table.why}): {'; '.join(problems[:5])}", file=sys.stderr)
                else:
                    print(f"reproduce: {table.name} ({table.doc}): agrees within {table.rel_tol:g}", file=sys.stderr)
            else:
                path.write_text(replace_block(text, table.name, fresh), encoding="utf-8")
                report[table.name] = {"doc": table.doc, "written": True}
                print(f"reproduce: {table.name}: written to {table.doc}", file=sys.stderr)
        if args.json and print_json(report, "reproduce"):
            return 1
        return 1 if failed else 0
    return run_tool("reproduce", work)


if __name__ == "__main__":
    raise SystemExit(main())
