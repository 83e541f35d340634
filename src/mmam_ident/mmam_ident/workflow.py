"""The Section 4 workflow on one record: fit models, evaluate, choose, match to physics, plot.

Pure (numpy/scipy; matplotlib with the Agg backend only when plotting). The record is split
as in the paper: estimation on the first ``estimation_s`` (2 s = 1000 samples), validation on
the rest (2-8 s). Every model is simulated from the start of the record (the rig is at rest
there, so zero initial conditions are right) and scored on the validation part, which
avoids the initial-condition transient the paper's Figs. 9-14 show at 2 s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mmam_common.plotting import pyplot
from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_common.rig.validation import RenamedAttribute, renamed_keywords
from mmam_ident.greybox import FREE_PARAMETERS, STRUCTURES, refine_on_rig_model, simulate_rig_model
from mmam_ident.models import MODEL_KINDS, IdentificationError, PolynomialModel, fit_model, fit_percent
from mmam_ident.physical import PhysicalEstimate, actuator_parameters, base_parameters

__all__ = [
    "EXPERIMENTS",
    "STRUCTURE_MARGIN_PERCENT",
    "TIE_MARGIN_PERCENT",
    "IdentificationResult",
    "ModelEvaluation",
    "StructureFit",
    "choose_model",
    "identify_record",
    "plot_evaluations",
]

EXPERIMENTS = ("actuator", "base")

TIE_MARGIN_PERCENT = 0.5
"""Models whose validation simulation fits are within this of the best are a tie [% points];
the one with the fewest parameters wins (OE over ARMAX at the same orders). Measured: over 50
noise seeds of the bench experiment the OE fit's own spread is 0.1-0.2 points, and ARMAX and
OE differed by 0.001 points on the slide-held bag (docs/identification.md): a choice made on
such a difference is noise, the simpler model is the honest one."""

STRUCTURE_MARGIN_PERCENT = 2.0
"""A physical structure explains a record when its validation simulation fit is at least the
best black-box fit minus this [% points]. Measured: the right structure comes within 0.3
points of (or above) the best black-box fit on every bag here; a wrong one falls 25-50 points
below it (the bench bag through the slide-held model: 49 % against 98 %)."""

_TITLES = {"actuator": "MMAM actuator", "base": "slide base mechanism"}
_OUTPUT_LABELS = {"actuator": "proof-mass stroke [mm]", "base": "slide position X [mm]"}


@dataclasses.dataclass(frozen=True)
class ModelEvaluation:
    """One fitted model and its fits [%].

    Attributes
    ----------
    model : PolynomialModel
    simulation_fit, prediction_fit : float
        Validation-part fits of the simulated output and of the one-step prediction [%].
    estimation_simulation_fit : float
        The simulation fit on the estimation part [%].
    simulated : ndarray, shape (N,)
        Simulated output over the whole record.
    """

    model: PolynomialModel
    simulation_fit: float
    prediction_fit: float
    estimation_simulation_fit: float
    simulated: FloatArray

    def to_dict(self) -> dict[str, Any]:
        d = self.model.to_dict()
        d["fit_percent"] = {
            "validation_simulation": self.simulation_fit,
            "validation_one_step_prediction": self.prediction_fit,
            "estimation_simulation": self.estimation_simulation_fit,
        }
        return d


@dataclasses.dataclass(frozen=True)
class StructureFit:
    """The physical parameters fitted through one structure, and how well they explain the data.

    Attributes
    ----------
    structure : str
        One of ``greybox.STRUCTURES``.
    estimate : PhysicalEstimate or None
        None when the fit failed (``error`` says why).
    fit : float or None
        Validation simulation fit [%].
    error : str or None
    """

    structure: str
    estimate: PhysicalEstimate | None
    fit: float | None
    error: str | None = None

    def to_dict(self, rig_document: Mapping[str, Any] | None = None) -> dict[str, Any]:
        return {
            "validation_simulation_fit": self.fit,
            "error": self.error,
            **({} if self.estimate is None else self.estimate.to_dict(rig_document)),
        }


@dataclasses.dataclass(frozen=True)
class IdentificationResult:
    """Everything :func:`identify_record` found.

    Attributes
    ----------
    experiment : str
    evaluations : dict of str to ModelEvaluation
    chosen : str
        The kind with the best validation simulation fit.
    physical : PhysicalEstimate or None
        Physical parameters matched to the chosen model, corrected Eq. 20 or Eqs. 10-11
        (None if ``rig`` was not given or the match failed; ``physical_error`` says why).
    rig_model : PhysicalEstimate or None
        The grey-box refinement through the full plant model (``greybox``), started from
        ``physical``; None unless requested (``rig_model_error`` says why if it failed).
    rig_model_fit : float or None
        Its validation simulation fit [%].
    n_estimation, n_validation : int
        Sample counts.
    """

    experiment: str
    u: FloatArray
    y: FloatArray
    sample_time_s: float
    evaluations: dict[str, ModelEvaluation]
    chosen: str
    physical: PhysicalEstimate | None
    physical_error: str | None
    n_estimation: int
    n_validation: int
    structures: dict[str, StructureFit] = dataclasses.field(default_factory=dict)
    chosen_structure: str | None = None
    structure_error: str | None = None


    sample_time = RenamedAttribute("sample_time_s")
    """Deprecated: :attr:`sample_time_s`."""

    @property
    def rig_model(self) -> PhysicalEstimate | None:
        """The physical parameters of the chosen structure (None when none explains the data)."""
        return None if self.chosen_structure is None else self.structures[self.chosen_structure].estimate

    @property
    def rig_model_fit(self) -> float | None:
        return None if self.chosen_structure is None else self.structures[self.chosen_structure].fit

    @property
    def rig_model_error(self) -> str | None:
        return self.structure_error

    def to_dict(self, rig_document: Mapping[str, Any] | None = None) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "sample_time_s": self.sample_time_s,
            "n_samples": int(self.u.size),
            "estimation_samples": self.n_estimation,
            "validation_samples": self.n_validation,
            "models": {kind: ev.to_dict() for kind, ev in self.evaluations.items()},
            "chosen_model": self.chosen,
            "chosen_by": f"best validation simulation fit; within {TIE_MARGIN_PERCENT:g} points, the fewest parameters",
            "physical": None if self.physical is None else self.physical.to_dict(rig_document),
            "physical_error": self.physical_error,
            "physical_rig_model": None if self.rig_model is None else {
                **self.rig_model.to_dict(rig_document),
                "validation_simulation_fit": self.rig_model_fit,
                "structure": self.chosen_structure,
            },
            "physical_rig_model_error": self.rig_model_error,
            "structures": {name: fit.to_dict(rig_document) for name, fit in self.structures.items()},
            "chosen_structure": self.chosen_structure,
            "structure_margin_percent": STRUCTURE_MARGIN_PERCENT,
        }


@renamed_keywords(sample_time="sample_time_s")
def identify_record(
    u: ArrayLike,
    y: ArrayLike,
    sample_time_s: float,
    experiment: str = "actuator",
    kinds: Sequence[str] = MODEL_KINDS,
    na: int = 2,
    nb: int = 2,
    nk: int = 1,
    estimation_s: float = 2.0,
    rig: RigParameters | None = None,
    refine: bool | Sequence[str] = False,
) -> IdentificationResult:
    """Fit ``kinds`` on the estimation part, evaluate on the validation part, match physics.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Aligned input [V] and output [m] from rest (see ``records.Record``).
    sample_time_s : float
        T [s].
    experiment : {"actuator", "base"}
        Selects the physical match (corrected Eq. 20, or Eqs. 10-11).
    kinds : sequence of str
        Models to fit, among ``"arx"``, ``"armax"``, ``"oe"``.
    na, nb, nk : int
        Orders (Eq. 21: 2, 2, 1).
    estimation_s : float
        Length of the estimation part [s] (2 s in the paper).
    rig : RigParameters, optional
        Known parameters for the physical match; skipped when None.
    refine : bool or sequence of str
        Also fit the physical parameters through the plant's linear model (``greybox``; needs
        ``rig``) for these structures (``greybox.STRUCTURES``; True: all of the experiment's),
        and keep the one whose fit comes within :data:`STRUCTURE_MARGIN_PERCENT` of the best
        black-box fit (``chosen_structure``; None, with ``structure_error``, if none does).

    Raises
    ------
    IdentificationError
        For bad data (see ``models.check_record``), an unknown experiment or model, or a
        validation part too short (fewer than 10 samples).
    """
    if experiment not in EXPERIMENTS:
        raise IdentificationError(f"experiment: unknown {experiment!r}; use one of {', '.join(EXPERIMENTS)}")
    kinds = list(dict.fromkeys(kinds))
    if not kinds:
        raise IdentificationError("model: no model kind requested")
    for kind in kinds:
        if kind not in MODEL_KINDS:
            raise IdentificationError(f"model: unknown kind {kind!r}; use one of {', '.join(MODEL_KINDS)}")
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise IdentificationError(f"data: input and output must be 1-D of equal length, got {u.shape} and {y.shape}")
    if not (estimation_s > 0):
        raise IdentificationError(f"estimation: length must be > 0 s, got {estimation_s!r}")
    n_est = int(round(estimation_s / sample_time_s))
    n_val = u.size - n_est
    if n_val < 10:
        raise IdentificationError(
            f"data: {u.size} samples ({u.size * sample_time_s:.3f} s) leave no validation data after "
            f"the {estimation_s:g} s estimation part"
        )
    for name, arr in (("input", u), ("output", y)):
        if not np.all(np.isfinite(arr)):
            raise IdentificationError(f"data: the {name} has {np.count_nonzero(~np.isfinite(arr))} non-finite (NaN/inf) samples")
    evaluations = {}
    for kind in kinds:
        model = fit_model(kind, u[:n_est], y[:n_est], na, nb, nk, sample_time_s)
        simulated = model.simulate(u)
        predicted = model.predict(u, y)
        evaluations[kind] = ModelEvaluation(
            model=model,
            simulation_fit=fit_percent(y[n_est:], simulated[n_est:]),
            prediction_fit=fit_percent(y[n_est:], predicted[n_est:]),
            estimation_simulation_fit=fit_percent(y[:n_est], simulated[:n_est]),
            simulated=simulated,
        )
    chosen = choose_model(evaluations)
    physical, error = None, None
    if rig is not None:
        match = actuator_parameters if experiment == "actuator" else base_parameters
        try:
            physical = match(evaluations[chosen].model, rig)
        except IdentificationError as exc:
            error = str(exc)
    structures: dict[str, StructureFit] = {}
    chosen_structure, structure_error = None, None
    wanted = (STRUCTURES[experiment] if refine is True else tuple(refine or ())) if rig is not None else ()
    if wanted:
        start = physical.values if physical is not None else {n: getattr(rig, n) for n in FREE_PARAMETERS[experiment]}
        assert rig is not None
        for structure in wanted:
            try:
                estimate = refine_on_rig_model(u[:n_est], y[:n_est], rig, experiment, sample_time_s, start,
                                               structure=structure)
                trial = rig.replace(**{k: v for k, v in estimate.values.items() if k != "c"})
                simulated_fit = fit_percent(y[n_est:], simulate_rig_model(trial, experiment, u, sample_time_s,
                                                                          structure=structure)[n_est:])
                structures[structure] = StructureFit(structure, estimate, simulated_fit)
            except IdentificationError as exc:
                structures[structure] = StructureFit(structure, None, None, str(exc))
        fitted = {k: f for k, f in structures.items() if f.fit is not None}
        best_black_box = max(ev.simulation_fit for ev in evaluations.values())
        if fitted:
            best = max(fitted, key=lambda k: fitted[k].fit or -math.inf)
            if (fitted[best].fit or -math.inf) >= best_black_box - STRUCTURE_MARGIN_PERCENT:
                chosen_structure = best
        if chosen_structure is None:
            fits = ", ".join(f"{k} {f.fit:.1f} %" if f.fit is not None else f"{k} failed ({f.error})"
                             for k, f in structures.items())
            structure_error = (f"no physical structure explains the data: {fits}, against the best black-box "
                               f"fit {best_black_box:.1f} % (a structure must come within {STRUCTURE_MARGIN_PERCENT:g} "
                               "points)")
    return IdentificationResult(
        experiment, u, y, float(sample_time_s), evaluations, chosen, physical, error, n_est, n_val,
        structures, chosen_structure, structure_error,
    )


def choose_model(evaluations: Mapping[str, ModelEvaluation]) -> str:
    """The best validation simulation fit; within :data:`TIE_MARGIN_PERCENT`, the fewest parameters.

    Among models whose fits are within the margin of the best, the one with the fewest free
    parameters (then the better fit) is chosen.
    """
    best = max(ev.simulation_fit for ev in evaluations.values())
    tied = [k for k, ev in evaluations.items() if ev.simulation_fit >= best - TIE_MARGIN_PERCENT]
    return min(tied, key=lambda k: (len(evaluations[k].model.parameter_names), -evaluations[k].simulation_fit))


def plot_evaluations(result: IdentificationResult, directory: str | Path) -> list[Path]:
    """One PNG per model: measured vs simulated output on the validation part (Figs. 9-14).

    Returns
    -------
    list of Path
        The files written, ``<directory>/<experiment>_<kind>.png``.
    """
    plt = pyplot()

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    t = np.arange(result.u.size) * result.sample_time_s
    val = slice(result.n_estimation, None)
    files = []
    for kind, ev in result.evaluations.items():
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t[val], result.y[val] * 1e3, "k-", lw=0.8, label="measured")
        ax.plot(t[val], ev.simulated[val] * 1e3, "r--", lw=0.8, label=f"{kind.upper()} simulated")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(_OUTPUT_LABELS[result.experiment])
        ax.set_title(
            f"{kind.upper()} model evaluation for {_TITLES[result.experiment]}: "
            f"simulation fit {ev.simulation_fit:.1f} %, one-step fit {ev.prediction_fit:.1f} %"
            + ("  (chosen)" if kind == result.chosen else ""),
            fontsize=9,
        )
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        path = directory / f"{result.experiment}_{kind}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files
