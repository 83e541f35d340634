"""``loop_host`` node: bridge + estimator + controller on a rig, their cores in one loop.

It takes the place of the ``bridge``, ``estimator`` and ``controller`` nodes (docs/architecture.md,
"Two deployments of the same cores"). The loop (:class:`~mmam_loop_host.runner.LoopRunner`
around :class:`~mmam_loop_host.loop_core.LoopCore`, SCHED_FIFO ``fifo_priority``, optionally
pinned to ``cpu``) blocks on the rig transport, runs the cores per frame, sends the command
frame and hands the rest off (bounded, drop-oldest, counted). It never calls into rclpy. Where:

* ``loop_process: true`` (default): in a process of its own with no other Python thread
  (:mod:`mmam_loop_host.loop_process`), so that nothing of ROS can hold the GIL it needs; the
  hand-off is a Unix socket pair, the node's requests go the other way;
* ``loop_process: false``: in a thread of this process (the tests' in-memory transport).

This process: the **publishing thread** takes the hand-off, builds the messages and publishes
``mmam/lvdt``, ``mmam/encoder``, ``mmam/accel``, ``mmam/vision``, ``mmam/estimate``,
``mmam/command``, ``mmam/controller/status``; writes the frame log; logs state changes and
publishes ``/diagnostics`` on each. The **executor** (``spin_node``'s thread) serves
``mmam/bridge/arm``, ``mmam/bridge/estop``, ``mmam/estop``, ``mmam/setpoint``, the
``/diagnostics`` timer and parameter changes; a request is taken by the loop between two frames.

A lifecycle node (:class:`~mmam_bridge.managed_node.ManagedRigNode`; docs/hardware_protocol.md,
"Lifecycle"): the loop (process or thread) exists from ``configure`` (settings loaded, the loop
started on its transport, the device's first frame awaited) to ``cleanup`` / ``shutdown`` /
error processing (the loop stopped, the transport closed, its final report kept). The loop
starts inactive; ``activate`` and ``deactivate`` reach it as requests between two frames. A
transport failure is told by the loop (``failure``) and becomes error processing.
``autostart`` (default) configures and activates at the first executor callback.

Parameters: those of the three nodes under ``bridge.``, ``estimator.`` and ``controller.``
(same ranges and refusals; the controller's design parameters may change at run time and
re-design it, every other change is refused) and :data:`~mmam_loop_host.node_params.LOOP_HOST_PARAMS`.
At exit the bridge's ``report_file`` (``bridge.json``) gets the bridge's report plus
``loop_host`` (the loop's counts and latency, hand-off drops, the collector's passes) and
``lifecycle`` (every transition).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import queue
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from mmam_bridge.bridge_core import _quantiles_ms, foreign_drops, foreign_warning, network_exposure
from mmam_bridge.bridge_node import DIAGNOSTIC_LEVELS, REPORT_PREFIX, _flatten
from mmam_bridge.frame_log import FrameLogWriter
from mmam_bridge.managed_node import ManagedRigNode, RigSetupError
from mmam_bridge.transport import Transport, describe_transport
from mmam_common.rig.plausibility import FRAMES
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import qos, services, topics
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read
from mmam_common.ros.runtime import settle_garbage_collector
from mmam_controller.node_params import DESIGN_PARAMS
from mmam_loop_host.loop_core import PARTS, LoopCore, LoopSettings, loop_settings
from mmam_loop_host.loop_process import LoopProcess
from mmam_loop_host.node_params import LOOP_HOST_PARAMS
from mmam_loop_host.runner import LATENCY_WINDOW, set_thread_scheduling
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

START_TIMEOUT_S = 60.0
"""Wall time for the loop process to come up (imports on a loaded machine) [s]."""

REPLY_TIMEOUT_S = 1.0
"""Longest wait for the loop's answer to a request (it answers between two frames) [s]."""


def _declare_part(node: Node, part: str) -> dict[str, Any]:
    """Declare ``part``'s parameters as ``part.name``; their validated values by plain name."""
    specs = tuple(dataclasses.replace(spec, name=f"{part}.{spec.name}") for spec in PARTS[part])
    values = declare_and_read(node, specs)
    return {name.split(".", 1)[1]: value for name, value in values.items()}


class LoopHostNode(ManagedRigNode):
    """The loop host (module docstring). ``transport``: run the loop in this process on it
    (tests; ``loop_process`` is then ignored)."""

    def __init__(self, transport: Transport | None = None, **kwargs: Any) -> None:
        super().__init__("loop_host", **kwargs)
        self._foreign_seen = 0
        exposure = network_exposure(os.environ)
        if exposure:
            self.get_logger().warning(exposure)
        self.own = declare_and_read(self, LOOP_HOST_PARAMS)
        self.part_values = {part: _declare_part(self, part) for part in PARTS}
        # With autostart a bad parameter or calibration ends the process at once (exit 2), as ever;
        # a managed node finds it in configure.
        self.settings: LoopSettings | None = loop_settings(self.part_values) if self.own["autostart"] else None
        frame_log = self.part_values["bridge"]["frame_log"]
        self.frame_log = FrameLogWriter(frame_log) if frame_log else None
        self._given_transport = transport
        self.in_process = transport is not None or not self.own["loop_process"]
        self._sock: socket.socket | None = None
        self.loop: LoopProcess | None = None
        self.child: subprocess.Popen[bytes] | None = None
        self.counts: dict[str, Any] = {}
        self.final: dict[str, Any] | None = None
        self._replies: queue.Queue[tuple[bool, str]] = queue.Queue()
        self._request_lock = threading.Lock()
        self._device = threading.Event()
        self._estop_engaged = False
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
        self.create_timer(self.part_values["bridge"]["diagnostics_period_s"], self.publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.publish_ns: deque[int] = deque(maxlen=LATENCY_WINDOW)
        """Time to publish one frame's output (the publishing thread's work per frame) [ns]."""
        self.side_scheduling = "not started"
        self._last_status_state: int | None = None
        self.status_published = 0
        self.controller_values = dict(self.part_values["controller"])
        self.mode = str(self.controller_values["mode"])
        self._running = True
        self._session = False
        """A loop is running (configured): cleared to stop it."""
        self.switch_interval_s = float(self.own["switch_interval_s"])
        self._publisher: threading.Thread | None = None
        self._loop_thread: threading.Thread | None = None
        # Everything starts from the executor's first callback: after spin_node's collection and
        # gc.freeze of start-up's objects, which hold the GIL for tens of ms (in a first version
        # that stalled the loop past the 50 ms sensor timeout right after arming).
        self._start_timer = self.create_timer(0.0, self._start)
        self.endpoint_reporter = EndpointReporter(self)

    # ------------------------------------------------------------------ start
    def _start(self) -> None:
        self._start_timer.cancel()
        if self.side_scheduling != "not started" or not self._running:
            return
        sys.setswitchinterval(self.switch_interval_s)
        settle_garbage_collector()
        self.side_scheduling = set_thread_scheduling(int(self.own["side_priority"]), -1)  # the executor's thread
        if self.own["autostart"]:
            self.autostart()

    # ------------------------------------------------------------------ lifecycle
    def configure_rig(self, wait_for_device: bool) -> str:
        settings = self.settings or loop_settings(self.part_values)
        self.settings = None  # the next configure loads the files again
        self._sock, peer = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        for end in (self._sock, peer):
            end.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self._device.clear()
        self.counts, self.final = {}, None
        self._session = True
        if self.in_process:
            try:
                loop = self.loop = LoopProcess(peer, self.part_values, self.own, self._given_transport)
            except BaseException:
                peer.close()
                raise
            self._loop_thread = threading.Thread(
                target=loop.run, name="loop-host-loop", daemon=True,
                args=(lambda: self._session, 0.01))
            self._loop_thread.start()
            where = "a thread of the node's process"
        else:
            self._spawn(peer)
            where = f"process {self.child.pid if self.child else '?'}"
        self._publisher = threading.Thread(target=self._publish_loop, name="loop-host-publish", daemon=True)
        self._publisher.start()
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.counts and time.monotonic() < deadline:
            time.sleep(0.005)
        if self._estop_engaged:
            self._request("estop", (True, "e-stop topic (held)"))
        controller = self.loop.core.controller if self.loop is not None else LoopCore(settings).controller
        self.mode = controller.mode
        self.get_logger().info(
            f"controller: mode {self.mode}, sync lockstep (loop host), spectral radius "
            f"{controller.gain.lqr.spectral_radius:.6f}, observer {controller.observer.gain.error_spectral_radius:.6f}")
        self.get_logger().info(f"loop: {self.counts.get('scheduling', 'not started')} in {where}; executor and "
                               f"publishing threads: {self.side_scheduling}; switch interval "
                               f"{self.switch_interval_s * 1e6:.0f} us; hand-off depth {self.own['handoff_depth']}")
        transport = describe_transport(settings.bridge.values) if self._given_transport is None else "a given transport"
        if not wait_for_device:
            return f"{transport}; not waiting for the device (autostart: it counts as lost until it answers)"
        timeout = float(self.own["device_timeout_s"])
        if not self._device.wait(timeout):
            peer_address = settings.bridge.peers.device
            raise RigSetupError(f"the device did not answer within {timeout:g} s ({transport}; no sensor frame"
                                + (f" from {peer_address[0]}:{peer_address[1]}" if peer_address else "") + ")")
        return f"{transport}; the device answered"

    def _spawn(self, peer: socket.socket) -> None:
        assert self._sock is not None
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")  # no spinning BLAS workers beside the loop
        self.child = subprocess.Popen([sys.executable, "-m", "mmam_loop_host.loop_process", str(peer.fileno())],
                                      pass_fds=(peer.fileno(),), env=env, stdin=subprocess.DEVNULL)
        peer.close()
        self._sock.send(pickle.dumps(("settings", (self.part_values, dict(self.own)))))
        self._sock.settimeout(START_TIMEOUT_S)
        try:
            kind, payload = pickle.loads(self._sock.recv(1 << 20))
        except (OSError, EOFError) as exc:
            raise RigSetupError(f"the loop process did not start: {exc}") from None
        finally:
            self._sock.settimeout(None)
        if kind != "ready":
            raise RigSetupError(f"loop process: {payload}")

    def activate_rig(self) -> str:
        ok, message = self._request("lifecycle", (True, "activated"))
        if not ok:
            raise RigSetupError(message)
        return "arming allowed"

    def deactivate_rig(self, reason: str) -> str:
        if self._session:
            ok, message = self._request("lifecycle", (False, reason))
            if not ok:
                return f"{message}: the device's watchdog zeroes the outputs"
        return "disarmed, zero commands"

    def close_rig(self, reason: str) -> str:
        """Stop the loop (it closes the transport) and the publishing thread; keep the final report."""
        if self._sock is None:
            return "no transport was open"
        self._session = False
        try:
            self._sock.send(pickle.dumps(("stop", None)))
        except OSError:
            pass
        if self._loop_thread is not None:
            self._loop_thread.join(timeout=1.0)
            self._loop_thread = None
            if self.loop is not None:
                self.loop.channel.put("final", self.loop.final_report())
                self.loop.transport.close()
        if self._publisher is not None and self._publisher.is_alive():
            self._publisher.join(timeout=2.0)
        self._publisher = None
        if self.child is not None:
            try:
                self.child.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self.child.kill()
                self.child.wait()
        self._sock.close()
        self._sock = None
        return "loop stopped, transport closed"

    # ------------------------------------------------------------------ publishing thread
    def _publish_loop(self) -> None:
        sock = self._sock
        assert sock is not None
        set_thread_scheduling(int(self.own["side_priority"]), -1)
        sock.settimeout(0.05)
        while True:
            try:
                data = sock.recv(1 << 20)
            except TimeoutError:
                if not self._session and self.final is not None:
                    return
                continue
            except OSError:
                return
            if not data:
                return
            try:
                kind, payload = pickle.loads(data)
                self._dispatch(kind, payload)
            except Exception as exc:  # noqa: BLE001 - a context shut down under us at exit
                if self._running:
                    self.get_logger().error(f"publishing thread: {exc}")
                return
            if kind == "final":
                return

    def _dispatch(self, kind: str, payload: Any) -> None:
        if kind == "out":
            started = time.perf_counter_ns()
            self._publish_output(payload)
            self.publish_ns.append(time.perf_counter_ns() - started)
        elif kind == "log":
            if self.frame_log is not None:
                self.frame_log.write(*payload)
        elif kind == "event":
            _t_ns, state, reason = payload
            self.get_logger().info(f"state {state}: {reason}")
            self.counts = {**self.counts, "state": state, "reason": reason}
            self.publish_diagnostics()
        elif kind == "counts":
            self.counts = payload
        elif kind == "reply":
            self._replies.put(payload)
        elif kind == "notice":
            self.get_logger().warning(f"{payload} (previous setpoint kept)", throttle_duration_sec=1.0)
        elif kind == "device":
            self._device.set()
        elif kind == "failure":
            self.fail_transport(str(payload))
        elif kind == "final":
            self.final = payload

    def _publish_output(self, message: tuple[Any, ...]) -> None:
        sample, vision, estimates, commands, steps, rejected = message
        if sample is not None:
            stamp_ns, _seq, stroke, counts, angle, position, acceleration, _status = sample
            lvdt, enc, acc = LvdtStroke(), BaseEncoder(), TipAcceleration()
            for msg in (lvdt, enc, acc):
                set_stamp(msg.header.stamp, stamp_ns)
            lvdt.stroke = float(stroke)
            enc.counts, enc.motor_angle, enc.position = int(counts), float(angle), float(position)
            lvdt.header.frame_id, enc.header.frame_id = FRAMES["lvdt"], FRAMES["encoder"]
            acc.header.frame_id = FRAMES["accel"]
            acc.acceleration = float(acceleration)
            self._lvdt.publish(lvdt)
            self._encoder.publish(enc)
            self._accel.publish(acc)
        if vision is not None:
            stamp_ns, position, valid = vision
            msg = VisionPosition()
            set_stamp(msg.header.stamp, max(0, stamp_ns))
            msg.header.frame_id = FRAMES["vision"]
            msg.position, msg.valid = float(position), bool(valid)
            self._vision.publish(msg)
        for t_ns, position, velocity, covariance, since, dropout, updated in estimates:
            est = EndPointEstimate()
            set_stamp(est.header.stamp, t_ns)
            est.header.frame_id = FRAMES["accel"]
            est.position, est.velocity, est.covariance = position, velocity, covariance
            est.time_since_vision, est.vision_dropout, est.vision_updated = since, dropout, updated
            self._estimate.publish(est)
        for command in commands:
            self._publish_command(command, steps, rejected)

    def _publish_command(self, command: tuple[Any, ...], steps: int, rejected: int) -> None:
        stamp_ns, coil, base, coil_sat, base_sat, integral, state_estimate, state, reason = command
        msg = ActuatorCommand()
        set_stamp(msg.header.stamp, stamp_ns)
        msg.coil_voltage, msg.base_voltage = coil, base
        self._command.publish(msg)
        changed = state != self._last_status_state
        self._last_status_state = state
        if not (changed or steps % STATUS_IDLE_EVERY == 0 or self._status.get_subscription_count() > 0):
            return
        status = ControllerStatus()
        status.header.stamp = msg.header.stamp
        status.state, status.reason, status.mode = state, reason, self.mode
        status.coil_voltage, status.base_voltage = coil, base
        status.coil_saturated, status.base_saturated = coil_sat, base_sat
        status.integral_state = integral
        status.state_estimate = state_estimate
        status.rejected_inputs = rejected
        self._status.publish(status)
        self.status_published += 1

    # ------------------------------------------------------------------ requests (executor thread)
    def _request(self, kind: str, payload: Any = None, reply: bool = True) -> tuple[bool, str]:
        """Send a request to the loop; its answer (taken between two frames)."""
        with self._request_lock:
            while not self._replies.empty():
                self._replies.get_nowait()
            if self._sock is None or not self._session:
                return False, f"no loop: the node is {self.lifecycle.state}"
            try:
                self._sock.send(pickle.dumps((kind, payload)))
            except OSError as exc:
                return False, f"the loop is gone: {exc}"
            if not reply:
                return True, ""
            try:
                return self._replies.get(timeout=REPLY_TIMEOUT_S)
            except queue.Empty:
                return False, f"the loop did not answer within {REPLY_TIMEOUT_S:g} s"

    def _on_arm(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        refusal = self.lifecycle.arm_refusal()
        response.success, response.message = (False, refusal) if refusal else self._request("arm")
        return response

    def _on_estop_service(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._session:
            response.success, response.message = self._request("estop", (False, "e-stop service"))
        else:
            response.success = True
            response.message = f"disarmed (the node is {self.lifecycle.state}: no loop, no command goes out)"
        return response

    def _on_estop_topic(self, msg: EStop) -> None:
        self._estop_engaged = bool(msg.engaged)
        if not self._session:
            return
        if msg.engaged:
            self._request("estop", (True, "e-stop topic"))
        else:
            self._request("release", reply=False)

    def _on_setpoint(self, msg: Setpoint) -> None:
        self._request("setpoint", (stamp_to_ns(msg.header.stamp), msg.position, msg.velocity, msg.header.frame_id),
                      reply=False)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        proposed = dict(self.controller_values)
        for p in params:
            part, _, name = p.name.partition(".")
            if part == "controller" and name in DESIGN_PARAMS:
                proposed[name] = p.value
            elif part in PARTS or p.name in {spec.name for spec in LOOP_HOST_PARAMS}:
                return SetParametersResult(successful=False,
                                           reason=f"{p.name}: cannot be changed at run time (restart the node)")
        if proposed == self.controller_values:
            return SetParametersResult(successful=True)
        try:
            checked = validate_values(PARTS["controller"], proposed)
        except (ParameterError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=f"controller.{exc}")
        ok, message = self._request("redesign", checked)
        if not ok:
            return SetParametersResult(successful=False, reason=message)
        self.controller_values = checked
        self.get_logger().info(f"controller: {message}")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ diagnostics
    def loop_report(self, base: dict[str, Any] | None = None) -> dict[str, Any]:
        """The loop's counts (from the loop) with the ROS side's: publishing time, scheduling."""
        report = dict(base or {})
        report.update({"switch_interval_s": self.switch_interval_s, "side_scheduling": self.side_scheduling,
                       "publish_per_frame": _quantiles_ms(self.publish_ns), "status_published": self.status_published,
                       "process": "thread" if self.in_process else "process"})
        return report

    def publish_diagnostics(self) -> None:
        counts = self.counts
        array = DiagnosticArray()
        set_stamp(array.header.stamp, time.time_ns())
        array.status = [self.lifecycle_status()]
        if counts and self._session:
            array.status += self._loop_statuses(counts)
        self._diag.publish(array)

    def _loop_statuses(self, counts: dict[str, Any]) -> list[DiagnosticStatus]:
        state = counts["state"]
        name = self.get_fully_qualified_name()
        bridge = DiagnosticStatus(name=f"{name}: hardware bridge", hardware_id="mmam_bridge")
        bridge.level = DIAGNOSTIC_LEVELS[state]
        bridge.message = f"{state}: {counts['reason']}"
        foreign = foreign_drops(counts)
        if foreign > self._foreign_seen:
            self._foreign_seen = foreign
            self.get_logger().warning(foreign_warning(foreign))
        bridge.values = [KeyValue(key=k, value=v) for k, v in _flatten("", {key: counts[key] for key in (
            "state", "reason", "commands", "sensor_frames", "sensor_drops", "vision_frames", "vision_drops")
            if key in counts})]
        estimator = DiagnosticStatus(name=f"{name}: multirate kalman", hardware_id="", message="ok",
                                     level=DiagnosticStatus.OK)
        estimator.values = [KeyValue(key=k, value=v) for k, v in _flatten("", counts.get("estimator", {}))]
        loop = self.loop_report({k: counts[k] for k in ("loop", "channel", "controller", "scheduling", "collector")
                                 if k in counts})
        host = DiagnosticStatus(name=f"{name}: loop", hardware_id="mmam_loop_host")
        late, overruns = loop.get("loop", {}).get("late_answers", 0), loop.get("loop", {}).get("overruns", 0)
        dropped = loop.get("channel", {}).get("dropped", 0)
        host.level = DiagnosticStatus.WARN if late or overruns or dropped else DiagnosticStatus.OK
        host.message = f"{late} late answers, {overruns} overruns, {dropped} hand-off drops; {loop.get('scheduling')}"
        host.values = [KeyValue(key=k, value=v) for k, v in _flatten("", loop)]
        return [bridge, estimator, host]

    # ------------------------------------------------------------------ stop
    def destroy_node(self) -> None:
        self._running = False
        self.finalize()
        report = self.final or {"state": self.counts.get("state", self.lifecycle.state),
                                "error": "no final report from the loop"}
        report["loop_host"] = self.loop_report(report.get("loop_host"))
        report["lifecycle"] = self.lifecycle.report()
        print(REPORT_PREFIX + json.dumps(report, sort_keys=True), flush=True)
        print(LOOP_REPORT_PREFIX + json.dumps(report["loop_host"], sort_keys=True), flush=True)
        report_file = self.part_values["bridge"].get("report_file")
        if report_file:
            with open(report_file, "w", encoding="utf-8") as handle:
                handle.write(json.dumps(report, sort_keys=True) + "\n")
        if self.frame_log is not None:
            self.frame_log.close()
        super().destroy_node()


main = node_script(LoopHostNode, "loop_host")


if __name__ == "__main__":
    raise SystemExit(main())
