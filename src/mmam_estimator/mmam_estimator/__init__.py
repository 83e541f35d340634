"""Multirate Kalman estimator of the end point from a 2 ms accelerometer and slow landmark vision (Section 5).
Re-exported here: the pure cores (the node imports rclpy)."""

from __future__ import annotations

from mmam_estimator.config import (
    KalmanConfig,
    validate_kalman_config,
)
from mmam_estimator.core import (
    ESTIMATOR_PARAMS,
    INPUT_ORDERS,
    EstimatorCore,
    config_from_values,
    stamp_order_from_values,
)
from mmam_estimator.equations import (
    PeriodicSteadyState,
    lifted_system,
    measurement_update,
    n_step_covariance,
    n_step_noise_coefficients,
    periodic_steady_state,
    time_update,
    transition,
)
from mmam_estimator.kalman import (
    EVENT_NAMES,
    REJECT_REASONS,
    Estimate,
    FilterStep,
    GateStatistics,
    MultirateKalman,
    VisionResult,
)
from mmam_estimator.ordering import (
    ORDER_COUNTERS,
    AccelInput,
    StampOrder,
    VisionInput,
)

__all__ = [
    "AccelInput",
    "ESTIMATOR_PARAMS",
    "EVENT_NAMES",
    "Estimate",
    "EstimatorCore",
    "FilterStep",
    "GateStatistics",
    "INPUT_ORDERS",
    "KalmanConfig",
    "MultirateKalman",
    "ORDER_COUNTERS",
    "PeriodicSteadyState",
    "REJECT_REASONS",
    "StampOrder",
    "VisionInput",
    "VisionResult",
    "config_from_values",
    "lifted_system",
    "measurement_update",
    "n_step_covariance",
    "n_step_noise_coefficients",
    "periodic_steady_state",
    "stamp_order_from_values",
    "time_update",
    "transition",
    "validate_kalman_config",
]
