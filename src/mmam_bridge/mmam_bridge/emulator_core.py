"""The rig emulator's device side, without sockets or clocks: the plant core behind the frame
protocol. Pure (numpy via mmam_plant_sim).

One :meth:`RigEmulatorCore.tick` per 2 ms period, like the plant's ``wall_clock`` mode:
integrate ``[t_{k-1}, t_k)`` with the command in effect, then sample the sensors at ``t_k``
and return sensor frame ``k``. What the device does with commands, as a rig must:

* a command is used only if it is new (a higher command sequence number than any before:
  a late or duplicated command is counted and ignored; a far jump only after the host's
  stream has moved over, :mod:`mmam_bridge.sequence`) and finite;
* with a boot number (protocol version 2), the sensor frames carry it and a command is used
  only if it answers this boot (a command recorded before a reboot is ignored, counted);
* the amplifiers are enabled only while the newest command has ``COMMAND_ARM``;
* the **watchdog**: when no valid command arrived for ``watchdog_timeout_ns`` the outputs are
  zero and the status says ``STATUS_WATCHDOG`` (it clears with the next valid command);
* the voltages are saturated at the amplifier limits by the plant model itself.

Sensors read as a device's A/D and counter would (the constants of :class:`DeviceConstants`):
accelerometer and LVDT in volts (sensitivity, offset, noise), encoder in counts from a home
offset. The truth of every tick is returned as a :class:`TruthRow` for the metrics.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from mmam_bridge.errors import BridgeError
from mmam_bridge.protocol import (
    COMMAND_ARM,
    STATUS_AMP_FAULT,
    STATUS_ARMED,
    STATUS_END_STOP,
    STATUS_WATCHDOG,
    CommandFrame,
    SensorFrame,
    VisionFrame,
)
from mmam_bridge.sequence import SequenceTracker
from mmam_common.rig.params import RigParameters
from mmam_plant_sim.lockstep import PlantStepper
from mmam_plant_sim.sensors import Accelerometer, Encoder, Lvdt, VisionCamera
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

__all__ = ["DeviceConstants", "EmulatorConfig", "RigEmulatorCore", "TruthRow", "TRUTH_FIELDS"]


@dataclasses.dataclass(frozen=True)
class DeviceConstants:
    """How the emulated device's sensors read (what calibration must find).

    Attributes
    ----------
    accel_v_per_mps2 : float
        Accelerometer sensitivity [V/(m/s^2)] (10.2 mV/(m/s^2) = 100 mV/g).
    accel_bias_v : float
        Accelerometer output at rest [V].
    accel_noise_mps2 : float
        Accelerometer noise [m/s^2] (the simulation's 0.05).
    lvdt_v_per_m : float
        LVDT sensitivity [V/m] (1 V/mm: +/-4.6 V over the +/-0.18 in stroke).
    lvdt_zero_v : float
        LVDT output at zero stroke [V].
    lvdt_noise_m : float
        LVDT noise [m].
    encoder_counts_per_rev : int
    encoder_home_counts : int
        Counter value with the slide at its home (X = 0).
    camera_px_per_m : float
        Camera scale [px/m] (2000 px/m = 0.5 mm per pixel).
    camera_u0_px : float
        Image column of y = 0 [px].
    camera_noise_m : float
        Landmark position noise [m].
    camera_period_ns, camera_latency_ns : int
        Exposure period and processing delay [ns] (30 ms, 0).
    camera_dropout : float
        Probability of no detection.
    slide_travel_m : float
        Slide end-stop switches close at |X| >= slide_travel_m / 2 [m].
    """

    accel_v_per_mps2: float = 0.0102
    accel_bias_v: float = 0.0031
    accel_noise_mps2: float = 0.05
    lvdt_v_per_m: float = 1000.0
    lvdt_zero_v: float = 0.042
    lvdt_noise_m: float = 2e-6
    encoder_counts_per_rev: int = 2000
    encoder_home_counts: int = 1000
    camera_px_per_m: float = 2000.0
    camera_u0_px: float = 320.0
    camera_noise_m: float = 0.0005
    camera_period_ns: int = 30_000_000
    camera_latency_ns: int = 0
    camera_dropout: float = 0.0
    slide_travel_m: float = 0.4


@dataclasses.dataclass(frozen=True)
class EmulatorConfig:
    """One emulated rig.

    Attributes
    ----------
    period_ns : int
        Sample period [ns] (2 ms).
    n_modes : int
    clamp_proof_mass : bool
        The base modes' rig (proof mass locked).
    linear : bool
        Every plant non-linearity off.
    watchdog_timeout_ns : int
        Longest time without a valid command before the outputs are zeroed [ns] (20 ms:
        ten periods, far above the loop's latency, far below the beam's 1.4 s settling).
    strike_time_ns, strike_impulse_Ns, strike_duration_s
        The ball strike: a pulse of impulse/duration from strike_time_ns (device time since
        start; negative: no strike).
    seeds : tuple of int
        LVDT, accelerometer and camera noise seeds.
    """

    period_ns: int = 2_000_000
    n_modes: int = 3
    clamp_proof_mass: bool = False
    linear: bool = False
    watchdog_timeout_ns: int = 20_000_000
    strike_time_ns: int = -1
    strike_impulse_Ns: float = 0.05
    strike_duration_s: float = 0.002
    seeds: tuple[int, int, int] = (1, 2, 3)
    device: DeviceConstants = DeviceConstants()
    initial_slide_m: float = 0.0
    """Slide (and undeflected beam) at rest at X = this at start [m]: a rig owner who moved the
    slide by hand (the calibration tool's second position)."""

    def __post_init__(self) -> None:
        if self.period_ns <= 0 or self.watchdog_timeout_ns <= 0:
            raise BridgeError(f"period_ns, watchdog_timeout_ns: must be > 0, got {self.period_ns}, "
                              f"{self.watchdog_timeout_ns}")
        if not math.isfinite(self.strike_impulse_Ns) or not (math.isfinite(self.strike_duration_s)
                                                             and self.strike_duration_s > 0):
            raise BridgeError("strike_impulse_Ns, strike_duration_s: must be finite (duration > 0)")


class TruthRow(NamedTuple):
    """The emulated rig's true state at one tick (the reference sensor of a real rig)."""

    seq: int
    t_s: float
    tip_position: float
    tip_velocity: float
    stroke: float
    base_position: float
    coil_command: float
    base_command: float
    coil_applied: float
    base_applied: float
    stroke_at_stop: bool
    watchdog: bool
    armed: bool


TRUTH_FIELDS = TruthRow._fields


class RigEmulatorCore:
    """The device (module docstring)."""

    def __init__(self, rig: RigParameters, config: EmulatorConfig = EmulatorConfig(),
                 boot: int | None = None) -> None:
        if boot is not None and (isinstance(boot, bool) or not isinstance(boot, int) or not 0 <= boot < 2**32):
            raise BridgeError(f"boot: expected an integer in 0..2^32-1 or None, got {boot!r}")
        self.config = config
        self.boot = boot
        self.rejected_wrong_boot = 0
        options = NonlinearOptions.linear() if config.linear else NonlinearOptions()
        self.simulator = PlantSimulator(rig, config.n_modes, options, clamp_proof_mass=config.clamp_proof_mass)
        if config.initial_slide_m:
            state = self.simulator.state
            state[self.simulator.linear_model.state_names.index("X")] = config.initial_slide_m
            self.simulator.set_state(state)
        self.stepper = PlantStepper(self.simulator, config.period_ns)
        d = config.device
        lvdt_seed, accel_seed, camera_seed = config.seeds
        self._accel = Accelerometer(d.accel_noise_mps2, 0.0, accel_seed)
        self._lvdt = Lvdt(d.lvdt_noise_m, lvdt_seed)
        self._encoder = Encoder(d.encoder_counts_per_rev)
        self._camera = VisionCamera(d.camera_period_ns, d.camera_noise_m, d.camera_latency_ns, d.camera_dropout,
                                    camera_seed)
        if config.strike_time_ns >= 0:
            force = config.strike_impulse_Ns / config.strike_duration_s
            self.stepper.add_force(config.strike_time_ns, config.strike_duration_s, force)
        self.commands = SequenceTracker()
        self.rejected_non_finite = 0
        self.watchdog_trips = 0
        self._trips_at_last_command = 0
        self.seq = 0
        self.vision_seq = 0
        self._last_command_ns: int | None = None
        self._command = (0.0, 0.0)
        self._armed = False
        self._watchdog = False
        self._outputs = self.simulator.outputs()
        self.amp_fault = False
        self._ticks_since_command = 0
        self._misses_since_command = 0
        self._misses_by_second: dict[int, int] = {}
        self._deadline_at_last_command: tuple[int, int, dict[int, int]] = (0, 0, {})
        self._answered: int | None = None

    # ------------------------------------------------------------------ commands
    def on_command(self, frame: CommandFrame, now_ns: int) -> bool:
        """Take a decoded command frame received at device time ``now_ns``; True if used."""
        if self.boot is not None and frame.boot != self.boot:
            self.rejected_wrong_boot += 1
            return False
        arrival = self.commands.on_frame(frame.seq, int(now_ns))
        if arrival.kind != "new":
            return False
        if not (math.isfinite(frame.coil_v) and math.isfinite(frame.base_v)):
            self.rejected_non_finite += 1
            return False
        self._command = (float(frame.coil_v), float(frame.base_v))
        if self._answered is None or 0 < (frame.answers_seq - self._answered) % 2**32 < 2**31:
            self._answered = frame.answers_seq
        misses = self._misses_since_command
        by_second = self._deadline_at_last_command[2]
        if misses != self._deadline_at_last_command[1]:
            by_second = dict(self._misses_by_second)
        self._deadline_at_last_command = (self._ticks_since_command, misses, by_second)
        self._armed = bool(frame.flags & COMMAND_ARM)
        self._last_command_ns = int(now_ns)
        self._trips_at_last_command = self.watchdog_trips
        return True

    def _effective_command(self, now_ns: int) -> tuple[float, float]:
        timed_out = self._last_command_ns is None or now_ns - self._last_command_ns > self.config.watchdog_timeout_ns
        if timed_out and not self._watchdog and self._last_command_ns is not None:
            self.watchdog_trips += 1
        self._watchdog = timed_out and self._last_command_ns is not None
        if timed_out or not self._armed or self.amp_fault:
            return 0.0, 0.0
        return self._command

    @property
    def latest_answered(self) -> bool:
        """A command answering the latest sensor frame (``answers_seq`` = :attr:`seq`) has arrived:
        the next :meth:`tick` will count no miss and integrates with that command."""
        return self._answered is not None and self._answered == self.seq

    @property
    def misses_counted(self) -> int:
        """Deadline misses counted so far, the ticks after the last command included (a miss's
        tick is known at once; :attr:`deadline_misses` only once the next command arrives)."""
        return self._misses_since_command

    @property
    def deadline_ticks(self) -> int:
        """Ticks from the first valid command to the last one (the host was up): the deadline's
        denominator. Ticks after the last command (the host stopped first, as at the end of
        every run) are not the host's deadline; the watchdog counts them."""
        return self._deadline_at_last_command[0]

    @property
    def deadline_misses(self) -> int:
        """Of :attr:`deadline_ticks`, those at which no command answering the previous sensor
        frame had arrived."""
        return self._deadline_at_last_command[1]

    @property
    def deadline_misses_by_second(self) -> dict[int, int]:
        """:attr:`deadline_misses` per second of device time (where in the run they were)."""
        return dict(self._deadline_at_last_command[2])

    @property
    def watchdog_trips_in_run(self) -> int:
        """Watchdog trips up to the last valid command: while the host ran. The trip after the
        host stopped (every run ends so: the device outlives the host by its watchdog timeout)
        is not the run's; :attr:`watchdog_trips` counts it too."""
        return self._trips_at_last_command

    @property
    def last_command_s(self) -> float | None:
        """Device time of the last valid command [s] (None before any)."""
        return None if self._last_command_ns is None else self._last_command_ns * 1e-9

    # ------------------------------------------------------------------ time
    @property
    def t_ns(self) -> int:
        """Device time of the current sample [ns] (k T)."""
        return self.stepper.t_ns

    def tick(self) -> tuple[SensorFrame, list[VisionFrame], TruthRow]:
        """Integrate one period and sample: sensor frame ``k``, camera results due, truth.

        The deadline: from the first valid command on, a tick at which no command answering the
        previous sensor frame (``answers_seq`` = its ``seq``) has arrived is a miss
        (:attr:`deadline_misses`)."""
        if self._answered is not None:
            self._ticks_since_command += 1
            if self._answered != self.seq:
                self._misses_since_command += 1
                second = self.stepper.t_ns // 1_000_000_000
                self._misses_by_second[second] = self._misses_by_second.get(second, 0) + 1
        now = self.stepper.t_ns
        coil, base = self._effective_command(now)
        self.stepper.coil_voltage, self.stepper.base_voltage = coil, base
        out = self.stepper.advance()
        self._outputs = out
        t = self.stepper.t_ns
        self.seq = (self.seq + 1) % 2**32
        d = self.config.device
        accel_v = d.accel_bias_v + d.accel_v_per_mps2 * self._accel.sample(out.tip_acceleration)
        lvdt_v = d.lvdt_zero_v + d.lvdt_v_per_m * self._lvdt.read(out.stroke)
        counts, _ = self._encoder.read(out.motor_angle)
        status = 0
        if self._watchdog:
            status |= STATUS_WATCHDOG
        if self._armed and not self._watchdog:
            status |= STATUS_ARMED
        if self.amp_fault:
            status |= STATUS_AMP_FAULT
        if abs(out.base_position) >= d.slide_travel_m / 2:
            status |= STATUS_END_STOP
        frame = SensorFrame(self.seq, t, accel_v, lvdt_v, counts + d.encoder_home_counts, status, self.boot)
        vision: list[VisionFrame] = []
        for exposure_ns, position, valid in self._camera.observe(t, out.tip_position):
            self.vision_seq = (self.vision_seq + 1) % 2**32
            u = d.camera_u0_px + d.camera_px_per_m * position if valid else math.nan
            vision.append(VisionFrame(self.vision_seq, exposure_ns, u, 0.0, valid, self.boot))
        truth = TruthRow(self.seq, t * 1e-9, out.tip_position, out.tip_velocity, out.stroke, out.base_position,
                         coil, base, out.coil_voltage_applied, out.base_voltage_applied, bool(out.stroke_at_stop),
                         self._watchdog, self._armed and not self._watchdog)
        return frame, vision, truth
