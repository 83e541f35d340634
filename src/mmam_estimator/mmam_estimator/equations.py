"""The paper's estimator equations (Section 5, Eqs. 22-28) as plain functions.

Pure module (numpy/scipy). State ``x = [y, y_dot]`` (absolute tip position [m], velocity
[m/s]); ``R_w`` [m^2/s^4] the variance of each 2 ms accelerometer sample's error, ``R_v`` [m^2]
that of one vision sample. :func:`periodic_steady_state` gives the figures of
``kalman_design``; the on-line filter (:mod:`mmam_estimator.kalman`) is tested against these.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import scipy.linalg

from mmam_common.rig.arrays import FloatArray

__all__ = [
    "PeriodicSteadyState",
    "lifted_system",
    "measurement_update",
    "n_step_covariance",
    "n_step_noise_coefficients",
    "periodic_steady_state",
    "time_update",
    "transition",
]

def transition(dt: float) -> tuple[FloatArray, FloatArray]:
    """``F`` (2x2) and ``G`` (2,) of Eq. 22 for a step of ``dt`` [s]."""
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([0.5 * dt * dt, dt])


def time_update(x: FloatArray, P: FloatArray, u: float, dt: float, R_w: float) -> tuple[FloatArray, FloatArray]:
    """One time update (Eq. 24): ``x+ = F x + G u``, ``P+ = F P F^T + G R_w G^T``.

    Parameters
    ----------
    x : ndarray, shape (2,)
        State ``[y, y_dot]`` [m, m/s].
    P : ndarray, shape (2, 2)
        Its error covariance.
    u : float
        Measured acceleration held over the step [m/s^2].
    dt : float
        Step [s].
    R_w : float
        Variance of the acceleration sample's error [m^2/s^4].

    Returns
    -------
    x_next : ndarray, shape (2,)
    P_next : ndarray, shape (2, 2)
    """
    F, G = transition(dt)
    return F @ x + G * u, F @ P @ F.T + R_w * np.outer(G, G)


def n_step_noise_coefficients(N: int, T: float) -> tuple[float, float, float]:
    """``(a1, a2, a3)`` of Eq. 25: the ``R_w`` coefficients of ``N`` steps of Eq. 24.

    ``sum_{j=0}^{N-1} F^j G G^T F^jT = [[a1, a2], [a2, a3]]`` with ``F^j G = [T^2 (j + 1/2), T]``:
    ``a1 = T^4 sum (j + 1/2)^2 = T^4 (N^3/3 - N/12)`` (the same as the paper's
    ``N^3 T^4/3 - N T^4/12``), ``a2 = T^3 sum (j + 1/2) = N^2 T^3 / 2``, ``a3 = N T^2``.

    Parameters
    ----------
    N : int
        Number of accelerometer steps per vision sample.
    T : float
        Accelerometer period [s].

    Returns
    -------
    tuple of float
        ``a1`` [s^4], ``a2`` [s^3], ``a3`` [s^2].
    """
    return T**4 * (N**3 / 3.0 - N / 12.0), N**2 * T**3 / 2.0, N * T**2


def n_step_covariance(P: FloatArray, N: int, T: float, R_w: float) -> FloatArray:
    """Covariance just before the next vision sample, ``N`` steps after ``P`` (Eq. 25).

    (The paper writes ``F_{(k+1)N}`` for the covariance ``P^-_{(k+1)N}``.)

    Parameters
    ----------
    P : ndarray, shape (2, 2)
        Covariance just after a vision update ``P_{kN}``.
    N : int
        Steps between vision samples.
    T : float
        Accelerometer period [s].
    R_w : float
        Per-sample accelerometer error variance [m^2/s^4].

    Returns
    -------
    ndarray, shape (2, 2)
        ``P^-_{(k+1)N}``.
    """
    a1, a2, a3 = n_step_noise_coefficients(N, T)
    p_y, p_yv, p_v = P[0, 0], P[0, 1], P[1, 1]
    nt = N * T
    pyy = a1 * R_w + p_y + 2.0 * nt * p_yv + nt * nt * p_v
    pyv = a2 * R_w + p_yv + nt * p_v
    pvv = a3 * R_w + p_v
    return np.array([[pyy, pyv], [pyv, pvv]])


def measurement_update(
    x: FloatArray, P: FloatArray, z: float, R_v: float, joseph: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Vision measurement update (Eqs. 26-28) with ``H = [1, 0]``.

    Parameters
    ----------
    x : ndarray, shape (2,)
        Prior state ``x^-``.
    P : ndarray, shape (2, 2)
        Prior covariance ``P^-``.
    z : float
        Vision position [m].
    R_v : float
        Vision error variance [m^2].
    joseph : bool
        Joseph form ``(I - L H) P (I - L H)^T + L R_v L^T`` (default, stays PSD) instead of
        Eq. 28's ``(I - L H) P``; equal in exact arithmetic for the optimal gain. The Joseph
        result is symmetrized.

    Returns
    -------
    x_post : ndarray, shape (2,)
    P_post : ndarray, shape (2, 2)
    gain : ndarray, shape (2,)
        ``L`` of Eq. 27 [-, 1/s].
    nis : float
        Squared normalized innovation ``nu^2 / S`` (chi-square with 1 dof when consistent).
    """
    H = np.array([1.0, 0.0])
    S = float(H @ P @ H) + R_v
    gain = P @ H / S
    innovation = z - float(H @ x)
    x_post = x + gain * innovation
    A = np.eye(2) - np.outer(gain, H)
    if joseph:
        P_post = A @ P @ A.T + R_v * np.outer(gain, gain)
        P_post = 0.5 * (P_post + P_post.T)
    else:
        P_post = A @ P
    return x_post, P_post, gain, innovation * innovation / S


def lifted_system(N: int, T: float, R_w: float) -> tuple[FloatArray, FloatArray]:
    """The N-step (vision-rate) system: ``F_N = F^N`` and ``Q_N = R_w [[a1, a2], [a2, a3]]`` (Eq. 25)."""
    a1, a2, a3 = n_step_noise_coefficients(N, T)
    return np.array([[1.0, N * T], [0.0, 1.0]]), R_w * np.array([[a1, a2], [a2, a3]])


@dataclasses.dataclass(frozen=True)
class PeriodicSteadyState:
    """Steady state of the periodic multirate filter, just before/after a vision update.

    Attributes
    ----------
    P_prior, P_post : ndarray, shape (2, 2)
        Covariance just before and just after the vision update.
    gain : ndarray, shape (2,)
        Steady Kalman gain ``[L_y, L_ydot]`` (Eq. 27) [-, 1/s].
    """

    P_prior: FloatArray
    P_post: FloatArray
    gain: FloatArray

    def as_dict(self) -> dict[str, Any]:
        """The figures printed by ``kalman_design --json``."""
        return {
            "std_y_prior_m": math.sqrt(self.P_prior[0, 0]),
            "std_y_post_m": math.sqrt(self.P_post[0, 0]),
            "std_ydot_prior_mps": math.sqrt(self.P_prior[1, 1]),
            "std_ydot_post_mps": math.sqrt(self.P_post[1, 1]),
            "gain": [float(self.gain[0]), float(self.gain[1])],
        }


def periodic_steady_state(N: int, T: float, R_w: float, R_v: float) -> PeriodicSteadyState:
    """Solve the periodic Riccati equation exactly, as the DARE of the lifted system.

    Between vision samples the covariance obeys Eq. 25, ``P^-_{next} = F_N P F_N^T + Q_N``,
    with ``P`` from Eq. 28; the prior is the stabilizing solution of the filter DARE of
    ``(F_N, H, Q_N, R_v)``.

    Parameters
    ----------
    N : int
        Accelerometer steps per vision sample (>= 1).
    T : float
        Accelerometer period [s] (> 0).
    R_w, R_v : float
        Per-sample accelerometer [m^2/s^4] and vision [m^2] error variances (> 0).

    Raises
    ------
    ValueError
        If an argument is out of range.
    """
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ValueError(f"N: expected an integer >= 1, got {N!r}")
    for name, value in (("T", T), ("R_w", R_w), ("R_v", R_v)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    F_N, Q_N = lifted_system(int(N), float(T), float(R_w))
    H = np.array([[1.0, 0.0]])
    try:
        P_prior = scipy.linalg.solve_discrete_are(F_N.T, H.T, Q_N, np.array([[float(R_v)]]))
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ArithmeticError(
            f"the Riccati equation of N = {int(N)}, T = {float(T)!r} s (vision every {int(N) * float(T):g} s) "
            f"cannot be solved in double precision ({exc})"
        ) from None
    if not np.all(np.isfinite(P_prior)):
        raise ArithmeticError(f"the Riccati solution of N = {int(N)}, T = {float(T)!r} s is not finite")
    P_prior = 0.5 * (P_prior + P_prior.T)
    R_v = float(R_v)
    S = P_prior[0, 0] + R_v
    gain = P_prior[:, 0] / S
    # Eq. 28, P+ = P- - L P-[0, :], written without cancellation where it matters: the
    # position entries as P-[0, j] R_v / S (a sum of positive terms). The naive P-00 - L0 P-00
    # subtracts two numbers near P-00 whose difference is ~R_v: once P-00 / R_v exceeds
    # 1/eps (vision every >= ~10^8 steps at the default noises) it came out 0.0.
    # The velocity entry keeps Eq. 28 (its result is of the order of P-11, no cancellation).
    p_yy = P_prior[0, 0] * R_v / S
    p_yv = P_prior[0, 1] * R_v / S
    p_vv = P_prior[1, 1] - gain[1] * P_prior[0, 1]
    P_post = np.array([[p_yy, p_yv], [p_yv, p_vv]])
    return PeriodicSteadyState(P_prior=P_prior, P_post=P_post, gain=gain)
