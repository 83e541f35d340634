"""``loop_host`` node: bridge + estimator + controller on a rig, their cores in one loop thread.

It takes the place of the ``bridge``, ``estimator`` and ``controller`` nodes (docs/architecture.md,
"Two deployments of the same cores"). Three threads:

* the **loop thread** (:class:`~mmam_loop_host.runner.LoopRunner`, SCHED_FIFO ``fifo_priority``,
  optionally pinned to ``cpu``): blocks on the rig transport, runs
  :class:`~mmam_loop_host.loop_core.LoopCore` per frame, sends the command frame, hands the rest
  off (bounded, drop-oldest, counted). It never calls into rclpy.
* the **publishing thread**: takes the hand-off, builds the messages and publishes
  ``mmam/lvdt``, ``mmam/encoder``, ``mmam/accel``, ``mmam/vision``, ``mmam/estimate``,
  ``mmam/command``, ``mmam/controller/status``; writes the frame log; logs state changes and
  publishes ``/diagnostics`` on each.
* the **executor** (the main thread, ``spin_node``): services ``mmam/bridge/arm`` and
  ``mmam/bridge/estop``, topics ``mmam/estop`` and ``mmam/setpoint``, the ``/diagnostics``
  timer, parameter changes. A request takes the loop's lock between two frames.

Parameters: those of the three nodes under ``bridge.``, ``estimator.`` and ``controller.``
(same ranges and refusals; the controller's design parameters may change at run time and
re-design it, every other change is refused) and :data:`~mmam_loop_host.node_params.LOOP_HOST_PARAMS`.
At exit the bridge's ``report_file`` (``bridge.json``) gets the bridge's report plus
``loop_host`` (the loop's counts and latency, hand-off drops, the collector's passes).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from mmam_bridge.bridge_core import SafetyState, _quantiles_ms
from mmam_bridge.bridge_node import REPORT_PREFIX, _flatten
from mmam_bridge.frame_log import FrameLogWriter
from mmam_bridge.transport import SerialTransport, Transport, UdpTransport
from mmam_common import qos, services, topics
from mmam_common.endpoint_reporter import EndpointReporter
from mmam_common.node_main import spin_node
from mmam_common.params import ParameterError, validate_values
from mmam_common.plausibility import FRAMES
from mmam_common.ros_params import declare_and_read
from mmam_common.runtime import settle_garbage_collector
from mmam_common.stamps import set_stamp, stamp_to_ns
from mmam_controller.node_params import DESIGN_PARAMS
from mmam_estimator.estimator_node import diagnostic_status, estimate_message
from mmam_loop_host.loop_core import PARTS, ControllerOutput, LoopCore, LoopOutput, loop_settings
from mmam_loop_host.node_params import LOOP_HOST_PARAMS
from mmam_loop_host.runner import LATENCY_WINDOW, HandOff, LoopRunner, set_thread_scheduling
from mmam_msgs.msg import (
    ActuatorCommand,
    BaseEncoder,
    ControllerStatus,
    EndPointEstimate,
    EStop,
    LvdtStroke,
    Setpoint,
    TipAcceleration,
    VisionPosition,
)

__all__ = ["LoopHostNode", "main", "LOOP_REPORT_PREFIX"]

LOOP_REPORT_PREFIX = "loop_host: report "
"""Start of the JSON line of the loop's own counts printed at exit."""

STATUS_IDLE_EVERY = 50
"""As the controller node: steps between status messages when nobody subscribes."""


def _declare_part(node: Node, part: str) -> dict[str, Any]:
    """Declare ``part``'s parameters as ``part.name``; their validated values by plain name."""
    specs = tuple(dataclasses.replace(spec, name=f"{part}.{spec.name}") for spec in PARTS[part])
    values = declare_and_read(node, specs)
    return {name.split(".", 1)[1]: value for name, value in values.items()}


class LoopHostNode(Node):
    """The loop host (module docstring)."""

    def __init__(self, transport: Transport | None = None, **kwargs: Any) -> None:
        super().__init__("loop_host", **kwargs)
        self.own = declare_and_read(self, LOOP_HOST_PARAMS)
        self.part_values = {part: _declare_part(self, part) for part in PARTS}
        settings = loop_settings(self.part_values)
        self.settings = settings
        self.core = LoopCore(settings, command_clock=time.time_ns)
        bv = settings.bridge.values
        if transport is None:
            if bv["transport"] == "udp":
                transport = UdpTransport(bv["listen_address"], bv["listen_port"], bv["camera_port"],
                                         bv["device_address"], bv["device_port"])
            else:
                transport = SerialTransport(bv["serial_port"], bv["serial_baud"])
        self.transport = transport
        self.frame_log = FrameLogWriter(bv["frame_log"]) if bv["frame_log"] else None
        self.outputs: HandOff[LoopOutput] = HandOff(int(self.own["handoff_depth"]))
        self.log_records: HandOff[tuple[int, int, bytes]] = HandOff(int(self.own["frame_log_depth"]))
        period_ns = int(round(settings.controller["period_s"] * 1e9))
        self.runner = LoopRunner(self.core, transport, outputs=self.outputs if self.own["publish"] else None,
                                 frame_log=self.log_records if self.frame_log is not None else None,
                                 period_ns=period_ns)
        self._lvdt = self.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS)
        self._encoder = self.create_publisher(BaseEncoder, topics.SENSOR_ENCODER, qos.SENSOR_QOS)
        self._accel = self.create_publisher(TipAcceleration, topics.SENSOR_ACCEL, qos.SENSOR_QOS)
        self._vision = self.create_publisher(VisionPosition, topics.SENSOR_VISION, qos.SENSOR_QOS)
        self._estimate = self.create_publisher(EndPointEstimate, topics.ESTIMATE, qos.SENSOR_QOS)
        self._command = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
        self._status = self.create_publisher(ControllerStatus, topics.CONTROLLER_STATUS, qos.STATUS_QOS)
        self._diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.STATUS_QOS)
        self.create_subscription(EStop, topics.ESTOP, self._on_estop_topic, qos.COMMAND_QOS)
        self.create_subscription(Setpoint, topics.SETPOINT, self._on_setpoint, qos.SETPOINT_QOS)
        self.create_service(Trigger, services.BRIDGE_ARM, self._on_arm)
        self.create_service(Trigger, services.BRIDGE_ESTOP, self._on_estop_service)
        self.create_timer(bv["diagnostics_period_s"], self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.publish_ns: deque[int] = deque(maxlen=LATENCY_WINDOW)
        """Time to publish one frame's output (the publishing thread's GIL hold, mostly) [ns]."""
        self._events_seen = 0
        self.side_scheduling = "not started"
        self._last_status_state: int | None = None
        self.status_published = 0
        self._running = True
        controller = self.core.controller
        self.get_logger().info(
            f"controller: mode {settings.controller['mode']}, sync lockstep (loop host), spectral radius "
            f"{controller.gain.lqr.spectral_radius:.6f}, observer {controller.observer.gain.error_spectral_radius:.6f}")
        self.switch_interval_s = float(self.own["switch_interval_s"])
        self._publisher = threading.Thread(target=self._publish_loop, name="loop-host-publish", daemon=True)
        self._loop = threading.Thread(target=self.runner.run, name="loop-host-loop", daemon=True,
                                      args=(lambda: self._running, int(self.own["fifo_priority"]), int(self.own["cpu"])))
        # The threads start from the executor's first callback: after spin_node's collection
        # and gc.freeze of start-up's objects, which would hold the GIL for tens of ms (in a
        # first version that stalled the loop past the 50 ms sensor timeout right after arming).
        self._start_timer = self.create_timer(0.0, self._start_threads)
        self.endpoint_reporter = EndpointReporter(self)

    def _start_threads(self) -> None:
        self._start_timer.cancel()
        if self._loop.is_alive() or not self._running:
            return
        sys.setswitchinterval(self.switch_interval_s)
        settle_garbage_collector()
        self.side_scheduling = set_thread_scheduling(int(self.own["side_priority"]), -1)  # this, the executor's thread
        self._publisher.start()
        self._loop.start()
        self._wait_for_scheduling()

    def _wait_for_scheduling(self) -> None:
        deadline = time.monotonic() + 2.0
        while self.runner.scheduling == "not started" and time.monotonic() < deadline:
            time.sleep(0.001)
        self.get_logger().info(f"loop thread: {self.runner.scheduling}; executor and publishing threads: "
                               f"{self.side_scheduling}; switch interval "
                               f"{self.switch_interval_s * 1e6:.0f} us; hand-off depth {self.outputs.depth}")

    # ------------------------------------------------------------------ time
    @staticmethod
    def _now() -> int:
        return time.time_ns()

    # ------------------------------------------------------------------ publishing thread
    def _publish_loop(self) -> None:
        set_thread_scheduling(int(self.own["side_priority"]), -1)
        while self._running or len(self.outputs) or len(self.log_records):
            outputs = self.outputs.take(0.05)
            try:
                for out in outputs:
                    started = time.perf_counter_ns()
                    self._publish_output(out)
                    self.publish_ns.append(time.perf_counter_ns() - started)
                self._write_log()
                self._after_events()
            except Exception as exc:  # noqa: BLE001 - a context shut down under us at exit
                if self._running:
                    self.get_logger().error(f"publishing thread: {exc}")
                return

    def _write_log(self) -> None:
        if self.frame_log is None:
            return
        for direction, t_ns, data in self.log_records.take(0.0):
            self.frame_log.write(direction, t_ns, data)

    def _publish_output(self, out: LoopOutput) -> None:
        s = out.sample
        if s is not None:
            lvdt, enc, acc = LvdtStroke(), BaseEncoder(), TipAcceleration()
            for msg in (lvdt, enc, acc):
                set_stamp(msg.header.stamp, s.stamp_ns)
            lvdt.stroke = float(s.stroke_m)
            enc.counts, enc.motor_angle, enc.position = int(s.encoder_counts), float(s.motor_angle_rad), \
                float(s.base_position_m)
            lvdt.header.frame_id, enc.header.frame_id = FRAMES["lvdt"], FRAMES["encoder"]
            acc.header.frame_id = FRAMES["accel"]
            acc.acceleration = float(s.acceleration_mps2)
            self._lvdt.publish(lvdt)
            self._encoder.publish(enc)
            self._accel.publish(acc)
        v = out.vision
        if v is not None:
            msg = VisionPosition()
            set_stamp(msg.header.stamp, max(0, v.stamp_ns))
            msg.header.frame_id = FRAMES["vision"]
            msg.position, msg.valid = float(v.position_m), bool(v.valid)
            self._vision.publish(msg)
        for estimate in out.estimates:
            self._estimate.publish(estimate_message(estimate, FRAMES["accel"]))
        for command in out.commands:
            self._publish_command(command)

    def _publish_command(self, command: ControllerOutput) -> None:
        msg = ActuatorCommand()
        set_stamp(msg.header.stamp, command.stamp_ns)
        step = command.step
        msg.coil_voltage, msg.base_voltage = step.coil_voltage, step.base_voltage
        self._command.publish(msg)
        stage = self.core.controller_stage
        changed = command.state != self._last_status_state
        self._last_status_state = command.state
        if not (changed or stage.steps % STATUS_IDLE_EVERY == 0 or self._status.get_subscription_count() > 0):
            return
        status = ControllerStatus()
        status.header.stamp = msg.header.stamp
        status.state, status.reason, status.mode = command.state, command.reason, self.core.controller.mode
        status.coil_voltage, status.base_voltage = step.coil_voltage, step.base_voltage
        status.coil_saturated, status.base_saturated = step.coil_saturated, step.base_saturated
        status.integral_state = float(step.integral_state)
        status.state_estimate = [float(x) for x in step.state_estimate]
        status.rejected_inputs = stage.rejected_inputs_total
        self._status.publish(status)
        self.status_published += 1

    def _after_events(self) -> None:
        events = self.core.bridge.events
        if len(events) <= self._events_seen:
            return
        new = events[self._events_seen:]
        self._events_seen = len(events)
        for event in new:
            self.get_logger().info(f"state {event.state}: {event.reason}")
        self._publish_diagnostics()

    # ------------------------------------------------------------------ requests (executor thread)
    def _on_arm(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self.runner.lock:
            response.success, response.message = self.core.arm(self._now())
        return response

    def _on_estop_service(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        now = self._now()
        with self.runner.lock:
            frame = self.core.estop(now, held=False, source="e-stop service")
        self.runner.send([frame], now)
        response.success, response.message = True, "disarmed"
        return response

    def _on_estop_topic(self, msg: EStop) -> None:
        now = self._now()
        if msg.engaged:
            with self.runner.lock:
                frame = self.core.estop(now, held=True, source="e-stop topic")
            self.runner.send([frame], now)
        else:
            with self.runner.lock:
                self.core.release_estop()

    def _on_setpoint(self, msg: Setpoint) -> None:
        with self.runner.lock:
            refused = self.core.setpoint(stamp_to_ns(msg.header.stamp), msg.position, msg.velocity,
                                         msg.header.frame_id)
        if refused:
            self.get_logger().warning(f"{refused} (previous setpoint kept)", throttle_duration_sec=1.0)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        proposed = dict(self.core.controller_stage.values)
        for p in params:
            part, _, name = p.name.partition(".")
            if part == "controller" and name in DESIGN_PARAMS:
                proposed[name] = p.value
            elif part in PARTS or p.name in {spec.name for spec in LOOP_HOST_PARAMS}:
                return SetParametersResult(successful=False,
                                           reason=f"{p.name}: cannot be changed at run time (restart the node)")
        if proposed == self.core.controller_stage.values:
            return SetParametersResult(successful=True)
        try:
            checked = validate_values(PARTS["controller"], proposed)
            with self.runner.lock:
                self.core.controller_stage.redesign(checked)
        except (ParameterError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=f"controller.{exc}")
        self.get_logger().info(f"controller: re-designed; spectral radius "
                               f"{self.core.controller.gain.lqr.spectral_radius:.6f}")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ diagnostics
    def loop_report(self) -> dict[str, Any]:
        """The loop's own counts: :meth:`LoopRunner.report` plus the hand-offs and the ROS side."""
        report = self.runner.report()
        stage = self.core.controller_stage
        report.update({
            "handoff": {"depth": self.outputs.depth, "put": self.outputs.put_count, "dropped": self.outputs.dropped},
            "frame_log": {"depth": self.log_records.depth, "put": self.log_records.put_count,
                          "dropped": self.log_records.dropped},
            "switch_interval_s": self.switch_interval_s, "side_scheduling": self.side_scheduling,
            "publish_per_frame": _quantiles_ms(self.publish_ns),
            "controller": {"steps": stage.steps, "watchdog_steps": stage.watchdog_steps,
                           "rejected_inputs": stage.rejected_inputs_total, "rejected_setpoints": stage.rejected_setpoints,
                           "implausible": dict(stage.implausible), "redesigns": stage.redesigns,
                           "status_published": self.status_published},
            "estimator": {"input": dict(self.core.estimator_counts), "rejected": dict(self.core.estimator.kalman.rejected)},
        })
        return report

    def _publish_diagnostics(self) -> None:
        with self.runner.lock:
            report = self.core.bridge.report()
            state = self.core.bridge.state
            kalman, order = self.core.estimator.kalman, self.core.estimator.order
            estimator = diagnostic_status(kalman, f"{self.get_fully_qualified_name()}: multirate kalman", order,
                                          self.core.estimator_counts)
        loop = self.loop_report()
        bridge = DiagnosticStatus()
        bridge.name = f"{self.get_fully_qualified_name()}: hardware bridge"
        bridge.hardware_id = "mmam_bridge"
        bridge.level = {SafetyState.ARMED: DiagnosticStatus.OK, SafetyState.DISARMED: DiagnosticStatus.OK,
                        SafetyState.ESTOP: DiagnosticStatus.WARN, SafetyState.FAULT: DiagnosticStatus.ERROR,
                        SafetyState.DEVICE_LOST: DiagnosticStatus.ERROR}[state]
        bridge.message = f"{state}: {report['reason']}"
        bridge.values = [KeyValue(key=k, value=val) for k, val in _flatten("", report)]
        counts = loop["counts"]
        host = DiagnosticStatus()
        host.name = f"{self.get_fully_qualified_name()}: loop"
        host.hardware_id = "mmam_loop_host"
        missed = counts["late_answers"] + counts["overruns"] + loop["handoff"]["dropped"]
        host.level = DiagnosticStatus.WARN if missed else DiagnosticStatus.OK
        host.message = (f"{counts['late_answers']} late answers, {counts['overruns']} overruns, "
                        f"{loop['handoff']['dropped']} hand-off drops; {loop['scheduling']}")
        host.values = [KeyValue(key=k, value=val) for k, val in _flatten("", loop)]
        array = DiagnosticArray()
        set_stamp(array.header.stamp, self._now())
        array.status = [bridge, estimator, host]
        self._diag.publish(array)

    def report(self) -> dict[str, Any]:
        """The bridge's report (as the bridge node writes it) with ``loop_host`` added."""
        with self.runner.lock:
            report = self.core.bridge.report()
        deframer = getattr(self.transport, "deframer", None)
        if deframer is not None:
            report["serial"] = {"skipped_bytes": deframer.counts.skipped_bytes, "drops": dict(deframer.counts.by_reason)}
        report["send_errors"] = getattr(self.transport, "send_errors", 0)
        report["loop_host"] = self.loop_report()
        return report

    def destroy_node(self) -> None:
        self._running = False
        if self._loop.is_alive():
            self._loop.join(timeout=1.0)
        if self._publisher.is_alive():
            self._publisher.join(timeout=1.0)
        if self.frame_log is not None:
            self._write_log()
        report = self.report()
        print(REPORT_PREFIX + json.dumps(report, sort_keys=True), flush=True)
        print(LOOP_REPORT_PREFIX + json.dumps(report["loop_host"], sort_keys=True), flush=True)
        report_file = self.settings.bridge.values.get("report_file")
        if report_file:
            Path(report_file).write_text(json.dumps(report, sort_keys=True) + "\n", encoding="utf-8")
        self.transport.close()
        if self.frame_log is not None:
            self.frame_log.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``loop_host``."""
    return spin_node(lambda: LoopHostNode(), args)


if __name__ == "__main__":
    raise SystemExit(main())
