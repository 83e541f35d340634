"""The bridge's logic, without rclpy or sockets: frames in, samples and command frames out,
the safety state machine, the counts. Pure. Times are integer nanoseconds passed in.

Sensor path (:meth:`BridgeCore.on_sensor_datagram`): decode (junk is dropped and counted),
count the sequence (lost / late / duplicate), map the device clock to ROS time
(:class:`~mmam_bridge.clock_map.ClockMapper`), convert with the calibration, and return one
:class:`SensorSample` (one stamp for LVDT, encoder and accelerometer). Only *new* frames
are returned: a late (reordered) or duplicated frame is counted and not published (its
stamp would go backwards for the estimator).

Command path (:meth:`BridgeCore.on_command`): a non-finite command is rejected (counted) and
the last valid one held; voltages are saturated at +/-``voltage_limit``; a base command
that drives the slide further beyond a soft limit is zeroed; while not armed both are zero.
The command frame answers the sensor sequence number of the command's stamp.

Safety (:class:`SafetyState`): the bridge starts ``disarmed``. :meth:`arm` enables the
amplifiers only when the sensors are live (a sensor frame within ``sensor_timeout_ns``),
the device reports no amplifier fault, end-stop or watchdog, ``|stroke| <= stroke_arm_limit_m``
and ``|X| <= slide_soft_limit_m``. :meth:`estop` disarms at once (state ``estop`` until the
next successful :meth:`arm`). An amplifier fault or end-stop switch disarms (``fault``); no
sensor frame for ``sensor_timeout_ns`` disarms (``device_lost``). No command for
``command_timeout_ns`` while sensors arrive: a zero command answers every sample. Every
change of state is appended to :attr:`BridgeCore.events` (the node puts it on /diagnostics).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping
from typing import Any, NamedTuple

from mmam_bridge.calibration import Calibration
from mmam_bridge.clock_map import ClockMapper
from mmam_bridge.errors import BridgeError
from mmam_bridge.protocol import (
    COMMAND_ARM,
    STATUS_AMP_FAULT,
    STATUS_END_STOP,
    STATUS_WATCHDOG,
    CommandFrame,
    Drop,
    DropCounts,
    DropReason,
    FrameKey,
    Kind,
    SensorFrame,
    VisionFrame,
    decode,
    encode,
)
from mmam_bridge.sequence import SequenceTracker

VISION_QUIET_NS = 100_000_000
"""The camera stream is quiet after 100 ms without a frame: 3 camera periods (30 ms each at
vision_every 15) and a margin (docs/hardware_protocol.md, "Sequence rule")."""

__all__ = ["BridgeConfig", "BridgeCore", "SensorSample", "VisionSample", "SafetyState", "StateEvent", "Peers",
           "network_exposure", "foreign_drops", "foreign_warning"]


def network_exposure(environ: Mapping[str, str]) -> str:
    """The warning a node that drives the rig gives when its ROS side is open to the network
    (``ROS_AUTOMATIC_DISCOVERY_RANGE`` not ``LOCALHOST``; unset is the middleware's default,
    the subnet), or ``""``."""
    value = environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    if value == "LOCALHOST":
        return ""
    return (f"ROS_AUTOMATIC_DISCOVERY_RANGE={value or '(unset: SUBNET)'}: hosts on the network can discover "
            "this graph, call mmam/bridge/arm and publish mmam/command and mmam/estop; these wheels have no DDS "
            "security (docs/hardware_protocol.md, \"Who can reach the ROS side\")")


@dataclasses.dataclass(frozen=True)
class Peers:
    """Who may send what (docs/hardware_protocol.md, "Peers"): device frames only from
    ``device``, camera frames only from ``camera``, each an ``(IPv4 address, port)``; ``None``
    takes any source (a serial line has one peer and gives no source). A datagram from anyone
    else is dropped and counted as ``foreign_source``, before it is decoded."""

    device: tuple[str, int] | None = None
    camera: tuple[str, int] | None = None


class SafetyState:
    DISARMED = "disarmed"
    ARMED = "armed"
    ESTOP = "estop"
    FAULT = "fault"
    DEVICE_LOST = "device_lost"


@dataclasses.dataclass(frozen=True)
class BridgeConfig:
    """Limits and timeouts of the bridge (docs/hardware_protocol.md "Bridge").

    Attributes
    ----------
    voltage_limit : float
        Saturation of both commands [V] (the +/-10 V amplifier input, Section 3.2).
    command_timeout_ns : int
        No command for this long: zero commands [ns] (50 ms: below the device's 100 ms
        watchdog, so the host zeroes first).
    sensor_timeout_ns : int
        No sensor frame for this long: ``device_lost`` [ns] (50 ms = 25 periods).
    stroke_arm_limit_m : float
        Largest |stroke| at which arming is allowed [m].
    slide_soft_limit_m : float
        |X| beyond which a base command driving outwards is zeroed, and arming refused [m].
    meters_per_motor_rad : float
        r / N of the rig [m/rad].
    """

    voltage_limit: float = 10.0
    command_timeout_ns: int = 50_000_000
    sensor_timeout_ns: int = 50_000_000
    stroke_arm_limit_m: float = 0.002
    slide_soft_limit_m: float = 0.15
    meters_per_motor_rad: float = 0.0381 / 76.4385

    def __post_init__(self) -> None:
        for name in ("voltage_limit", "stroke_arm_limit_m", "slide_soft_limit_m", "meters_per_motor_rad"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise BridgeError(f"{name}: expected a finite number > 0, got {value!r}")
        for name in ("command_timeout_ns", "sensor_timeout_ns"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value > 0):
                raise BridgeError(f"{name}: expected an integer > 0 ns, got {value!r}")


class SensorSample(NamedTuple):
    """One sample in SI, stamped in ROS time (ns)."""

    stamp_ns: int
    seq: int
    stroke_m: float
    encoder_counts: int
    motor_angle_rad: float
    base_position_m: float
    acceleration_mps2: float
    status: int


class VisionSample(NamedTuple):
    """One camera result, stamped at the exposure (ROS time, ns)."""

    stamp_ns: int
    position_m: float
    valid: bool


class StateEvent(NamedTuple):
    t_ns: int
    state: str
    reason: str


def _quantiles_ms(values: deque[int]) -> dict[str, float]:
    if not values:
        return {"n": 0}
    ordered = sorted(values)
    n = len(ordered)

    def q(p: float) -> float:
        return ordered[min(n - 1, int(p * n))] / 1e6

    return {"n": n, "p50_ms": q(0.5), "p99_ms": q(0.99), "max_ms": ordered[-1] / 1e6}


def foreign_drops(report: dict[str, Any]) -> int:
    """Datagrams dropped as ``foreign_source`` in a :meth:`BridgeCore.report` (sensor and camera)."""
    return sum(int(report.get(key, {}).get("foreign_source", 0)) for key in ("sensor_drops", "vision_drops"))


def foreign_warning(count: int, last_source: tuple[str, int] | None = None) -> str:
    """The warning of the bridge and the loop host when foreign datagrams were dropped."""
    last = f" (last from {last_source})" if last_source is not None else ""
    return (f"{count} datagrams from foreign sources dropped{last}: only the pinned device and camera are taken "
            "(docs/hardware_protocol.md, \"Peers\")")


class BridgeCore:
    """Frames <-> samples and commands, with the safety state machine (module docstring)."""

    def __init__(self, calibration: Calibration, config: BridgeConfig = BridgeConfig(),
                 key: FrameKey | None = None, peers: Peers = Peers()) -> None:
        self.calibration = calibration
        self.config = config
        self.key = key
        self.peers = peers
        self.last_foreign_source: tuple[str, int] | None = None
        self.clock = ClockMapper()
        self.sensor_seq = SequenceTracker()
        # The camera's stream is quiet after 3 of its periods (30 ms at vision_every 15).
        self.vision_seq = SequenceTracker(quiet_ns=VISION_QUIET_NS)
        self.sensor_drops = DropCounts()
        self.vision_drops = DropCounts()
        self.state = SafetyState.DISARMED
        self.reason = "start-up: amplifiers disarmed until armed"
        self.events: list[StateEvent] = []
        self.last_restart: StateEvent | None = None
        self.counts = {"commands_in": 0, "commands_non_finite": 0, "commands_saturated": 0,
                       "commands_unmatched": 0, "commands_sent": 0, "zero_commands_sent": 0,
                       "soft_limit_zeroed": 0, "command_timeouts": 0, "device_lost": 0, "arm_refused": 0}
        self._command_seq = 0
        self._held = (0.0, 0.0)
        self._last_command_ns: int | None = None
        self._last_sensor_ns: int | None = None
        self._last_sample: SensorSample | None = None
        self._stamp_to_seq: dict[int, tuple[int, int]] = {}
        self._stamp_order: deque[int] = deque()
        self.latencies_ns: deque[int] = deque(maxlen=20_000)
        self._timed_out = False
        self._estop_held = False

    # ------------------------------------------------------------------ state
    def _set_state(self, state: str, reason: str, now_ns: int) -> None:
        if state != self.state or reason != self.reason:
            self.state, self.reason = state, reason
            self.events.append(StateEvent(int(now_ns), state, reason))

    @property
    def armed(self) -> bool:
        return self.state == SafetyState.ARMED

    def sensors_live(self, now_ns: int) -> bool:
        return self._last_sensor_ns is not None and now_ns - self._last_sensor_ns <= self.config.sensor_timeout_ns

    def arm(self, now_ns: int) -> tuple[bool, str]:
        """Try to enable the amplifiers; (success, message)."""
        problem = self._arm_problem(now_ns)
        if problem:
            self.counts["arm_refused"] += 1
            return False, f"not armed: {problem}"
        self._set_state(SafetyState.ARMED, "armed by request", now_ns)
        return True, "armed"

    def _arm_problem(self, now_ns: int) -> str:
        if self._estop_held:
            return "the e-stop is held"
        if not self.sensors_live(now_ns) or self._last_sample is None:
            return "no live sensor frames"
        s = self._last_sample
        if s.status & STATUS_AMP_FAULT:
            return "amplifier fault"
        if s.status & STATUS_END_STOP:
            return "slide end-stop switch closed"
        if abs(s.stroke_m) > self.config.stroke_arm_limit_m:
            return f"stroke {s.stroke_m * 1e3:.3f} mm outside +/-{self.config.stroke_arm_limit_m * 1e3:.3f} mm"
        if abs(s.base_position_m) > self.config.slide_soft_limit_m:
            return f"slide at {s.base_position_m:.4f} m outside the soft limits +/-{self.config.slide_soft_limit_m} m"
        return ""

    def estop(self, now_ns: int, held: bool = True, source: str = "e-stop") -> bytes:
        """Disarm at once; the zero, disarmed command frame to send now. ``held`` keeps arming
        refused until :meth:`release_estop`."""
        self._estop_held = self._estop_held or held
        self._set_state(SafetyState.ESTOP, f"{source}: disarmed", now_ns)
        self.counts["zero_commands_sent"] += 1
        return self._frame(self._last_sample.seq if self._last_sample is not None else 0, 0.0, 0.0)

    def release_estop(self) -> None:
        """The e-stop input is released (arming possible again; the bridge stays disarmed)."""
        self._estop_held = False

    # ------------------------------------------------------------------ sensors
    def from_peer(self, channel: str, source: tuple[str, int] | None) -> bool:
        """Whether a datagram on ``channel`` (``device`` or ``camera``) from ``source`` comes from
        its pinned peer (or the channel has none). A caller runs :meth:`on_tick` after a device
        datagram only if it does: a stranger's datagrams must not decide when a silent device
        is declared lost."""
        pinned = self.peers.device if channel == "device" else self.peers.camera
        return pinned is None or source == pinned

    def _decoded(self, data: bytes, kind: Kind, drops: DropCounts, pinned: tuple[str, int] | None,
                 source: tuple[str, int] | None) -> Any:
        """The frame of a datagram from the pinned peer, or None (a foreign source, or a drop: counted)."""
        if pinned is not None and source != pinned:
            drops.add(Drop(DropReason.FOREIGN_SOURCE, len(data)))
            self.last_foreign_source = source
            return None
        result = decode(data, kind, self.key)
        if isinstance(result, Drop):
            drops.add(result)
            return None
        return result

    def on_sensor_datagram(self, data: bytes, arrival_ns: int,
                           source: tuple[str, int] | None = None) -> SensorSample | None:
        """One datagram from ``source``; the sample to publish, or None (module docstring)."""
        frame = self._decoded(data, Kind.SENSOR, self.sensor_drops, self.peers.device, source)
        return None if frame is None else self.on_sensor_frame(frame, arrival_ns)

    def on_sensor_frame(self, frame: SensorFrame, arrival_ns: int) -> SensorSample | None:
        arrival = self.sensor_seq.on_frame(frame.seq, int(arrival_ns), frame.boot)
        if arrival.kind != "new":
            return None
        if arrival.restart:
            # A new stream (a device that restarted its count, or a new boot): its clock
            # restarted too, and arming does not carry over to a device that restarted.
            self.clock.restart()
            self._stamp_to_seq.clear()
            self._stamp_order.clear()
            if self.state in (SafetyState.ARMED, SafetyState.DEVICE_LOST):
                self._set_state(SafetyState.DISARMED, f"sequence moved over to {frame.seq} (device restarted, "
                                "or back after a gap): disarmed until armed", arrival_ns)
            self.last_restart = StateEvent(int(arrival_ns), self.state, f"sequence moved over to {frame.seq}")
        self.clock.observe(frame.device_time_ns, arrival_ns)
        stamp = self.clock.to_ros(frame.device_time_ns)
        cal = self.calibration
        counts, angle, x = cal.encoder(frame.encoder_counts, self.config.meters_per_motor_rad)
        sample = SensorSample(stamp, frame.seq, cal.stroke(frame.lvdt_v), counts, angle, x,
                              cal.acceleration(frame.accel_v), frame.status)
        self._last_sensor_ns = int(arrival_ns)
        self._last_sample = sample
        self._stamp_to_seq[stamp] = (frame.seq, int(arrival_ns))
        self._stamp_order.append(stamp)
        while len(self._stamp_order) > 512:
            self._stamp_to_seq.pop(self._stamp_order.popleft(), None)
        if self.state == SafetyState.DEVICE_LOST:
            self._set_state(SafetyState.DISARMED, "device back: disarmed until armed", arrival_ns)
        if self.armed and frame.status & (STATUS_AMP_FAULT | STATUS_END_STOP | STATUS_WATCHDOG):
            what = ("amplifier fault" if frame.status & STATUS_AMP_FAULT else
                    "slide end-stop switch" if frame.status & STATUS_END_STOP else "device watchdog tripped")
            self._set_state(SafetyState.FAULT, f"{what}: disarmed", arrival_ns)
        return sample

    def on_vision_datagram(self, data: bytes, arrival_ns: int,
                           source: tuple[str, int] | None = None) -> VisionSample | None:
        """One smart-camera datagram from ``source``; the vision sample (stamped at exposure), or None."""
        result: VisionFrame | None = self._decoded(data, Kind.VISION, self.vision_drops, self.peers.camera, source)
        if result is None:
            return None
        if not self.vision_seq.on_frame(result.seq, int(arrival_ns), result.boot).fresh or not self.clock.ready:
            return None
        stamp = self.clock.map_only(result.exposure_ns)
        if not result.valid:
            return VisionSample(stamp, math.nan, False)
        return VisionSample(stamp, self.calibration.camera_position(result.u_px), True)

    # ------------------------------------------------------------------ commands
    def _frame(self, answers: int, coil: float, base: float) -> bytes:
        self._command_seq = (self._command_seq + 1) % 2**32
        flags = COMMAND_ARM if self.armed else 0
        if self.key is None or (self.key.accept_v1 and self.sensor_seq.highest is not None and self.sensor_seq.boot is None):
            return encode(CommandFrame(self._command_seq, answers, coil, base, flags))
        # Version 2 answers the device's boot (0 before any frame: a device drops it).
        boot = self.sensor_seq.boot if self.sensor_seq.boot is not None else 0
        return encode(CommandFrame(self._command_seq, answers, coil, base, flags, boot), self.key)

    def on_command(self, stamp_ns: int, coil_v: float, base_v: float, now_ns: int) -> bytes:
        """The command frame for a ``mmam/command`` message (module docstring)."""
        self.counts["commands_in"] += 1
        if math.isfinite(coil_v) and math.isfinite(base_v):
            self._held = (float(coil_v), float(base_v))
        else:
            self.counts["commands_non_finite"] += 1
        self._last_command_ns = int(now_ns)
        if self._timed_out:
            self._timed_out = False
        lim = self.config.voltage_limit
        coil, base = self._held
        if abs(coil) > lim or abs(base) > lim:
            self.counts["commands_saturated"] += 1
        coil, base = max(-lim, min(lim, coil)), max(-lim, min(lim, base))
        if self._last_sample is not None:
            x, soft = self._last_sample.base_position_m, self.config.slide_soft_limit_m
            if (x > soft and base > 0) or (x < -soft and base < 0):
                base = 0.0
                self.counts["soft_limit_zeroed"] += 1
        match = self._stamp_to_seq.get(int(stamp_ns))
        if match is None:
            self.counts["commands_unmatched"] += 1
            answers = self._last_sample.seq if self._last_sample is not None else 0
        else:
            answers = match[0]
            self.latencies_ns.append(int(now_ns) - match[1])
        if not self.armed:
            coil, base = 0.0, 0.0
        self.counts["commands_sent"] += 1
        return self._frame(answers, coil, base)

    def on_tick(self, now_ns: int) -> bytes | None:
        """Call after each sensor sample and from a timer: the zero command frame to send when
        commands have timed out (None otherwise); detects a lost device."""
        if self._last_sensor_ns is not None and not self.sensors_live(now_ns) \
                and self.state != SafetyState.DEVICE_LOST:
            self.counts["device_lost"] += 1
            self._set_state(SafetyState.DEVICE_LOST,
                            f"no sensor frame for {(now_ns - self._last_sensor_ns) / 1e6:.0f} ms: disarmed, "
                            "commanding zero", now_ns)
        stale = self._last_command_ns is None or now_ns - self._last_command_ns > self.config.command_timeout_ns
        if not stale and self.state != SafetyState.DEVICE_LOST:
            return None
        if not self._timed_out and self._last_command_ns is not None:
            self.counts["command_timeouts"] += 1
        self._timed_out = True
        self.counts["zero_commands_sent"] += 1
        answers = self._last_sample.seq if self._last_sample is not None else 0
        return self._frame(answers, 0.0, 0.0)

    # ------------------------------------------------------------------ report
    def report(self) -> dict[str, object]:
        """Everything counted, for /diagnostics and the run summary."""
        est = self.clock.estimate()
        return {
            "state": self.state, "reason": self.reason,
            "sensor_frames": self.sensor_seq.counts.as_dict(),
            "sensor_drops": dict(self.sensor_drops.by_reason),
            "vision_frames": self.vision_seq.counts.as_dict(),
            "vision_drops": dict(self.vision_drops.by_reason),
            "commands": dict(self.counts),
            "clock": {"offset_ms": est.offset_ns / 1e6, "drift_ppm": est.drift_ppm, "fit_points": est.points,
                      "jitter_ms": est.jitter_ns / 1e6},
            "command_latency": _quantiles_ms(self.latencies_ns),
        }
