"""ROS 2 node: the multirate Kalman estimate of the end point (Section 5).

Subscribes to ``mmam/accel`` (TipAcceleration) and ``mmam/vision`` (VisionPosition);
publishes ``mmam/estimate`` (EndPointEstimate) at every accepted accelerometer sample,
stamped with its stamp, and ``/diagnostics`` once per second of sample time. All the
filtering is :class:`mmam_estimator.kalman.MultirateKalman`; this file only wires it.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from mmam_common import qos, topics
from mmam_common.node_main import spin_node
from mmam_common.params import ParamSpec
from mmam_common.ros_params import declare_and_read
from mmam_common.stamps import NS_PER_S, stamp_to_ns
from mmam_estimator.kalman import Estimate, KalmanConfig, MultirateKalman
from mmam_msgs.msg import EndPointEstimate, TipAcceleration, VisionPosition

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
)
"""The node's ROS parameters (validated by ``mmam_common.params.validate_values``)."""

DIAGNOSTIC_PERIOD_NS = NS_PER_S


def config_from_values(values: dict) -> KalmanConfig:
    """The :class:`KalmanConfig` for validated ``ESTIMATOR_PARAMS`` values.

    The history covers ``max_latency_s`` with a margin (at least 64 steps).
    """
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
    )


def estimate_message(estimate: Estimate, frame_id: str = "") -> EndPointEstimate:
    """An EndPointEstimate message for ``estimate`` (stamp = the estimate's stamp)."""
    msg = EndPointEstimate()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(estimate.t_ns, NS_PER_S)
    msg.header.frame_id = frame_id
    msg.position = float(estimate.position)
    msg.velocity = float(estimate.velocity)
    msg.covariance = [float(v) for v in estimate.covariance.reshape(4)]
    msg.time_since_vision = float(estimate.time_since_vision_s)
    msg.vision_dropout = bool(estimate.vision_dropout)
    msg.vision_updated = bool(estimate.vision_updated)
    return msg


def diagnostic_status(kalman: MultirateKalman, name: str) -> DiagnosticStatus:
    """The filter's health: rejected inputs per reason, events, vision age, gate statistics."""
    gate = kalman.gate_statistics()
    since = kalman.time_since_vision_s()
    dropout = since > kalman.config.dropout_after_s
    if kalman.rejected["numerical"]:
        level, message = DiagnosticStatus.ERROR, "numerical reset happened"
    elif dropout:
        level, message = DiagnosticStatus.WARN, "vision overdue: accelerometer only"
    else:
        level, message = DiagnosticStatus.OK, "ok"
    values = [KeyValue(key=f"rejected.{k}", value=str(v)) for k, v in kalman.rejected.items()]
    values += [KeyValue(key=f"events.{k}", value=str(v)) for k, v in kalman.events.items()]
    values += [
        KeyValue(key="time_since_vision_s", value=f"{since:.6f}"),
        KeyValue(key="vision_dropout", value=str(dropout).lower()),
        KeyValue(key="gate.fused", value=str(gate.fused)),
        KeyValue(key="gate.gated", value=str(gate.gated)),
        KeyValue(key="gate.forced", value=str(gate.forced)),
        KeyValue(key="gate.mean_nis_fused", value=f"{gate.mean_nis_fused:.6g}"),
        KeyValue(key="gate.max_nis", value=f"{gate.max_nis:.6g}"),
        KeyValue(key="gate.last_nis", value=f"{gate.last_nis:.6g}"),
    ]
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id="", values=values)


class EstimatorNode(Node):
    """Wires :class:`MultirateKalman` to the accel/vision topics; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("estimator", **kwargs)
        self.values = declare_and_read(self, ESTIMATOR_PARAMS)
        self.kalman = MultirateKalman(config_from_values(self.values))
        self._next_diagnostics_ns: int | None = None
        self.estimate_pub = self.create_publisher(EndPointEstimate, topics.ESTIMATE, qos.SENSOR_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.STATUS_QOS)
        self.create_subscription(TipAcceleration, topics.SENSOR_ACCEL, self._on_accel, qos.SENSOR_QOS)
        self.create_subscription(VisionPosition, topics.SENSOR_VISION, self._on_vision, qos.SENSOR_QOS)

    def _on_accel(self, msg: TipAcceleration) -> None:
        t_ns = stamp_to_ns(msg.header.stamp)
        estimate = self.kalman.accel_update(t_ns, msg.acceleration)
        if not estimate.stepped:
            return
        self.estimate_pub.publish(estimate_message(estimate, msg.header.frame_id))
        if self._next_diagnostics_ns is None or t_ns >= self._next_diagnostics_ns:
            self._publish_diagnostics(t_ns)
            self._next_diagnostics_ns = (t_ns // DIAGNOSTIC_PERIOD_NS + 1) * DIAGNOSTIC_PERIOD_NS

    def _on_vision(self, msg: VisionPosition) -> None:
        self.kalman.vision_update(stamp_to_ns(msg.header.stamp), msg.position, msg.valid)

    def _publish_diagnostics(self, t_ns: int) -> None:
        array = DiagnosticArray()
        array.header.stamp.sec, array.header.stamp.nanosec = divmod(t_ns, NS_PER_S)
        array.status = [diagnostic_status(self.kalman, f"{self.get_name()}: multirate kalman")]
        self.diagnostics_pub.publish(array)


def main(args=None) -> int:
    """Console script ``estimator``."""
    return spin_node(lambda: EstimatorNode(), args)


if __name__ == "__main__":
    raise SystemExit(main())
