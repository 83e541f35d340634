"""``pareto_tune``'s files: an earlier run's ``pareto.json`` read back (``--screening``), the
controller parameter file of the pick, and the plot of the candidates and the front."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import yaml

from mmam_common.plotting import pyplot
from mmam_common.rig.params import default_config_dir
from mmam_common.rig.units import INCH_M
from mmam_experiments.analysis import save_figure
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.pareto import STROKE_PICK_FRACTION, Candidate

__all__ = ["default_parameter_file", "load_screening", "plot_front", "write_parameter_file"]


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
    doc = {"controller": {"ros__parameters": {"mode": "lqr_pareto", "weight_units": chosen.weights.units,
                                              **chosen.weights.as_dict()}}}
    header = "".join(f"# {line}\n" for line in note.splitlines())
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(header + yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")


def plot_front(result: dict[str, Any], path: str | Path) -> None:
    """Candidates (median rms vs peak stroke), the front, the pick, paper and --tune; with a
    confirmation, the screening's points in grey and the confirmed ones over them."""
    plt = pyplot()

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
    save_figure(fig, path, legend_ax=ax)
