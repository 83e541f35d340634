"""Discrete LQR design for the MMAM beam (Section 6, Eqs. 29-34). Pure: numpy/scipy only.

The design model (:class:`DesignPlant`) is the plant's exported linear model reduced to the
first two beam modes and discretised at the control period (Eq. 29). The cost is the output
cost of Eq. 33 plus the integral term of Eq. 34, turned into a state cost ``Q = C_w^T W C_w``
(Eq. 30). The gain solves the *correct* discrete algebraic Riccati equation (the paper's
Eq. 32 is misprinted; docs/controller.md)::
    S = A^T S A - A^T S B (R + B^T S B)^{-1} B^T S A + Q            (Eq. 32, corrected)
    K = (R + B^T S B)^{-1} B^T S A                                  (Eq. 31)

Everything is validated before the design (:func:`validate_lqr_problem`) and the closed loop
after it; anything wrong raises :class:`DesignError` with a message naming the problem.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import scipy.linalg
import yaml
from numpy.typing import NDArray

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import default_config_dir
from mmam_common.rig.units import INCH_M
from mmam_common.rig.validation import ParameterError, check_number
from mmam_plant_sim.model import zoh_matrices

__all__ = [
    "DesignError",
    "LQR_DESIGNS",
    "pareto_weights",
    "WEIGHT_NAMES",
    "WEIGHT_UNITS",
    "with_units",
    "DesignPlant",
    "LqrWeights",
    "LqrDesign",
    "paper_weights",
    "design_plant_from_linear_model",
    "augment_with_integral",
    "weight_matrices",
    "validate_lqr_problem",
    "solve_lqr",
    "design_controller_gain",
    "ControllerGain",
]

LQR_DESIGNS = ("base", "base_integral", "mmam")
"""The paper's LQR designs: base motor only, base motor + integral, both actuators + integral.
Every control design (:mod:`mmam_controller.designs`) is built on one of them."""

WEIGHT_NAMES = ("q1", "q2", "q3", "q4", "r1", "r2")
"""The six scalar weights of :class:`LqrWeights` (Eqs. 33 and 34), in order."""

WEIGHT_UNITS = ("paper", "si")
"""Units the weights apply to: ``paper`` = outputs in inches and in/s (integral in in*s),
voltages in V (the paper's model was in inches); ``si`` = metres, m/s, m*s, V."""

# Eigenvalues with modulus at or above this are "unstable or marginal" for the PBH tests.
_MARGINAL_MODULUS = 1.0 - 1e-9


class DesignError(ParameterError):
    """An LQR problem is ill-posed (shapes, non-finite, Q not PSD, R not PD, not
    stabilizable/detectable) or its solution fails the closed-loop check."""


@dataclasses.dataclass(frozen=True)
class DesignPlant:
    """A discrete linear design model ``x(k+1) = A x(k) + B u(k)``, ``z(k) = C x(k)``.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
        Control inputs only (``input_names``), in volts.
    C : ndarray, shape (p, n)
        Measured outputs (``output_names``), SI.
    dt : float
        Sample period [s].
    state_names, input_names, output_names : tuple of str
    disturbance : ndarray, shape (n,) or None
        Column of the tip-force input ``F_ext`` [N] (process noise of the observer).
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    dt: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    disturbance: FloatArray | None = None

    def __post_init__(self) -> None:
        a, b, c = (np.asarray(self.A, float), np.asarray(self.B, float), np.asarray(self.C, float))
        _check_matrix("A", a)
        _check_matrix("B", b)
        _check_matrix("C", c)
        n = a.shape[0]
        if a.shape != (n, n):
            raise DesignError(f"A: must be square, got shape {a.shape}")
        if b.shape[0] != n:
            raise DesignError(f"B: must have {n} rows (like A), got shape {b.shape}")
        if c.shape[1] != n:
            raise DesignError(f"C: must have {n} columns (like A), got shape {c.shape}")
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise DesignError(f"dt: must be a finite period > 0 s, got {self.dt!r}")
        for label, names, size in (
            ("state_names", self.state_names, n),
            ("input_names", self.input_names, b.shape[1]),
            ("output_names", self.output_names, c.shape[0]),
        ):
            if len(names) != size:
                raise DesignError(f"{label}: expected {size} names, got {len(names)}")
        object.__setattr__(self, "A", a)
        object.__setattr__(self, "B", b)
        object.__setattr__(self, "C", c)
        if self.disturbance is not None:
            d = np.asarray(self.disturbance, float).reshape(-1)
            if d.shape != (n,):
                raise DesignError(f"disturbance: expected shape ({n},), got {d.shape}")
            _check_matrix("disturbance", d.reshape(-1, 1))
            object.__setattr__(self, "disturbance", d)

    @property
    def n_states(self) -> int:
        return cast(int, self.A.shape[0])

    def output_row(self, name: str) -> FloatArray:
        """Row of C for the output ``name`` (shape (n,))."""
        try:
            return cast(FloatArray, self.C[self.output_names.index(name)])
        except ValueError:
            raise DesignError(
                f"output {name!r} is not in the design model (has {', '.join(self.output_names)})"
            ) from None


@dataclasses.dataclass(frozen=True)
class LqrWeights:
    """The scalar weights of Eq. 33 and Eq. 34.

    ``q1`` on ``y``, ``q2`` on ``Y - y`` (stroke), ``q3`` on ``y_dot``, ``q4`` on the
    integral of ``y`` (Eq. 34); ``r1`` on ``V_m``, ``r2`` on ``V_b``. In the base modes the
    paper's single ``R`` is ``r2`` (V_m is not used). The weights carry their units
    (``units``, one of :data:`WEIGHT_UNITS`): the output weights apply to inches (``paper``,
    the default) or metres (``si``), the input weights to volts.
    """

    q1: float = 1.0
    q2: float = 1.0
    q3: float = 1.0
    q4: float = 0.1
    r1: float = 30.0
    r2: float = 0.01
    units: str = "paper"

    def __post_init__(self) -> None:
        if self.units not in WEIGHT_UNITS:
            raise DesignError(f"weight_units: {self.units!r} is not one of {', '.join(WEIGHT_UNITS)}")
        for name in WEIGHT_NAMES:
            value = getattr(self, name)
            check_number(name, value, error=DesignError)
            if name.startswith("q") and value < 0:
                raise DesignError(f"{name}: state weight {value!r} must be >= 0 (Q >= 0)")
            if name.startswith("r") and not value > 0:
                raise DesignError(f"{name}: input weight {value!r} must be > 0 (R > 0)")

    @classmethod
    def of(cls, values: Mapping[str, float], units: str = "paper") -> LqrWeights:
        """The weights named in ``values`` (the others at their defaults), in ``units``."""
        unknown = sorted(set(values) - set(WEIGHT_NAMES))
        if unknown:
            raise DesignError(f"{unknown[0]}: not one of the weights {', '.join(WEIGHT_NAMES)}")
        return cls(**values, units=units)

    def replace(self, **changes: Any) -> LqrWeights:
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """The six weights by name (their units are :attr:`units`)."""
        return {name: getattr(self, name) for name in WEIGHT_NAMES}


def with_units(weights: LqrWeights, weight_units: str | None, where: str) -> LqrWeights:
    """``weights``, or, when a caller still passes the deprecated ``weight_units`` argument of
    ``where``, the same numbers in ``weight_units`` (with a DeprecationWarning: the weights carry
    their units, ``LqrWeights(..., units=...)``)."""
    if weight_units is None:
        return weights
    warnings.warn(f"{where}: the weight_units argument is deprecated; the weights carry their units "
                  f"(LqrWeights(..., units={weight_units!r}))", DeprecationWarning, stacklevel=3)
    return weights.replace(units=weight_units)


def paper_weights(mode: str) -> LqrWeights:
    """The weights of the paper's Figs. 18 (``base``), 19 (``base_integral``), 20 (``mmam``)."""
    _check_mode(mode)
    if mode == "base":
        return LqrWeights(q1=1.0, q2=0.0, q3=1.0, q4=0.0, r1=1.0, r2=1e-3)
    if mode == "base_integral":
        return LqrWeights(q1=1.0, q2=0.0, q3=1.0, q4=0.1, r1=1.0, r2=1e-5)
    return LqrWeights(q1=1.0, q2=1.0, q3=1.0, q4=0.1, r1=30.0, r2=0.01)


def pareto_weights(path: str | None = None) -> LqrWeights:
    """The weights of a ``pareto_tune`` parameter file (``config/lqr_pareto.yaml`` by default).

    Raises
    ------
    DesignError
        If the file cannot be read or holds no controller weights.
    """
    file = Path(path) if path else default_config_dir() / "lqr_pareto.yaml"
    try:
        values = yaml.safe_load(file.read_text(encoding="utf-8"))["controller"]["ros__parameters"]
        return LqrWeights(**{k: float(values[k]) for k in WEIGHT_NAMES}, units=str(values.get("weight_units", "paper")))
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise DesignError(f"lqr_pareto parameter file {file}: cannot be read: {exc}") from None


def _check_mode(mode: str) -> None:
    if mode not in LQR_DESIGNS:
        raise DesignError(f"mode: {mode!r} is not one of {', '.join(LQR_DESIGNS)}")


def _check_matrix(name: str, a: FloatArray) -> None:
    if a.ndim != 2:
        raise DesignError(f"{name}: must be a 2-D matrix, got {a.ndim} dimension(s)")
    if a.size == 0:
        raise DesignError(f"{name}: is empty (shape {a.shape})")
    if not np.all(np.isfinite(a)):
        raise DesignError(f"{name}: has non-finite entries")


def design_plant_from_linear_model(
    model: Any,
    dt: float,
    *,
    inputs: Sequence[str],
    outputs: Sequence[str],
    disturbance_input: str | None = "F_ext",
) -> DesignPlant:
    """Select inputs/outputs of a plant ``LinearModel`` and discretise it (Eq. 29).

    Parameters
    ----------
    model : LinearModel
        ``mmam_plant_sim.model.LinearModel`` (or anything with ``A, B, C, state_names,
        input_names, output_names, dt``); continuous (``dt is None``) or already discrete.
    dt : float
        Control period [s] (2 ms).
    inputs, outputs : sequence of str
        Names of the control inputs and measured outputs to keep.
    disturbance_input : str or None
        Input kept separately as the disturbance column (observer process noise).
    """
    names_in = list(model.input_names)
    names_out = list(model.output_names)
    for name in inputs:
        if name not in names_in:
            raise DesignError(f"input {name!r} is not in the model (has {', '.join(names_in)})")
    for name in outputs:
        if name not in names_out:
            raise DesignError(f"output {name!r} is not in the model (has {', '.join(names_out)})")
    if model.dt is None:
        a, b = zoh_matrices(np.asarray(model.A, float), np.asarray(model.B, float), dt)
    else:
        if not math.isclose(float(model.dt), dt, rel_tol=1e-9):
            raise DesignError(f"dt: model is discrete at {model.dt} s, not {dt} s")
        a, b = np.asarray(model.A, float), np.asarray(model.B, float)
    c = np.asarray(model.C, float)
    cols = [names_in.index(name) for name in inputs]
    rows = [names_out.index(name) for name in outputs]
    dist = None
    if disturbance_input is not None and disturbance_input in names_in:
        dist = b[:, names_in.index(disturbance_input)]
    return DesignPlant(
        A=a,
        B=b[:, cols],
        C=c[rows, :],
        dt=float(dt),
        state_names=tuple(model.state_names),
        input_names=tuple(inputs),
        output_names=tuple(outputs),
        disturbance=dist,
    )


def augment_with_integral(plant: DesignPlant, output: str = "y") -> DesignPlant:
    """Append the integral of an output as the last state (Eq. 34, forward-Euler).

    ``x_I(k+1) = x_I(k) + dt * y(k)`` [m*s]. The measured outputs are unchanged (the
    integral is computed, not measured), so the returned ``C`` gets a zero column.
    """
    row = plant.output_row(output)
    n = plant.n_states
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = plant.A
    a[n, :n] = plant.dt * row
    a[n, n] = 1.0
    b = np.vstack([plant.B, np.zeros((1, plant.B.shape[1]))])
    c = np.hstack([plant.C, np.zeros((plant.C.shape[0], 1))])
    dist = None if plant.disturbance is None else np.append(plant.disturbance, 0.0)
    return DesignPlant(
        A=a,
        B=b,
        C=c,
        dt=plant.dt,
        state_names=plant.state_names + (f"integral_{output}",),
        input_names=plant.input_names,
        output_names=plant.output_names,
        disturbance=dist,
    )


def weight_matrices(
    plant: DesignPlant,
    weights: LqrWeights,
    *,
    integral: bool,
    weight_units: str | None = None,
    tip_position: FloatArray,
    tip_velocity: FloatArray,
    stroke: FloatArray | None,
) -> tuple[FloatArray, FloatArray]:
    """State and input weights of Eqs. 30/33/34: ``Q = C_w^T W C_w``, ``R = diag(r)``.

    Parameters
    ----------
    plant : DesignPlant
        The model being designed on (with the integral state last if ``integral``).
    weights : LqrWeights
    integral : bool
        Whether the last state is the integral of ``y`` (weighted by ``q4``).
    weight_units : {"paper", "si"}, optional
        Deprecated: the weights carry their units (``weights.units``). ``paper``: the output
        weights apply to inches, in/s, in*s (each ``q`` is divided by ``0.0254**2`` to act on
        metres); ``si``: to metres.
    tip_position, tip_velocity, stroke : ndarray, shape (n_plant,)
        Rows mapping the plant states to ``y`` [m], ``y_dot`` [m/s], ``Y - y`` [m]
        (``stroke`` None when the proof mass is clamped).

    Returns
    -------
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)
    """
    weights = with_units(weights, weight_units, "weight_matrices")
    scale = 1.0 / INCH_M**2 if weights.units == "paper" else 1.0
    n = plant.n_states
    n_plant = n - 1 if integral else n
    rows, w = [], []

    def pad(row: FloatArray) -> FloatArray:
        full = np.zeros(n)
        full[:n_plant] = row
        return full

    rows += [pad(tip_position), pad(tip_velocity)]
    w += [weights.q1 * scale, weights.q3 * scale]
    if stroke is not None:
        rows.append(pad(stroke))
        w.append(weights.q2 * scale)
    if integral:
        e = np.zeros(n)
        e[-1] = 1.0
        rows.append(e)
        w.append(weights.q4 * scale)
    cw = np.vstack(rows)
    q = cw.T @ np.diag(w) @ cw
    q = 0.5 * (q + q.T)
    input_weight = {"V_m": weights.r1, "V_b": weights.r2}
    try:
        r = np.diag([input_weight[name] for name in plant.input_names])
    except KeyError as exc:
        raise DesignError(f"input {exc.args[0]!r} has no weight (known: V_m, V_b)") from None
    return q, r


@dataclasses.dataclass(frozen=True)
class LqrDesign:
    """Solution of a discrete LQR problem.

    Attributes
    ----------
    K : ndarray, shape (m, n)
        Gain of ``u = -K x`` (Eq. 31).
    S : ndarray, shape (n, n)
        Stabilising solution of the corrected Eq. 32.
    closed_loop_eigenvalues : ndarray, shape (n,)
        Eigenvalues of ``A - B K``.
    spectral_radius : float
        ``max |eig(A - B K)|`` (< 1).
    """

    K: FloatArray
    S: FloatArray
    closed_loop_eigenvalues: NDArray[np.complex128]
    spectral_radius: float


def _rank(m: NDArray[Any], rtol: float = 1e-10) -> int:
    sv = np.linalg.svd(m, compute_uv=False)
    if sv.size == 0 or sv[0] == 0:
        return 0
    return int(np.sum(sv > rtol * sv[0]))


def validate_lqr_problem(a: Any, b: Any, q: Any, r: Any) -> tuple[FloatArray, ...]:
    """Check a discrete LQR problem before solving it; return the arrays as float.

    Checks: finite entries; shapes (A n x n, B n x m, Q n x n, R m x m); Q and R symmetric;
    Q positive semidefinite; R positive definite; (A, B) stabilizable and (A, Q^1/2)
    detectable, both by the PBH rank test on every eigenvalue with ``|lambda| >= 1``.

    Raises
    ------
    DesignError
        Naming the first failed check.
    """
    arrays = []
    for name, x in (("A", a), ("B", b), ("Q", q), ("R", r)):
        arr = np.asarray(x, dtype=float) if not isinstance(x, np.ndarray) else x.astype(float)
        if arr.ndim == 0:
            arr = arr.reshape(1, 1)
        _check_matrix(name, arr)
        arrays.append(arr)
    a, b, q, r = arrays
    n = a.shape[0]
    if a.shape != (n, n):
        raise DesignError(f"A: must be square, got shape {a.shape}")
    if b.shape[0] != n:
        raise DesignError(f"B: must have {n} rows (like A), got shape {b.shape}")
    m = b.shape[1]
    if q.shape != (n, n):
        raise DesignError(f"Q: must be {n}x{n} (like A), got shape {q.shape}")
    if r.shape != (m, m):
        raise DesignError(f"R: must be {m}x{m} (B has {m} inputs), got shape {r.shape}")
    for name, x in (("Q", q), ("R", r)):
        if not np.allclose(x, x.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(x).max())):
            raise DesignError(f"{name}: must be symmetric")
    q_eig = np.linalg.eigvalsh(0.5 * (q + q.T))
    q_tol = 1e-10 * max(1.0, np.abs(q_eig).max())
    if q_eig.min() < -q_tol:
        raise DesignError(
            f"Q: must be positive semidefinite (Q >= 0); smallest eigenvalue {q_eig.min():.6g}"
        )
    r_eig = np.linalg.eigvalsh(0.5 * (r + r.T))
    if not r_eig.min() > 0:
        raise DesignError(
            f"R: must be positive definite (R > 0); smallest eigenvalue {r_eig.min():.6g}"
        )
    w, v = np.linalg.eigh(0.5 * (q + q.T))
    q_half = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T
    eye = np.eye(n)
    for lam in np.linalg.eigvals(a):
        if abs(lam) < _MARGINAL_MODULUS:
            continue
        if _rank(np.hstack([lam * eye - a, b.astype(complex)])) < n:
            raise DesignError(
                f"(A, B): not stabilizable: the mode at eigenvalue {lam:.6g} (|lambda| = "
                f"{abs(lam):.6g} >= 1) is uncontrollable (PBH test)"
            )
        if _rank(np.vstack([lam * eye - a, q_half.astype(complex)])) < n:
            raise DesignError(
                f"(A, Q^1/2): not detectable: the mode at eigenvalue {lam:.6g} (|lambda| = "
                f"{abs(lam):.6g} >= 1) is not seen by the cost (PBH test); weight it in Q"
            )
    return a, b, 0.5 * (q + q.T), 0.5 * (r + r.T)


def solve_lqr(a: Any, b: Any, q: Any, r: Any) -> LqrDesign:
    """Validate, then solve the discrete LQR problem (corrected Eq. 32, Eq. 31).

    Parameters
    ----------
    a : array_like, shape (n, n)
    b : array_like, shape (n, m)
    q : array_like, shape (n, n)
        State weight, Q >= 0.
    r : array_like, shape (m, m)
        Input weight, R > 0.

    Returns
    -------
    LqrDesign

    Raises
    ------
    DesignError
        If the problem fails :func:`validate_lqr_problem`, the Riccati solver fails, or the
        closed loop ``A - B K`` is not strictly stable.
    """
    a, b, q, r = validate_lqr_problem(a, b, q, r)
    try:
        s = scipy.linalg.solve_discrete_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"Riccati equation (Eq. 32): no stabilising solution: {exc}") from None
    s = 0.5 * (s + s.T)
    gram = r + b.T @ s @ b
    k = np.linalg.solve(gram, b.T @ s @ a)
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(k))):
        raise DesignError("Riccati equation (Eq. 32): solution is not finite")
    eig = np.linalg.eigvals(a - b @ k)
    rho = float(np.max(np.abs(eig)))
    if not rho < 1.0:
        raise DesignError(
            f"closed loop A - B K is not stable: spectral radius {rho:.9g} >= 1"
        )
    return LqrDesign(K=k, S=s, closed_loop_eigenvalues=eig, spectral_radius=rho)


@dataclasses.dataclass(frozen=True)
class ControllerGain:
    """An LQR gain for one control mode, with the model it was designed on.

    Attributes
    ----------
    mode : str
        One of :data:`LQR_DESIGNS`.
    plant : DesignPlant
        The design model without the integral state (observer model).
    K_state : ndarray, shape (m, n)
        Gain on the plant states.
    K_integral : ndarray, shape (m,) or None
        Gain on the integral of ``y`` (None without integral action).
    lqr : LqrDesign
        The full solution (on the augmented model when integral).
    weights : LqrWeights
        With their units.
    """

    mode: str
    plant: DesignPlant
    K_state: FloatArray
    K_integral: FloatArray | None
    lqr: LqrDesign
    weights: LqrWeights

    @property
    def weight_units(self) -> str:
        """The units of :attr:`weights` (``weights.units``)."""
        return self.weights.units

    @property
    def integral(self) -> bool:
        return self.K_integral is not None


def design_controller_gain(
    plant: DesignPlant,
    mode: str,
    weights: LqrWeights,
    *,
    weight_units: str | None = None,
) -> ControllerGain:
    """Design the LQR gain of a mode on ``plant`` (outputs must include ``y``, ``y_dot`` and,
    for ``mmam``, ``s``).

    ``base`` has no integral state; ``base_integral`` and ``mmam`` append the integral of
    ``y`` (Eq. 34), weighted by ``q4``. ``weight_units`` is deprecated (the weights carry
    their units).
    """
    weights = with_units(weights, weight_units, "design_controller_gain")
    _check_mode(mode)
    integral = mode != "base"
    tip = plant.output_row("y")
    vel = plant.output_row("y_dot")
    stroke = plant.output_row("s") if "s" in plant.output_names else None
    design_model = augment_with_integral(plant, "y") if integral else plant
    q, r = weight_matrices(
        design_model,
        weights,
        integral=integral,
        tip_position=tip,
        tip_velocity=vel,
        stroke=stroke,
    )
    lqr = solve_lqr(design_model.A, design_model.B, q, r)
    n = plant.n_states
    return ControllerGain(
        mode=mode,
        plant=plant,
        K_state=lqr.K[:, :n],
        K_integral=lqr.K[:, n] if integral else None,
        lqr=lqr,
        weights=weights,
    )
