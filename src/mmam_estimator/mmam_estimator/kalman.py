"""Multirate Kalman filter of the end point: 2 ms accelerometer input, slow vision (Section 5).

Pure core (numpy/scipy only, no rclpy); time is passed in explicitly as integer nanoseconds.

Model (Eqs. 22-23), state ``x = [y, y_dot]`` (absolute tip position [m] and velocity [m/s]):

.. math::

    x_{k+1} = F x_k + G (u_k + w_k),\\quad F = [[1, T], [0, 1]],\\quad G = [T^2/2, T]^T

    z_{jN} = H x_{jN} + v_{jN},\\quad H = [1, 0]

where ``u_k`` is the accelerometer sample at ``t_k`` held over ``[t_k, t_{k+1})`` and ``z`` the
vision position. (The seed's Eq. 23 writes ``u`` for the measurement error in its first line;
it is ``v``, as its second line says.)

Noise conventions
-----------------
``R_w`` [m^2/s^4] is the variance of the error ``w_k`` of *each* 2 ms accelerometer sample
(the paper's ``R_w = E{w w^T}``, a per-sample variance, not a continuous-time density), and
``R_v`` [m^2] the variance of the error of *one* vision sample.

Functions
---------
:func:`time_update` (Eq. 24), :func:`n_step_covariance` (Eq. 25 closed form),
:func:`measurement_update` (Eqs. 26-28, Joseph or standard form),
:func:`lifted_system` and :func:`periodic_steady_state` (steady state of the periodic filter),
and :class:`MultirateKalman`, the on-line filter with vision by timestamp, late vision
(re-propagation from a short history), dropouts, Mahalanobis gating and input checks.
See docs/estimator.md.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import deque
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg

from mmam_common.params import ParameterError

__all__ = [
    "KalmanConfig",
    "validate_kalman_config",
    "Estimate",
    "VisionResult",
    "GateStatistics",
    "PeriodicSteadyState",
    "MultirateKalman",
    "REJECT_REASONS",
    "EVENT_NAMES",
    "transition",
    "time_update",
    "n_step_covariance",
    "n_step_noise_coefficients",
    "measurement_update",
    "lifted_system",
    "periodic_steady_state",
]

NS_PER_S = 1_000_000_000

REJECT_REASONS = (
    "accel_bad_stamp",
    "accel_repeated_stamp",
    "accel_backwards_stamp",
    "accel_wrong_size",
    "accel_nonfinite",
    "accel_out_of_range",
    "vision_bad_stamp",
    "vision_wrong_size",
    "vision_nonfinite",
    "vision_out_of_range",
    "vision_duplicate",
    "vision_too_late",
    "vision_too_early",
    "vision_before_start",
    "numerical",
)
"""Every reason an input can be rejected for; keys of :attr:`MultirateKalman.rejected`."""

EVENT_NAMES = (
    "accel_samples",
    "vision_samples",
    "vision_invalid",
    "accel_gap_resets",
    "replays",
    "replayed_steps",
)
"""Counters of :attr:`MultirateKalman.events` (not rejections)."""


# ---------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class KalmanConfig:
    """Settings of :class:`MultirateKalman`; check with :func:`validate_kalman_config`.

    Attributes
    ----------
    accel_noise_var : float
        ``R_w`` [m^2/s^4]: variance of each 2 ms accelerometer sample's error (Eq. 24), > 0.
    vision_noise_var : float
        ``R_v`` [m^2]: variance of one vision sample's error (Eq. 27), > 0.
    period_s : float
        Nominal accelerometer period ``T`` [s], > 0.
    vision_every : int
        Nominal ``N`` with ``T_v = N T`` (used for the design figures only; vision is fused
        by timestamp), >= 1.
    gate_threshold : float
        Mahalanobis gate on the squared normalized innovation ``nu^2 / S`` (chi-square,
        1 degree of freedom), > 0. The first vision sample fused is never gated.
    max_latency_s : float
        Oldest vision exposure, relative to the newest accelerometer stamp, still fused
        (retroactively) [s], >= 0.
    dropout_after_s : float
        Vision is flagged overdue when the last accepted sample is older than this [s], > 0.
    history_length : int
        Accelerometer steps kept for re-propagation; must cover ``max_latency_s / period_s``
        plus 2.
    max_vision_lead_s : float
        A vision exposure more than this ahead of the newest accelerometer stamp is rejected
        [s], >= 0.
    max_accel_gap_s : float
        A gap between accelerometer stamps longer than this restarts the filter (history
        cleared, covariance widened by the initial covariance) [s], > period_s.
    accel_limit : float
        Accelerometer samples with ``|a|`` above this are rejected [m/s^2], > 0.
    position_limit : float
        Vision samples with ``|z|`` above this are rejected [m], > 0.
    max_consecutive_gated : int
        After this many consecutive gated vision samples the next one is fused anyway, with
        ``initial_covariance`` added to the prior first so that the estimate jumps to it
        (recovery from a diverged estimate or a real jump); 0 never forces, >= 0.
    initial_state : tuple of float
        ``(y, y_dot)`` at the first accelerometer sample [m, m/s].
    initial_covariance : tuple of tuple of float
        2x2 symmetric positive definite ``P_0`` [m^2, m^2/s; m^2/s, m^2/s^2].
    initialise_at_rest : bool
        Bumpless start (issue 9): the first vision sample fused sets ``y`` to its position and
        ``y_dot`` to 0 (the rig is at rest until then), with covariance
        ``diag(R_v, P_post[1, 1])``: the position is as good as one vision sample, the velocity
        as good as the converged filter's (:func:`periodic_steady_state`). The default is a
        Kalman update of the guess ``initial_state``/``initial_covariance``, whose velocity
        variance then lets the first vision samples drive a velocity transient of about
        (vision noise) / T_v: 0.9 in/s with the paper's figures, which the base-motor loops
        answered with full voltage before any strike.
    """

    accel_noise_var: float
    vision_noise_var: float
    period_s: float = 0.002
    vision_every: int = 15
    gate_threshold: float = 16.0
    max_latency_s: float = 0.1
    dropout_after_s: float = 0.1
    history_length: int = 256
    max_vision_lead_s: float = 0.1
    max_accel_gap_s: float = 0.1
    accel_limit: float = 1000.0
    position_limit: float = 100.0
    max_consecutive_gated: int = 10
    initial_state: tuple[float, float] = (0.0, 0.0)
    initial_covariance: tuple[tuple[float, float], tuple[float, float]] = ((1e-4, 0.0), (0.0, 1e-2))
    initialise_at_rest: bool = False

    @classmethod
    def from_std(cls, accel_noise_std: float, vision_noise_std: float, **kwargs: Any) -> KalmanConfig:
        """Build from standard deviations: ``R_w = accel_noise_std^2``, ``R_v = vision_noise_std^2``.

        Parameters
        ----------
        accel_noise_std : float
            Per-sample accelerometer error std [m/s^2].
        vision_noise_std : float
            Per-sample vision error std [m].
        """
        return cls(
            accel_noise_var=_number("accel_noise_std", accel_noise_std) ** 2,
            vision_noise_var=_number("vision_noise_std", vision_noise_std) ** 2,
            **kwargs,
        )


def _number(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: value {value!r} is not finite")
    return value


def _integer(name: str, value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ParameterError(f"{name}: expected an integer, got {value!r}")
    return int(value)


def validate_kalman_config(config: KalmanConfig) -> KalmanConfig:
    """Check every field of ``config``; return it unchanged if valid.

    Raises
    ------
    ParameterError
        Naming the field, for a wrong type, a non-finite value, a value out of range, a
        history too short for ``max_latency_s``, or an initial covariance that is not
        symmetric positive definite.
    """
    if not isinstance(config, KalmanConfig):
        raise ParameterError(f"config: expected a KalmanConfig, got {type(config).__name__}")
    positive = ("accel_noise_var", "vision_noise_var", "period_s", "gate_threshold",
                "dropout_after_s", "accel_limit", "position_limit")
    for name in positive:
        if not _number(name, getattr(config, name)) > 0:
            raise ParameterError(f"{name}: value {getattr(config, name)!r} must be > 0")
    for name in ("max_latency_s", "max_vision_lead_s"):
        if not _number(name, getattr(config, name)) >= 0:
            raise ParameterError(f"{name}: value {getattr(config, name)!r} must be >= 0")
    if not _number("max_accel_gap_s", config.max_accel_gap_s) > config.period_s:
        raise ParameterError(
            f"max_accel_gap_s: value {config.max_accel_gap_s!r} must be > period_s ({config.period_s})"
        )
    if _integer("vision_every", config.vision_every) < 1:
        raise ParameterError(f"vision_every: value {config.vision_every!r} must be >= 1")
    if _integer("max_consecutive_gated", config.max_consecutive_gated) < 0:
        raise ParameterError(f"max_consecutive_gated: value {config.max_consecutive_gated!r} must be >= 0")
    needed = math.ceil(config.max_latency_s / config.period_s) + 2
    if _integer("history_length", config.history_length) < needed:
        raise ParameterError(
            f"history_length: value {config.history_length!r} must be >= {needed} "
            f"(max_latency_s / period_s + 2)"
        )
    x0 = np.asarray(config.initial_state, dtype=float) if _is_numeric_seq(config.initial_state) else None
    if x0 is None or x0.shape != (2,):
        raise ParameterError(f"initial_state: expected (y, y_dot), got {config.initial_state!r}")
    if not np.all(np.isfinite(x0)):
        raise ParameterError("initial_state: has non-finite entries")
    p0 = np.asarray(config.initial_covariance, dtype=float) if _is_numeric_seq(config.initial_covariance) else None
    if p0 is None or p0.shape != (2, 2):
        raise ParameterError(f"initial_covariance: expected a 2x2 matrix, got {config.initial_covariance!r}")
    if not np.all(np.isfinite(p0)):
        raise ParameterError("initial_covariance: has non-finite entries")
    if abs(p0[0, 1] - p0[1, 0]) > 1e-12 * max(1.0, abs(p0[0, 1])):
        raise ParameterError("initial_covariance: must be symmetric")
    if not (p0[0, 0] > 0 and p0[0, 0] * p0[1, 1] - p0[0, 1] ** 2 > 0):
        raise ParameterError("initial_covariance: must be positive definite")
    return config


def _is_numeric_seq(value: Any) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


# ---------------------------------------------------------------------------------------
# The paper's equations as plain functions
# ---------------------------------------------------------------------------------------


def transition(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``F`` (2x2) and ``G`` (2,) of Eq. 22 for a step of ``dt`` [s]."""
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([0.5 * dt * dt, dt])


def time_update(x: np.ndarray, P: np.ndarray, u: float, dt: float, R_w: float) -> tuple[np.ndarray, np.ndarray]:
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
    ``a1 = T^4 sum (j + 1/2)^2 = T^4 (N^3/3 - N/12)`` (the same as the seed's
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


def n_step_covariance(P: np.ndarray, N: int, T: float, R_w: float) -> np.ndarray:
    """Covariance just before the next vision sample, ``N`` steps after ``P`` (Eq. 25).

    (The seed writes ``F_{(k+1)N}`` for the covariance ``P^-_{(k+1)N}``.)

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
    x: np.ndarray, P: np.ndarray, z: float, R_v: float, joseph: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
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


def lifted_system(N: int, T: float, R_w: float) -> tuple[np.ndarray, np.ndarray]:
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

    P_prior: np.ndarray
    P_post: np.ndarray
    gain: np.ndarray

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
    P_prior = scipy.linalg.solve_discrete_are(F_N.T, H.T, Q_N, np.array([[float(R_v)]]))
    P_prior = 0.5 * (P_prior + P_prior.T)
    S = P_prior[0, 0] + R_v
    gain = P_prior[:, 0] / S
    P_post = P_prior - np.outer(gain, P_prior[0, :])
    P_post = 0.5 * (P_post + P_post.T)
    return PeriodicSteadyState(P_prior=P_prior, P_post=P_post, gain=gain)


# ---------------------------------------------------------------------------------------
# On-line filter
# ---------------------------------------------------------------------------------------


class Estimate(NamedTuple):
    """The filter's output at one accelerometer stamp (immutable; a NamedTuple for speed).

    Attributes
    ----------
    t_ns : int
        Stamp of the estimate (the accelerometer sample's) [ns].
    position, velocity : float
        ``y`` [m] and ``y_dot`` [m/s].
    covariance : ndarray, shape (2, 2)
        Error covariance of ``[y, y_dot]``.
    time_since_vision_s : float
        Time since the exposure of the last fused vision sample (since the filter started
        when none yet) [s].
    vision_dropout : bool
        ``time_since_vision_s > dropout_after_s``: running on the accelerometer alone.
    vision_updated : bool
        A vision sample exposed in ``(t_previous, t_ns]`` was fused in this step.
    stepped : bool
        The filter advanced to ``t_ns`` (false when the stamp was rejected: the estimate
        returned is then the previous one).
    rejected : str or None
        Why the input was rejected (a key of :data:`REJECT_REASONS`), else None. With a bad
        sample value but a good stamp the filter still steps (``stepped`` true), holding the
        last good acceleration.
    """

    t_ns: int
    position: float
    velocity: float
    covariance: np.ndarray
    time_since_vision_s: float
    vision_dropout: bool
    vision_updated: bool
    stepped: bool = True
    rejected: str | None = None


class VisionResult(NamedTuple):
    """What :meth:`MultirateKalman.vision_update` did with one vision sample.

    Attributes
    ----------
    status : str
        ``"fused"`` (fused now, possibly retroactively), ``"forced"`` (fused past the gate
        after too many consecutive gated samples), ``"gated"`` (Mahalanobis outlier),
        ``"pending"`` (exposed after the newest accelerometer stamp: fused when the
        accelerometer reaches it), ``"invalid"`` (``valid`` false: a dropout) or
        ``"rejected"``.
    reason : str or None
        Rejection reason (a key of :data:`REJECT_REASONS`) when ``status == "rejected"``.
    nis : float or None
        Squared normalized innovation, when evaluated.
    replayed_steps : int
        Accelerometer steps re-propagated to fuse a late sample.
    """

    status: str
    reason: str | None = None
    nis: float | None = None
    replayed_steps: int = 0


@dataclasses.dataclass(frozen=True)
class GateStatistics:
    """Mahalanobis-gate statistics over the vision samples currently decided.

    Attributes
    ----------
    fused, gated, forced : int
        Samples fused, rejected by the gate, fused past the gate.
    mean_nis_fused : float
        Mean squared normalized innovation of the fused samples (about 1 when consistent;
        NaN when none).
    max_nis : float
        Largest NIS seen (NaN when none).
    last_nis : float
        NIS of the most recently decided sample (NaN when none).
    """

    fused: int
    gated: int
    forced: int
    mean_nis_fused: float
    max_nis: float
    last_nis: float


class _Vision:
    __slots__ = ("t_ns", "z", "decision", "nis")

    def __init__(self, t_ns: int, z: float) -> None:
        self.t_ns = t_ns
        self.z = z
        self.decision: str | None = None  # None (pending), "fused", "gated", "forced"
        self.nis = math.nan


# One accelerometer step, posterior at t_ns:
# (t_ns, held_accel, y, v, p00, p01, p11, last_vision_ns, consecutive_gated, vision_updated)
_T, _U, _Y, _V, _P00, _P01, _P11, _LASTV, _CONSEC, _UPDATED = range(10)


class MultirateKalman:
    """The on-line multirate filter (Eqs. 22-28) with timestamped inputs.

    Call :meth:`accel_update` for every accelerometer sample (increasing stamps) and
    :meth:`vision_update` for every vision sample, in any order. A vision sample is fused at
    its exposure time ``t_e`` in the step ``(t_{k-1}, t_k]`` that contains it; if the
    estimate for ``t_k`` was already produced, the steps from ``t_k`` on are re-propagated
    from the stored history (up to ``max_latency_s`` back), so the current estimate is the
    one an in-order arrival would have given. Off-grid exposures split the step exactly
    (the held sample's error is shared by both parts).

    Parameters
    ----------
    config : KalmanConfig
        Validated with :func:`validate_kalman_config`.

    Attributes
    ----------
    rejected : dict of str to int
        Count of rejected inputs per reason (:data:`REJECT_REASONS`).
    events : dict of str to int
        Other counters (:data:`EVENT_NAMES`).
    """

    def __init__(self, config: KalmanConfig) -> None:
        self.config = validate_kalman_config(config)
        self._R_w = float(config.accel_noise_var)
        self._R_v = float(config.vision_noise_var)
        self._x0 = tuple(float(v) for v in config.initial_state)
        p0 = np.asarray(config.initial_covariance, dtype=float)
        self._p0 = (float(p0[0, 0]), float(p0[0, 1]), float(p0[1, 1]))
        self._max_latency_ns = int(round(config.max_latency_s * NS_PER_S))
        self._max_lead_ns = int(round(config.max_vision_lead_s * NS_PER_S))
        self._max_gap_ns = int(round(config.max_accel_gap_s * NS_PER_S))
        self._dropout_ns = int(round(config.dropout_after_s * NS_PER_S))
        self._history: deque[tuple] = deque(maxlen=int(config.history_length))
        self._p_rest: tuple[float, float, float] | None = None
        if config.initialise_at_rest:
            # Position: one vision sample's error (R_v). Velocity: at rest, known as well as the
            # converged filter knows it (its posterior variance); uncorrelated.
            post = periodic_steady_state(int(config.vision_every), float(config.period_s), self._R_w, self._R_v).P_post
            self._p_rest = (self._R_v, 0.0, float(post[1, 1]))
        self._history_is_complete = True  # history[0] is the filter's start (no truncation)
        self._start_ns: int | None = None
        self._start_seed: tuple | None = None  # the first record before any vision fusion
        self._visions: list[_Vision] = []  # sorted by t_ns; fused, gated or pending
        self._vision_times: list[int] = []
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.events: dict[str, int] = dict.fromkeys(EVENT_NAMES, 0)
        self._decided = {"fused": 0, "gated": 0, "forced": 0}
        self._nis_fused_sum = 0.0
        self._max_nis = math.nan
        self._last_nis = math.nan

    # -- public API ------------------------------------------------------------------

    @property
    def started(self) -> bool:
        """Whether an accelerometer sample has been accepted."""
        return bool(self._history)

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the newest accelerometer step, None before the first."""
        return self._history[-1][_T] if self._history else None

    def estimate(self) -> Estimate:
        """The estimate at the newest accelerometer stamp.

        Raises
        ------
        RuntimeError
            Before the first accelerometer sample.
        """
        if not self._history:
            raise RuntimeError("no estimate yet: no accelerometer sample accepted")
        return self._make_estimate(self._history[-1])

    def gate_statistics(self) -> GateStatistics:
        """Statistics of the Mahalanobis gate (see :class:`GateStatistics`)."""
        fused = self._decided["fused"] + self._decided["forced"]
        return GateStatistics(
            fused=self._decided["fused"],
            gated=self._decided["gated"],
            forced=self._decided["forced"],
            mean_nis_fused=self._nis_fused_sum / fused if fused else math.nan,
            max_nis=self._max_nis,
            last_nis=self._last_nis,
        )

    def time_since_vision_s(self) -> float:
        """Time from the last fused vision exposure (or the start) to the newest stamp [s]."""
        if not self._history:
            return 0.0
        record = self._history[-1]
        return (record[_T] - self._last_vision_or_start(record)) / NS_PER_S

    def accel_update(self, t_ns: int, acceleration: Any) -> Estimate:
        """Advance to the accelerometer stamp ``t_ns`` and take its sample (Eqs. 22, 24).

        The estimate at ``t_k`` uses the samples up to ``t_{k-1}`` (Eq. 22: ``u_k`` acts over
        ``[t_k, t_{k+1})``) and every vision sample exposed at or before ``t_k`` received so
        far.

        Parameters
        ----------
        t_ns : int
            Sample stamp [ns]; must increase strictly.
        acceleration : float
            Measured absolute tip acceleration [m/s^2] (a scalar or size-1 array).

        Returns
        -------
        Estimate
            At ``t_ns``; if the stamp is bad, repeated or backwards, the previous estimate
            with ``stepped=False`` (raises nothing). If only the value is bad (non-finite,
            out of range, wrong size), the filter still steps and holds the last good
            acceleration (``rejected`` names the reason).
        """
        if not _is_int_stamp(t_ns):
            return self._reject_accel("accel_bad_stamp")
        t_ns = int(t_ns)
        last = self.last_stamp_ns
        if last is not None and t_ns == last:
            return self._reject_accel("accel_repeated_stamp")
        if last is not None and t_ns < last:
            return self._reject_accel("accel_backwards_stamp")
        accel, bad_value = self._check_scalar(acceleration, self.config.accel_limit, "accel")
        if bad_value:
            self.rejected[bad_value] += 1
        self.events["accel_samples"] += 1

        if last is None or t_ns - last > self._max_gap_ns:
            if last is not None:
                self.events["accel_gap_resets"] += 1
            record = self._restart(t_ns, 0.0 if accel is None else accel)
        else:
            prev = self._history[-1]
            held = prev[_U] if accel is None else accel
            record = self._advance(prev, t_ns, held)
            if record is None:
                self.rejected["numerical"] += 1
                record = self._restart(t_ns, held)
        self._history.append(record)
        self._after_append()
        return self._make_estimate(record, rejected=bad_value)

    def vision_update(self, t_exposure_ns: int, position: Any, valid: bool = True) -> VisionResult:
        """Take one vision sample exposed at ``t_exposure_ns`` (Eqs. 23, 26-28).

        Parameters
        ----------
        t_exposure_ns : int
            Exposure instant [ns] (not the processing time).
        position : float
            Measured absolute tip position [m].
        valid : bool
            False when the landmark was not found (dropout): counted, not fused.

        Returns
        -------
        VisionResult
            Raises nothing for bad input: it is rejected and counted.
        """
        self.events["vision_samples"] += 1
        if not _is_int_stamp(t_exposure_ns):
            return self._reject_vision("vision_bad_stamp")
        t_e = int(t_exposure_ns)
        try:
            is_valid = bool(valid)
        except (TypeError, ValueError):  # e.g. an array
            return self._reject_vision("vision_wrong_size")
        if not is_valid:
            self.events["vision_invalid"] += 1
            return VisionResult(status="invalid")
        z, bad_value = self._check_scalar(position, self.config.position_limit, "vision")
        if bad_value:
            return self._reject_vision(bad_value)
        last = self.last_stamp_ns
        if last is not None:
            if t_e > last + self._max_lead_ns:
                return self._reject_vision("vision_too_early")
            if t_e < last - self._max_latency_ns:
                return self._reject_vision("vision_too_late")
            first = self._history[0][_T]
            if t_e < first or (t_e == first and not self._history_is_complete):
                return self._reject_vision("vision_before_start" if self._history_is_complete else "vision_too_late")
        index = bisect.bisect_left(self._vision_times, t_e)
        if index < len(self._vision_times) and self._vision_times[index] == t_e:
            return self._reject_vision("vision_duplicate")
        vision = _Vision(t_e, z)
        self._vision_times.insert(index, t_e)
        self._visions.insert(index, vision)
        if last is None and len(self._visions) > self.config.history_length:
            # No accelerometer yet: keep a bounded backlog, dropping the oldest exposure.
            self._drop_visions_before(self._vision_times[1], "vision_before_start")
            if vision.t_ns < self._vision_times[0]:
                return VisionResult(status="rejected", reason="vision_before_start")
        if last is None or t_e > last:
            return VisionResult(status="pending")
        replayed = self._replay_from(t_e)
        return VisionResult(status=vision.decision or "pending", nis=vision.nis, replayed_steps=replayed)

    # -- internals -------------------------------------------------------------------

    def _reject_accel(self, reason: str) -> Estimate:
        self.rejected[reason] += 1
        if self._history:
            return self._make_estimate(self._history[-1], stepped=False, rejected=reason)
        p = np.array([[self._p0[0], self._p0[1]], [self._p0[1], self._p0[2]]])
        return Estimate(0, self._x0[0], self._x0[1], p, 0.0, False, False, stepped=False, rejected=reason)

    def _reject_vision(self, reason: str) -> VisionResult:
        self.rejected[reason] += 1
        return VisionResult(status="rejected", reason=reason)

    @staticmethod
    def _check_scalar(value: Any, limit: float, prefix: str) -> tuple[float | None, str | None]:
        if type(value) is float:
            number = value
        elif isinstance(value, (bool, np.bool_)):
            return None, f"{prefix}_wrong_size"
        elif isinstance(value, (int, float, np.integer, np.floating)):
            number = float(value)
        else:
            try:
                array = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                return None, f"{prefix}_wrong_size"
            if array.size != 1:
                return None, f"{prefix}_wrong_size"
            number = float(array.reshape(()))
        if not math.isfinite(number):
            return None, f"{prefix}_nonfinite"
        if abs(number) > limit:
            return None, f"{prefix}_out_of_range"
        return number, None

    def _last_vision_or_start(self, record: tuple) -> int:
        return record[_LASTV] if record[_LASTV] is not None else self._start_ns

    def _make_estimate(self, record: tuple, stepped: bool = True, rejected: str | None = None) -> Estimate:
        last_vision = record[_LASTV]
        since_ns = record[_T] - (self._start_ns if last_vision is None else last_vision)
        p01 = record[_P01]
        return Estimate(
            record[_T],
            record[_Y],
            record[_V],
            np.array([[record[_P00], p01], [p01, record[_P11]]]),
            since_ns / NS_PER_S,
            since_ns > self._dropout_ns,
            record[_UPDATED],
            stepped,
            rejected,
        )

    def _restart(self, t_ns: int, accel: float) -> tuple:
        """A first step at ``t_ns``: from the initial state, or after a gap from the last one."""
        if self._history:
            prev = self._history[-1]
            y, v = prev[_Y], prev[_V]
            p00, p01, p11 = prev[_P00] + self._p0[0], prev[_P01] + self._p0[1], prev[_P11] + self._p0[2]
            last_vision = prev[_LASTV]
            consecutive = prev[_CONSEC]
        else:
            y, v = self._x0
            p00, p01, p11 = self._p0
            last_vision = None
            consecutive = 0
        self._history.clear()
        self._history_is_complete = True
        self._start_ns = t_ns
        self._drop_visions_before(t_ns, "vision_before_start")
        self._start_seed = (t_ns, accel, y, v, p00, p01, p11, last_vision, consecutive, False)
        return self._fuse_at_start(self._start_seed)

    def _fuse_at_start(self, seed: tuple) -> tuple:
        """Fuse a vision sample exposed exactly at the start stamp, if any."""
        t_ns = seed[_T]
        index = bisect.bisect_left(self._vision_times, t_ns)
        if index < len(self._vision_times) and self._vision_times[index] == t_ns:
            state = np.array([seed[_Y], seed[_V]])
            P = np.array([[seed[_P00], seed[_P01]], [seed[_P01], seed[_P11]]])
            state, P, consecutive, fused = self._fuse(self._visions[index], state, P, seed[_CONSEC],
                                                     seed[_LASTV] is None)
            return (t_ns, seed[_U], state[0], state[1], P[0, 0], P[0, 1], P[1, 1],
                    t_ns if fused else seed[_LASTV], consecutive, fused)
        return seed

    def _drop_visions_before(self, t_ns: int, reason: str) -> None:
        index = bisect.bisect_left(self._vision_times, t_ns)
        for vision in self._visions[:index]:
            if vision.decision is None:
                self.rejected[reason] += 1
        del self._visions[:index]
        del self._vision_times[:index]

    def _after_append(self) -> None:
        # Once the deque has dropped its first record, the start can no longer be replayed.
        if self._history.maxlen is not None and len(self._history) == self._history.maxlen:
            self._history_is_complete = self._history[0][_T] == self._start_ns
        oldest = self._history[0][_T]
        if self._vision_times and self._vision_times[0] < oldest:
            index = bisect.bisect_left(self._vision_times, oldest)
            del self._visions[:index]
            del self._vision_times[:index]

    def _advance(self, prev: tuple, t_ns: int, held_next: float) -> tuple | None:
        """From the posterior ``prev`` to the posterior at ``t_ns`` (None if non-finite).

        ``prev[_U]`` is held over ``(prev_t, t_ns]``; ``held_next`` is stored for the next step.
        """
        t_prev = prev[_T]
        u = prev[_U]
        lo = bisect.bisect_right(self._vision_times, t_prev)
        hi = bisect.bisect_right(self._vision_times, t_ns)
        consecutive = prev[_CONSEC]
        last_vision = prev[_LASTV]
        updated = False
        dt = (t_ns - t_prev) / NS_PER_S
        R_w = self._R_w
        if lo == hi or (hi - lo == 1 and self._vision_times[lo] == t_ns):
            # Common path: whole step, then at most one vision sample at t_ns (scalar algebra).
            y = prev[_Y] + dt * prev[_V] + 0.5 * dt * dt * u
            v = prev[_V] + dt * u
            p00, p01, p11 = prev[_P00], prev[_P01], prev[_P11]
            p00 = p00 + 2.0 * dt * p01 + dt * dt * p11 + 0.25 * dt**4 * R_w
            p01 = p01 + dt * p11 + 0.5 * dt**3 * R_w
            p11 = p11 + dt * dt * R_w
            if lo != hi:
                vision = self._visions[lo]
                innovation = vision.z - y
                S = p00 + self._R_v
                nis = innovation * innovation / S
                decision, consecutive = self._decide(nis, consecutive, last_vision is None)
                self._record_decision(vision, decision, nis)
                if last_vision is None and self._p_rest is not None:
                    y, v = vision.z, 0.0
                    p00, p01, p11 = self._p_rest
                    last_vision = t_ns
                    updated = True
                elif decision != "gated":
                    if decision == "forced":
                        p00, p01, p11 = p00 + self._p0[0], p01 + self._p0[1], p11 + self._p0[2]
                        S = p00 + self._R_v
                    l0 = p00 / S
                    l1 = p01 / S
                    y += l0 * innovation
                    v += l1 * innovation
                    # Joseph form (Eq. 28 made PSD-preserving), expanded for H = [1, 0].
                    a = 1.0 - l0
                    R_v = self._R_v
                    n00 = a * a * p00 + l0 * l0 * R_v
                    n01 = a * (p01 - l1 * p00) + l0 * l1 * R_v
                    n11 = p11 - 2.0 * l1 * p01 + l1 * l1 * p00 + l1 * l1 * R_v
                    p00, p01, p11 = n00, n01, n11
                    last_vision = t_ns
                    updated = True
            record = (t_ns, held_next, y, v, p00, p01, p11, last_vision, consecutive, updated)
        else:
            record = self._advance_split(prev, t_ns, held_next, lo, hi)
        y, v, p00, p01, p11 = record[_Y:_P11 + 1]
        # finite (an inf or nan fails every comparison below or makes the sum non-finite)
        if not math.isfinite(y + v + p00 + p01 + p11):
            return None
        if not (p00 > 0 and p11 > 0 and p00 * p11 >= p01 * p01):
            return None
        return record

    def _advance_split(self, prev: tuple, t_ns: int, held_next: float, lo: int, hi: int) -> tuple:
        """A step with vision exposures inside it: augmented state ``[y, y_dot, w]``.

        The held sample's error ``w`` is one random variable over the whole step, so it is
        carried as a third state (prior variance ``R_w``) across the exposures and
        marginalized at ``t_ns``; this equals Eq. 24 when nothing splits the step.
        """
        z = np.array([prev[_Y], prev[_V], 0.0])
        P = np.zeros((3, 3))
        P[0, 0], P[0, 1], P[1, 0], P[1, 1] = prev[_P00], prev[_P01], prev[_P01], prev[_P11]
        P[2, 2] = self._R_w
        u = prev[_U]
        t = prev[_T]
        consecutive = prev[_CONSEC]
        last_vision = prev[_LASTV]
        updated = False

        def propagate(z, P, dt):
            A = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
            return A @ z + np.array([0.5 * dt * dt, dt, 0.0]) * u, A @ P @ A.T

        for vision in self._visions[lo:hi]:
            z, P = propagate(z, P, (vision.t_ns - t) / NS_PER_S)
            t = vision.t_ns
            innovation = vision.z - z[0]
            S = P[0, 0] + self._R_v
            nis = innovation * innovation / S
            decision, consecutive = self._decide(nis, consecutive, last_vision is None)
            self._record_decision(vision, decision, nis)
            if last_vision is None and self._p_rest is not None:
                z[0], z[1] = vision.z, 0.0
                P[:2, :] = 0.0
                P[:, :2] = 0.0
                P[0, 0], P[0, 1], P[1, 0], P[1, 1] = self._p_rest[0], self._p_rest[1], self._p_rest[1], self._p_rest[2]
                last_vision = t
                updated = True
            elif decision != "gated":
                if decision == "forced":
                    P[:2, :2] += np.array([[self._p0[0], self._p0[1]], [self._p0[1], self._p0[2]]])
                    S = P[0, 0] + self._R_v
                gain = P[:, 0] / S
                z = z + gain * innovation
                A = np.eye(3)
                A[:, 0] -= gain
                P = A @ P @ A.T + self._R_v * np.outer(gain, gain)
                P = 0.5 * (P + P.T)
                last_vision = t
                updated = True
        if t < t_ns:
            z, P = propagate(z, P, (t_ns - t) / NS_PER_S)
        return (t_ns, held_next, float(z[0]), float(z[1]), float(P[0, 0]), float(0.5 * (P[0, 1] + P[1, 0])),
                float(P[1, 1]), last_vision, consecutive, updated)

    def _fuse(self, vision: _Vision, x: np.ndarray, P: np.ndarray, consecutive: int, first: bool):
        innovation = vision.z - x[0]
        S = P[0, 0] + self._R_v
        nis = innovation * innovation / S
        decision, consecutive = self._decide(nis, consecutive, first)
        self._record_decision(vision, decision, nis)
        if first and self._p_rest is not None:
            p00, p01, p11 = self._p_rest
            return np.array([vision.z, 0.0]), np.array([[p00, p01], [p01, p11]]), consecutive, True
        if decision == "gated":
            return x, P, consecutive, False
        if decision == "forced":
            P = P + np.array([[self._p0[0], self._p0[1]], [self._p0[1], self._p0[2]]])
        x, P, _gain, _nis = measurement_update(x, P, vision.z, self._R_v, joseph=True)
        return x, 0.5 * (P + P.T), consecutive, True

    def _decide(self, nis: float, consecutive: int, first: bool) -> tuple[str, int]:
        # The first vision sample is never gated: before it the prior is only the guess P_0.
        if first or nis <= self.config.gate_threshold:
            return "fused", 0
        limit = self.config.max_consecutive_gated
        if limit and consecutive >= limit:
            return "forced", 0
        return "gated", consecutive + 1

    def _record_decision(self, vision: _Vision, decision: str, nis: float) -> None:
        # A replay re-decides a sample: take its old decision out of the statistics first.
        if vision.decision is not None:
            self._decided[vision.decision] -= 1
            if vision.decision != "gated":
                self._nis_fused_sum -= vision.nis
        vision.decision = decision
        vision.nis = nis
        self._decided[decision] += 1
        if decision != "gated":
            self._nis_fused_sum += nis
        self._last_nis = nis
        if not nis <= self._max_nis:
            self._max_nis = nis

    def _replay_from(self, t_e: int) -> int:
        """Re-propagate every stored step whose interval contains or follows ``t_e``.

        Returns the number of steps recomputed.
        """
        times = [record[_T] for record in self._history]
        j = bisect.bisect_left(times, t_e)  # first step with t_j >= t_e
        old = list(self._history)
        if j == 0:
            # Exposed exactly at the start stamp (vision_update checked the history is complete).
            new = [self._fuse_at_start(self._start_seed)]
            first_recomputed = 1
        else:
            new = old[:j]
            first_recomputed = j
        for record in old[first_recomputed:]:
            advanced = self._advance(new[-1], record[_T], record[_U])
            if advanced is None:
                self.rejected["numerical"] += 1
                return 0
            new.append(advanced)
        self._history.clear()
        self._history.extend(new)
        self.events["replays"] += 1
        self.events["replayed_steps"] += len(old) - j
        return len(old) - j


def _is_int_stamp(value: Any) -> bool:
    if type(value) is int:
        return True
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
