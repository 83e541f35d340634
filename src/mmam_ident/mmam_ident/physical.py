"""From an identified discrete model to the rig's physical parameters (Section 4, Eqs. 20-21).

Pure module (numpy/scipy/yaml, no rclpy). Steps:

1. :func:`discrete_to_continuous` inverts the zero-order-hold discretisation exactly: with
   the discrete model in state-space form (Ad, Bd), ``[[Ad, Bd], [0, 1]] = expm([[Ac, Bc],
   [0, 0]] T)``, so ``[[Ac, Bc], [0, 0]] = logm(...) / T`` (defined when no pole lies on the
   negative real axis).
2. The continuous ``(beta1 s + beta0) / (s^2 + alpha1 s + alpha0)`` is matched to the
   corrected Eq. 20 (actuator, :func:`actuator_parameters`) or the rigid-load form of
   Eqs. 10-11 (base, :func:`base_parameters`).
3. Uncertainties: the covariance of the discrete coefficients (from the fit) is propagated
   through steps 1-2 with a central-difference Jacobian (first-order, delta method).

Corrected Eq. 20 (proof mass on a held actuator housing, SI; the paper prints ``C_1 K_t1`` for
the stiffness term, which must be ``K_1``)::

    Y(s) / V_m(s) = (K_t1 / (R_1 m_c)) / (s^2 + ((K_t1 K_e1 / R_1 + B_1) / m_c) s + K_1 / m_c)

With R_1 and m_c known, one transfer function determines K_t1, K_1 and the total damping
``c = K_t1 K_e1 / R_1 + B_1`` only. The split of c uses ``K_e1 = K_t1`` in SI (V s/m = N/A,
energy conservation of the moving-magnet transducer: the paper's Table 1 values satisfy it,
0.061441 V/(in/s) = 2.419 V s/m and 0.54376 lbf/A = 2.419 N/A), so ``B_1 = c - K_t1^2 / R_1``.

Base (Eq. 10 with the motor circuit, X = (r / N) theta, the beam moving as a rigid load of
mass ``m L + M + m_c`` below its first mode)::

    X(s) / V_b(s) = (K_t2 r / (R_2 N)) / (s (J_tot s + B_2 + K_t2 K_e2 / R_2)),
    J_tot = J + (m L + M + m_c) (r / N)^2

With R_2, K_t2, K_e2, N, r known, the gain gives J_tot (hence J) and the pole gives B_2.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import linalg, signal

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters, load_rig_parameters
from mmam_common.rig.units import from_si
from mmam_ident.models import IdentificationError, PolynomialModel

__all__ = [
    "base_time_constant",
    "ContinuousModel",
    "PhysicalEstimate",
    "discrete_to_continuous",
    "actuator_parameters",
    "base_parameters",
    "actuator_transfer_function",
    "base_transfer_function",
    "write_rig_yaml",
    "IDENTIFIED_ENTRIES",
]

IDENTIFIED_ENTRIES: dict[str, tuple[str, str]] = {
    "Ke1": ("table1", "Ke1"),
    "Kt1": ("table1", "Kt1"),
    "K1": ("table1", "K1"),
    "B1": ("table1", "B1"),
    "J": ("table2", "J"),
    "B2": ("choices", "B2"),
}
"""Rig-file section and key of every parameter this module can identify."""


@dataclasses.dataclass(frozen=True)
class ContinuousModel:
    """``(beta1 s + beta0) / (s^2 + alpha1 s + alpha0)``, SI (output unit per volt)."""

    beta1: float
    beta0: float
    alpha1: float
    alpha0: float

    @property
    def natural_frequency(self) -> float:
        """sqrt(alpha0) [rad/s] (NaN if alpha0 <= 0)."""
        return math.sqrt(self.alpha0) if self.alpha0 > 0 else math.nan

    @property
    def damping_ratio(self) -> float:
        """alpha1 / (2 sqrt(alpha0)) [-] (NaN if alpha0 <= 0)."""
        return self.alpha1 / (2.0 * math.sqrt(self.alpha0)) if self.alpha0 > 0 else math.nan


@dataclasses.dataclass(frozen=True)
class PhysicalEstimate:
    """Physical parameters matched to one identified model.

    Attributes
    ----------
    experiment : str
        ``"actuator"`` or ``"base"``.
    values, std : dict
        ``{name: SI value}`` and its 1-sigma standard deviation.
    continuous : ContinuousModel
        The d2c of the identified model.
    notes : list of str
        What was assumed (the K_e1 = K_t1 split, the rigid beam load, consistency checks).
    """

    experiment: str
    values: dict[str, float]
    std: dict[str, float]
    continuous: ContinuousModel
    notes: list[str]

    def paper_units(self, rig_document: Mapping[str, Any] | None = None) -> dict[str, dict[str, Any]]:
        """``{name: {"value", "std", "unit"}}`` in the paper's units (those of ``rig.yaml``)."""
        units = _paper_units(rig_document)
        units.setdefault("c", units["B1"])  # total stroke damping: B1's unit
        out: dict[str, dict[str, Any]] = {}
        for name, value in self.values.items():
            unit = units[name]
            out[name] = {"value": from_si(value, unit), "std": from_si(self.std[name], unit), "unit": unit}
        return out

    def to_dict(self, rig_document: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """JSON-ready: SI values/std, paper-unit values, continuous model, notes."""
        c = self.continuous
        return {
            "experiment": self.experiment,
            "si": {name: {"value": v, "std": self.std[name]} for name, v in self.values.items()},
            "paper_units": self.paper_units(rig_document),
            "continuous": {
                "beta1": _json_float(c.beta1),
                "beta0": _json_float(c.beta0),
                "alpha1": _json_float(c.alpha1),
                "alpha0": _json_float(c.alpha0),
                "natural_frequency_rad_s": _json_float(c.natural_frequency),
                "damping_ratio": _json_float(c.damping_ratio),
            },
            "notes": list(self.notes),
        }


def _json_float(x: float) -> float | None:
    return None if not math.isfinite(x) else x


_DEFAULT_UNITS = {
    "Ke1": "V/(in/s)",
    "Kt1": "lbf/A",
    "K1": "lbf/in",
    "B1": "lbf/(in/s)",
    "J": "ozf*in*s^2",
    "B2": "N*m/(rad/s)",
}


def _paper_units(rig_document: Mapping[str, Any] | None) -> dict[str, str]:
    units = dict(_DEFAULT_UNITS)
    if rig_document:
        for name, (section, key) in IDENTIFIED_ENTRIES.items():
            entry = rig_document.get(section, {}).get(key)
            if isinstance(entry, Mapping) and "unit" in entry:
                units[name] = str(entry["unit"])
    return units


def _continuous_from_tf(num: FloatArray, den: FloatArray, sample_time_s: float) -> ContinuousModel:
    """d2c of ``num/den`` (equal-length arrays in z^-1) for a second-order, nk = 1 model."""
    if len(den) != 3 or abs(num[0]) > 0.0:
        raise IdentificationError(
            "physical: matching Eq. 20/21 needs a second-order model with nk = 1 and nb <= 2 "
            f"(got denominator order {len(den) - 1})"
        )
    trimmed = np.trim_zeros(np.asarray(num, dtype=float), "f")
    if trimmed.size == 0:
        raise IdentificationError("physical: the model's numerator B is zero (no response to the input)")
    ad, bd, cd, dd = signal.tf2ss(trimmed, den)
    n = ad.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n] = ad
    augmented[:n, n:] = bd
    augmented[n, n] = 1.0
    poles = np.linalg.eigvals(ad)
    if np.any((np.abs(poles.imag) < 1e-12) & (poles.real <= 0.0)):
        raise IdentificationError(
            f"physical: the model has a pole on the negative real axis ({poles.real.min():.4g}); "
            "it has no continuous-time equivalent (zero-order hold)"
        )
    log = linalg.logm(augmented)
    if np.max(np.abs(np.imag(log))) > 1e-8 * max(1.0, np.max(np.abs(log))):
        raise IdentificationError("physical: the zero-order-hold inverse is not real for this model")
    log = np.real(log) / sample_time_s
    ac, bc = log[:n, :n], log[:n, n:]
    with warnings.catch_warnings():  # ss2tf pads the numerator with a leading zero
        warnings.simplefilter("ignore", signal.BadCoefficients)
        num_c, den_c = signal.ss2tf(ac, bc, cd, dd)
    num_c = np.atleast_1d(np.squeeze(num_c))
    num_c = np.pad(num_c, (3 - len(num_c), 0)) if len(num_c) < 3 else num_c[-3:]
    return ContinuousModel(beta1=float(num_c[1]), beta0=float(num_c[2]), alpha1=float(den_c[1]), alpha0=float(den_c[2]))


def discrete_to_continuous(model: PolynomialModel) -> ContinuousModel:
    """Zero-order-hold inverse of a second-order (na = 2 or nf = 2, nb <= 2, nk = 1) model.

    Raises
    ------
    IdentificationError
        If the model is not of that shape or has no real continuous equivalent.
    """
    n_poles = len(model.a) - 1 + len(model.f) - 1
    if n_poles != 2 or model.nk != 1 or len(model.b) > 2:
        raise IdentificationError(
            "physical: matching Eq. 20/21 needs a second-order model with nk = 1 and nb <= 2 "
            f"(got {n_poles} poles, nk = {model.nk}, nb = {len(model.b)}); use --na 2 --nb 2 --nk 1"
        )
    num, den = model.transfer_function()
    return _continuous_from_tf(num, den, model.sample_time_s)


def _deterministic_parameters(
    model: PolynomialModel,
) -> tuple[FloatArray, FloatArray, Callable[[FloatArray], tuple[FloatArray, FloatArray]]]:
    """(g, cov_g, rebuild): the parameters of B/(A F) only, their covariance, and g -> (num, den)."""
    names = model.parameter_names
    index = {name: i for i, name in enumerate(names)}
    den_poly = model.a if len(model.a) > 1 else model.f
    den_prefix = "a" if len(model.a) > 1 else "f"
    if len(model.a) > 1 and len(model.f) > 1:
        raise IdentificationError("physical: models with both A and F are not supported")
    picks = [f"{den_prefix}{i}" for i in range(1, len(den_poly))] + [f"b{j}" for j in range(1, len(model.b) + 1)]
    idx = [index[p] for p in picks]
    g = model.parameters[idx]
    cov = model.covariance[np.ix_(idx, idx)]
    n_den = len(den_poly) - 1
    nk = model.nk

    def rebuild(g_vec: FloatArray) -> tuple[FloatArray, FloatArray]:
        den = np.concatenate([[1.0], g_vec[:n_den]])
        num = np.concatenate([np.zeros(nk), g_vec[n_den:]])
        size = max(len(num), len(den))
        return np.pad(num, (0, size - len(num))), np.pad(den, (0, size - len(den)))

    return g, cov, rebuild


def _propagate(
    model: PolynomialModel, mapping: Callable[[ContinuousModel], dict[str, float]]
) -> tuple[dict[str, float], dict[str, float]]:
    """Values and first-order std of ``mapping(d2c(model))`` from the fit covariance."""
    g, cov, rebuild = _deterministic_parameters(model)

    def evaluate(g_vec: FloatArray) -> dict[str, float]:
        num, den = rebuild(g_vec)
        return mapping(_continuous_from_tf(num, den, model.sample_time_s))

    values = evaluate(g)
    names = list(values)
    jac = np.zeros((len(names), g.size))
    for i in range(g.size):
        step = 1e-6 * max(abs(g[i]), 1e-12)
        # Keep both steps in the same stable region: this is only for the derivative.
        plus = g.copy()
        minus = g.copy()
        plus[i] += step
        minus[i] -= step
        vp, vm = evaluate(plus), evaluate(minus)
        jac[:, i] = [(vp[n] - vm[n]) / (2 * step) for n in names]
    cov_p = jac @ cov @ jac.T
    std = {n: float(math.sqrt(max(cov_p[k, k], 0.0))) for k, n in enumerate(names)}
    return values, std


def actuator_transfer_function(rig: RigParameters) -> tuple[list[float], list[float]]:
    """Corrected Eq. 20, ``Y/V_m`` [m/V]: (num, den) in powers of s."""
    c = rig.Kt1 * rig.Ke1 / rig.R1 + rig.B1
    return [rig.Kt1 / (rig.R1 * rig.m_c)], [1.0, c / rig.m_c, rig.K1 / rig.m_c]


def base_load_mass(rig: RigParameters) -> float:
    """Mass the slide carries: beam, tip mass and proof mass, ``m L + M + m_c`` [kg]."""
    return rig.m * rig.L + rig.M + rig.m_c


def base_time_constant(rig: RigParameters) -> float:
    """Mechanical time constant of the slide with its rigid load, ``J_tot / (B2 + K_t2 K_e2 / R2)`` [s]
    (Eqs. 10-11: the lag between the base voltage and the slide's velocity)."""
    _num, den = base_transfer_function(rig)
    return 1.0 / den[1]


def base_transfer_function(rig: RigParameters) -> tuple[list[float], list[float]]:
    """Rigid-load Eqs. 10-11, ``X/V_b`` [m/V]: (num, den) in powers of s."""
    ratio = rig.meters_per_motor_rad
    j_total = rig.J + base_load_mass(rig) * ratio**2
    damping = rig.B2 + rig.Kt2 * rig.Ke2 / rig.R2
    return [rig.Kt2 * ratio / (rig.R2 * j_total)], [1.0, damping / j_total, 0.0]


def actuator_parameters(model: PolynomialModel, rig: RigParameters) -> PhysicalEstimate:
    """Match an identified ``Y/V_m`` model to the corrected Eq. 20.

    Parameters
    ----------
    model : PolynomialModel
        Second-order model of the proof-mass stroke [m] from the coil voltage [V].
    rig : RigParameters
        Supplies the known R_1 [ohm] and m_c [kg].

    Returns
    -------
    PhysicalEstimate
        ``Kt1`` [N/A], ``Ke1`` [V/(m/s)] (= Kt1), ``K1`` [N/m], ``B1`` [N/(m/s)] with 1-sigma.

    Raises
    ------
    IdentificationError
        If the continuous model is not a damped oscillator with positive gain.
    """

    def mapping(c: ContinuousModel) -> dict[str, float]:
        kt1 = c.beta0 * rig.R1 * rig.m_c
        return {
            "Kt1": kt1,
            "Ke1": kt1,
            "K1": c.alpha0 * rig.m_c,
            "B1": c.alpha1 * rig.m_c - kt1 * kt1 / rig.R1,
        }

    continuous = discrete_to_continuous(model)
    if continuous.beta0 <= 0 or continuous.alpha0 <= 0 or continuous.alpha1 <= 0:
        raise IdentificationError(
            "physical: the identified actuator model is not a stable spring-mass with positive gain "
            f"(beta0={continuous.beta0:.4g}, alpha1={continuous.alpha1:.4g}, alpha0={continuous.alpha0:.4g}); "
            "check the input/output topics and signs"
        )
    values, std = _propagate(model, mapping)
    notes = [
        "Eq. 20 corrected: the stiffness term is K1/m_c (the paper prints C1*Kt1/m_c).",
        "Only Kt1, K1 and c = Kt1*Ke1/R1 + B1 are identifiable from Y/V_m; Ke1 = Kt1 (SI, "
        "transducer energy conservation) splits c, so B1 = c - Kt1^2/R1.",
        f"Continuous numerator s-term beta1 = {continuous.beta1:.4g} m/(V s) is not in Eq. 20 and is ignored.",
    ]
    if values["B1"] < 0:
        notes.append("B1 came out negative: the total damping is below Kt1^2/R1 (check R1 or the split).")
    return PhysicalEstimate("actuator", values, std, continuous, notes)


def base_parameters(model: PolynomialModel, rig: RigParameters) -> PhysicalEstimate:
    """Match an identified ``X/V_b`` model to the rigid-load form of Eqs. 10-11.

    Parameters
    ----------
    model : PolynomialModel
        Second-order model of the slide position X [m] from the base voltage [V].
    rig : RigParameters
        Supplies the known R_2, K_t2, K_e2, N, r and the beam load (m, L, M, m_c).

    Returns
    -------
    PhysicalEstimate
        ``J`` [kg m^2] (motor axis, beam load removed) and ``B2`` [N m/(rad/s)], with 1-sigma.
    """
    ratio = rig.meters_per_motor_rad
    load = base_load_mass(rig) * ratio**2
    electrical = rig.Kt2 * rig.Ke2 / rig.R2

    def mapping(c: ContinuousModel) -> dict[str, float]:
        j_total = rig.Kt2 * ratio / (rig.R2 * c.beta0)
        return {"J": j_total - load, "B2": c.alpha1 * j_total - electrical}

    continuous = discrete_to_continuous(model)
    if continuous.beta0 <= 0 or continuous.alpha1 <= 0:
        raise IdentificationError(
            "physical: the identified base model has no positive gain and damping "
            f"(beta0={continuous.beta0:.4g}, alpha1={continuous.alpha1:.4g}); check the topics and signs"
        )
    values, std = _propagate(model, mapping)
    notes = [
        "Eq. 11 read with Eq. 10 physics: X/V_b = (Kt2 r/(R2 N)) / (s (J_tot s + B2 + Kt2 Ke2/R2)) "
        "(the paper's C2*B2 is B2 on the motor axis).",
        f"J excludes the rigid beam load (m L + M + m_c)(r/N)^2 = {load:.4g} kg m^2.",
        f"Residual stiffness alpha0 = {continuous.alpha0:.4g} 1/s^2 (0 for a pure integrator).",
    ]
    return PhysicalEstimate("base", values, std, continuous, notes)


def write_rig_yaml(
    input_path: str | Path,
    output_path: str | Path,
    estimate: PhysicalEstimate,
    description: str,
) -> RigParameters:
    """Write a rig parameter file: the input file with the identified entries replaced.

    Values keep the input file's unit for each entry; ``source`` says how they were found
    and their 1-sigma uncertainty. The written file is loaded back with
    :func:`mmam_common.rig.params.load_rig_parameters` (so an invalid value fails here).

    Parameters
    ----------
    input_path, output_path : path-like
        Source rig file (paper units) and the file to write.
    estimate : PhysicalEstimate
        The identified values.
    description : str
        Appended to each ``source`` (e.g. the model and its validation fit).

    Returns
    -------
    RigParameters
        The written file, loaded back (SI).
    """
    input_path = Path(input_path)
    load_rig_parameters(input_path)  # the input must itself be valid
    document = yaml.safe_load(input_path.read_text(encoding="utf-8"))
    units = _paper_units(document)
    for name, value in estimate.values.items():
        if name not in IDENTIFIED_ENTRIES:
            continue  # derived (the total damping c), not a rig-file entry
        section, key = IDENTIFIED_ENTRIES[name]
        unit = units[name]
        document[section][key] = {
            "value": float(f"{from_si(value, unit):.6g}"),
            "unit": unit,
            "source": (
                f"identified by mmam_ident ({estimate.experiment} experiment, {description}); "
                f"1-sigma {from_si(estimate.std[name], unit):.3g} {unit}"
            ),
        }
    header = (
        "# Rig parameters written by mmam_ident (identify --write-params), from "
        f"{input_path.name}.\n# Identified entries say so in their source; the others are copied.\n"
    )
    output_path = Path(output_path)
    output_path.parent.mkdir(parents=True, exist_ok=True)
    output_path.write_text(header + yaml.safe_dump(document, sort_keys=False, width=200), encoding="utf-8")
    return load_rig_parameters(output_path)
