"""The loop thread: block on the rig transport, run :class:`~mmam_loop_host.loop_core.LoopCore`,
send the command, hand everything else off. No rclpy: the ``loop_host`` node and ``bare_loop``
(no ROS at all) run the same :class:`LoopRunner`.

The model is ros2_control's ``controller_manager`` (a dedicated read -> update -> write thread
at SCHED_FIFO that never touches ROS) and ``realtime_tools::RealtimePublisher`` (the loop only
hands off; another thread publishes and drops when busy). Per datagram, in this order:

1. ``transport.receive`` returns (the host's arrival time is taken at once);
2. the core's update (under :attr:`LoopRunner.lock`, for a reader of the core from another
   thread; the node's requests are taken in this thread, by :attr:`LoopRunner.after_receive`,
   between two frames);
3. the command frame is sent: nothing of ROS, the logger, the disk or the collector is before it;
4. the output (when there is one) and the frame-log records go to a :class:`Sink` (the loop
   process's :class:`~mmam_loop_host.loop_process.ChannelOut`): bounded, drop-oldest, every drop
   counted, never blocking. A datagram from a sender that is not the pinned peer produces
   nothing to publish (the core drops it): only its frame-log record is handed off.

Counted (:meth:`LoopRunner.report`, on ``/diagnostics`` by the node): the latency from arrival to
send (p50 / p99 / max), *late answers* (a sensor frame whose command went out after
``period_ns``, or after the next sensor frame had already arrived), *overruns* (a frame whose
work, hand-off included, took longer than ``period_ns``), *foreign datagrams* (from a sender
that is not the pinned peer; not sensor frames, not a backlog), the hand-off drops, the collector's
passes after start-up and their longest pause, the thread's scheduling and CPU time.
"""

from __future__ import annotations

import gc
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol, TypeVar

from mmam_bridge.bridge_core import _quantiles_ms
from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, HOST_TO_DEVICE
from mmam_bridge.transport import Transport
from mmam_loop_host.loop_core import LoopCore, LoopOutput

__all__ = ["Sink", "LoopRunner", "CollectorWatch", "set_thread_scheduling", "TICK_PERIOD_NS"]

T_contra = TypeVar("T_contra", contravariant=True)

TICK_PERIOD_NS = 10_000_000
"""The bridge node's timer period (command timeout, device lost) and the controller's lockstep
watchdog poll, here run by the loop thread itself between frames [ns]."""

LATENCY_WINDOW = 20_000
"""Latencies kept for the quantiles (40 s of frames), as the bridge core keeps its own."""


class Sink(Protocol[T_contra]):
    """Where the loop hands its outputs: ``put`` must never block (a bounded, drop-oldest queue:
    :class:`mmam_loop_host.loop_process.ChannelOut`)."""

    def put(self, item: T_contra) -> None: ...


class CollectorWatch:
    """Counts the cyclic collector's passes (and their longest pause) from :meth:`start` on:
    after ``gc.freeze`` there should be few, short ones (``gc.callbacks``)."""

    def __init__(self) -> None:
        self.passes = [0, 0, 0]
        self.longest_pause_ns = 0
        self._started_at = 0
        self._active = False
        self.frozen_objects = 0

    def start(self) -> None:
        if not self._active:
            # Counted once: gc.get_freeze_count walks the frozen objects (about 4 ms for the loop
            # process's 50 000, once a second on the loop's path before this was moved here).
            self.frozen_objects = gc.get_freeze_count()
            gc.callbacks.append(self._callback)
            self._active = True

    def stop(self) -> None:
        if self._active:
            gc.callbacks.remove(self._callback)
            self._active = False

    def _callback(self, phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            self._started_at = time.perf_counter_ns()
            return
        self.passes[int(info.get("generation", 0))] += 1
        self.longest_pause_ns = max(self.longest_pause_ns, time.perf_counter_ns() - self._started_at)

    def report(self) -> dict[str, Any]:
        return {"passes_by_generation": list(self.passes), "longest_pause_ms": self.longest_pause_ns / 1e6,
                "frozen_objects": self.frozen_objects, "counts_now": list(gc.get_count())}


def set_thread_scheduling(priority: int, cpu: int) -> str:
    """SCHED_FIFO at ``priority`` (0: leave it) and, for ``cpu`` >= 0, affinity to that CPU, for
    the *calling thread* (Linux applies both to the thread given pid 0); what it runs under, as text.
    Refused (no CAP_SYS_NICE, no such CPU): said in the text, and the thread runs normally."""
    parts = []
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            parts.append(f"SCHED_FIFO {priority}")
        except (PermissionError, OSError) as exc:
            parts.append(f"normal (SCHED_FIFO {priority} refused: {exc.strerror or exc})")
    else:
        parts.append("normal")
    if cpu >= 0:
        try:
            os.sched_setaffinity(0, {cpu})
            parts.append(f"on CPU {cpu}")
        except (OSError, ValueError) as exc:
            parts.append(f"any CPU (affinity to {cpu} refused: {getattr(exc, 'strerror', None) or exc})")
    return ", ".join(parts)


class LoopRunner:
    """The loop thread's body around a core and a transport (module docstring).

    Parameters
    ----------
    core : LoopCore
    transport : Transport
    outputs : Sink of LoopOutput, optional
        Where each frame's output goes for publishing (None: nowhere, ``bare_loop``).
    frame_log : Sink of (direction, t_ns, bytes[, source]), optional
        Where the frame-log records go (written by another thread).
    period_ns : int
        The sample period: the late-answer and overrun bound [ns].
    now_ns, steady_ns : callable
        The host's ROS (system) time and its monotonic clock [ns].
    """

    def __init__(self, core: LoopCore, transport: Transport, *, outputs: Sink[LoopOutput] | None = None,
                 frame_log: Sink[tuple[Any, ...]] | None = None, period_ns: int = 2_000_000,
                 now_ns: Callable[[], int] = time.time_ns, steady_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.core = core
        self.transport = transport
        self.outputs = outputs
        self.frame_log = frame_log
        self.period_ns = int(period_ns)
        self._now = now_ns
        self._steady = steady_ns
        self.lock = threading.Lock()
        self.latencies_ns: deque[int] = deque(maxlen=LATENCY_WINDOW)
        self.counts = {"sensor_frames": 0, "camera_frames": 0, "commands_sent": 0, "late_answers": 0,
                       "overruns": 0, "backlog_frames": 0, "receive_errors": 0, "foreign_datagrams": 0}
        self.scheduling = "not started"
        self.cpu_s = 0.0
        self.wall_s = 0.0
        self.collector = CollectorWatch()
        self.running = False
        self._next_tick_ns = 0
        self.after_receive: Callable[[], None] | None = None
        """Called after every receive (with or without frames): the loop process takes the node's
        requests there, between two frames."""

    def send(self, frames: list[bytes], now_ns: int) -> None:
        """Send ``frames`` (and log them): for frames made outside the loop (an e-stop)."""
        for frame in frames:
            self.transport.send(frame)
            if self.frame_log is not None:
                self.frame_log.put((HOST_TO_DEVICE, now_ns, frame))

    def run(self, keep_running: Callable[[], bool], priority: int = 0, cpu: int = -1,
            receive_timeout_s: float = 0.01) -> None:
        """The loop (module docstring) until ``keep_running()`` is false; scheduling as
        :func:`set_thread_scheduling` for this thread."""
        self.scheduling = set_thread_scheduling(priority, cpu)
        self.collector.start()
        self.running = True
        cpu0, wall0 = time.thread_time(), time.monotonic()
        try:
            while keep_running():
                self._once(receive_timeout_s)
        finally:
            self.cpu_s, self.wall_s = time.thread_time() - cpu0, time.monotonic() - wall0
            self.running = False
            self.collector.stop()

    def _once(self, timeout_s: float) -> None:
        try:
            datagrams = self.transport.receive(timeout_s)
        except (OSError, ValueError):
            self.counts["receive_errors"] += 1
            return
        arrival = self._steady()
        now = self._now()
        # The pinned device's frames only: a stranger's datagrams (dropped by the core) are
        # neither sensor frames nor a backlog (docs/hardware_protocol.md, "Peers").
        bridge = self.core.bridge
        sensors = sum(1 for d in datagrams if d.channel == "device" and bridge.from_peer("device", d.source))
        if sensors > 1:
            self.counts["backlog_frames"] += sensors - 1
        seen = 0
        for channel, data, source in datagrams:
            with self.lock:
                out = self.core.on_datagram(channel, data, now, arrival, source)
            for frame in out.frames:
                self.transport.send(frame)
            sent = self._steady()
            if not bridge.from_peer(channel, source):
                self.counts["foreign_datagrams"] += 1
            elif channel == "device":
                seen += 1
                self.counts["sensor_frames"] += 1
                if out.commands:
                    latency = sent - arrival
                    self.latencies_ns.append(latency)
                    self.counts["commands_sent"] += len(out.commands)
                    if latency > self.period_ns or seen < sensors:
                        self.counts["late_answers"] += 1
            else:
                self.counts["camera_frames"] += 1
            if self.outputs is not None and (out.sample is not None or out.vision is not None or out.commands
                                             or out.estimates):
                self.outputs.put(out)
            if self.frame_log is not None:
                self.frame_log.put((DEVICE_TO_HOST if channel == "device" else CAMERA_TO_HOST, now, data, source))
                for frame in out.frames:
                    self.frame_log.put((HOST_TO_DEVICE, now, frame))
            if self._steady() - arrival > self.period_ns:
                self.counts["overruns"] += 1
        if self.after_receive is not None:
            self.after_receive()
        if arrival >= self._next_tick_ns:
            # The times of the receive, not of now: a loop that stalled after it (a preemption)
            # must not take the frames waiting in the socket for a silent device.
            self._next_tick_ns = arrival + TICK_PERIOD_NS
            with self.lock:
                out = self.core.on_tick(now, arrival)
            self.send(out.frames, now)
            if out.commands and self.outputs is not None:
                self.outputs.put(out)

    def report(self) -> dict[str, Any]:
        """The loop's counts (module docstring)."""
        return {"counts": dict(self.counts), "latency": _quantiles_ms(self.latencies_ns),
                "scheduling": self.scheduling, "collector": self.collector.report(),
                "cpu_s": self.cpu_s, "wall_s": self.wall_s,
                "cpu_share": self.cpu_s / self.wall_s if self.wall_s > 0 else 0.0}
