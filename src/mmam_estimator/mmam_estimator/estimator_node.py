"""ROS 2 node: the multirate Kalman estimate of the end point (Section 5).

Subscribes to ``mmam/accel`` (TipAcceleration) and ``mmam/vision`` (VisionPosition);
publishes ``mmam/estimate`` (EndPointEstimate) at every accepted accelerometer sample,
stamped with its stamp, and ``/diagnostics`` once per second of sample time. All the
filtering is :class:`mmam_estimator.core.EstimatorCore` (the filter and the order it takes
its inputs in, ``input_order``); this file only wires it.

In front of the core (docs/reliability.md): the time rule (:mod:`mmam_common.rig.time_rule`) per
stream (an accelerometer stamp too far ahead, a negative one, or a vision stamp not accepted is
dropped and counted; a stream re-synchronised backwards, i.e. a restarted plant, restarts the
filter) and the frame check (an accelerometer sample of another frame is taken as a bad value,
a vision sample of another frame is dropped). Every run-time parameter change is refused (the
filter's design is fixed at start; restart the node).
"""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from mmam_common.rig.plausibility import FRAMES
from mmam_common.rig.stamps import NS_PER_S, s_to_ns, stamp_to_ns
from mmam_common.rig.time_rule import StampRule, TimeVerdict
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import apply_or_refuse, declare_and_read
from mmam_estimator.core import (  # noqa: F401  (re-exported: the node's parameters)
    ESTIMATOR_PARAMS,
    INPUT_ORDERS,
    EstimatorCore,
    config_from_values,
)
from mmam_estimator.kalman import Estimate, MultirateKalman
from mmam_estimator.ordering import StampOrder
from mmam_msgs.msg import EndPointEstimate, TipAcceleration, VisionPosition

DIAGNOSTIC_PERIOD_NS = NS_PER_S

_ORDER_POLL_S = 0.02
"""Steady-time period of the wait-timeout check of ``input_order: stamp`` [s]."""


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


def diagnostic_status(kalman: MultirateKalman, name: str, order: StampOrder | None = None,
                      inputs: dict[str, int] | None = None) -> DiagnosticStatus:
    """The filter's health: rejected inputs per reason, events, vision age, gate statistics."""
    gate = kalman.gate_statistics()
    since = kalman.time_since_vision_s()
    dropout = since > kalman.config.dropout_after_s
    order_counts = order.counts if order is not None else {}
    if kalman.rejected["numerical"]:
        level, message = DiagnosticStatus.ERROR, "numerical reset happened"
    elif order_counts.get("vision_wait_timeouts") or order_counts.get("vision_late"):
        level, message = DiagnosticStatus.WARN, "vision missed its step: estimates not repeatable"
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
    values += [KeyValue(key=f"order.{k}", value=str(v)) for k, v in order_counts.items()]
    values += [KeyValue(key=f"input.{k}", value=str(v)) for k, v in (inputs or {}).items()]
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id="", values=values)


class EstimatorNode(Node):
    """Wires :class:`EstimatorCore` to the accel/vision topics; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("estimator", **kwargs)
        self.log_throttled = ThrottledLog(self.get_logger())
        self.values = declare_and_read(self, ESTIMATOR_PARAMS)
        self.core = EstimatorCore(self.values)
        self.kalman: MultirateKalman = self.core.kalman
        self.order: StampOrder | None = self.core.order
        self._next_diagnostics_ns: int | None = None
        self._frame_id = ""
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.estimate_pub = self.create_publisher(EndPointEstimate, topics.ESTIMATE, qos.SENSOR_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.STATUS_QOS)
        self.create_subscription(TipAcceleration, topics.SENSOR_ACCEL, self._on_accel,
                                 qos.loop_input_qos(qos.SENSOR_QOS, int(self.values["input_depth"])))
        self.create_subscription(VisionPosition, topics.SENSOR_VISION, self._on_vision, qos.SENSOR_QOS)
        if self.order is not None:
            self.create_timer(_ORDER_POLL_S, self._on_order_poll, clock=self._steady)
        self.endpoint_reporter = EndpointReporter(self)
        self.clock_guard = guard_clock(self)
        period_ns = s_to_ns(self.values["period_s"])
        # The bound is the accelerometer's (its gaps are what wall-clock shedding makes); vision
        # keeps the default 5 of its own periods (150 ms at N = 15).
        self.stamp_rules = {"accel": StampRule(period_ns, int(self.values["max_ahead_periods"])),
                            "vision": StampRule(period_ns * self.values["vision_every"])}
        self.input_counts = {f"{stream}_{what}": 0 for stream in self.stamp_rules
                             for what in ("ahead", "old", "negative", "repeat", "resync", "wrong_frame")}
        """Inputs the node dropped or flagged before the filter (the ``input.*`` diagnostics)."""
        apply_or_refuse(self, ESTIMATOR_PARAMS, self.values, {})

    def _time_rule(self, stream: str, msg: Any) -> int | None:
        """The stamp if the time rule lets the sample through to the core, else None (counted).

        Accelerometer samples repeated or before the stream's now go on (the filter rejects and
        counts them itself); vision samples only when accepted (a burst costs one check each).
        """
        t_ns = stamp_to_ns(msg.header.stamp)
        verdict = self.stamp_rules[stream].check(t_ns)
        if verdict is not TimeVerdict.NEW:
            self.input_counts[f"{stream}_{verdict.value}"] += 1
        if verdict is TimeVerdict.RESYNC and self._restart_needed(t_ns):
            self.get_logger().warning(f"{stream} re-synchronised back to {t_ns} ns: filter restarted")
            self.core = EstimatorCore(self.values)
            self.kalman, self.order = self.core.kalman, self.core.order
            self._next_diagnostics_ns = None
        if verdict.accepted or (stream == "accel" and verdict in (TimeVerdict.REPEAT, TimeVerdict.OLD)):
            return t_ns
        if verdict is not TimeVerdict.REPEAT:
            self.log_throttled("warning", f"{stream} stamped {t_ns} ns dropped ({verdict.value}; the stream is at "
                               f"{self.stamp_rules[stream].now_ns} ns)", 1.0)
        return None

    def _restart_needed(self, t_ns: int) -> bool:
        last = self.kalman.last_stamp_ns
        return last is not None and t_ns <= last

    def _now_ns(self) -> int:
        return self._steady.now().nanoseconds

    def _on_accel(self, msg: TipAcceleration) -> None:
        t_ns = self._time_rule("accel", msg)
        if t_ns is None:
            return
        acceleration = msg.acceleration
        if msg.header.frame_id != FRAMES["accel"]:
            self.input_counts["accel_wrong_frame"] += 1
            acceleration = float("nan")  # a bad value: the filter steps on, holding the last good one
        else:
            self._frame_id = msg.header.frame_id
        self._publish(self.core.accel(t_ns, acceleration, self._now_ns()))

    def _on_vision(self, msg: VisionPosition) -> None:
        if msg.header.frame_id != FRAMES["vision"]:
            self.input_counts["vision_wrong_frame"] += 1
            return
        t_ns = self._time_rule("vision", msg)
        if t_ns is None:
            return
        self._publish(self.core.vision(t_ns, msg.position, msg.valid, self._now_ns()))

    def _on_order_poll(self) -> None:
        self._publish(self.core.poll(self._now_ns()))

    def _publish(self, estimates: list[Estimate]) -> None:
        for estimate in estimates:
            self.estimate_pub.publish(estimate_message(estimate, self._frame_id))
            t_ns = estimate.t_ns
            if self._next_diagnostics_ns is None or t_ns >= self._next_diagnostics_ns:
                self._publish_diagnostics(t_ns)
                self._next_diagnostics_ns = (t_ns // DIAGNOSTIC_PERIOD_NS + 1) * DIAGNOSTIC_PERIOD_NS

    def _publish_diagnostics(self, t_ns: int) -> None:
        array = DiagnosticArray()
        array.header.stamp.sec, array.header.stamp.nanosec = divmod(t_ns, NS_PER_S)
        array.status = [diagnostic_status(self.kalman, f"{self.get_name()}: multirate kalman", self.order,
                                          self.input_counts)]
        self.diagnostics_pub.publish(array)


main = node_script(EstimatorNode, "estimator")


if __name__ == "__main__":
    raise SystemExit(main())
