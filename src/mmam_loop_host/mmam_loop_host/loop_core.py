"""The rig loop's frame-by-frame logic: bridge, estimator and controller cores in-line. Pure (no rclpy).

:class:`LoopCore` is what the three nodes ``bridge``, ``estimator`` and ``controller`` do on a
rig (``config/rig_host.yaml``: estimator ``input_order: arrival``, controller ``sync_mode:
lockstep`` answering each stamped sample), with the messages between them replaced by calls:

1. :meth:`LoopCore.on_datagram` with a sensor frame: :class:`~mmam_bridge.bridge_core.BridgeCore`
   decodes, counts, maps the clock, calibrates (the bridge node's receive path, ``auto_arm``
   included);
2. the sample's accelerometer reading goes through the estimator node's time rule into
   :class:`~mmam_estimator.core.EstimatorCore` (the estimator node's ``_on_accel``);
3. the estimate, the LVDT and the encoder reading go through the controller node's time rule
   and plausibility limits into :class:`~mmam_controller.inputs.LockstepInputs`, and the step
   is computed by the controller core (``design_from_values``) with the engage gate and the
   setpoint schedule (the controller node's ``_input`` / ``_compute``);
4. the command goes through ``BridgeCore.on_command`` (saturation, soft limits, arming) and
   becomes the command frame, returned first in :attr:`LoopOutput.frames`.

Camera frames take the bridge's and the estimator's vision path. :meth:`LoopCore.on_tick`
is the bridge's 10 ms timer (command timeout, device lost) and the controller's lockstep
watchdog. Every time is passed in: ``now_ns`` the host's ROS (system) time, the bridge
nodes' clock; ``steady_ns`` the monotonic clock of the controller's watchdog.

The same inputs give the separate nodes' commands: ``test_loop_equivalence.py`` replays one
frame sequence through both. What the nodes do that cannot happen here (messages of another
frame id, a plant re-sending a lockstep step, run-time re-design of the estimator) is left
out; the ROS-facing part (messages, topics, parameters) is the node's
(:mod:`mmam_loop_host.loop_host_node`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from mmam_bridge.bridge_core import BridgeCore, SafetyState, SensorSample, VisionSample
from mmam_bridge.node_params import BRIDGE_PARAMS, BridgeSettings, bridge_settings
from mmam_common.rig.params import RigParameters, load_rig_parameters
from mmam_common.rig.plausibility import InputLimits, load_input_limits
from mmam_common.rig.stamps import s_to_ns
from mmam_common.rig.time_rule import StampRule, TimeVerdict
from mmam_common.rig.validation import ParameterError, ParamSpec, validate_values
from mmam_controller.controller import LqrController
from mmam_controller.inputs import INPUT_KINDS, LockstepInputs, StepDecision
from mmam_controller.node_params import CONTROLLER_PARAMS
from mmam_controller.step_rules import (
    STATE_INVALID_INPUT,
    STATE_OK,
    STATE_WAITING,
    STATE_WATCHDOG,
    ControllerOutput,
    ControllerSteps,
    plausible,
)
from mmam_estimator.core import ESTIMATOR_PARAMS, EstimatorCore
from mmam_estimator.kalman import Estimate

__all__ = ["PARTS", "LoopSettings", "loop_settings", "ControllerOutput", "LoopOutput", "LoopCore",
           "STATE_OK", "STATE_WAITING", "STATE_INVALID_INPUT", "STATE_WATCHDOG"]

PARTS: dict[str, tuple[ParamSpec, ...]] = {"bridge": BRIDGE_PARAMS, "estimator": ESTIMATOR_PARAMS,
                                           "controller": CONTROLLER_PARAMS}
"""The nodes the loop host replaces and their parameters; the loop host declares each under its
part's name (``estimator.period_s``), with the same ranges and refusals."""



@dataclasses.dataclass(frozen=True)
class LoopSettings:
    """The validated parameters of the three parts and what they load."""

    bridge: BridgeSettings
    estimator: dict[str, Any]
    controller: dict[str, Any]
    rig: RigParameters
    limits: InputLimits


def loop_settings(values: dict[str, dict[str, Any]]) -> LoopSettings:
    """Validate ``{"bridge": {...}, "estimator": {...}, "controller": {...}}`` (each part may be
    partial: the node's defaults fill it). A bad value raises ParameterError naming
    ``part.parameter``."""
    unknown = sorted(set(values) - set(PARTS))
    if unknown:
        raise ParameterError(f"{unknown[0]}: not one of the loop host's parts {', '.join(PARTS)}")
    checked: dict[str, dict[str, Any]] = {}
    for part, specs in PARTS.items():
        given = dict(values.get(part, {}))
        names = {spec.name for spec in specs}
        extra = sorted(set(given) - names)
        if extra:
            raise ParameterError(f"{part}.{extra[0]}: not a parameter of the {part}")
        full = {spec.name: given.get(spec.name, spec.default) for spec in specs}
        try:
            checked[part] = validate_values(specs, full)
        except ParameterError as exc:
            raise ParameterError(f"{part}.{exc}") from None
    if checked["estimator"]["input_order"] != "arrival":
        raise ParameterError("estimator.input_order: the loop host takes inputs as they come (arrival); "
                             "'stamp' waits for the camera, which a 2 ms loop must not")
    if checked["controller"]["sync_mode"] != "lockstep":
        raise ParameterError("controller.sync_mode: the loop host answers each stamped sample (lockstep); "
                             "wall_clock runs the controller on a timer of its own")
    try:
        bridge = bridge_settings(checked["bridge"])
    except ParameterError as exc:
        raise ParameterError(f"bridge.{exc}") from None
    rig_file = checked["controller"]["rig_file"] or None
    return LoopSettings(bridge, checked["estimator"], checked["controller"], load_rig_parameters(rig_file),
                        load_input_limits(rig_file))


class LoopOutput:
    """What one call of :class:`LoopCore` produced, in the order it must be acted on.

    Attributes
    ----------
    frames : list of bytes
        Command frames to send now (first: nothing else may delay them).
    sample : SensorSample or None
        The bridge's sample (``mmam/lvdt``, ``mmam/encoder``, ``mmam/accel``).
    vision : VisionSample or None
        A camera result (``mmam/vision``).
    estimates : list of Estimate
        ``mmam/estimate``.
    commands : list of ControllerOutput
        ``mmam/command`` and ``mmam/controller/status``.
    """

    __slots__ = ("frames", "sample", "vision", "estimates", "commands")

    def __init__(self) -> None:
        self.frames: list[bytes] = []
        self.sample: SensorSample | None = None
        self.vision: VisionSample | None = None
        self.estimates: list[Estimate] = []
        self.commands: list[ControllerOutput] = []


class _EstimatorStage:
    """The estimator node's input path (its time rule and restart) around :class:`EstimatorCore`."""

    def __init__(self, values: dict[str, Any]) -> None:
        self.values = values
        self.core = EstimatorCore(values)
        period_ns = s_to_ns(values["period_s"])
        self.rules = {"accel": StampRule(period_ns, int(values["max_ahead_periods"])),
                      "vision": StampRule(period_ns * values["vision_every"])}
        self.counts = {f"{stream}_{what}": 0 for stream in self.rules
                       for what in ("ahead", "old", "negative", "repeat", "resync", "wrong_frame")}
        self.restarts = 0

    def _time_rule(self, stream: str, t_ns: int) -> int | None:
        verdict = self.rules[stream].check(t_ns)
        if verdict is not TimeVerdict.NEW:
            self.counts[f"{stream}_{verdict.value}"] += 1
        if verdict is TimeVerdict.RESYNC:
            last = self.core.kalman.last_stamp_ns
            if last is not None and t_ns <= last:
                self.core = EstimatorCore(self.values)
                self.restarts += 1
        if verdict.accepted or (stream == "accel" and verdict in (TimeVerdict.REPEAT, TimeVerdict.OLD)):
            return t_ns
        return None

    def accel(self, t_ns: int, acceleration: float, steady_ns: int) -> list[Estimate]:
        stamp = self._time_rule("accel", t_ns)
        return [] if stamp is None else self.core.accel(stamp, acceleration, steady_ns)

    def vision(self, t_ns: int, position: float, valid: bool, steady_ns: int) -> list[Estimate]:
        stamp = self._time_rule("vision", t_ns)
        return [] if stamp is None else self.core.vision(stamp, position, valid, steady_ns)


class _ControllerStage(ControllerSteps):
    """The controller node's lockstep path (time rule, plausibility, lockstep assembly and
    watchdog) around the step it shares with the node (:class:`ControllerSteps`: design, engage
    gate, setpoints, status)."""

    def __init__(self, values: dict[str, Any], rig: RigParameters, limits: InputLimits) -> None:
        super().__init__(values, rig, limits)
        self.lockstep = LockstepInputs(int(round(values["input_timeout_s"] * 1e9)))
        self.rules = {kind: StampRule(s_to_ns(values["period_s"]), int(values["max_ahead_periods"]))
                      for kind in INPUT_KINDS}
        self.implausible = dict.fromkeys(INPUT_KINDS, 0)
        self.watchdog_steps = 0

    @property
    def rejected_inputs_total(self) -> int:
        """As the controller node's ``rejected_inputs_total``."""
        return (self.rejected_inputs + self.lockstep.late_inputs + self.rejected_setpoints
                + sum(rule.rejected for rule in self.rules.values()))

    def _plausible(self, kind: str, value: tuple[float, ...]) -> tuple[tuple[float, ...], str]:
        out, reason = plausible(self.limits, kind, value)
        if reason:
            self.implausible[kind] += 1
        return out, reason

    def input(self, kind: str, stamp_ns: int, value: tuple[float, ...], steady_ns: int,
              out: list[ControllerOutput]) -> None:
        verdict = self.rules[kind].check(stamp_ns)
        if verdict is TimeVerdict.REPEAT or not verdict.accepted:
            return
        if verdict is TimeVerdict.RESYNC:
            self.lockstep.resync(kind, stamp_ns)
        value, invalid = self._plausible(kind, value)
        if invalid:
            self.note_invalid(stamp_ns, invalid)
        decision = self.lockstep.add(kind, stamp_ns, value, steady_ns)
        if decision is not None:
            out.append(self._decide(decision))

    def poll(self, steady_ns: int, out: list[ControllerOutput]) -> None:
        decision = self.lockstep.poll(steady_ns)
        if decision is not None:
            out.append(self._decide(decision))

    def _decide(self, decision: StepDecision) -> ControllerOutput:
        if decision.compute:
            return self.compute(decision.stamp_ns, decision.values)
        self.watchdog_steps += 1
        return ControllerOutput(decision.stamp_ns, self.core.coast(self.period_s), STATE_WATCHDOG, decision.reason)


class LoopCore:
    """Bridge, estimator and controller in one call per frame (module docstring).

    Parameters
    ----------
    settings : LoopSettings
        From :func:`loop_settings`.
    command_clock : callable, optional
        The host's time [ns] when a command is handed to the bridge core (its
        ``command_latency``: arrival to command); default the ``now_ns`` of the frame (latency 0).

    Attributes
    ----------
    bridge : BridgeCore
    estimator : EstimatorCore
        The current one (replaced when the accelerometer stream re-synchronises backwards).
    controller : LqrController
    """

    def __init__(self, settings: LoopSettings, command_clock: Callable[[], int] | None = None) -> None:
        self.settings = settings
        self._command_clock = command_clock
        self.bridge = BridgeCore(settings.bridge.calibration, settings.bridge.config, settings.bridge.key,
                                 settings.bridge.peers)
        self._estimator = _EstimatorStage(settings.estimator)
        self._controller = _ControllerStage(settings.controller, settings.rig, settings.limits)
        self._auto_arm = bool(settings.bridge.values["auto_arm"])

    @property
    def estimator(self) -> EstimatorCore:
        return self._estimator.core

    @property
    def controller(self) -> LqrController:
        return self._controller.core

    @property
    def controller_stage(self) -> _ControllerStage:
        """The controller's counters and schedule (status, diagnostics, setpoints)."""
        return self._controller

    @property
    def estimator_counts(self) -> dict[str, int]:
        """The estimator node's ``input.*`` counts."""
        return self._estimator.counts

    # ------------------------------------------------------------------ frames
    def on_datagram(self, channel: str, data: bytes, now_ns: int, steady_ns: int,
                    source: tuple[str, int] | None = None) -> LoopOutput:
        """One datagram from the transport (``channel`` ``device`` or ``camera``) from ``source``
        (checked against the pinned peers by the bridge core)."""
        out = LoopOutput()
        stage = self._controller
        if channel != "device":
            vision = self.bridge.on_vision_datagram(data, now_ns, source)
            if vision is not None:
                out.vision = vision
                out.estimates = self._estimator.vision(vision.stamp_ns, vision.position_m, vision.valid, steady_ns)
                self._feed_estimates(out.estimates, steady_ns, out.commands)
                self._command_frames(out, now_ns)
            return out
        sample = self.bridge.on_sensor_datagram(data, now_ns, source)
        if not self.bridge.from_peer("device", source):
            return out  # dropped (counted) by the bridge core, and no run of its timer

        if sample is not None:
            out.sample = sample
            if self._auto_arm and self.bridge.state == SafetyState.DISARMED:
                ok, _ = self.bridge.arm(now_ns)
                self._auto_arm = not ok
            out.estimates = self._estimator.accel(sample.stamp_ns, sample.acceleration_mps2, steady_ns)
            stage.input("lvdt", sample.stamp_ns, (sample.stroke_m,), steady_ns, out.commands)
            stage.input("encoder", sample.stamp_ns, (sample.base_position_m,), steady_ns, out.commands)
            self._feed_estimates(out.estimates, steady_ns, out.commands)
            self._command_frames(out, now_ns)
        tick = self.bridge.on_tick(now_ns)
        if tick is not None:
            out.frames.append(tick)
        return out

    def _feed_estimates(self, estimates: list[Estimate], steady_ns: int, commands: list[ControllerOutput]) -> None:
        for e in estimates:
            self._controller.input("estimate", e.t_ns, (e.position, e.velocity, float(e.covariance[0, 0])),
                                   steady_ns, commands)

    def _command_frames(self, out: LoopOutput, now_ns: int) -> None:
        if out.commands and self._command_clock is not None:
            now_ns = self._command_clock()
        for command in out.commands:
            step = command.step
            out.frames.append(self.bridge.on_command(command.stamp_ns, step.coil_voltage, step.base_voltage, now_ns))

    def on_tick(self, now_ns: int, steady_ns: int) -> LoopOutput:
        """The bridge's timer (command timeout, device lost) and the controller's watchdog."""
        out = LoopOutput()
        self._controller.poll(steady_ns, out.commands)
        self._command_frames(out, now_ns)
        tick = self.bridge.on_tick(now_ns)
        if tick is not None:
            out.frames.append(tick)
        return out

    # ------------------------------------------------------------------ requests
    def arm(self, now_ns: int) -> tuple[bool, str]:
        """``mmam/bridge/arm``."""
        return self.bridge.arm(now_ns)

    def estop(self, now_ns: int, held: bool, source: str) -> bytes:
        """``mmam/bridge/estop`` (held False) or ``mmam/estop`` engaged (held True): the zero frame to send now."""
        return self.bridge.estop(now_ns, held=held, source=source)

    def release_estop(self) -> None:
        self.bridge.release_estop()

    def setpoint(self, stamp_ns: int, position: float, velocity: float, frame_id: str) -> str:
        """``mmam/setpoint``; '' if taken, else why refused."""
        return self._controller.setpoint(stamp_ns, position, velocity, frame_id)
