"""The Section 4 workflow on one record: fit models, evaluate, choose, match to physics, plot.

Pure (numpy/scipy; matplotlib with the Agg backend only when plotting). The record is split
as in the seed: estimation on the first ``estimation_s`` (2 s = 1000 samples), validation on
the rest (2-8 s). Every model is simulated from the start of the record (the rig is at rest
there, so zero initial conditions are right) and scored on the validation part, which
avoids the initial-condition transient the seed's Figs. 9-14 show at 2 s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mmam_common.params import RigParameters
from mmam_ident.greybox import FREE_PARAMETERS, refine_on_rig_model, simulate_rig_model
from mmam_ident.models import MODEL_KINDS, IdentificationError, PolynomialModel, fit_model, fit_percent
from mmam_ident.physical import PhysicalEstimate, actuator_parameters, base_parameters

__all__ = ["ModelEvaluation", "IdentificationResult", "identify_record", "plot_evaluations", "EXPERIMENTS"]

EXPERIMENTS = ("actuator", "base")

_TITLES = {"actuator": "MMAM actuator", "base": "slide base mechanism"}
_OUTPUT_LABELS = {"actuator": "proof-mass stroke [mm]", "base": "slide position X [mm]"}

FloatArray: TypeAlias = NDArray[np.float64]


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
    sample_time: float
    evaluations: dict[str, ModelEvaluation]
    chosen: str
    physical: PhysicalEstimate | None
    physical_error: str | None
    n_estimation: int
    n_validation: int
    rig_model: PhysicalEstimate | None = None
    rig_model_error: str | None = None
    rig_model_fit: float | None = None

    def to_dict(self, rig_document: Mapping[str, Any] | None = None) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "sample_time_s": self.sample_time,
            "n_samples": int(self.u.size),
            "estimation_samples": self.n_estimation,
            "validation_samples": self.n_validation,
            "models": {kind: ev.to_dict() for kind, ev in self.evaluations.items()},
            "chosen_model": self.chosen,
            "chosen_by": "best validation simulation fit",
            "physical": None if self.physical is None else self.physical.to_dict(rig_document),
            "physical_error": self.physical_error,
            "physical_rig_model": None if self.rig_model is None else {
                **self.rig_model.to_dict(rig_document),
                "validation_simulation_fit": self.rig_model_fit,
            },
            "physical_rig_model_error": self.rig_model_error,
        }


def identify_record(
    u: ArrayLike,
    y: ArrayLike,
    sample_time: float,
    experiment: str = "actuator",
    kinds: Sequence[str] = MODEL_KINDS,
    na: int = 2,
    nb: int = 2,
    nk: int = 1,
    estimation_s: float = 2.0,
    rig: RigParameters | None = None,
    refine: bool = False,
) -> IdentificationResult:
    """Fit ``kinds`` on the estimation part, evaluate on the validation part, match physics.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Aligned input [V] and output [m] from rest (see ``records.Record``).
    sample_time : float
        T [s].
    experiment : {"actuator", "base"}
        Selects the physical match (corrected Eq. 20, or Eqs. 10-11).
    kinds : sequence of str
        Models to fit, among ``"arx"``, ``"armax"``, ``"oe"``.
    na, nb, nk : int
        Orders (Eq. 21: 2, 2, 1).
    estimation_s : float
        Length of the estimation part [s] (2 s in the seed).
    rig : RigParameters, optional
        Known parameters for the physical match; skipped when None.
    refine : bool
        Also fit the physical parameters through the full plant model (``greybox``; needs
        ``rig``), which accounts for the flexible beam that Eq. 20 leaves out.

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
    n_est = int(round(estimation_s / sample_time))
    n_val = u.size - n_est
    if n_val < 10:
        raise IdentificationError(
            f"data: {u.size} samples ({u.size * sample_time:.3f} s) leave no validation data after "
            f"the {estimation_s:g} s estimation part"
        )
    for name, arr in (("input", u), ("output", y)):
        if not np.all(np.isfinite(arr)):
            raise IdentificationError(f"data: the {name} has {np.count_nonzero(~np.isfinite(arr))} non-finite (NaN/inf) samples")
    evaluations = {}
    for kind in kinds:
        model = fit_model(kind, u[:n_est], y[:n_est], na, nb, nk, sample_time)
        simulated = model.simulate(u)
        predicted = model.predict(u, y)
        evaluations[kind] = ModelEvaluation(
            model=model,
            simulation_fit=fit_percent(y[n_est:], simulated[n_est:]),
            prediction_fit=fit_percent(y[n_est:], predicted[n_est:]),
            estimation_simulation_fit=fit_percent(y[:n_est], simulated[:n_est]),
            simulated=simulated,
        )
    chosen = max(evaluations, key=lambda k: evaluations[k].simulation_fit)
    physical, error = None, None
    if rig is not None:
        match = actuator_parameters if experiment == "actuator" else base_parameters
        try:
            physical = match(evaluations[chosen].model, rig)
        except IdentificationError as exc:
            error = str(exc)
    refined, refined_error, refined_fit = None, None, None
    if refine and rig is not None:
        start = physical.values if physical is not None else {n: getattr(rig, n) for n in FREE_PARAMETERS[experiment]}
        try:
            refined = refine_on_rig_model(u[:n_est], y[:n_est], rig, experiment, sample_time, start)
            trial = rig.replace(**refined.values)
            refined_fit = fit_percent(y[n_est:], simulate_rig_model(trial, experiment, u, sample_time)[n_est:])
        except IdentificationError as exc:
            refined_error = str(exc)
    return IdentificationResult(
        experiment, u, y, float(sample_time), evaluations, chosen, physical, error, n_est, n_val,
        refined, refined_error, refined_fit,
    )


def plot_evaluations(result: IdentificationResult, directory: str | Path) -> list[Path]:
    """One PNG per model: measured vs simulated output on the validation part (Figs. 9-14).

    Returns
    -------
    list of Path
        The files written, ``<directory>/<experiment>_<kind>.png``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    t = np.arange(result.u.size) * result.sample_time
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
