"""The estimator's pure core: its parameters, the filter and the input order, wired together.

Pure module (no rclpy). The ``estimator`` node and the offline ``estimate_bag`` tool both run
an :class:`EstimatorCore`, so that a bag replayed offline gives the live node's estimates.
"""

from __future__ import annotations

import math
from typing import Any

from mmam_common.rig.loop_params import input_depth_spec, max_ahead_periods_spec
from mmam_common.rig.plausibility import load_input_limits
from mmam_common.rig.stamps import NS_PER_S
from mmam_common.rig.validation import ParamSpec
from mmam_estimator.config import KalmanConfig
from mmam_estimator.kalman import Estimate, MultirateKalman
from mmam_estimator.ordering import AccelInput, Input, StampOrder, VisionInput

__all__ = ["ESTIMATOR_PARAMS", "INPUT_ORDERS", "EstimatorCore", "config_from_values", "stamp_order_from_values"]


INPUT_ORDERS = ("stamp", "arrival")
"""Values of the estimator's ``input_order`` parameter (:mod:`mmam_estimator.ordering`)."""

ESTIMATOR_PARAMS = (
    ParamSpec("accel_noise_std", 0.05, 1e-9, 1e4, "m/s^2",
              "std of each accelerometer sample's error; R_w = std^2 (Eq. 24)"),
    ParamSpec("vision_noise_std", 0.0005, 1e-9, 10.0, "m",
              "std of one vision sample's error; R_v = std^2 (Eq. 27)"),
    ParamSpec("period_s", 0.002, 1e-5, 1.0, "s", "nominal accelerometer period T"),
    ParamSpec("vision_every", 15, 1, 100000, "", "nominal N, T_v = N T"),
    ParamSpec("gate_threshold", 16.0, 1e-3, 1e9, "",
              "Mahalanobis gate on nu^2/S (chi-square, 1 dof)"),
    ParamSpec("max_latency_s", 0.1, 0.0, 10.0, "s",
              "oldest vision exposure (behind the newest accel stamp) still fused retroactively"),
    ParamSpec("dropout_after_s", 0.1, 1e-4, 1e4, "s",
              "vision is flagged overdue when the last fused sample is older than this"),
    ParamSpec("initial_position_std", 0.01, 1e-9, 100.0, "m", "std of the initial position"),
    ParamSpec("initial_velocity_std", 0.1, 1e-9, 1000.0, "m/s", "std of the initial velocity"),
    ParamSpec("initialise_at_rest", True,
              description="bumpless start: the first vision sample sets y, y_dot = 0, steady-state P"),
    max_ahead_periods_spec("an accelerometer stamp"),
    input_depth_spec("accelerometer"),
    ParamSpec("input_order", "stamp", choices=INPUT_ORDERS,
              description="stamp: inputs taken in stamp order, repeatable (simulation); "
              "arrival: as they come (a real rig, docs/estimator.md)"),
    ParamSpec("vision_latency_s", 0.0, 0.0, 10.0, "s",
              "nominal camera latency L: the estimate at t_k takes the vision exposed at or before t_k - L"),
    ParamSpec("vision_wait_timeout_s", 0.2, 1e-3, 60.0, "s",
              "input_order stamp: longest steady time to wait for a due vision sample"),
)
"""The estimator's ROS parameters (validated by ``mmam_common.rig.validation.validate_values``)."""


def config_from_values(values: dict[str, Any]) -> KalmanConfig:
    """The :class:`KalmanConfig` for validated ``ESTIMATOR_PARAMS`` values.

    The history covers ``max_latency_s`` with a margin (at least 64 steps). The accelerometer
    and position limits are the plausibility limits of ``config/rig.yaml``
    (:mod:`mmam_common.rig.plausibility`).
    """
    limits = load_input_limits()  # the rig's plausibility limits (docs/reliability.md)
    period = values["period_s"]
    history = max(64, math.ceil(values["max_latency_s"] / period) + 8)
    return KalmanConfig.from_std(
        values["accel_noise_std"],
        values["vision_noise_std"],
        period_s=period,
        vision_every=values["vision_every"],
        gate_threshold=values["gate_threshold"],
        max_latency_s=values["max_latency_s"],
        dropout_after_s=values["dropout_after_s"],
        history_length=history,
        max_accel_gap_s=max(0.1, 10 * period),
        initial_covariance=((values["initial_position_std"] ** 2, 0.0),
                            (0.0, values["initial_velocity_std"] ** 2)),
        initialise_at_rest=values["initialise_at_rest"],
        accel_limit=limits.accel,
        position_limit=limits.position,
    )


def stamp_order_from_values(values: dict[str, Any]) -> StampOrder | None:
    """The :class:`StampOrder` of validated ``ESTIMATOR_PARAMS`` values (None for arrival order)."""
    if values["input_order"] != "stamp":
        return None
    period_ns = int(round(values["period_s"] * NS_PER_S)) * values["vision_every"]
    return StampOrder(period_ns, int(round(values["vision_latency_s"] * NS_PER_S)),
                      int(round(values["vision_wait_timeout_s"] * NS_PER_S)))


class EstimatorCore:
    """The filter fed in the order of ``input_order`` (:mod:`mmam_estimator.ordering`).

    Parameters
    ----------
    values : dict
        Validated :data:`ESTIMATOR_PARAMS` values.

    Attributes
    ----------
    kalman : MultirateKalman
    order : StampOrder or None
        None with ``input_order: arrival``.
    """

    def __init__(self, values: dict[str, Any]) -> None:
        self.kalman = MultirateKalman(config_from_values(values))
        self.order = stamp_order_from_values(values)

    def accel(self, t_ns: int, acceleration: Any, now_ns: int) -> list[Estimate]:
        """Take an accelerometer sample; the estimates this releases (stamp order)."""
        sample = AccelInput(t_ns, acceleration)
        return self._take([sample] if self.order is None else self.order.add_accel(sample, now_ns))

    def vision(self, t_ns: int, position: Any, valid: bool, now_ns: int) -> list[Estimate]:
        """Take a vision sample (exposure stamp ``t_ns``); the estimates this releases."""
        sample = VisionInput(t_ns, position, valid)
        return self._take([sample] if self.order is None else self.order.add_vision(sample, now_ns))

    def poll(self, now_ns: int) -> list[Estimate]:
        """The estimates a vision wait timeout releases at steady time ``now_ns``."""
        return [] if self.order is None else self._take(self.order.poll(now_ns))

    def _take(self, inputs: list[Input]) -> list[Estimate]:
        estimates = []
        for item in inputs:
            if isinstance(item, VisionInput):
                self.kalman.vision_update(item.t_ns, item.position, item.valid)
                continue
            estimate = self.kalman.accel_update(item.t_ns, item.acceleration)
            if estimate.stepped:
                estimates.append(estimate)
        return estimates
