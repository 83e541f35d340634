"""Grey-box refinement: fit the physical parameters through the plant's full linear model.

Pure (numpy/scipy and the pure plant core ``mmam_plant_sim.model``, no rclpy).

Why: the corrected Eq. 20 holds for a proof mass in a rigidly held housing. On the paper's
Fig. 8 rig as this project models it, only the slide is held (``hold_base``): the beam tip
that carries the actuator still bends, and its first mode (about 1.5 Hz with the tip
masses) lies close to the actuator resonance (about 3 Hz), so the stroke response is of
fourth order and a second-order match (``physical.actuator_parameters``) is biased. Likewise
the base sees the flexible beam as its load (Eq. 11), which the rigid-load match of
``physical.base_parameters`` ignores. Here the unknown parameters (actuator: K_t1 = K_e1,
K_1, B_1; base: J, B_2) are fitted by output error on the estimation data through
``build_linear_model`` (beam modes, actuator, slide), starting from the black-box match.
Uncertainties come from the Jacobian of the residuals (the same delta method as PEM).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_common.rig.validation import ParameterError, renamed_keywords
from mmam_ident.models import IdentificationError, check_record
from mmam_ident.physical import ContinuousModel, PhysicalEstimate
from mmam_plant_sim.model import build_linear_model, discretize

__all__ = ["refine_on_rig_model", "simulate_rig_model", "FREE_PARAMETERS", "STRUCTURES"]

FREE_PARAMETERS = {"actuator": ("Kt1", "K1", "B1"), "base": ("J", "B2")}
"""Parameters fitted per experiment (the actuator's Ke1 follows Kt1: Ke1 = Kt1 in SI)."""

STRUCTURES = {"actuator": ("fixed_mount", "slide_held"), "base": ("rig",)}
"""The physical structures each experiment can have been run on (docs/identification.md):

``fixed_mount``
    The actuator housing on a fixed mount: Eq. 20 exactly (``build_linear_model(hold_housing=True)``).
``slide_held``
    Only the slide held: the beam tip carrying the housing bends (``hold_base=True``).
``rig``
    The whole rig, the beam a flexible load on the slide (the base experiment).

A bag carries no hint of the mount; ``identify`` fits each and keeps the one the data support."""

_CHANNELS = {"actuator": ("V_m", "s"), "base": ("V_b", "X")}


def _rig_with(rig: RigParameters, experiment: str, values: dict[str, float]) -> RigParameters:
    changes = dict(values)
    if experiment == "actuator":
        changes["Ke1"] = changes["Kt1"]
    return rig.replace(**changes)


@renamed_keywords(sample_time="sample_time_s")
def simulate_rig_model(
    rig: RigParameters, experiment: str, u: FloatArray, sample_time_s: float, n_modes: int = 3,
    structure: str | None = None,
) -> FloatArray:
    """Output of the plant's linear model from rest: stroke s [m] (actuator) or slide
    position X [m] (base), for the input voltage ``u`` [V] held over each period.

    ``structure`` is one of :data:`STRUCTURES` for the experiment (default: the experiment's
    last, ``slide_held`` or ``rig``). ``y[k]`` is the output at ``k T``; ``u[k]`` acts on
    ``[k T, (k + 1) T)``.
    """

    structure = _check_structure(experiment, structure)
    linear = build_linear_model(rig, n_modes, hold_base=structure == "slide_held",
                                hold_housing=structure == "fixed_mount")
    model = discretize(linear, sample_time_s)
    input_name, output_name = _CHANNELS[experiment]
    b = model.B[:, model.input_names.index(input_name)]
    c = model.C[model.output_names.index(output_name)]
    a = model.A
    x = np.zeros(a.shape[0])
    y = np.empty(len(u))
    for k, value in enumerate(np.asarray(u, dtype=float)):
        y[k] = c @ x
        x = a @ x + b * value
    return y


def _check_structure(experiment: str, structure: str | None) -> str:
    if experiment not in STRUCTURES:
        raise IdentificationError(f"experiment: unknown {experiment!r}; use actuator or base")
    if structure is None:
        return STRUCTURES[experiment][-1]
    if structure not in STRUCTURES[experiment]:
        raise IdentificationError(
            f"structure: {structure!r} is not one of {', '.join(STRUCTURES[experiment])} for the {experiment}"
        )
    return structure


@renamed_keywords(sample_time="sample_time_s")
def refine_on_rig_model(
    u: ArrayLike,
    y: ArrayLike,
    rig: RigParameters,
    experiment: str,
    sample_time_s: float,
    start: dict[str, float],
    n_modes: int = 3,
    structure: str | None = None,
) -> PhysicalEstimate:
    """Output-error fit of the experiment's free parameters through the full plant model.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Estimation record from rest: input [V], output [m].
    rig : RigParameters
        Known parameters (beam, motor, masses).
    experiment : {"actuator", "base"}
    sample_time_s : float
        T [s].
    start : dict
        Starting values [SI] of :data:`FREE_PARAMETERS` (the black-box match).
    n_modes : int
        Beam modes in the model.
    structure : str, optional
        One of :data:`STRUCTURES` for the experiment (default ``slide_held`` / ``rig``).

    Returns
    -------
    PhysicalEstimate
        Values and 1-sigma std [SI]; ``continuous`` holds the start's second-order model
        fields as NaN (not used by this fit).

    Raises
    ------
    IdentificationError
        For bad data, an unknown experiment, or a fit that leaves the physical range.
    """
    structure = _check_structure(experiment, structure)
    names = FREE_PARAMETERS[experiment]
    u, y = check_record(u, y, len(names))
    scale = np.array([abs(start[n]) if start.get(n) else abs(getattr(rig, n)) or 1.0 for n in names], dtype=float)
    # Non-physical starts (e.g. a negative B1) are replaced by the rig file's value.
    x0 = np.array([start[n] / s if start.get(n, 0) > 0 else getattr(rig, n) / s for n, s in zip(names, scale)])

    def residuals(x: FloatArray) -> FloatArray:
        try:
            trial = _rig_with(rig, experiment, {n: float(v * s) for n, v, s in zip(names, x, scale)})
        except ParameterError:
            return np.full(y.size, 1e3 * (np.abs(y).max() + 1.0))
        return simulate_rig_model(trial, experiment, u, sample_time_s, n_modes, structure) - y

    lower = np.full(len(names), 1e-6)
    result = optimize.least_squares(residuals, x0, bounds=(lower, np.inf), x_scale=1.0, xtol=1e-10, ftol=1e-12)
    if not result.success:
        raise IdentificationError(f"physical: the rig-model fit did not converge ({result.message})")
    dof = max(y.size - len(names), 1)
    variance = float(result.fun @ result.fun / dof)
    cov = variance * np.linalg.pinv(result.jac.T @ result.jac)
    values = {n: float(v * s) for n, v, s in zip(names, result.x, scale)}
    std = {n: float(np.sqrt(max(cov[i, i], 0.0)) * s) for i, (n, s) in enumerate(zip(names, scale))}
    if experiment == "actuator":
        # The total stroke damping c = Kt1 Ke1 / R1 + B1 = Kt1^2 / R1 + B1 (what the data fix;
        # B1 alone rests on Ke1 = Kt1), with its 1-sigma by the delta method.
        gradient = np.array([2.0 * values["Kt1"] / rig.R1, 0.0, 1.0]) * scale
        c_std = float(np.sqrt(max(gradient @ cov @ gradient, 0.0)))
        values = {"Kt1": values["Kt1"], "Ke1": values["Kt1"], "K1": values["K1"], "B1": values["B1"],
                  "c": values["Kt1"] ** 2 / rig.R1 + values["B1"]}
        std = {"Kt1": std["Kt1"], "Ke1": std["Kt1"], "K1": std["K1"], "B1": std["B1"], "c": c_std}
    fit = 100.0 * (1.0 - np.linalg.norm(result.fun) / np.linalg.norm(y - y.mean()))
    described = {"fixed_mount": "actuator housing on a fixed mount (Eq. 20)",
                 "slide_held": f"{n_modes} beam modes, slide held", "rig": f"{n_modes} beam modes as the slide's load"}
    notes = [
        f"Fitted through the plant's linear model ({described[structure]}), output-error on the estimation "
        f"data (fit {fit:.2f} %); 1-sigma from the residuals.",
    ]
    if experiment == "actuator":
        notes.append("Ke1 = Kt1 (SI, transducer energy conservation): Kt1, K1, B1 are the free parameters.")
    nan = float("nan")
    return PhysicalEstimate(experiment, values, std, ContinuousModel(nan, nan, nan, nan), notes)
