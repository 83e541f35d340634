"""Settings of the on-line multirate filter (:class:`KalmanConfig`) and their validation.

Pure module (numpy only). :func:`validate_kalman_config` checks every field once; the filter
(:mod:`mmam_estimator.kalman`) and the node's parameter translation
(:func:`mmam_estimator.core.config_from_values`) rely on it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from mmam_common.rig.validation import ParameterError, check_number

__all__ = ["KalmanConfig", "validate_kalman_config"]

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
        Bumpless start: the first vision sample fused sets ``y`` to its position and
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


def _number(name: str, value: object) -> float:
    return check_number(name, value)


def _integer(name: str, value: Any) -> int:
    if isinstance(value, (float, np.floating)):  # an integer field takes no float, even 15.0
        raise ParameterError(f"{name}: expected an integer, got {value!r}")
    return int(check_number(name, value, integer=True))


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
