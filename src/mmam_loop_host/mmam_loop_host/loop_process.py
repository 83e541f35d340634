"""The loop in a process of its own, with no ROS and no other Python thread: the loop host's
fix for the GIL (docs/benchmarks.md, "The loop host"). No rclpy.

The ``loop_host`` node (``loop_process: true``) starts ``python -m mmam_loop_host.loop_process
FD`` with one end of a Unix ``SOCK_SEQPACKET`` socket pair as file descriptor ``FD``, sends it
the settings (the first message), and from then on:

* this process runs :class:`~mmam_loop_host.runner.LoopRunner` on the rig transport in its main
  thread (SCHED_FIFO ``fifo_priority``): every frame's output goes to the node as one message
  through :class:`ChannelOut` (non-blocking; bounded, drop-oldest, every drop counted), and so do
  the frame-log records, the bridge's state changes and, once a second, the counts;
* between frames it takes the node's requests (arm, e-stop, release, setpoint, re-design,
  the lifecycle state, stop) from the socket without waiting, and answers the ones that need an
  answer;
* it tells the node once when the device first answered (``device``: the lifecycle's configure
  waits for it) and, if the transport fails, why (``failure``: the loop then sends a zero frame
  if it still can, and ends).

The loop starts inactive (every command frame zero, arming refused) until the node, on its
lifecycle's ``activate``, sends ``("lifecycle", (True, reason))``; ``deactivate`` sends
``(False, reason)``: disarmed, a zero frame at once (docs/hardware_protocol.md, "Lifecycle").

Messages are pickled tuples ``(kind, payload)``. The process ends on ``stop``, on SIGINT/SIGTERM
or when the node's end of the socket closes (the node died): then the device's watchdog
zeroes the outputs, as when any loop stops.
"""

from __future__ import annotations

import os
import pickle
import socket
import sys
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from mmam_bridge.transport import Transport, open_transport
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import shutdown
from mmam_common.ros.runtime import settle_garbage_collector
from mmam_loop_host.loop_core import LoopCore, LoopOutput, loop_settings
from mmam_loop_host.node_params import LOOP_HOST_PARAMS
from mmam_loop_host.runner import LoopRunner

__all__ = ["ChannelOut", "output_message", "LoopProcess", "main"]

REPORT_PERIOD_NS = 1_000_000_000
"""Counts sent to the node once a second of the host's clock [ns]."""


class ChannelOut:
    """A non-blocking, bounded, drop-oldest outbox on a socket: :meth:`put` queues one message
    (the oldest dropped and counted past ``depth``) and sends what the socket takes now."""

    def __init__(self, sock: socket.socket, depth: int) -> None:
        self.sock = sock
        self.depth = depth
        self._queue: deque[bytes] = deque(maxlen=depth)
        self.put_count = 0
        self.dropped = 0
        self.closed = False

    def put(self, kind: str, payload: Any) -> None:
        if len(self._queue) == self.depth:
            self.dropped += 1
        self._queue.append(pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL))
        self.put_count += 1
        self.flush()

    def flush(self) -> None:
        queue = self._queue
        while queue and not self.closed:
            try:
                self.sock.send(queue[0], socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.closed = True  # the node is gone
                return
            queue.popleft()


def output_message(out: LoopOutput, steps: int, rejected: int) -> tuple[Any, ...]:
    """One frame's output as plain data (what the node publishes)."""
    commands = [(c.stamp_ns, c.step.coil_voltage, c.step.base_voltage, c.step.coil_saturated, c.step.base_saturated,
                 float(c.step.integral_state), [float(x) for x in c.step.state_estimate], c.state, c.reason)
                for c in out.commands]
    estimates = [(e.t_ns, float(e.position), float(e.velocity), [float(v) for v in e.covariance.reshape(4)],
                  float(e.time_since_vision_s), bool(e.vision_dropout), bool(e.vision_updated)) for e in out.estimates]
    return (tuple(out.sample) if out.sample is not None else None,
            tuple(out.vision) if out.vision is not None else None, estimates, commands, steps, rejected)


class _Tagged:
    """``put(item)`` for the runner, as ``channel.put(kind, item)``."""

    def __init__(self, channel: ChannelOut, kind: str, convert: Any = None) -> None:
        self.channel, self.kind, self.convert = channel, kind, convert

    def put(self, item: Any) -> None:
        self.channel.put(self.kind, self.convert(item) if self.convert else item)


class LoopProcess:
    """The process's loop around a runner (module docstring)."""

    def __init__(self, sock: socket.socket, parts: dict[str, dict[str, Any]], own: dict[str, Any],
                 transport: Transport | None = None) -> None:
        self.sock = sock
        self.own = validate_values(LOOP_HOST_PARAMS, own)
        self.settings = loop_settings(parts)
        self.core = LoopCore(self.settings, command_clock=time.time_ns, active=False)
        bv = self.settings.bridge.values
        self.transport: Transport = transport if transport is not None else open_transport(bv, self.settings.bridge.key)
        self.channel = ChannelOut(sock, int(self.own["handoff_depth"]))
        stage = self.core.controller_stage
        outputs = _Tagged(self.channel, "out", lambda out: output_message(out, stage.steps, stage.rejected_inputs_total))
        frame_log = _Tagged(self.channel, "log") if bv["frame_log"] else None
        self.runner = LoopRunner(self.core, self.transport, outputs=outputs if self.own["publish"] else None,
                                 frame_log=frame_log, period_ns=int(round(self.settings.controller["period_s"] * 1e9)))
        self._events_seen = 0
        self._next_report_ns = 0
        self._device_told = False
        self.stopping = False

    def run(self, keep_running: Callable[[], bool], receive_timeout_s: float = 0.002) -> None:
        """:meth:`LoopRunner.run` with :meth:`between_frames` after each receive, until
        ``keep_running()`` is false, a ``stop`` or the node's end closing, or the transport failing
        (then disarmed, a zero frame sent if the transport still takes one, and ``failure`` told)."""
        runner = self.runner
        runner.after_receive = self.between_frames
        runner.run(lambda: keep_running() and not self.stopping, int(self.own["fifo_priority"]),
                   int(self.own["cpu"]), receive_timeout_s=receive_timeout_s)
        if runner.failure:
            now = time.time_ns()
            frame = self.core.set_active(False, now, runner.failure)
            if frame is not None:
                runner.send([frame], now)  # a failed send is counted by the transport
            self.channel.put("failure", runner.failure)

    def between_frames(self) -> None:
        """Flush, take the node's requests, pass on state changes and (once a second) the counts."""
        self.channel.flush()
        while True:
            try:
                data = self.sock.recv(65536, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                data = b""
            if not data:
                self.stopping = True  # the node closed its end
                return
            self._request(*pickle.loads(data))
        if not self._device_told and self.core.bridge.device_answered:
            self._device_told = True
            self.channel.put("device", self.core.bridge.sensor_seq.counts.as_dict())
        events = self.core.bridge.events
        if len(events) > self._events_seen:
            for event in events[self._events_seen:]:
                self.channel.put("event", tuple(event))
            self._events_seen = len(events)
        now = time.monotonic_ns()
        if now >= self._next_report_ns:
            self._next_report_ns = now + REPORT_PERIOD_NS
            self.channel.put("counts", self.counts())

    def counts(self) -> dict[str, Any]:
        """The counts without the latency quantiles (a sort of 20 000 values: at exit only)."""
        bridge = self.core.bridge
        stage = self.core.controller_stage
        return {"state": bridge.state, "reason": bridge.reason, "commands": dict(bridge.counts),
                "sensor_frames": bridge.sensor_seq.counts.as_dict(), "sensor_drops": dict(bridge.sensor_drops.by_reason),
                "vision_frames": bridge.vision_seq.counts.as_dict(), "vision_drops": dict(bridge.vision_drops.by_reason),
                "loop": dict(self.runner.counts), "scheduling": self.runner.scheduling,
                "collector": self.runner.collector.report(),
                "channel": {"put": self.channel.put_count, "dropped": self.channel.dropped},
                "controller": {"steps": stage.steps, "watchdog_steps": stage.watchdog_steps,
                               "rejected_inputs": stage.rejected_inputs_total, "redesigns": stage.redesigns},
                "estimator": {"input": dict(self.core.estimator_counts),
                              "rejected": dict(self.core.estimator.kalman.rejected),
                              "events": dict(self.core.estimator.kalman.events)}}

    def _request(self, kind: str, payload: Any) -> None:
        now = time.time_ns()
        core = self.core
        if kind == "arm":
            self.channel.put("reply", core.arm(now))
        elif kind == "estop":
            held, source = payload
            self.runner.send([core.estop(now, held=held, source=source)], now)
            self.channel.put("reply", (True, "disarmed"))
        elif kind == "release":
            core.release_estop()
        elif kind == "lifecycle":
            active, reason = payload
            frame = core.set_active(active, now, reason)
            if frame is not None:
                self.runner.send([frame], now)
            self.channel.put("reply", (True, "active" if active else "inactive"))
        elif kind == "setpoint":
            refused = core.setpoint(*payload)
            if refused:
                self.channel.put("notice", refused)
        elif kind == "redesign":
            try:
                core.controller_stage.redesign(payload)
                self.channel.put("reply", (True, f"re-designed; spectral radius "
                                                 f"{core.controller.gain.lqr.spectral_radius:.6f}"))
            except (ParameterError, ValueError) as exc:
                self.channel.put("reply", (False, f"controller.{exc}"))
        elif kind == "stop":
            self.stopping = True

    def final_report(self) -> dict[str, Any]:
        report = self.core.bridge.report()
        deframer = getattr(self.transport, "deframer", None)
        if deframer is not None:
            report["serial"] = {"skipped_bytes": deframer.counts.skipped_bytes, "drops": dict(deframer.counts.by_reason)}
        report["send_errors"] = getattr(self.transport, "send_errors", 0)
        report["loop_host"] = {**self.runner.report(), "channel": {"put": self.channel.put_count,
                                                                   "dropped": self.channel.dropped,
                                                                   "depth": self.channel.depth}}
        return report


def main(argv: list[str] | None = None) -> int:
    """``python -m mmam_loop_host.loop_process FD`` (module docstring)."""
    args = sys.argv[1:] if argv is None else argv
    sock = socket.socket(fileno=int(args[0]))
    request = shutdown.install()
    try:
        kind, (parts, own) = pickle.loads(sock.recv(1 << 20))
        if kind != "settings":
            raise ParameterError(f"loop process: expected the settings first, got {kind!r}")
        process = LoopProcess(sock, parts, own)
    except (ParameterError, OSError, ValueError) as exc:
        sock.send(pickle.dumps(("error", str(exc))))
        return 2
    settle_garbage_collector()
    sock.send(pickle.dumps(("ready", {"pid": os.getpid()})))
    cpu0, wall0 = time.process_time(), time.monotonic()
    # The loop is this process's only thread: nothing else holds the GIL.
    process.run(lambda: not request.requested)
    wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
    print(f"mmam-cpu: {cpu:.3f} s in {wall:.3f} s ({100 * cpu / max(wall, 1e-9):.1f} %)", file=sys.stderr, flush=True)
    report = process.final_report()
    try:
        sock.setblocking(True)
        sock.settimeout(2.0)
        sock.send(pickle.dumps(("final", report)))
    except OSError:
        pass
    process.transport.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
