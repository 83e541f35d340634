"""Full-state observer of the design model (Section 6: "a full state observer is applied").

Pure (numpy/scipy). Steady-state Kalman filter in *current-estimator* form on the design
model of Eq. 29, from the measured outputs (the estimator's ``y`` and ``y_dot``, the LVDT
``s = Y - y``, the encoder ``X``; ``s`` is absent when the proof mass is clamped)::

    correct:  x(k|k)   = x(k|k-1) + L (z(k) - C x(k|k-1))
    predict:  x(k+1|k) = A x(k|k) + B u_applied(k)

``L = P C^T (C P C^T + V)^{-1}`` with ``P`` the a-priori error covariance solving the dual
Riccati equation ``P = A P A^T - A P C^T (C P C^T + V)^{-1} C P A^T + W``. ``u_applied`` is
the command after saturation (what the amplifier really gets).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from mmam_common.rig.arrays import FloatArray
from mmam_controller.design import DesignError, DesignPlant, solve_lqr

__all__ = [
    "DEFAULT_MEASUREMENT_STD",
    "ObserverNoise",
    "ObserverGain",
    "design_observer",
    "StateObserver",
]

DEFAULT_MEASUREMENT_STD: dict[str, float] = {
    "y": 2e-4,  # m: Kalman estimate of the tip position (Section 5)
    "y_dot": 5e-3,  # m/s: its velocity
    "s": 2e-5,  # m: LVDT
    "X": 2e-5,  # m: encoder quantisation at the slide (r / N per count)
}
"""Measurement noise standard deviations per output name (SI)."""


@dataclasses.dataclass(frozen=True)
class ObserverNoise:
    """Noise model of the observer design.

    Attributes
    ----------
    force_std_N : float
        Standard deviation of the tip force per sample [N] (enters through the ``F_ext``
        column of the model: the strike and unmodelled forces).
    state_std : float
        Small white noise on every state (regularises the Riccati equation) [state units].
    measurement_std : Mapping[str, float]
        Per output name [SI]; :data:`DEFAULT_MEASUREMENT_STD` for missing names.
    """

    force_std_N: float = 1.0
    state_std: float = 1e-5
    measurement_std: Mapping[str, float] = dataclasses.field(
        default_factory=lambda: dict(DEFAULT_MEASUREMENT_STD)
    )

    def __post_init__(self) -> None:
        for name in ("force_std_N", "state_std"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise DesignError(f"{name}: must be a finite number >= 0, got {value!r}")
        for name, value in self.measurement_std.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"measurement_std[{name}]: must be finite and > 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class ObserverGain:
    """Observer design.

    Attributes
    ----------
    L : ndarray, shape (n, p)
        Current-estimator (filter) gain.
    P : ndarray, shape (n, n)
        A-priori error covariance.
    error_spectral_radius : float
        ``max |eig(A (I - L C))|`` (< 1): the a-priori error dynamics.
    """

    L: FloatArray
    P: FloatArray
    error_spectral_radius: float


def design_observer(plant: DesignPlant, noise: ObserverNoise | None = None) -> ObserverGain:
    """Steady-state Kalman filter gain of ``plant`` (solved as the dual LQR problem).

    Raises
    ------
    DesignError
        If (A, C) is not detectable, or the noise model leaves a marginal mode unexcited.
    """
    noise = noise or ObserverNoise()
    n = plant.n_states
    w = noise.state_std**2 * np.eye(n)
    if plant.disturbance is not None:
        w = w + noise.force_std_N**2 * np.outer(plant.disturbance, plant.disturbance)
    stds = [noise.measurement_std.get(name, DEFAULT_MEASUREMENT_STD.get(name)) for name in plant.output_names]
    if any(s is None for s in stds):
        missing = [n_ for n_, s in zip(plant.output_names, stds) if s is None]
        raise DesignError(f"measurement_std: no noise level for output(s) {', '.join(missing)}")
    v = np.diag(np.square(cast("list[float]", stds)))  # no None left: checked just above
    try:
        dual = solve_lqr(plant.A.T, plant.C.T, w, v)
    except DesignError as exc:
        text = str(exc).replace("(A, B): not stabilizable", "(A, C): not detectable").replace(
            "(A, Q^1/2): not detectable", "(A, W^1/2): noise does not excite"
        )
        raise DesignError(f"observer: {text}") from None
    p = dual.S
    c = plant.C
    gain = np.linalg.solve(c @ p @ c.T + v, c @ p).T
    err = plant.A @ (np.eye(n) - gain @ c)
    rho = float(np.max(np.abs(np.linalg.eigvals(err))))
    if not rho < 1.0:
        raise DesignError(f"observer: error dynamics not stable, spectral radius {rho:.9g}")
    return ObserverGain(L=gain, P=p, error_spectral_radius=rho)


class StateObserver:
    """Run the current-estimator Kalman filter (see module docstring).

    Parameters
    ----------
    plant : DesignPlant
    gain : ObserverGain
    """

    def __init__(self, plant: DesignPlant, gain: ObserverGain) -> None:
        if gain.L.shape != (plant.n_states, plant.C.shape[0]):
            raise DesignError(
                f"observer gain: shape {gain.L.shape} does not fit the model "
                f"({plant.n_states} states, {plant.C.shape[0]} outputs)"
            )
        self.plant = plant
        self.gain = gain
        self._prior = np.zeros(plant.n_states)
        self._posterior = np.zeros(plant.n_states)

    def reset(self, state: ArrayLike | None = None) -> None:
        """Set the prior to ``state`` (zeros when omitted)."""
        x = np.zeros(self.plant.n_states) if state is None else np.asarray(state, float).copy()
        self._prior = x
        self._posterior = x.copy()

    @property
    def estimate(self) -> FloatArray:
        """Latest corrected estimate x(k|k), shape (n,)."""
        return self._posterior.copy()

    @property
    def prior(self) -> FloatArray:
        """Prediction x(k|k-1), shape (n,)."""
        return self._prior.copy()

    def correct(self, z: ArrayLike) -> tuple[FloatArray, int]:
        """Correct with the measurements ``z`` (shape (p,), ``plant.output_names`` order).

        Non-finite entries are ignored (their innovation is set to zero).

        Returns
        -------
        estimate : ndarray, shape (n,)
        rejected : int
            How many entries of ``z`` were non-finite.
        """
        z = np.asarray(z, dtype=float).reshape(-1)
        if z.shape != (self.plant.C.shape[0],):
            raise ValueError(f"measurements: expected shape ({self.plant.C.shape[0]},), got {z.shape}")
        predicted = self.plant.C @ self._prior
        innovation = z - predicted
        bad = ~np.isfinite(innovation)
        innovation[bad] = 0.0
        self._posterior = self._prior + self.gain.L @ innovation
        return self._posterior.copy(), int(bad.sum())

    def predict(self, u_applied: ArrayLike) -> None:
        """Propagate to the next sample with the input actually applied (shape (m,))."""
        u = np.asarray(u_applied, dtype=float).reshape(-1)
        self._prior = self.plant.A @ self._posterior + self.plant.B @ u
        self._posterior = self._prior.copy()
