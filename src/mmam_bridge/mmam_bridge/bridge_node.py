"""``bridge`` node: the hardware seam (docs/interfaces.md) on the frame protocol.

It replaces ``plant``, ``accelerometer`` and ``vision``: every sensor frame becomes
``mmam/lvdt``, ``mmam/encoder`` and ``mmam/accel`` with one stamp (the device clock mapped to
ROS time), every smart-camera frame ``mmam/vision`` stamped at exposure. It subscribes to
``mmam/command`` and sends each as a command frame, saturated and safety-checked by
:class:`~mmam_bridge.bridge_core.BridgeCore`. Safety: services ``mmam/bridge/arm`` and
``mmam/bridge/estop`` (std_srvs/Trigger), topic ``mmam/estop`` (mmam_msgs/EStop). It publishes
``/diagnostics`` every ``diagnostics_period_s`` and on each change of state. It publishes no
``mmam/truth`` and no ``/clock``. A receiver thread waits on the transport; everything the
core does is under one lock.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_srvs.srv import Trigger

from mmam_bridge.bridge_core import BridgeCore, SafetyState, SensorSample, VisionSample, foreign_warning, network_exposure
from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, HOST_TO_DEVICE, FrameLogWriter
from mmam_bridge.node_params import BRIDGE_PARAMS, bridge_settings
from mmam_bridge.transport import SerialTransport, Transport, UdpTransport
from mmam_common.rig.plausibility import FRAMES
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, services, topics
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import spin_node
from mmam_common.ros.ros_params import declare_and_read
from mmam_msgs.msg import ActuatorCommand, BaseEncoder, EStop, LvdtStroke, TipAcceleration, VisionPosition

REPORT_PREFIX = "bridge: report "
"""Start of the JSON line the node prints at exit (its counts)."""

DIAGNOSTIC_LEVELS = {SafetyState.ARMED: DiagnosticStatus.OK, SafetyState.DISARMED: DiagnosticStatus.OK,
                     SafetyState.ESTOP: DiagnosticStatus.WARN, SafetyState.FAULT: DiagnosticStatus.ERROR,
                     SafetyState.DEVICE_LOST: DiagnosticStatus.ERROR}
"""The ``/diagnostics`` level of each bridge state (the bridge node's and the loop host's)."""


def _flatten(prefix: str, value: Any) -> list[tuple[str, str]]:
    """``{"a": {"b": 1}}`` -> ``[("a.b", "1")]``."""
    if not isinstance(value, dict):
        return [(prefix, str(value))]
    out: list[tuple[str, str]] = []
    for key, item in value.items():
        out += _flatten(f"{prefix}.{key}" if prefix else str(key), item)
    return out


class BridgeNode(Node):
    """The hardware bridge (module docstring)."""

    def __init__(self, transport: Transport | None = None, **kwargs: Any) -> None:
        super().__init__("bridge", **kwargs)
        settings = bridge_settings(declare_and_read(self, BRIDGE_PARAMS))
        v = self.values = settings.values
        self.core = BridgeCore(settings.calibration, settings.config, settings.key, settings.peers)
        self._warn = ThrottledLog(self.get_logger())
        self._foreign_seen = 0
        self._lock = threading.Lock()
        self._auto_arm = bool(v["auto_arm"])
        if transport is None:
            if v["transport"] == "udp":
                transport = UdpTransport(v["listen_address"], v["listen_port"], v["camera_port"],
                                         v["device_address"], v["device_port"])
            else:
                transport = SerialTransport(v["serial_port"], v["serial_baud"], key=settings.key)
        self.transport = transport
        self.log = FrameLogWriter(v["frame_log"]) if v["frame_log"] else None
        self._lvdt = self.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS)
        self._encoder = self.create_publisher(BaseEncoder, topics.SENSOR_ENCODER, qos.SENSOR_QOS)
        self._accel = self.create_publisher(TipAcceleration, topics.SENSOR_ACCEL, qos.SENSOR_QOS)
        self._vision = self.create_publisher(VisionPosition, topics.SENSOR_VISION, qos.SENSOR_QOS)
        self._diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.STATUS_QOS)
        self.create_subscription(ActuatorCommand, topics.COMMAND, self._on_command,
                                 qos.loop_input_qos(qos.COMMAND_QOS, int(v["input_depth"])))
        self.create_subscription(EStop, topics.ESTOP, self._on_estop_topic, qos.COMMAND_QOS)
        self.create_service(Trigger, services.BRIDGE_ARM, self._on_arm)
        self.create_service(Trigger, services.BRIDGE_ESTOP, self._on_estop_service)
        self.create_timer(0.01, self._on_timer)
        self.create_timer(v["diagnostics_period_s"], self._publish_diagnostics)
        self._events_seen = 0
        self._running = True
        self._thread = threading.Thread(target=self._receive_loop, name="bridge-rx", daemon=True)
        self._thread.start()
        self.endpoint_reporter = EndpointReporter(self)
        exposure = network_exposure(os.environ)
        if exposure:
            self.get_logger().warning(exposure)

    # ------------------------------------------------------------------ time
    def _now(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    # ------------------------------------------------------------------ device -> graph
    def _receive_loop(self) -> None:
        while self._running:
            try:
                datagrams = self.transport.receive(0.02)
            except (OSError, ValueError):
                if not self._running:
                    return
                continue
            for channel, data, source in datagrams:
                now = self._now()
                with self._lock:
                    if self.log is not None:
                        self.log.write(DEVICE_TO_HOST if channel == "device" else CAMERA_TO_HOST, now, data, source)
                    if channel == "device":
                        sample = self.core.on_sensor_datagram(data, now, source)
                        if sample is not None:
                            self._publish_sample(sample)
                            if self._auto_arm and self.core.state == SafetyState.DISARMED:
                                ok, _ = self.core.arm(now)
                                self._auto_arm = not ok
                        if self.core.from_peer("device", source):
                            self._send(self.core.on_tick(now), now)
                    else:
                        vision = self.core.on_vision_datagram(data, now, source)
                        if vision is not None:
                            self._publish_vision(vision)
                self._after_events()
                self._warn_foreign()

    def _publish_sample(self, s: SensorSample) -> None:
        lvdt, enc, acc = LvdtStroke(), BaseEncoder(), TipAcceleration()
        for msg in (lvdt, enc, acc):
            set_stamp(msg.header.stamp, s.stamp_ns)
        lvdt.stroke = float(s.stroke_m)
        enc.counts, enc.motor_angle, enc.position = int(s.encoder_counts), float(s.motor_angle_rad), \
            float(s.base_position_m)
        lvdt.header.frame_id, enc.header.frame_id, acc.header.frame_id = FRAMES["lvdt"], FRAMES["encoder"], FRAMES["accel"]
        acc.acceleration = float(s.acceleration_mps2)
        self._lvdt.publish(lvdt)
        self._encoder.publish(enc)
        self._accel.publish(acc)

    def _publish_vision(self, s: VisionSample) -> None:
        msg = VisionPosition()
        set_stamp(msg.header.stamp, max(0, s.stamp_ns))
        msg.header.frame_id = FRAMES["vision"]
        msg.position, msg.valid = float(s.position_m), bool(s.valid)
        self._vision.publish(msg)

    # ------------------------------------------------------------------ graph -> device
    def _send(self, data: bytes | None, now: int) -> None:
        if data is None:
            return
        if self.log is not None:
            self.log.write(HOST_TO_DEVICE, now, data)
        self.transport.send(data)

    def _on_command(self, msg: ActuatorCommand) -> None:
        now = self._now()
        with self._lock:
            self._send(self.core.on_command(stamp_to_ns(msg.header.stamp), msg.coil_voltage, msg.base_voltage, now), now)
        self._after_events()

    def _on_timer(self) -> None:
        now = self._now()
        with self._lock:
            self._send(self.core.on_tick(now), now)
        self._after_events()

    # ------------------------------------------------------------------ safety
    def _on_arm(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            response.success, response.message = self.core.arm(self._now())
        self._after_events()
        return response

    def _on_estop_service(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            now = self._now()
            self._send(self.core.estop(now, held=False, source="e-stop service"), now)
        response.success, response.message = True, "disarmed"
        self._after_events()
        return response

    def _on_estop_topic(self, msg: EStop) -> None:
        with self._lock:
            if msg.engaged:
                now = self._now()
                self._send(self.core.estop(now, held=True, source="e-stop topic"), now)
            else:
                self.core.release_estop()
        self._after_events()

    # ------------------------------------------------------------------ diagnostics
    def _warn_foreign(self) -> None:
        foreign = self.core.sensor_drops.by_reason["foreign_source"] + self.core.vision_drops.by_reason["foreign_source"]
        if foreign != self._foreign_seen:
            self._foreign_seen = foreign
            self._warn("warning", foreign_warning(foreign, self.core.last_foreign_source), 5.0)

    def _after_events(self) -> None:
        new = []
        with self._lock:
            if len(self.core.events) > self._events_seen:
                new = self.core.events[self._events_seen:]
                self._events_seen = len(self.core.events)
        for event in new:
            self.get_logger().info(f"state {event.state}: {event.reason}")
        if new:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        with self._lock:
            report = self.core.report()
            state = self.core.state
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: hardware bridge"
        status.hardware_id = "mmam_bridge"
        status.level = DIAGNOSTIC_LEVELS[state]
        status.message = f"{state}: {report['reason']}"
        status.values = [KeyValue(key=k, value=val) for k, val in _flatten("", report)]
        array = DiagnosticArray()
        set_stamp(array.header.stamp, self._now())
        array.status = [status]
        self._diag.publish(array)

    def report(self) -> dict[str, Any]:
        with self._lock:
            report = self.core.report()
        deframer = getattr(self.transport, "deframer", None)
        if deframer is not None:
            report["serial"] = {"skipped_bytes": deframer.counts.skipped_bytes, "drops": dict(deframer.counts.by_reason)}
        report["send_errors"] = getattr(self.transport, "send_errors", 0)
        return report

    def destroy_node(self) -> None:
        self._running = False
        self._thread.join(timeout=0.5)
        report = self.report()
        print(REPORT_PREFIX + json.dumps(report, sort_keys=True), flush=True)
        if self.values.get("report_file"):
            Path(self.values["report_file"]).write_text(json.dumps(report, sort_keys=True) + "\n", encoding="utf-8")
        self.transport.close()
        if self.log is not None:
            self.log.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``bridge``."""
    return spin_node(lambda: BridgeNode(), args)


if __name__ == "__main__":
    raise SystemExit(main())
