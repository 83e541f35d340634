"""``rig_emulator``: the plant core behind the frame protocol, in real time, over loopback UDP.

::

    rig_emulator [--mode base|base_integral|mmam] [--duration S] [--strike-time S] [--impulse NS]
                 [--loss P] [--corrupt P] [--duplicate P] [--reorder P] [--delay S] [--jitter S]
                 [--fault-seed N] [--command-faults] [--watchdog-timeout S] [--drift-ppm PPM]
                 [--device-port N] [--host-port N] [--camera-port N] [--truth-log F] [--report F]
                 [--integrate-on-tick]

A device, not a ROS node (no rclpy): every 2 ms (steady clock) it integrates one period with
the command in effect (:class:`~mmam_bridge.emulator_core.RigEmulatorCore`: arming, its own
command watchdog), and sends sensor frame ``k`` to ``127.0.0.1:host-port`` through the seeded
fault injector (:mod:`mmam_bridge.faults`). The command in effect over period ``k`` is the one
answering frame ``k``; once it is in, the period is integrated at once and frame ``k + 1`` waits
in the outbox for its due time, so it leaves on time as a device's sample does (with
``--integrate-on-tick``, or when no answer came, the integration runs at the tick and the frame
leaves after it). Either way the same command drives the same period: the runs differ in timing
only. It listens for command frames on
``127.0.0.1:device-port`` (with ``--command-faults`` the same faults, another seed, act on
them). A smart camera on its own socket sends vision frames (landmark column in pixels,
exposure on the device clock) to ``127.0.0.1:camera-port``. The strike is physical: scheduled
on the command line (device time), or requested on the control port (``strike IMPULSE_NS DURATION_S``, a test's
ball, applied two periods later). ``--truth-log`` writes every tick's true state (CSV, the
reference sensor for the metrics); at exit one line ``rig_emulator: report {json}`` (and
``--report F``) gives the injected faults, the command counts, the watchdog trips and the
late ticks. Addresses are loopback only: this is a test device.

Exit 0 at ``--duration`` or on SIGINT/SIGTERM, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import csv
import heapq
import json
import os
import secrets
import select
import socket
import sys
import time
import tty
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from mmam_bridge.emulator_core import TRUTH_FIELDS, DeviceConstants, EmulatorConfig, RigEmulatorCore
from mmam_bridge.errors import BridgeError
from mmam_bridge.faults import FaultConfig, FaultInjector
from mmam_bridge.protocol import (
    CommandFrame,
    Drop,
    DropCounts,
    DropReason,
    FrameKey,
    Kind,
    StreamDeframer,
    decode,
    encode,
    load_key,
)
from mmam_common.cli import ArgumentParser, fail, int_in_range, positive_seconds, probability
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import shutdown
from mmam_common.ros.runtime import settle_garbage_collector

__all__ = ["main", "DEFAULT_PORTS", "LOOPBACK"]

LOOPBACK = "127.0.0.1"
DEFAULT_PORTS = {"device": 47100, "host": 47101, "camera": 47102, "control": 47103, "camera-source": 47104}
"""UDP ports: the device listens on ``device`` and sends its sensor frames from it to ``host``
(the host sends commands from ``host``); camera frames go from ``camera-source`` to ``camera``;
``control`` takes test requests (``strike IMPULSE_NS DURATION_S``). Every endpoint sends from
a bound port, so each side can pin the other (docs/hardware_protocol.md, "Peers")."""

STRIKE_LEAD_NS = 4_000_000
"""A strike requested on the control port starts this long after the current tick [ns] (two
periods: on the grid, never in the past)."""

_TAG = "rig_emulator"

DEVICE_LATE_NS = 1_000_000
"""A sensor frame that leaves the emulator this long after its tick's due time [ns] (half a
period) leaves the host less than half its budget: a miss after it is put down to the
emulator (:class:`DeadlineTrace`), not the host. A hardware device sends at its timer's edge."""


class LatencyHistogram:
    """Durations in 10 µs bins up to 50 ms (beyond: the last bin), for quantiles in bounded
    memory over runs of any length."""

    BIN_NS = 10_000
    BINS = 5_000

    def __init__(self) -> None:
        self.counts = [0] * self.BINS
        self.total = 0
        self.max_ns = 0

    def add(self, duration_ns: int) -> None:
        self.counts[min(self.BINS - 1, max(0, duration_ns) // self.BIN_NS)] += 1
        self.total += 1
        self.max_ns = max(self.max_ns, duration_ns)

    def quantile_ms(self, q: float) -> float:
        """The upper edge of the bin holding quantile ``q`` [ms]."""
        rank, seen = q * self.total, 0
        for index, count in enumerate(self.counts):
            seen += count
            if seen >= rank and count:
                return (index + 1) * self.BIN_NS * 1e-6
        return self.max_ns * 1e-6

    def report(self) -> dict[str, float] | None:
        if not self.total:
            return None
        return {"p50": self.quantile_ms(0.5), "p99": self.quantile_ms(0.99), "max": self.max_ns * 1e-6}


class DeadlineTrace:
    """Where the deadline misses come from: each sensor frame's send time against its tick's due
    time, and each answer's arrival against the frame's send (monotonic clock [ns]).

    A miss at tick ``k + 1`` (no answer to frame ``k`` yet) is put down to one cause:
    ``device_late`` (frame ``k`` left :data:`DEVICE_LATE_NS` or more after its due time),
    ``answered_late`` (the answer came, after the tick) or ``never_answered``. With injected
    jitter or delay a frame leaves later than traced: read the causes on runs without faults."""

    def __init__(self, keep: int = 64) -> None:
        self.keep = keep
        self.frames: dict[int, tuple[int, int]] = {}  # seq -> (due, sent), the last `keep`
        self.send_late = LatencyHistogram()
        self.answer = LatencyHistogram()
        self.missed: dict[int, str] = {}  # seq of an unanswered frame -> cause (the last `keep`)
        self.causes = {"device_late": 0, "answered_late": 0, "never_answered": 0}
        self.worst = (0, 0)  # (send lateness [ns], seq) of the latest frame
        self.last_answered: int | None = None
        self.first_missed: list[int] = []  # the seqs of the first 100 unanswered frames

    def sent(self, seq: int, due_ns: int, sent_ns: int) -> None:
        self.frames[seq] = (due_ns, sent_ns)
        self.send_late.add(sent_ns - due_ns)
        if sent_ns - due_ns > self.worst[0]:
            self.worst = (sent_ns - due_ns, seq)
        # By age, not by the one number ``keep`` back: a frame lost on the way is never traced,
        # and an entry waiting for it would stay for the run (a 30-minute soak: +12.9 MB).
        while self.frames and self._stale(next(iter(self.frames)), seq):
            del self.frames[next(iter(self.frames))]
        while self.missed and self._stale(next(iter(self.missed)), seq):
            old, cause = next(iter(self.missed.items()))
            del self.missed[old]
            if self._before_last_answer(old):
                self.causes[cause] += 1

    def _stale(self, old: int, seq: int) -> bool:
        """Frame ``old`` is ``keep`` or more numbers behind frame ``seq`` (modulo 2^32)."""
        return self.keep <= (seq - old) % 2**32 < 2**31

    def _before_last_answer(self, seq: int) -> bool:
        """Frame ``seq`` came before the last answered one: its tick fell while the host was up
        (as :attr:`RigEmulatorCore.deadline_misses`, the ticks after the host stopped are not
        its misses)."""
        return self.last_answered is not None and 0 <= (self.last_answered - seq) % 2**32 < 2**31

    def missed_tick(self, seq: int) -> None:
        """The tick after frame ``seq`` found no answer to it."""
        due, sent = self.frames.get(seq, (0, 0))
        self.missed[seq] = "device_late" if sent - due >= DEVICE_LATE_NS else "never_answered"
        if len(self.first_missed) < 100:
            self.first_missed.append(seq)

    def answered(self, seq: int, now_ns: int) -> None:
        frame = self.frames.get(seq)
        if frame is not None:
            self.answer.add(now_ns - frame[1])
        if self.missed.get(seq) == "never_answered":
            self.missed[seq] = "answered_late"
        if self.last_answered is None or 0 < (seq - self.last_answered) % 2**32 < 2**31:
            self.last_answered = seq

    def report(self) -> dict[str, Any]:
        causes = dict(self.causes)
        for seq, cause in self.missed.items():
            if self._before_last_answer(seq):
                causes[cause] += 1
        return {"misses_by_cause": causes, "send_late_ms": self.send_late.report(),
                "answer_ms": self.answer.report(),
                "first_missed_seqs": [seq for seq in self.first_missed if self._before_last_answer(seq)],
                "latest_frame": {"seq": self.worst[1], "send_late_ms": self.worst[0] * 1e-6},
                "device_late_threshold_ms": DEVICE_LATE_NS * 1e-6}

SERIAL_BUFFER_BYTES = 64 * 36
"""The emulated UART's transmit buffer: 64 sensor frames (128 ms); beyond it frames are dropped."""


def _seconds_or_zero(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a time in [0, 1] s, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog=_TAG, description="The plant core behind the rig protocol over loopback UDP.")
    p.add_argument("--mode", default="mmam", choices=("base", "base_integral", "mmam"),
                   help="which rig: the base modes clamp the proof mass (mmam)")
    p.add_argument("--linear", action="store_true", help="every plant non-linearity off")
    p.add_argument("--rig-file", default="", help="rig YAML (default config/rig.yaml)")
    p.add_argument("--duration", type=positive_seconds, default=None, metavar="S", help="exit after S (default: run)")
    p.add_argument("--strike-time", type=float, default=-1.0, metavar="S",
                   help="strike the tip at device time S (negative: never) (-1)")
    p.add_argument("--impulse", type=float, default=0.05, metavar="NS", help="strike impulse [N s] (0.05)")
    p.add_argument("--strike-duration", type=positive_seconds, default=0.002, metavar="S", help="pulse length (0.002)")
    for name in ("loss", "corrupt", "duplicate", "reorder"):
        p.add_argument(f"--{name}", type=probability, default=0.0, metavar="P", help=f"{name} probability per frame")
    p.add_argument("--delay", type=_seconds_or_zero, default=0.0, metavar="S", help="fixed sensor-frame delay [s]")
    p.add_argument("--jitter", type=_seconds_or_zero, default=0.0, metavar="S",
                   help="uniform extra delay 0..S, order kept [s]")
    p.add_argument("--fault-seed", type=int_in_range(0), default=0, metavar="N", help="fault generator seed (0)")
    p.add_argument("--command-faults", action="store_true", help="apply the faults to received commands too")
    p.add_argument("--watchdog-timeout", type=positive_seconds, default=0.1, metavar="S",
                   help="zero the outputs after S without a valid command (0.1)")
    p.add_argument("--drift-ppm", type=float, default=0.0, metavar="PPM", help="device clock rate error (0)")
    p.add_argument("--seeds", default="1,2,3", metavar="L,A,C", help="LVDT, accelerometer, camera noise seeds")
    p.add_argument("--initial-slide", type=float, default=0.0, metavar="M",
                   help="slide at rest at X = M at start [m] (calibration's second position) (0)")
    p.add_argument("--camera-dropout", type=probability, default=0.0, metavar="P", help="camera: no detection")
    for name, port in DEFAULT_PORTS.items():
        p.add_argument(f"--{name}-port", type=int_in_range(1024, 65535), default=port, metavar="N")
    p.add_argument("--host-address", default=LOOPBACK, metavar="A",
                   help="the host's address: commands only from A:--host-port, strike requests only from A "
                        f"({LOOPBACK})")
    p.add_argument("--key-file", default="", metavar="F",
                   help="frame key file (hex, mode 600): authenticated version-2 frames under a random boot number "
                        "('' = version 1)")
    p.add_argument("--serial", action="store_true",
                   help="sensor and command frames over a pseudo-terminal pair instead of UDP (the slave's path is "
                        "printed: 'rig_emulator: serial on PATH'); camera frames stay on UDP")
    p.add_argument("--fifo-priority", type=int_in_range(0, 99), default=0, metavar="N",
                   help="run under SCHED_FIFO at priority N, as a device's own timer would (0: normal "
                        "scheduling; refused without CAP_SYS_NICE, then said and run normally) (0)")
    p.add_argument("--truth-log", default=None, metavar="F", help="CSV of the true state of every tick")
    p.add_argument("--integrate-on-tick", action="store_true",
                   help="integrate each period at its tick, so the frame leaves after the integration "
                        "(before issue 20's fix; default: as soon as the command for the period is in, "
                        "the frame leaving at its due time)")
    p.add_argument("--report", default=None, metavar="F", help="JSON report at exit")
    return p


def _waiting(sock: socket.socket) -> Iterator[tuple[bytes, Any]]:
    """The datagrams waiting on a non-blocking ``sock`` (and their sources), until none is left
    or the socket reports an error."""
    while True:
        try:
            yield sock.recvfrom(256)
        except OSError:  # BlockingIOError (none left) and InterruptedError included
            return


class _Emulator:
    """Sockets and the real-time loop around a :class:`RigEmulatorCore`."""

    def __init__(self, args: argparse.Namespace, core: RigEmulatorCore, key: FrameKey | None = None) -> None:
        self.args = args
        self.core = core
        self.period_ns = core.config.period_ns
        self.rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.rx.bind((LOOPBACK, args.device_port))
        self.rx.setblocking(False)
        self.control = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.control.bind((LOOPBACK, args.control_port))
        self.control.setblocking(False)
        self.strikes: list[dict[str, float]] = []
        self.control_foreign = 0
        if core.config.strike_time_ns >= 0:
            self.strikes.append({"t_s": core.config.strike_time_ns * 1e-9, "impulse_Ns": core.config.strike_impulse_Ns,
                                 "duration_s": core.config.strike_duration_s})
        # Sensor frames leave from the command port, camera frames from their own: pinned peers.
        self.camera = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.camera.bind((LOOPBACK, args.camera_source_port))
        self.host = (args.host_address, args.host_port)
        self.key = key
        config = FaultConfig(args.loss, args.corrupt, args.duplicate, args.reorder, args.delay, args.jitter,
                             args.fault_seed)
        self.sensor_faults = FaultInjector(config)
        self._held_trace: tuple[int, int] | None = None  # (seq, due) of the frame the injector holds
        self.command_faults = FaultInjector(FaultConfig(args.loss, args.corrupt, args.duplicate, args.reorder,
                                                        args.delay, args.jitter, args.fault_seed + 1)) \
            if args.command_faults else None
        self.command_drops = DropCounts()
        # (send_ns, order, data, socket index, (seq, due_ns) of a sensor frame to trace or None)
        self._outbox: list[tuple[int, int, bytes, int, tuple[int, int] | None]] = []
        self._inbox: list[tuple[int, int, bytes]] = []
        self._order = 0
        self.late_ticks = 0
        self.trace = DeadlineTrace()
        self._receive_ns = 0
        self.scheduling = "normal"
        self.drift = args.drift_ppm * 1e-6
        self.truth_file: IO[str] | None = None
        self.truth: Any = None
        if args.truth_log:
            Path(args.truth_log).parent.mkdir(parents=True, exist_ok=True)
            self.truth_file = open(args.truth_log, "w", newline="", encoding="utf-8")
            self.truth = csv.writer(self.truth_file)
            self.truth.writerow(TRUTH_FIELDS)
        self.first_watchdog_s: float | None = None
        self.serial_fd: int | None = None
        self.serial_path = ""
        self.serial_deframer = StreamDeframer(Kind.COMMAND, key)
        self.serial_overruns = 0
        self._serial_out = bytearray()
        if args.serial:
            master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no line discipline, before the host opens it
            os.set_blocking(master, False)
            self.serial_fd, self._serial_slave = master, slave
            self.serial_path = os.ttyname(slave)
        self._readable: list[Any] = [self.rx, self.control] + ([self.serial_fd] if self.serial_fd is not None else [])

    def device_ns(self, t_ns: int) -> int:
        """The device clock reading at true time t (its rate error applied)."""
        return int(round(t_ns * (1.0 + self.drift)))

    def _queue(self, items: list[tuple[int, bytes]], target: int,
               traces: list[tuple[int, int] | None] | None = None) -> None:
        """Put datagrams in the outbox at their send times; ``traces[i]`` = (seq, due) of the sensor
        frame that item ``i`` is the first copy of (its send goes into the deadline trace), or None."""
        for index, (send_ns, data) in enumerate(items):
            self._order += 1
            trace = traces[index] if traces is not None and index < len(traces) else None
            heapq.heappush(self._outbox, (send_ns, self._order, data, target, trace))

    def _queue_sensor(self, data: bytes, seq: int, due: int) -> None:
        """Sensor frame ``seq`` through the fault injector into the outbox, each frame's first copy
        traced: the frame itself leads the injector's items, and a frame the injector held back
        (reordering) follows as the second item of the push that releases it."""
        held = self.sensor_faults.held
        items = self.sensor_faults.push(data, due)
        if not held and self.sensor_faults.held:
            self._held_trace = (seq, due)
            return
        traces: list[tuple[int, int] | None] = [(seq, due)]
        if held and not self.sensor_faults.held:
            traces += [self._held_trace]
        self._queue(items, 0, traces)

    def _send_due(self, now_ns: int) -> None:
        while self._outbox and self._outbox[0][0] <= now_ns:
            _, _, data, target, trace = heapq.heappop(self._outbox)
            if trace is not None:
                self.trace.sent(trace[0], trace[1], time.monotonic_ns())
            if target == 0 and self.serial_fd is not None:
                # Whole frames only: a frame that does not fit the UART's buffer is dropped
                # (counted), never cut (a partial write would corrupt the next frame too).
                if len(self._serial_out) + len(data) > SERIAL_BUFFER_BYTES:
                    self.serial_overruns += 1
                else:
                    self._serial_out += data
                continue
            sock, port = (self.rx, self.args.host_port) if target == 0 else (self.camera, self.args.camera_port)
            try:
                sock.sendto(data, (LOOPBACK, port))
            except OSError:
                pass  # nobody listening (ECONNREFUSED on loopback): a frame into the void

    def _flush_serial(self) -> None:
        if self.serial_fd is None or not self._serial_out:
            return
        try:
            written = os.write(self.serial_fd, self._serial_out)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        del self._serial_out[:written]

    def _receive(self, now_ns: int, t_dev: int) -> None:
        self._receive_ns = now_ns
        self._flush_serial()
        if self.serial_fd is not None:
            try:
                chunk = os.read(self.serial_fd, 4096)
            except (BlockingIOError, OSError):
                chunk = b""
            for raw in self.serial_deframer.feed_bytes(chunk):
                self._receive_datagram(raw, now_ns, t_dev)
        for data, source in _waiting(self.rx):
            if source != self.host:
                self.command_drops.add(Drop(DropReason.FOREIGN_SOURCE, len(data)))
                continue
            self._receive_datagram(data, now_ns, t_dev)
        while self._inbox and self._inbox[0][0] <= now_ns:
            self._take(heapq.heappop(self._inbox)[2], t_dev)
        for raw_request, source in _waiting(self.control):
            if source[0] != self.host[0]:
                self.control_foreign += 1
                continue
            self._control(raw_request.decode("ascii", "replace").split(), t_dev)

    def _receive_datagram(self, data: bytes, now_ns: int, t_dev: int) -> None:
        if self.command_faults is not None:
            for due, d in self.command_faults.push(data, now_ns):
                self._order += 1
                heapq.heappush(self._inbox, (due, self._order, d))
        else:
            self._take(data, t_dev)

    def _control(self, request: list[str], t_dev: int) -> None:
        try:
            if len(request) != 3 or request[0] != "strike":
                raise ValueError("expected 'strike IMPULSE_NS DURATION_S'")
            impulse, duration = float(request[1]), float(request[2])
            start = t_dev + STRIKE_LEAD_NS
            if not self.core.stepper.add_force(start, duration, impulse / duration):
                raise ValueError("impulse or duration not finite / positive")
        except (ValueError, ZeroDivisionError) as exc:
            print(f"{_TAG}: control request {' '.join(request)!r} refused: {exc}", flush=True)
            return
        self.strikes.append({"t_s": start * 1e-9, "impulse_Ns": impulse, "duration_s": duration})
        print(f"{_TAG}: strike {impulse} N s at t={start * 1e-9:.3f} s", flush=True)

    def _take(self, data: bytes, t_dev: int) -> None:
        result = decode(data, Kind.COMMAND, self.key)
        if isinstance(result, Drop):
            self.command_drops.add(result)
            return
        assert isinstance(result, CommandFrame)
        if self.core.on_command(result, t_dev):
            self.trace.answered(result.answers_seq, self._receive_ns)

    def run(self, request: shutdown.ShutdownRequest) -> None:
        start = time.monotonic_ns()
        stop_ns = None if self.args.duration is None else int(round(self.args.duration * 1e9))
        if self.serial_fd is not None:
            print(f"{_TAG}: serial on {self.serial_path}", flush=True)
        else:
            print(f"{_TAG}: ready, sensor frames to {LOOPBACK}:{self.args.host_port}, commands on "
                  f"{LOOPBACK}:{self.args.device_port}", flush=True)
        next_flush = start + 500_000_000
        early = not self.args.integrate_on_tick
        while not request.requested:
            t_next = self.core.t_ns + self.period_ns  # true time of the next tick since start
            if stop_ns is not None and t_next > stop_ns:
                break
            due = start + t_next
            while True:
                now = time.monotonic_ns()
                self._receive(now, self.core.t_ns)
                self._send_due(now)
                if now >= due or request.requested:
                    break
                if early and self.core.latest_answered and not any(item[3] == 0 for item in self._outbox):
                    # The command the next period runs with is in: integrate now, and the frame
                    # leaves at its due time, as a device's sample does, instead of after the
                    # integration (0.3-0.7 ms here, several ms at a stick-slip event).
                    break
                wake = min(due, self._outbox[0][0]) if self._outbox else due
                if self._inbox:
                    wake = min(wake, self._inbox[0][0])
                # Woken by a command as it arrives (a device's receive interrupt), so that its
                # arrival time is the trace's, not the next poll's.
                select.select(self._readable, [], [], max(0.0, min(wake - now, 1_000_000)) / 1e9)
            if now - due > self.period_ns:
                self.late_ticks += 1
            answered_seq, misses = self.core.seq, self.core.misses_counted
            frame, vision, truth = self.core.tick()
            if self.core.misses_counted != misses:
                self.trace.missed_tick(answered_seq)
            frame = frame.__class__(frame.seq, self.device_ns(frame.device_time_ns), frame.accel_v, frame.lvdt_v,
                                    frame.encoder_counts, frame.status, frame.boot)
            self._queue_sensor(encode(frame, self.key), frame.seq, due)
            for v in vision:
                v = v.__class__(v.seq, self.device_ns(v.exposure_ns), v.u_px, v.v_px, v.valid, v.boot)
                self._queue([(due, encode(v, self.key))], 1)
            if truth.watchdog and self.first_watchdog_s is None:
                self.first_watchdog_s = truth.t_s
                print(f"{_TAG}: watchdog tripped at t={truth.t_s:.3f} s: outputs zero", flush=True)
            if self.truth is not None:
                self.truth.writerow([int(v) if isinstance(v, bool) else v for v in truth])
                if now >= next_flush and self.truth_file is not None:
                    self.truth_file.flush()
                    next_flush = now + 500_000_000
            self._send_due(time.monotonic_ns())
            self._flush_serial()
        self._send_held(request)

    def _send_held(self, request: shutdown.ShutdownRequest, bound_ns: int = 50_000_000) -> None:
        """At the end of a run, the datagrams still in the outbox at their send times (the last
        frame integrated ahead of its due time; at most ``bound_ns`` of injected delay)."""
        end = time.monotonic_ns() + bound_ns
        while self._outbox and not request.requested:
            now = time.monotonic_ns()
            if self._outbox[0][0] > end:
                break
            self._send_due(now)
            if self._outbox:
                time.sleep(max(0.0, min(self._outbox[0][0] - now, 1_000_000)) / 1e9)
        self._flush_serial()

    def report(self) -> dict[str, Any]:
        core = self.core
        return {
            "ticks": core.seq, "late_ticks": self.late_ticks, "watchdog_trips": core.watchdog_trips,
            "watchdog_trips_in_run": core.watchdog_trips_in_run,
            "deadline_ticks": core.deadline_ticks, "deadline_misses": core.deadline_misses,
            "deadline_misses_by_second": {str(k): v for k, v in sorted(core.deadline_misses_by_second.items())},
            "scheduling": self.scheduling,
            "integration": "on_tick" if self.args.integrate_on_tick else "on_answer",
            "first_watchdog_s": self.first_watchdog_s, "last_command_s": core.last_command_s,
            "sensor_faults": dict(self.sensor_faults.injected),
            "sensor_held_at_end": self.sensor_faults.held,
            "command_faults": dict(self.command_faults.injected) if self.command_faults else None,
            "commands": core.commands.counts.as_dict(), "command_drops": dict(self.command_drops.by_reason),
            "commands_non_finite": core.rejected_non_finite, "commands_wrong_boot": core.rejected_wrong_boot,
            "control_foreign": self.control_foreign, "boot": core.boot, "strikes": self.strikes,
            "deadline_trace": self.trace.report(),
            "serial": {"path": self.serial_path, "overruns": self.serial_overruns,
                       "skipped_bytes": self.serial_deframer.counts.skipped_bytes,
                       "drops": dict(self.serial_deframer.counts.by_reason)} if self.serial_fd is not None else None,
        }

    def close(self) -> None:
        for sock in (self.rx, self.camera, self.control):
            sock.close()
        if self.serial_fd is not None:
            os.close(self.serial_fd)
            os.close(self._serial_slave)
        if self.truth_file is not None:
            self.truth_file.close()


def set_fifo_priority(priority: int) -> str:
    """Put this process under SCHED_FIFO at ``priority`` (0: leave it); what it runs under, as text.

    The emulator stands for a device whose 2 ms tick is a hardware timer. Under normal
    scheduling a loaded host delays it (docs/benchmarks.md, "The wall-clock loop": 22 % late ticks
    with only niced jobs running), and the run then measures the emulator, not the graph. It
    sleeps between ticks (about 0.2 ms of work per tick), so a real-time priority cannot starve
    the machine; the kernel's RT throttling (95 % per second) is the backstop.
    """
    if priority <= 0:
        return "normal"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        return f"normal (SCHED_FIFO {priority} refused: {exc.strerror or exc})"
    return f"SCHED_FIFO {priority}"


def _seeds(text: str) -> tuple[int, int, int]:
    parts = text.split(",")
    if len(parts) != 3 or not all(p.strip().isdigit() for p in parts):
        raise ParameterError(f"--seeds: expected three integers >= 0 as L,A,C, got {text!r}")
    a, b, c = (int(p) for p in parts)
    return a, b, c


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``rig_emulator``."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    request = shutdown.install()
    try:
        rig = load_rig_parameters(args.rig_file or None)
        config = EmulatorConfig(
            clamp_proof_mass=args.mode != "mmam", linear=args.linear,
            watchdog_timeout_ns=int(round(args.watchdog_timeout * 1e9)),
            strike_time_ns=int(round(args.strike_time * 1e9)) if args.strike_time >= 0 else -1,
            strike_impulse_Ns=args.impulse, strike_duration_s=args.strike_duration, seeds=_seeds(args.seeds),
            device=DeviceConstants(camera_dropout=args.camera_dropout), initial_slide_m=args.initial_slide)
        key = FrameKey(load_key(args.key_file)) if args.key_file else None
        # A device draws its boot number at each boot (docs/hardware_protocol.md, version 2).
        boot = secrets.randbits(32) if key is not None else None
        emulator = _Emulator(args, RigEmulatorCore(rig, config, boot), key)
    except (ParameterError, BridgeError) as exc:
        return fail(str(exc))
    except OSError as exc:
        return fail(f"cannot open the emulator's sockets on {LOOPBACK}: {exc.strerror or exc}")
    emulator.scheduling = set_fifo_priority(args.fifo_priority)
    if args.fifo_priority:
        print(f"{_TAG}: scheduling {emulator.scheduling}", flush=True)
    settle_garbage_collector()  # a device holds its 2 ms tick: no collector pass over start-up's objects
    try:
        emulator.run(request)
    finally:
        report = emulator.report()
        emulator.close()
        line = json.dumps(report, sort_keys=True)
        print(f"{_TAG}: report {line}", flush=True)
        if args.report:
            Path(args.report).write_text(line + "\n", encoding="utf-8")
    return 0
