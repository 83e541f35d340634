"""``bridge`` node: the hardware seam (docs/interfaces.md) on the frame protocol, a lifecycle node.

It replaces ``plant``, ``accelerometer`` and ``vision``: every sensor frame becomes
``mmam/lvdt``, ``mmam/encoder`` and ``mmam/accel`` with one stamp (the device clock mapped to
ROS time), every smart-camera frame ``mmam/vision`` stamped at exposure. It subscribes to
``mmam/command`` and sends each as a command frame, saturated and safety-checked by
:class:`~mmam_bridge.bridge_core.BridgeCore`. Safety: services ``mmam/bridge/arm`` and
``mmam/bridge/estop`` (std_srvs/Trigger), topic ``mmam/estop`` (mmam_msgs/EStop). It publishes
``/diagnostics`` every ``diagnostics_period_s`` and on each change of state. It publishes no
``mmam/truth`` and no ``/clock``. A receiver thread waits on the transport; everything the
core does is under one lock.

Lifecycle (:class:`~mmam_bridge.managed_node.ManagedRigNode`, docs/hardware_protocol.md
"Lifecycle"): ``configure`` loads and checks the calibration, opens the transport, starts the
receiver and waits ``device_timeout_s`` for the device's first sensor frame; ``inactive``
publishes the sensors (plain publishers) and sends zero commands; ``active`` allows arming;
``deactivate`` disarms and sends zero; ``cleanup`` / ``shutdown`` close the transport. A
receive that fails is a transport failure: disarmed, a zero frame if the transport still takes
one, and error processing. ``autostart`` (default true) configures and activates in the
constructor, as before the lifecycle, without waiting for the device.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_srvs.srv import Trigger

from mmam_bridge.bridge_core import BridgeCore, SafetyState, SensorSample, VisionSample, foreign_warning, network_exposure
from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, HOST_TO_DEVICE, FrameLogWriter
from mmam_bridge.lifecycle import LIFECYCLE_PARAMS
from mmam_bridge.managed_node import ManagedRigNode, RigSetupError
from mmam_bridge.node_params import BRIDGE_PARAMS, bridge_settings
from mmam_bridge.transport import Transport, describe_transport, open_transport
from mmam_common.rig.plausibility import FRAMES
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, services, topics
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read
from mmam_msgs.msg import ActuatorCommand, BaseEncoder, EStop, LvdtStroke, TipAcceleration, VisionPosition

REPORT_PREFIX = "bridge: report "
"""Start of the JSON line the node prints at exit (its counts)."""

_BRIDGE_NAMES = frozenset(spec.name for spec in BRIDGE_PARAMS)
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


class BridgeNode(ManagedRigNode):
    """The hardware bridge (module docstring). ``transport``: use it instead of opening the
    one the parameters name (tests)."""

    def __init__(self, transport: Transport | None = None, **kwargs: Any) -> None:
        super().__init__("bridge", **kwargs)
        v = self.values = declare_and_read(self, (*BRIDGE_PARAMS, *LIFECYCLE_PARAMS))
        self._bridge_values = {k: value for k, value in v.items() if k in _BRIDGE_NAMES}
        self._given_transport = transport
        self.transport: Transport | None = None
        self._last_transport: Transport | None = None
        """The transport of the last configure, open or closed (its counts for the report)."""
        self.core: BridgeCore | None = None
        self._warn = ThrottledLog(self.get_logger())
        self._foreign_seen = 0
        self._lock = threading.Lock()
        self._auto_arm = bool(v["auto_arm"])
        self._estop_engaged = False
        self._answered = threading.Event()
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
        self.create_timer(v["diagnostics_period_s"], self.publish_diagnostics)
        self._events_seen = 0
        self._running = False
        self._thread: threading.Thread | None = None
        self.endpoint_reporter = EndpointReporter(self)
        exposure = network_exposure(os.environ)
        if exposure:
            self.get_logger().warning(exposure)
        if v["autostart"]:
            bridge_settings(self._bridge_values)  # a bad parameter or calibration: exit 2, as ever
            self.autostart()

    # ------------------------------------------------------------------ lifecycle
    def configure_rig(self, wait_for_device: bool) -> str:
        settings = bridge_settings(self._bridge_values)
        core = BridgeCore(settings.calibration, settings.config, settings.key, settings.peers, active=False)
        given = self._given_transport
        transport = given if given is not None else open_transport(self._bridge_values, settings.key)
        self._answered.clear()
        with self._lock:
            self.core, self.transport, self._last_transport, self._events_seen = core, transport, transport, 0
            if self._estop_engaged:
                self._send(core.estop(self._now(), held=True, source="e-stop topic (held)"), self._now())
        self._running = True
        self._thread = threading.Thread(target=self._receive_loop, name="bridge-rx", daemon=True)
        self._thread.start()
        where = describe_transport(self._bridge_values) if given is None else "a given transport"
        if not wait_for_device:
            return f"{where}; not waiting for the device (autostart: it counts as lost until it answers)"
        timeout = float(self.values["device_timeout_s"])
        if not self._answered.wait(timeout):
            peer = settings.peers.device
            raise RigSetupError(f"the device did not answer within {timeout:g} s ({where}; no sensor frame"
                                + (f" from {peer[0]}:{peer[1]}" if peer else "") + ")")
        return f"{where}; the device answered"

    def activate_rig(self) -> str:
        with self._lock:
            assert self.core is not None
            self.core.set_active(True, self._now(), "activated")
        self._after_events()
        return "arming allowed"

    def deactivate_rig(self, reason: str) -> str:
        with self._lock:
            if self.core is not None:
                now = self._now()
                self._send(self.core.set_active(False, now, reason), now)
        self._after_events()
        return "disarmed, zero commands"

    def close_rig(self, reason: str) -> str:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=0.5)
            self._thread = None
        with self._lock:
            transport, self.transport = self.transport, None
            if self.core is not None:
                self.core.set_active(False, self._now(), reason)
        if transport is not None:
            transport.close()
            return "transport closed"
        return "no transport was open"

    # ------------------------------------------------------------------ time
    def _now(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    # ------------------------------------------------------------------ device -> graph
    def _receive_loop(self) -> None:
        transport, core = self.transport, self.core
        assert transport is not None and core is not None
        while self._running:
            try:
                datagrams = transport.receive(0.02)
            except (OSError, ValueError) as exc:
                if self._running:
                    # Disarmed, zero sent if the transport still takes it; the lifecycle's error follows.
                    reason = f"transport failed: {type(exc).__name__}: {exc}"
                    self.deactivate_rig(reason)
                    self.fail_transport(reason)
                return
            for channel, data, source in datagrams:
                now = self._now()
                with self._lock:
                    if self.log is not None:
                        self.log.write(DEVICE_TO_HOST if channel == "device" else CAMERA_TO_HOST, now, data, source)
                    if channel == "device":
                        sample = core.on_sensor_datagram(data, now, source)
                        if sample is not None:
                            self._publish_sample(sample)
                            if not self._answered.is_set():
                                self._answered.set()
                            if self._auto_arm and core.active and core.state == SafetyState.DISARMED:
                                ok, _ = core.arm(now)
                                self._auto_arm = not ok
                        if core.from_peer("device", source):
                            self._send(core.on_tick(now), now)
                    else:
                        vision = core.on_vision_datagram(data, now, source)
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
        """Send ``data`` (under the lock); nothing while no transport is open."""
        if data is None or self.transport is None:
            return
        if self.log is not None:
            self.log.write(HOST_TO_DEVICE, now, data)
        self.transport.send(data)

    def _on_command(self, msg: ActuatorCommand) -> None:
        now = self._now()
        with self._lock:
            if self.core is None or self.transport is None:
                return
            self._send(self.core.on_command(stamp_to_ns(msg.header.stamp), msg.coil_voltage, msg.base_voltage, now), now)
        self._after_events()

    def _on_timer(self) -> None:
        now = self._now()
        with self._lock:
            if self.core is None or self.transport is None:
                return
            self._send(self.core.on_tick(now), now)
        self._after_events()

    # ------------------------------------------------------------------ safety
    def _on_arm(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        refusal = self.lifecycle.arm_refusal()
        with self._lock:
            if refusal or self.core is None:
                response.success, response.message = False, refusal
                if self.core is not None:
                    self.core.counts["arm_refused"] += 1
            else:
                response.success, response.message = self.core.arm(self._now())
        self._after_events()
        return response

    def _on_estop_service(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            now = self._now()
            if self.core is not None:
                self._send(self.core.estop(now, held=False, source="e-stop service"), now)
        response.success = True
        response.message = "disarmed" if self.transport is not None else \
            f"disarmed (the node is {self.lifecycle.state}: no transport, no command goes out)"
        self._after_events()
        return response

    def _on_estop_topic(self, msg: EStop) -> None:
        with self._lock:
            self._estop_engaged = bool(msg.engaged)
            if self.core is not None and msg.engaged:
                now = self._now()
                self._send(self.core.estop(now, held=True, source="e-stop topic"), now)
            elif self.core is not None:
                self.core.release_estop()
        self._after_events()

    # ------------------------------------------------------------------ diagnostics
    def _warn_foreign(self) -> None:
        if self.core is None:
            return
        foreign = self.core.sensor_drops.by_reason["foreign_source"] + self.core.vision_drops.by_reason["foreign_source"]
        if foreign != self._foreign_seen:
            self._foreign_seen = foreign
            self._warn("warning", foreign_warning(foreign, self.core.last_foreign_source), 5.0)

    def _after_events(self) -> None:
        new = []
        with self._lock:
            if self.core is not None and len(self.core.events) > self._events_seen:
                new = self.core.events[self._events_seen:]
                self._events_seen = len(self.core.events)
        for event in new:
            self.get_logger().info(f"state {event.state}: {event.reason}")
        if new:
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        array = DiagnosticArray()
        set_stamp(array.header.stamp, self._now())
        array.status = [self.lifecycle_status()]
        with self._lock:
            core = self.core
            report = core.report() if core is not None else None
        if core is not None and report is not None:
            array.status.append(self._bridge_status(report))
        self._diag.publish(array)

    def _bridge_status(self, report: dict[str, Any]) -> DiagnosticStatus:
        state = str(report["state"])
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: hardware bridge"
        status.hardware_id = "mmam_bridge"
        status.level = DIAGNOSTIC_LEVELS[state]
        status.message = f"{state}: {report['reason']}"
        status.values = [KeyValue(key=k, value=val) for k, val in _flatten("", report)]
        return status

    def report(self) -> dict[str, Any]:
        """The core's counts (the last configured one's), the transport's, and the lifecycle."""
        with self._lock:
            report: dict[str, Any] = self.core.report() if self.core is not None else {
                "state": self.lifecycle.state, "reason": f"never configured: {self.lifecycle.reason}"}
        report["lifecycle"] = self.lifecycle.report()
        deframer = getattr(self._last_transport, "deframer", None)
        if deframer is not None:
            report["serial"] = {"skipped_bytes": deframer.counts.skipped_bytes, "drops": dict(deframer.counts.by_reason)}
        report["send_errors"] = getattr(self._last_transport, "send_errors", 0)
        return report

    def destroy_node(self) -> None:
        self.finalize()
        report = self.report()
        print(REPORT_PREFIX + json.dumps(report, sort_keys=True), flush=True)
        if self.values.get("report_file"):
            Path(self.values["report_file"]).write_text(json.dumps(report, sort_keys=True) + "\n", encoding="utf-8")
        if self.log is not None:
            self.log.close()
        super().destroy_node()


main = node_script(BridgeNode, "bridge")


if __name__ == "__main__":
    raise SystemExit(main())
