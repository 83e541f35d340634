"""``pareto_tune``: a Pareto front of the LQR weights, median rms against peak stroke (issue 15).

Pure module (numpy/scipy, no rclpy). The seed says there is "no systematic way" to choose Q and
R beyond many simulations; this tool makes the many simulations systematic. Weights (paper
units: q1 on y [1/in^2], q2 on the stroke Y - y [1/in^2], q3 on y_dot [1/(in/s)^2], q4 on the
integral of y [1/(in s)^2], r1 on V_m and r2 on V_b [1/V^2]) of the ``mmam`` design; q1 stays 1
(only ratios matter). For every candidate:

1. **Design constraints** (cheap, first): the closed loop of the LQR state feedback on the
   design model with its integral has spectral radius <= 0.999, and a gain margin >= 6 dB at
   each input with the loop broken there and the other closed: the loop stays stable for every
   gain factor in [1/2, 2] on that input (:func:`input_gain_margins`).
2. **Voltage constraint**: the commands *before* the clip stay within 10 V for the family's
   largest strike (0.06 N s) on the tuning model (linear plant, ideal sensors), as ``--tune``
   checks: the design never relies on the amplifier clipping.
3. **Ensemble**: the non-linear closed loop of the node cores (the graph's numbers) over the
   first ``n`` cases of the ensemble's family, on every core (``ensemble.run_ensemble``, with
   its progress bar): median rms y, and the peak stroke and end-stop contacts over the cases.
   Stroke constraint: peak stroke <= 0.18 in in every case, no end-stop contact.

Candidates: the paper's and ``--tune``'s weights, then seeded samples (half log-uniform over
:data:`LOG_RANGES`, half log-normal around ``--tune``'s point), then (``--generations``) rounds
of perturbations of the front's points.

The front is the feasible candidates not dominated in (median rms, peak stroke). The pick is
the front's point of lowest median rms whose peak stroke stays within 90 % of the limit.

**Confirmation** (``--confirm-cases N``): the search runs on a few screening cases; the front
and the candidates near it (:func:`near_front`: feasible on the screening cases and not beaten
by another feasible one by more than ``--confirm-tolerance`` in *both* objectives) are then
re-simulated over the first N cases of the same family (the screening cases are the first of
them: a peak stroke over N cases is never below the screening's), and the front and the pick
are taken again, by the same rules, on the confirmed results only. ``--screening FILE`` reuses
the candidates of an earlier run's ``pareto.json`` instead of searching again. The pick is
written as a controller parameter file (``mode: lqr_pareto`` and its weights), which
``config/lqr_pareto.yaml`` holds for the committed pick, and a plot of the candidates with the
front, the pick, the paper's weights and ``--tune``'s marked.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mmam_common.cli import MAX_JOBS, MAX_SEED, ArgumentParser, fail, json_text, number_in, print_json
from mmam_common.params import ParameterError, RigParameters, default_config_dir, load_rig_parameters
from mmam_common.units import INCH_M
from mmam_controller.design import DesignError, LqrWeights, paper_weights
from mmam_controller.margins import input_gain_margins
from mmam_experiments.errors import ExperimentError

__all__ = [
    "GAIN_MARGIN_DB",
    "SPECTRAL_RADIUS_MAX",
    "STROKE_PICK_FRACTION",
    "CONFIRM_TOLERANCE",
    "TUNED_MMAM_WEIGHTS",
    "Candidate",
    "input_gain_margins",
    "design_checks",
    "pareto_front",
    "near_front",
    "confirm",
    "load_screening",
    "run_pareto",
    "write_parameter_file",
    "default_parameter_file",
    "main",
]

SPECTRAL_RADIUS_MAX = 0.999
"""Closed-loop spectral radius allowed (the slide's rigid-body mode sits at 1 without control)."""

GAIN_MARGIN_DB = 6.0
"""Gain margin required at each input, both ways: stable for a gain factor in [1/2, 2]."""

STROKE_PICK_FRACTION = 0.9
"""The pick's peak stroke over the ensemble stays within this fraction of 0.18 in."""

CONFIRM_TOLERANCE = 0.15
"""Relative margin of :func:`near_front` (15 %), from a measurement: confirming the 8-case
screening of ``pareto_tune --candidates 40 --cases 8 --generations 2`` over 50 cases moved the
candidates' median rms by -6 % to +5 % and their peak stroke by +1 % to +14.5 %
(docs/beyond_paper.md); 15 % covers the larger shift, so a candidate the extra cases could move
onto the front is re-simulated."""

VOLTAGE_CHECK_IMPULSE_NS = 0.06
"""Strike of the voltage check [N s]: the family's largest (0.05 N s + 20 %)."""

TUNED_MMAM_WEIGHTS = LqrWeights(q1=1.0, q2=1.74, q3=0.356, q4=0.537, r1=1.54, r2=0.0632)
"""``impulse_experiment --mode mmam --tune`` today (docs/controller.md's table), marked on the plot."""

FREE = ("q2", "q3", "q4", "r1", "r2")
"""Weights the tuner moves (log-uniform, :data:`LOG_RANGES`); q1 = 1."""

LOG_RANGES = {"q2": (-3.0, 1.0), "q3": (-3.0, 0.5), "q4": (-2.0, 1.0), "r1": (-3.0, 1.0), "r2": (-4.5, -0.5)}
"""log10 ranges of the sampled weights (paper units), around the paper's and --tune's points."""


@dataclasses.dataclass
class Candidate:
    """One weight set and what the tuner found for it."""

    label: str
    weights: LqrWeights
    spectral_radius: float = math.nan
    gain_margins_db: tuple[float, ...] = ()
    peak_demand_v: float = math.nan
    median_rms_m: float = math.nan
    peak_stroke_m: float = math.nan
    end_stop_steps: int = 0
    reason: str = ""  # why infeasible ("" = feasible)
    n_cases: int = 0  # cases of the ensemble behind median_rms_m and peak_stroke_m (0: not simulated)

    @property
    def feasible(self) -> bool:
        return not self.reason

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON form: a value that is not finite (not simulated: NaN; a loop unstable at
        gain 1: a margin of -inf) is ``None``."""
        def num(value: float) -> float | None:
            return float(value) if math.isfinite(value) else None

        return {"label": self.label, "weights": self.weights.as_dict(), "spectral_radius": num(self.spectral_radius),
                "gain_margins_db": [num(m) for m in self.gain_margins_db], "peak_demand_v": num(self.peak_demand_v),
                "median_rms_m": num(self.median_rms_m), "peak_stroke_m": num(self.peak_stroke_m),
                "end_stop_steps": self.end_stop_steps, "n_cases": self.n_cases, "feasible": self.feasible,
                "reason": self.reason}

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> Candidate:
        """The inverse of :meth:`to_dict` (``None`` margins read back as -inf, other ``None`` as NaN).

        Raises
        ------
        ExperimentError
            A field missing or of the wrong type.
        """
        def num(value: Any, missing: float = math.nan) -> float:
            return missing if value is None else float(value)

        try:
            return cls(label=str(doc["label"]), weights=LqrWeights(**{k: float(v) for k, v in doc["weights"].items()}),
                       spectral_radius=num(doc["spectral_radius"]),
                       gain_margins_db=tuple(num(m, -math.inf) for m in doc["gain_margins_db"]),
                       peak_demand_v=num(doc["peak_demand_v"]), median_rms_m=num(doc["median_rms_m"]),
                       peak_stroke_m=num(doc["peak_stroke_m"]), end_stop_steps=int(doc["end_stop_steps"]),
                       reason=str(doc["reason"]), n_cases=int(doc.get("n_cases", 0)))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ExperimentError(f"pareto: a candidate of the screening file is malformed ({exc!r}): "
                                  f"{str(doc)[:120]}") from None


def design_checks(rig: RigParameters, weights: LqrWeights) -> tuple[float, list[float], str]:
    """Spectral radius, gain margins [dB] per input, and "" or why the design fails the limits."""
    from mmam_controller.controller import build_controller
    from mmam_controller.design import augment_with_integral

    try:
        ctrl = build_controller(rig, "mmam", weights)
    except DesignError as exc:
        return math.nan, [], f"design: {exc}"
    aug = augment_with_integral(ctrl.plant, "y")
    rho = float(ctrl.gain.lqr.spectral_radius)
    margins = input_gain_margins(aug.A, aug.B, ctrl.gain.lqr.K)
    if rho > SPECTRAL_RADIUS_MAX:
        return rho, margins, f"spectral radius {rho:.5f} > {SPECTRAL_RADIUS_MAX}"
    low = [f"{name} {m:.1f} dB" for name, m in zip(ctrl.plant.input_names, margins) if m < GAIN_MARGIN_DB]
    if low:
        return rho, margins, f"gain margin < {GAIN_MARGIN_DB:g} dB at {', '.join(low)}"
    return rho, margins, ""


def _voltage_demand(rig: RigParameters, weights: LqrWeights) -> float:
    from mmam_experiments.simulation import simulate_impulse

    run = simulate_impulse(rig, "mmam", weights, impulse_Ns=VOLTAGE_CHECK_IMPULSE_NS, duration_s=3.0, plant="linear")
    return max(run.metrics["peak_vm_demand_v"], run.metrics["peak_vb_demand_v"])


def sample_candidates(n: int, seed: int = 0) -> list[Candidate]:
    """The paper's and --tune's weights, then ``n`` seeded samples: half log-uniform over
    :data:`LOG_RANGES`, half log-normal around --tune's point (0.5 decades)."""
    rng = np.random.default_rng([seed, 15])
    out = [Candidate("paper", paper_weights("mmam")), Candidate("tune", TUNED_MMAM_WEIGHTS)]
    for i in range(n):
        if i % 2 == 0:
            values = {name: float(10.0 ** rng.uniform(*LOG_RANGES[name])) for name in FREE}
        else:
            values = {name: float(getattr(TUNED_MMAM_WEIGHTS, name) * 10.0 ** rng.normal(0.0, 0.5)) for name in FREE}
        out.append(Candidate(f"c{i:03d}", LqrWeights(q1=1.0, **values)))
    return out


def refine_candidates(front: Sequence[Candidate], n: int, seed: int, generation: int) -> list[Candidate]:
    """``n`` seeded log-normal perturbations (0.25 decades) of the front's points, in turn."""
    rng = np.random.default_rng([seed, 15, generation])
    out = []
    for i in range(n if front else 0):
        parent = front[i % len(front)].weights
        values = {name: float(getattr(parent, name) * 10.0 ** rng.normal(0.0, 0.25)) for name in FREE}
        out.append(Candidate(f"g{generation}c{i:03d}", LqrWeights(q1=1.0, **values)))
    return out


def pareto_front(candidates: Sequence[Candidate]) -> list[Candidate]:
    """The feasible candidates no other feasible one beats in both median rms and peak stroke."""
    ok = [c for c in candidates if c.feasible]
    front = [c for c in ok if not any(
        (o.median_rms_m <= c.median_rms_m and o.peak_stroke_m <= c.peak_stroke_m)
        and (o.median_rms_m < c.median_rms_m or o.peak_stroke_m < c.peak_stroke_m) for o in ok)]
    return sorted(front, key=lambda c: c.peak_stroke_m)


def pick(front: Sequence[Candidate], stroke_limit_m: float) -> Candidate:
    """Lowest median rms with peak stroke <= 90 % of the limit (:data:`STROKE_PICK_FRACTION`)."""
    within = [c for c in front if c.peak_stroke_m <= STROKE_PICK_FRACTION * stroke_limit_m]
    if not within:
        raise ExperimentError(f"pareto: no front point keeps the peak stroke within "
                              f"{STROKE_PICK_FRACTION * 100:.0f} % of the limit (front of {len(front)})")
    return min(within, key=lambda c: c.median_rms_m)


def near_front(candidates: Sequence[Candidate], tolerance: float = CONFIRM_TOLERANCE) -> list[Candidate]:
    """The feasible candidates no feasible other beats by more than ``tolerance`` in *both* objectives.

    ``c`` is left out when some feasible ``o`` has ``o.median_rms_m * (1 + tolerance) < c.median_rms_m``
    and ``o.peak_stroke_m * (1 + tolerance) < c.peak_stroke_m``. With ``tolerance = 0`` this is the
    front plus the points tied with it in one objective; it always contains :func:`pareto_front`.
    Sorted by peak stroke.
    """
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise ExperimentError(f"pareto: the near-front tolerance must be finite and >= 0, got {tolerance}")
    ok = [c for c in candidates if c.feasible]
    scale = 1.0 + tolerance
    near = [c for c in ok if not any(o.median_rms_m * scale < c.median_rms_m and o.peak_stroke_m * scale < c.peak_stroke_m
                                     for o in ok)]
    return sorted(near, key=lambda c: c.peak_stroke_m)


def _simulate(rig: RigParameters, candidates: Sequence[Candidate], n_cases: int, *, seed: int, jobs: int | None,
              progress: bool, duration_s: float) -> None:
    """The ensemble over the first ``n_cases`` cases: median rms, peak stroke, end-stop steps, and
    the stroke constraint's verdict (in place; a reason already set is kept)."""
    from mmam_experiments.ensemble import Variant, run_ensemble

    if not candidates:
        return
    variants = [Variant(c.label, "mmam", c.weights) for c in candidates]
    result = run_ensemble(variants, n_cases, seed=seed, jobs=jobs, duration_s=duration_s, progress=progress)
    for c in candidates:
        runs = result.metrics[c.label]
        c.median_rms_m = float(np.median([r["rms_y_m"] for r in runs]))
        c.peak_stroke_m = float(max(r["peak_stroke_m"] for r in runs))
        c.end_stop_steps = int(sum(r["end_stop_steps"] for r in runs))
        c.n_cases = n_cases
        if c.feasible and (c.peak_stroke_m > rig.stroke_limit or c.end_stop_steps):
            c.reason = (f"peak stroke {c.peak_stroke_m / INCH_M:.3f} in, {c.end_stop_steps} steps on a stop "
                        f"over {n_cases} cases")


def confirm(rig: RigParameters, candidates: Sequence[Candidate], n_cases: int, *,
            tolerance: float = CONFIRM_TOLERANCE, seed: int = 0, jobs: int | None = None, progress: bool = True,
            duration_s: float = 5.0, reuse: Sequence[Candidate] = ()) -> list[Candidate]:
    """Re-simulate :func:`near_front` of the screened ``candidates`` over ``n_cases`` cases.

    Returns new :class:`Candidate` objects (same labels, weights and design-check results; the
    ensemble's numbers and the stroke verdict from the ``n_cases`` cases), sorted by their
    screening peak stroke; the screened candidates are not changed. ``reuse``: candidates
    already confirmed (an earlier ``pareto.json``); one with the same label, weights and
    ``n_cases`` is taken as it is instead of simulated again (the runs are deterministic).
    """
    chosen = near_front(candidates, tolerance)
    known = {c.label: c for c in reuse if c.n_cases == n_cases}
    out, fresh = [], []
    for c in chosen:
        old = known.get(c.label)
        if old is not None and old.weights == c.weights:
            out.append(dataclasses.replace(old))
        else:
            out.append(dataclasses.replace(c, median_rms_m=math.nan, peak_stroke_m=math.nan, end_stop_steps=0,
                                           reason="", n_cases=0))
            fresh.append(out[-1])
    if progress:
        import sys

        print(f"pareto confirm: {len(out)} candidates (front and near it, {tolerance * 100:g} %) over {n_cases} cases, "
              f"{len(out) - len(fresh)} of them from the screening file", file=sys.stderr, flush=True)
    _simulate(rig, fresh, n_cases, seed=seed, jobs=jobs, progress=progress, duration_s=duration_s)
    return out


def _evaluate(rig: RigParameters, candidates: Sequence[Candidate], n_cases: int, *, seed: int, jobs: int | None,
              progress: bool, duration_s: float, label: str) -> None:
    """Design and voltage checks, then the ensemble of the candidates that pass (in place)."""
    from mmam_experiments.ensemble import Progress

    bar = Progress(len(candidates), f"pareto {label}: design checks", progress)
    for c in candidates:
        c.spectral_radius, margins, c.reason = design_checks(rig, c.weights)
        c.gain_margins_db = tuple(margins)
        if not c.reason:
            c.peak_demand_v = _voltage_demand(rig, c.weights)
            if c.peak_demand_v > min(rig.coil_command_limit, rig.base_command_limit):
                c.reason = f"command before the clip {c.peak_demand_v:.1f} V > 10 V at {VOLTAGE_CHECK_IMPULSE_NS} N s"
        bar.step()
    # The reference points are simulated whatever the checks say (they are marked on the plot).
    simulate = [c for c in candidates if c.feasible or c.label in ("paper", "tune")]
    _simulate(rig, simulate, n_cases, seed=seed, jobs=jobs, progress=progress, duration_s=duration_s)


def run_pareto(n_candidates: int = 40, n_cases: int = 12, *, seed: int = 0, jobs: int | None = None,
               progress: bool = True, duration_s: float = 5.0, generations: int = 1, confirm_cases: int = 0,
               confirm_tolerance: float = CONFIRM_TOLERANCE,
               screening: Sequence[Candidate] | None = None, reuse: Sequence[Candidate] = ()) -> dict[str, Any]:
    """Evaluate the candidates (module docstring), then ``generations - 1`` rounds of
    ``n_candidates / 2`` perturbations of the front; with ``confirm_cases`` > ``n_cases``, the
    confirmation stage (:func:`confirm`) decides the front and the pick.

    ``screening``: candidates already screened over ``n_cases`` cases (``--screening``; the
    search is skipped); ``reuse``: confirmed candidates of an earlier run (:func:`confirm`).
    Returns ``{"candidates", "screening_front", "screening_pick", "confirmed",
    "front", "pick", "pick_error", ...}``: ``front`` and ``pick`` are the confirmed ones when
    there is a confirmation, the screening's otherwise. When no confirmed front point keeps the
    stroke within 90 % of the limit, ``pick`` is None and ``pick_error`` says so (the caller
    still writes what was simulated).

    Raises
    ------
    ExperimentError
        Bad counts, or no *screened* front point within 90 % of the limit (the confirmation
        cannot find one then: a candidate's peak stroke over more cases is never lower).
    """
    if n_candidates < 0 or n_cases < 1 or generations < 1:
        raise ExperimentError(f"pareto: needs candidates >= 0, cases >= 1, generations >= 1, got "
                              f"{n_candidates}, {n_cases}, {generations}")
    if confirm_cases and confirm_cases <= n_cases:
        raise ExperimentError(f"pareto: the confirmation needs more cases than the screening, got "
                              f"{confirm_cases} <= {n_cases}")
    rig = load_rig_parameters()
    kwargs: dict[str, Any] = {"seed": seed, "jobs": jobs, "progress": progress, "duration_s": duration_s}
    if screening is not None:
        candidates = list(screening)
    else:
        candidates = sample_candidates(n_candidates, seed)
        _evaluate(rig, candidates, n_cases, label="1", **kwargs)
        for gen in range(2, generations + 1):
            more = refine_candidates(pareto_front(candidates), max(1, n_candidates // 2), seed, gen)
            _evaluate(rig, more, n_cases, label=str(gen), **kwargs)
            candidates += more
    front = pareto_front(candidates)
    screening_pick = pick(front, rig.stroke_limit)
    confirmed: list[Candidate] = []
    final_front: list[Candidate] = front
    final_pick: Candidate | None = screening_pick
    pick_error = ""
    if confirm_cases:
        confirmed = confirm(rig, candidates, confirm_cases, tolerance=confirm_tolerance, reuse=reuse, **kwargs)
        final_front = pareto_front(confirmed)
        try:
            final_pick = pick(final_front, rig.stroke_limit)
        except ExperimentError as exc:
            final_pick, pick_error = None, f"{exc} after the confirmation over {confirm_cases} cases"
    return {"candidates": candidates, "screening_front": front, "screening_pick": screening_pick,
            "confirmed": confirmed, "front": final_front, "pick": final_pick, "pick_error": pick_error,
            "n_cases": n_cases,
            "confirm_cases": confirm_cases, "confirm_tolerance": confirm_tolerance, "seed": seed,
            "stroke_limit_m": rig.stroke_limit, "generations": generations}


def load_screening(path: str | Path) -> dict[str, Any]:
    """The candidates, cases, seed and generations of an earlier ``pareto.json`` (``--screening``),
    and the candidates it confirmed (reused where the new confirmation needs them).

    Raises
    ------
    ExperimentError
        The file cannot be read, is not JSON, or lacks a field.
    """
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        out: dict[str, Any] = {"candidates": [Candidate.from_dict(c) for c in doc["candidates"]],
                               "n_cases": int(doc["n_cases"]),
               "seed": int(doc["seed"]), "generations": int(doc["generations"]),
               "n_candidates": int(doc.get("n_candidates", 0)),
                               "confirmed": [Candidate.from_dict(c) for c in doc.get("confirmed", [])]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ExperimentError(f"pareto: --screening {path}: cannot be read as a pareto.json ({exc!r})") from None
    if not out["candidates"] or out["n_cases"] < 1:
        raise ExperimentError(f"pareto: --screening {path}: no candidates, or no cases")
    return out


def default_parameter_file() -> Path:
    """``config/lqr_pareto.yaml``: the committed pick (``mode: lqr_pareto``)."""
    return default_config_dir() / "lqr_pareto.yaml"


def write_parameter_file(path: str | Path, chosen: Candidate, note: str) -> None:
    """The controller's parameter file of the pick (ROS 2 params-file format)."""
    doc = {"controller": {"ros__parameters": {"mode": "lqr_pareto", "weight_units": "paper",
                                              **chosen.weights.as_dict()}}}
    header = "".join(f"# {line}\n" for line in note.splitlines())
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(header + yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")


def plot_front(result: dict[str, Any], path: str | Path) -> None:
    """Candidates (median rms vs peak stroke), the front, the pick, paper and --tune; with a
    confirmation, the screening's points in grey and the confirmed ones over them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    inch = 1.0 / INCH_M
    fig, ax = plt.subplots(figsize=(7, 5))
    confirmed = result.get("confirmed") or []
    screen = f" ({result['n_cases']} cases)" if confirmed else ""
    sim = [c for c in result["candidates"] if math.isfinite(c.median_rms_m)]
    ok = [c for c in sim if c.feasible]
    bad = [c for c in sim if not c.feasible]
    ax.scatter([c.peak_stroke_m * inch for c in ok], [c.median_rms_m * inch for c in ok], s=14, c="0.5",
               label="feasible candidates" + screen)
    ax.scatter([c.peak_stroke_m * inch for c in bad], [c.median_rms_m * inch for c in bad], s=14, marker="x",
               c="0.75", label="infeasible (simulated)" + screen)
    if confirmed:
        sf = result["screening_front"]
        ax.plot([c.peak_stroke_m * inch for c in sf], [c.median_rms_m * inch for c in sf], ".-", c="0.6",
                label=f"front over {result['n_cases']} cases")
        cok = [c for c in confirmed if c.feasible]
        cbad = [c for c in confirmed if not c.feasible]
        ax.scatter([c.peak_stroke_m * inch for c in cok], [c.median_rms_m * inch for c in cok], s=22, c="tab:green",
                   label=f"confirmed over {result['confirm_cases']} cases")
        ax.scatter([c.peak_stroke_m * inch for c in cbad], [c.median_rms_m * inch for c in cbad], s=22, marker="x",
                   c="tab:orange", label=f"infeasible over {result['confirm_cases']} cases")
    front = result["front"]
    ax.plot([c.peak_stroke_m * inch for c in front], [c.median_rms_m * inch for c in front], "b.-",
            label="Pareto front" + (f" ({result['confirm_cases']} cases)" if confirmed else ""))
    chosen = result["pick"]
    if chosen is not None:
        ax.plot(chosen.peak_stroke_m * inch, chosen.median_rms_m * inch, "r*", ms=14, label="pick (lqr_pareto)")
    for c in sim:
        if c.label in ("paper", "tune"):
            ax.plot(c.peak_stroke_m * inch, c.median_rms_m * inch, "s" if c.label == "paper" else "D", ms=8,
                    label=("paper weights" if c.label == "paper" else "--tune weights") + screen)
    limit = result["stroke_limit_m"] * inch
    ax.axvline(limit, color="r", ls=":", lw=0.8, label="stroke limit 0.18 in")
    ax.axvline(STROKE_PICK_FRACTION * limit, color="r", ls="--", lw=0.8, label="90 % of the limit")
    ax.set_xlabel("peak stroke over the cases [in]")
    ax.set_ylabel("median rms y [in]")
    title = (f"LQR weights (mmam): {len(result['candidates'])} candidates, {result['n_cases']} cases each, "
             f"{result['generations']} generation(s)")
    if confirmed:
        title += f"\n{len(confirmed)} confirmed over {result['confirm_cases']} cases"
    ax.set_title(title, fontsize=9)
    from mmam_experiments.analysis import save_figure

    save_figure(fig, path, legend_ax=ax)


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="pareto_tune", description=__doc__.split("\n\n")[0])
    parser.add_argument("--candidates", type=number_in(1, 10_000, integer=True), default=40,
                        help="sampled weight sets (plus paper and --tune); [1, 10000] (40)")
    parser.add_argument("--cases", type=number_in(1, 10_000, integer=True), default=12,
                        help="screening: ensemble cases per candidate; [1, 10000] (12)")
    parser.add_argument("--generations", type=number_in(1, 100, integer=True), default=1,
                        help="rounds: the first samples, then refinements of the front; [1, 100] (1)")
    parser.add_argument("--confirm-cases", type=number_in(0, 10_000, integer=True), default=0,
                        help="re-simulate the front and the candidates near it over this many cases (more than "
                             "--cases) and pick on those; 0: no confirmation; [0, 10000] (0)")
    parser.add_argument("--confirm-tolerance", type=number_in(0.0, 1.0), default=CONFIRM_TOLERANCE,
                        help="relative margin of 'near the front' in both objectives; "
                             f"[0, 1] ({CONFIRM_TOLERANCE:g})")
    parser.add_argument("--screening", metavar="PARETO_JSON", default=None,
                        help="reuse the candidates of an earlier run's pareto.json (its cases, seed and generations) "
                             "instead of searching, and the candidates it confirmed; with --confirm-cases")
    parser.add_argument("--seed", type=number_in(0, MAX_SEED, integer=True), default=0, help=f"[0, {MAX_SEED}] (0)")
    parser.add_argument("--jobs", type=number_in(1, MAX_JOBS, integer=True), default=None,
                        help=f"worker processes; [1, {MAX_JOBS}] (default: all cores)")
    parser.add_argument("--out", default="output/pareto", help="directory: lqr_pareto.yaml, pareto.png, pareto.json")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser


def _command_line(args: argparse.Namespace) -> str:
    if args.screening:
        text = f"pareto_tune --screening {args.screening}"
    else:
        text = (f"pareto_tune --candidates {args.candidates} --cases {args.cases} --generations {args.generations} "
                f"--seed {args.seed}")
    if args.confirm_cases:
        text += f" --confirm-cases {args.confirm_cases} --confirm-tolerance {args.confirm_tolerance:g}"
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``pareto_tune``."""
    args = build_parser().parse_args(argv)
    try:
        started = time.monotonic()
        kwargs: dict[str, Any] = {"n_candidates": args.candidates, "n_cases": args.cases, "seed": args.seed,
                                  "generations": args.generations}
        screening, reuse = None, []
        if args.screening:
            if not args.confirm_cases:
                return fail("pareto: --screening only makes sense with --confirm-cases")
            loaded = load_screening(args.screening)
            screening, reuse = loaded["candidates"], loaded["confirmed"]
            kwargs = {"n_candidates": loaded["n_candidates"], "n_cases": loaded["n_cases"], "seed": loaded["seed"],
                      "generations": loaded["generations"]}
        result = run_pareto(jobs=args.jobs, progress=not args.quiet, confirm_cases=args.confirm_cases,
                            confirm_tolerance=args.confirm_tolerance, screening=screening, reuse=reuse, **kwargs)
        out = Path(args.out)
        chosen = result["pick"]
        out.mkdir(parents=True, exist_ok=True)
        plot_front(result, out / "pareto.png")

        def dicts(cands: Sequence[Candidate]) -> list[dict[str, Any]]:
            return [c.to_dict() for c in cands]

        doc = {"pick": chosen.to_dict() if chosen else None, "pick_error": result["pick_error"],
               "front": dicts(result["front"]), "screening_pick": result["screening_pick"].to_dict(),
               "screening_front": dicts(result["screening_front"]), "confirmed": dicts(result["confirmed"]),
               "candidates": dicts(result["candidates"]), "n_cases": kwargs["n_cases"],
               "n_candidates": kwargs["n_candidates"], "confirm_cases": args.confirm_cases,
               "confirm_tolerance": args.confirm_tolerance, "seed": kwargs["seed"],
               "generations": kwargs["generations"], "command": _command_line(args),
               "elapsed_s": time.monotonic() - started}
        (out / "pareto.json").write_text(json_text(doc, indent=2), encoding="utf-8")
        if chosen is None:
            return fail(f"{result['pick_error']}; every result is in {out / 'pareto.json'}")
        n_stage = args.confirm_cases or kwargs["n_cases"]
        note = (f"{_command_line(args)}: the pick (median rms {chosen.median_rms_m / INCH_M:.4f} in, "
                f"peak stroke {chosen.peak_stroke_m / INCH_M:.4f} in over {n_stage} cases)\n"
                "scripts/ros2run mmam_controller controller --ros-args --params-file THIS_FILE")
        write_parameter_file(out / "lqr_pareto.yaml", chosen, note)
        if args.json:
            if print_json(doc, "pareto_tune"):
                return 1
        else:
            inch = 1.0 / INCH_M
            n_ok = sum(c.feasible for c in result["candidates"])
            print(f"pareto: {len(result['candidates'])} candidates, {n_ok} feasible over {kwargs['n_cases']} cases, "
                  f"front of {len(result['screening_front'])}")
            for c in result["screening_front"]:
                print(f"  {c.label}: median rms {c.median_rms_m * inch:.4f} in, peak stroke {c.peak_stroke_m * inch:.4f} in, "
                      f"{c.weights.as_dict()}")
            if result["confirmed"]:
                screened = {c.label: c for c in result["candidates"]}
                print(f"confirmation over {args.confirm_cases} cases: {len(result['confirmed'])} candidates "
                      f"(front and within {args.confirm_tolerance * 100:g} % of it), front of {len(result['front'])}")
                for c in result["confirmed"]:
                    s0 = screened[c.label]
                    mark = "front" if c in result["front"] else ("infeasible: " + c.reason if c.reason else "")
                    print(f"  {c.label}: median rms {c.median_rms_m * inch:.4f} in (screening {s0.median_rms_m * inch:.4f}), "
                          f"peak stroke {c.peak_stroke_m * inch:.4f} in ({s0.peak_stroke_m * inch:.4f}) {mark}")
            print(f"pick {chosen.label}: {chosen.weights.as_dict()} -> {out / 'lqr_pareto.yaml'}, plot {out / 'pareto.png'}")
        return 0
    except (ExperimentError, ParameterError, OSError) as exc:
        return fail(str(exc))
