"""ROS 2 node: the LQR controller (Section 6), publishing ``mmam/command`` every period.

Thin wiring around the pure cores (:mod:`mmam_controller.controller`,
:mod:`mmam_controller.inputs`):

* ``sync_mode = lockstep`` (simulation, docs/architecture.md "Time and lockstep"): once the
  estimate, LVDT and encoder stamped ``t_k`` are in, compute and publish the command stamped
  ``t_k``; a steady-clock watchdog timer zeroes the commands of a step whose inputs stay
  missing for more than ``input_timeout_s`` (stamped with the plant's ``t_k``, so a lockstep
  plant keeps going) and reports STATE_WATCHDOG with the reason.
* ``sync_mode = wall_clock``: a 2 ms steady-clock timer computes from the latest inputs;
  inputs silent for more than ``input_timeout_s`` zero the commands.

Every input goes through the time rule (:mod:`mmam_common.rig.time_rule`: a stamp too far ahead
or behind is rejected and counted, a repeated stamp is the plant re-sending its step, which is
answered with the last command again) and the plausibility limits of the rig
(:mod:`mmam_common.rig.plausibility`: a value beyond them, or a message of another frame, is
replaced by NaN, which the core ignores, and the status says STATE_INVALID_INPUT).

The end-point setpoint comes on ``mmam/setpoint`` (:mod:`mmam_controller.reference`): each
applies from the step stamped at or after it; one that is non-finite, outside the slide's
travel or of another frame than ``world`` is refused, counted (``rejected_setpoints``, and in
the status's ``rejected_inputs``) and the next status says why (STATE_INVALID_INPUT); the
previous setpoint stays. No setpoint: 0, the paper's regulator.

Weights, mode and observer noise are ROS parameters (:data:`CONTROLLER_PARAMS`); changing
them at run time re-designs the gain, or is refused (old gain kept) if the design fails.
"""

from __future__ import annotations

import math
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.plausibility import FRAMES, load_input_limits
from mmam_common.rig.stamps import s_to_ns, set_stamp, stamp_to_ns
from mmam_common.rig.time_rule import StampRule, TimeVerdict
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read, on_change
from mmam_controller.controller import ControlStep
from mmam_controller.inputs import INPUT_KINDS, FreshnessWatchdog, LockstepInputs
from mmam_controller.node_params import (  # noqa: F401 (re-exported)
    CONTROLLER_PARAMS,
    DESIGN_PARAMS,
    design_from_values,
)
from mmam_controller.step_rules import ControllerSteps, plausible
from mmam_msgs.msg import (
    ActuatorCommand,
    BaseEncoder,
    ControllerStatus,
    EndPointEstimate,
    LvdtStroke,
    Setpoint,
)

__all__ = ["CONTROLLER_PARAMS", "DESIGN_PARAMS", "ControllerNode", "main"]

RESEND_MIN_INTERVAL_NS = 10_000_000
"""Steady time between two re-sends of one command [ns]: the plant re-sends a step at most once
per ``lockstep_timeout_s``, whose minimum is 10 ms; so a burst of repeated stamps costs at
most one command per 10 ms (docs/reliability.md)."""

STATUS_IDLE_EVERY = 50
"""Steps between status messages when ``mmam/controller/status`` has no subscriber (10 Hz at 2 ms)."""


class _FromStage:
    """A read-only attribute of the node that is its :class:`ControllerSteps` stage's."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, node: Any, owner: type | None = None) -> Any:
        return self if node is None else getattr(node.stage, self.name)


class ControllerNode(Node):
    """The LQR controller node (module docstring).

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (tests pass ``context=``).

    Raises
    ------
    ParameterError
        On an invalid parameter or a design that fails validation, naming it.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("controller", **kwargs)
        self.log_throttled = ThrottledLog(self.get_logger())
        self.values = declare_and_read(self, CONTROLLER_PARAMS)
        v = self.values
        self.rig = load_rig_parameters(v["rig_file"] or None)
        self.limits = load_input_limits(v["rig_file"] or None)
        self.clock_guard = guard_clock(self)
        self.stage = ControllerSteps(v, self.rig, self.limits)
        """The step, design, engage gate and setpoints (shared with the loop host's core)."""
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        timeout_ns = int(round(v["input_timeout_s"] * 1e9))
        self.lockstep = LockstepInputs(timeout_ns)
        self.freshness = FreshnessWatchdog(timeout_ns, self._steady_ns())
        self._latest: dict[str, Any] = {}
        self._latest_invalid: dict[str, str] = {}
        self.stamp_rules = {kind: StampRule(s_to_ns(v["period_s"]), int(v["max_ahead_periods"])) for kind in INPUT_KINDS}
        self.implausible = dict.fromkeys(INPUT_KINDS, 0)
        """Inputs rejected by the plausibility limits or for their frame, per kind."""
        self.wrong_frame = dict.fromkeys(INPUT_KINDS, 0)
        self.resent_commands = 0
        """Commands sent again for a step the plant re-sent (lockstep healing)."""
        self._last_command: ActuatorCommand | None = None
        self._last_command_sent_ns = 0
        self.resends_skipped = 0
        """Repeats not answered: within RESEND_MIN_INTERVAL_NS of the last send (a burst)."""
        self.watchdog_steps = 0
        self._last_status_state: int | None = None
        self.status_published = 0

        self._command_pub = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
        self._status_pub = self.create_publisher(ControllerStatus, topics.CONTROLLER_STATUS, qos.STATUS_QOS)
        inputs = qos.loop_input_qos(qos.SENSOR_QOS, int(v["input_depth"]))
        self.create_subscription(EndPointEstimate, topics.ESTIMATE, self._on_estimate, inputs)
        self.create_subscription(LvdtStroke, topics.SENSOR_LVDT, self._on_lvdt, inputs)
        self.create_subscription(BaseEncoder, topics.SENSOR_ENCODER, self._on_encoder, inputs)
        self.create_subscription(Setpoint, topics.SETPOINT, self._on_setpoint, qos.SETPOINT_QOS)
        if v["sync_mode"] == "lockstep":
            # Polled every control period: a dead input is answered with zero within
            # input_timeout_s + one period (+ executor latency) of steady time.
            poll = min(v["period_s"], v["input_timeout_s"] / 4)
            self._timer = self.create_timer(poll, self._on_watchdog_poll, clock=self._steady)
        else:
            self._timer = self.create_timer(v["period_s"], self._on_wall_tick, clock=self._steady)
        on_change(self, CONTROLLER_PARAMS, lambda: self.values, self._apply_parameters)
        self.endpoint_reporter = EndpointReporter(self)
        self.get_logger().info(
            f"controller: mode {v['mode']}, sync {v['sync_mode']}, spectral radius "
            f"{self.core.gain.lqr.spectral_radius:.6f}, observer {self.core.observer.gain.error_spectral_radius:.6f}"
        )

    # The stage's state, read as the node's own (tests, the impulse experiment).
    core = _FromStage()  # the current design (LqrController)
    gate = _FromStage()
    setpoints = _FromStage()
    steps = _FromStage()
    redesigns = _FromStage()
    rejected_inputs = _FromStage()  # input entries the core ignored (non-finite, or implausible: NaN)
    rejected_setpoints = _FromStage()  # refused: non-finite, outside the travel, wrong frame, too many pending

    # ------------------------------------------------------------------ parameters
    def _apply_parameters(self, proposed: dict[str, Any]) -> None:
        changed = {k for k in proposed if proposed[k] != self.values[k]}
        fixed = sorted(changed - DESIGN_PARAMS)
        if fixed:
            raise ParameterError(f"{fixed[0]}: cannot be changed at run time (restart the node)")
        if not changed:
            return
        new_core = self.stage.redesign(proposed)  # raises: refused, old gain kept
        self.values = self.stage.values
        self.get_logger().info(
            f"controller: re-designed ({', '.join(sorted(changed))}); spectral radius "
            f"{new_core.gain.lqr.spectral_radius:.6f}"
        )

    # ------------------------------------------------------------------ inputs
    def _steady_ns(self) -> int:
        return self._steady.now().nanoseconds

    def _input(self, kind: str, msg: Any, value: tuple[float, ...]) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        verdict = self.stamp_rules[kind].check(stamp_ns)
        if verdict is TimeVerdict.REPEAT:
            self._on_repeat(kind, stamp_ns)
            return
        if not verdict.accepted:
            self.log_throttled("warning", f"{kind} stamped {stamp_ns} ns rejected ({verdict.value}; the stream is at "
                f"{self.stamp_rules[kind].now_ns} ns)", 1.0)
            return
        if verdict is TimeVerdict.RESYNC:
            self.lockstep.resync(kind, stamp_ns)
        value, invalid = self._plausible(kind, msg.header.frame_id, value)
        now = self._steady_ns()
        self.freshness.feed(kind, now)
        self._latest[kind] = value
        if invalid:
            self._latest_invalid[kind] = invalid
        else:
            self._latest_invalid.pop(kind, None)
        if self.values["sync_mode"] != "lockstep":
            return
        if invalid:
            self.stage.note_invalid(stamp_ns, invalid)
        decision = self.lockstep.add(kind, stamp_ns, value, now)
        if decision is None:
            return
        if decision.compute:
            self._compute(decision.stamp_ns, decision.values)
        else:
            self._zero(decision.stamp_ns, decision.reason)

    def _plausible(self, kind: str, frame_id: str, value: tuple[float, ...]) -> tuple[tuple[float, ...], str]:
        """``value`` with every implausible entry replaced by NaN, and the reason ('' if none)."""
        if frame_id != FRAMES[kind]:
            self.wrong_frame[kind] += 1
            self.implausible[kind] += 1
            return tuple(math.nan for _ in value), f"{kind}: frame {frame_id!r} is not {FRAMES[kind]!r}"
        out, reason = plausible(self.limits, kind, value)
        if reason:
            self.implausible[kind] += 1
        return out, reason

    def _on_repeat(self, kind: str, stamp_ns: int) -> None:
        """A repeated stamp: the plant re-sent its step. Answered again (once per re-send,
        on its LVDT sample) if this step's command went out; else the watchdog answers it."""
        last = self._last_command
        if kind != "lvdt" or last is None or stamp_to_ns(last.header.stamp) != stamp_ns:
            return
        now = self._steady_ns()
        if now - self._last_command_sent_ns < RESEND_MIN_INTERVAL_NS:
            self.resends_skipped += 1
            return
        self._last_command_sent_ns = now
        self._command_pub.publish(last)
        self.resent_commands += 1
        self.log_throttled("warning", f"step t={stamp_ns / 1e9:.3f} s re-sent by the plant: its command sent again", 1.0)

    def _on_estimate(self, msg: EndPointEstimate) -> None:
        covariance = msg.covariance[0] if len(msg.covariance) else math.nan
        self._input("estimate", msg, (msg.position, msg.velocity, covariance))

    def _on_setpoint(self, msg: Setpoint) -> None:
        refused = self.stage.setpoint(stamp_to_ns(msg.header.stamp), msg.position, msg.velocity, msg.header.frame_id)
        if refused:
            self.get_logger().warning(f"{refused} (previous setpoint kept)", throttle_duration_sec=1.0)

    def _on_lvdt(self, msg: LvdtStroke) -> None:
        self._input("lvdt", msg, (msg.stroke,))

    def _on_encoder(self, msg: BaseEncoder) -> None:
        self._input("encoder", msg, (msg.position,))

    # ------------------------------------------------------------------ stepping
    def _compute(self, stamp_ns: int, values: dict[str, Any], invalid: list[str] | None = None) -> None:
        self._publish(*self.stage.compute(stamp_ns, values, invalid))

    def _zero(self, stamp_ns: int, reason: str, state: int = ControllerStatus.STATE_WATCHDOG) -> None:
        step = self.core.coast(self.stage.period_s)
        if state == ControllerStatus.STATE_WATCHDOG:
            self.watchdog_steps += 1
            self.log_throttled("warning", f"watchdog: {reason}", 1.0)
        self._publish(stamp_ns, step, state, reason)

    def _on_watchdog_poll(self) -> None:
        decision = self.lockstep.poll(self._steady_ns())
        if decision is not None:
            self._zero(decision.stamp_ns, decision.reason)

    def _on_wall_tick(self) -> None:
        now = self._steady_ns()
        stamp_ns = self.get_clock().now().nanoseconds
        reason = self.freshness.reason(now)
        if reason:
            self._zero(stamp_ns, reason)
            return
        if len(self._latest) < 3:
            self._zero(stamp_ns, "waiting for the first estimate, LVDT and encoder samples",
                       ControllerStatus.STATE_WAITING)
            return
        self._compute(stamp_ns, self._latest, list(self._latest_invalid.values()))

    def _publish(self, stamp_ns: int, step: ControlStep, state: int, reason: str) -> None:
        command = ActuatorCommand()
        set_stamp(command.header.stamp, stamp_ns)
        command.coil_voltage = step.coil_voltage
        command.base_voltage = step.base_voltage
        self._command_pub.publish(command)
        self._last_command = command
        self._last_command_sent_ns = self._steady_ns()
        if not self._status_due(state):
            return
        status = ControllerStatus()
        status.header.stamp = command.header.stamp
        status.state = state
        status.reason = reason
        status.mode = self.core.mode
        status.coil_voltage = step.coil_voltage
        status.base_voltage = step.base_voltage
        status.coil_saturated = step.coil_saturated
        status.base_saturated = step.base_saturated
        status.integral_state = float(step.integral_state)
        status.state_estimate = [float(x) for x in step.state_estimate]
        status.rejected_inputs = self.rejected_inputs_total
        self._status_pub.publish(status)
        self.status_published += 1

    @property
    def rejected_inputs_total(self) -> int:
        """Every input not used so far: refused setpoints, entries the core ignored (non-finite, or implausible and
        so replaced by NaN: counted once, there), late inputs, stamps the time rule rejected."""
        return (self.rejected_inputs + self.lockstep.late_inputs + self.rejected_setpoints
                + sum(rule.rejected for rule in self.stamp_rules.values()))

    def _status_due(self, state: int) -> bool:
        """Every step while someone subscribes; else on a change of state and every STATUS_IDLE_EVERY steps.

        The status is a third of the controller's publishing per step; unread, it is cost only
        (docs/benchmarks.md, "Messages per step").
        """
        changed = state != self._last_status_state
        self._last_status_state = state
        if changed or self.steps % STATUS_IDLE_EVERY == 0:
            return True
        return self._status_pub.get_subscription_count() > 0


main = node_script(ControllerNode, "controller")


if __name__ == "__main__":
    raise SystemExit(main())
