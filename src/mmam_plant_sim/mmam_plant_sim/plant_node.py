"""``plant`` node: the simulated beam + MMAM + slide, stepped in lockstep with the graph.

Publishes ``/clock``, ``mmam/truth``, ``mmam/lvdt``, ``mmam/encoder`` (all stamped ``t_k``)
and ``/diagnostics`` (1 Hz of simulated time); subscribes to ``mmam/command`` and
``mmam/external_force``. The stepping rules live in :mod:`mmam_plant_sim.lockstep`; the
physics in :mod:`mmam_plant_sim.simulator`. See docs/interfaces.md.

Reliability (docs/reliability.md): in lockstep, a stall (no command for the current step) is
a WARN on ``/diagnostics`` once it lasts ``lockstep_timeout_s`` (each re-send publishes the
diagnostics) and an ERROR after ``stall_error_s``, naming the step and topic waited for; the
next step publishes them again (OK). In ``wall_clock`` mode zero is applied once no command
came for ``command_timeout_s``. ``lvdt_noise_std``, ``stall_error_s`` and
``command_timeout_s`` can be changed at run time; every other parameter is refused.
"""

from __future__ import annotations

import json
from typing import Any, cast

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock as ClockMsg

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.stamps import s_to_ns, set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import ReadinessMonitor
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import node_script
from mmam_common.ros.readiness import parse_node_list, unmatched_endpoints
from mmam_common.ros.ros_params import apply_or_refuse, declare_and_read
from mmam_msgs.msg import ActuatorCommand, BaseEncoder, ExternalForce, LvdtStroke, PlantState
from mmam_plant_sim.lockstep import (
    MAX_EXTERNAL_FORCE_N,
    MAX_FORCE_DURATION_S,
    MAX_PENDING_PULSES,
    PlantStepper,
    Verdict,
    check_period,
)
from mmam_plant_sim.node_params import NONLINEARITIES, PLANT_PARAMS  # noqa: F401 (re-exported)
from mmam_plant_sim.sensors import Encoder, Lvdt
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator
from mmam_plant_sim.timing import CommandTiming

_EXIT_DELAY_S = 0.5
"""Steady time between the last step and the shutdown, so reliable delivery can finish."""


class PlantNode(Node):
    """The simulated plant; see the module docstring and docs/interfaces.md.

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (tests pass ``context=``).

    Raises
    ------
    ParameterError
        On an invalid parameter or rig file, naming it.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant", **kwargs)
        self.log_throttled = ThrottledLog(self.get_logger())
        self.values = declare_and_read(self, PLANT_PARAMS)
        v = self.values
        self.mode: str = v["mode"]
        self.period_ns = check_period(v["period_s"])
        rig = load_rig_parameters(v["rig_file"] or None)
        self.rig = rig
        options = NonlinearOptions(**{name: v[name] for name in NONLINEARITIES})
        simulator = PlantSimulator(
            rig,
            n_modes=v["n_modes"],
            options=options,
            clamp_proof_mass=v["clamp_proof_mass"],
            hold_base=v["hold_base"],
            hold_housing=v["hold_housing"],
        )
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._created_ns = self._steady.now().nanoseconds
        start_ns = self.get_clock().now().nanoseconds if self.mode == "wall_clock" else 0
        # wall_clock: stop_after_s counts from t_0 (the node's clock at start).
        stop_ns = start_ns + s_to_ns(v["stop_after_s"]) if v["stop_after_s"] > 0 else 0
        self.stepper = PlantStepper(simulator, self.period_ns, stop_after_ns=stop_ns, start_ns=start_ns)
        if v["strike_time_s"] >= 0:
            self.stepper.add_force(
                start_ns + s_to_ns(v["strike_time_s"]),
                v["strike_duration_s"],
                v["strike_impulse_Ns"] / v["strike_duration_s"],
            )
        self.timing = CommandTiming() if self.mode == "wall_clock" else None
        """Command latency and missed periods (wall_clock only; plant.timing.CommandTiming)."""
        self.lvdt = Lvdt(noise_std=v["lvdt_noise_std"], seed=v["seed"])
        self.encoder = Encoder(counts_per_rev=v["encoder_counts_per_rev"])
        self.clock_guard = guard_clock(self)
        self._last_step_steady_ns = self._created_ns
        self._last_command_steady_ns: int | None = None
        self.command_timeouts = 0
        """wall_clock: times zero was applied because no command came for command_timeout_s."""
        self._command_timed_out = False
        self._stalled = False

        self._clock_pub = (
            self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK_QOS) if self.mode != "wall_clock" else None
        )
        self._truth_pub = self.create_publisher(PlantState, topics.TRUTH, qos.SENSOR_QOS)
        self._lvdt_pub = self.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS)
        self._encoder_pub = self.create_publisher(BaseEncoder, topics.SENSOR_ENCODER, qos.SENSOR_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.STATUS_QOS)
        self.create_subscription(ActuatorCommand, topics.COMMAND, self._on_command, qos.COMMAND_QOS)
        self.create_subscription(ExternalForce, topics.EXTERNAL_FORCE, self._on_force, qos.COMMAND_QOS)

        self._step_messages: list[tuple[Publisher, Any]] = []
        self._build_step_messages()
        self._stop_handled = False
        self._started = False
        self.waiting_for: list[str] = []
        """Why step 0 has not gone out yet (empty once started)."""
        self._last_diagnostics_ns: int | None = None
        self._timeout_timer: Timer | None = None
        self._step_timer: Timer | None = None
        self._exit_timer: Timer | None = None
        self._wait_for_nodes = parse_node_list(v["wait_for_nodes"])
        self.readiness = ReadinessMonitor(self) if self._wait_for_nodes else None
        self._next_wait_log_ns = 0
        # Step 0 goes out on the first executor turn, not from the constructor.
        waits = v["wait_truth_subscribers"] or v["wait_lvdt_subscribers"] or self._wait_for_nodes
        self._start_timer = self.create_timer(0.05 if waits else 0.0, self._on_start, clock=self._steady)
        if self.mode == "lockstep":
            self._timeout_timer = self.create_timer(
                v["lockstep_timeout_s"], self._on_lockstep_timeout, clock=self._steady
            )
        else:
            tick_s = 0.0 if self.mode == "free_run" else self.period_ns * 1e-9
            self._step_timer = self.create_timer(tick_s, self._on_free_run_tick, clock=self._steady)
        apply_or_refuse(self, PLANT_PARAMS, self.values, {
            "lvdt_noise_std": lambda x: setattr(self.lvdt, "noise_std", float(x)),
            "stall_error_s": lambda x: None,  # read from self.values where used
            "command_timeout_s": lambda x: None,
        })
        self.get_logger().info(
            f"plant: mode {self.mode}, T = {self.period_ns * 1e-6:g} ms, {v['n_modes']} modes, "
            f"non-linearities {[n for n in NONLINEARITIES if v[n]]}"
        )

    # ----------------------------------------------------------------- publishing
    def _build_step_messages(self) -> None:
        """Build (and keep, for a re-publish) the messages of the current step ``t_k``."""
        t_ns = self.stepper.t_ns
        out = self.stepper.outputs()
        messages: list[tuple[Publisher, Any]] = []
        if self._clock_pub is not None:
            clock = ClockMsg()
            set_stamp(clock.clock, t_ns)
            messages.append((self._clock_pub, clock))
        truth = PlantState()
        set_stamp(truth.header.stamp, t_ns)
        truth.header.frame_id = "world"
        for name in (
            "tip_position", "tip_velocity", "tip_acceleration", "tip_deflection", "stroke",
            "stroke_velocity", "base_position", "base_velocity", "motor_angle",
            "coil_voltage_applied", "base_voltage_applied", "coil_current", "external_force",
        ):
            setattr(truth, name, float(getattr(out, name)))
        truth.modal_coordinates = [float(q) for q in out.modal_coordinates]
        truth.modal_velocities = [float(q) for q in out.modal_velocities]
        truth.stroke_at_stop = bool(out.stroke_at_stop)
        truth.base_stuck = bool(out.base_stuck)
        truth.in_backlash = bool(out.in_backlash)
        messages.append((self._truth_pub, truth))
        lvdt = LvdtStroke()
        set_stamp(lvdt.header.stamp, t_ns)
        lvdt.header.frame_id = "lvdt"
        lvdt.stroke = float(self.lvdt.read(out.stroke))
        messages.append((self._lvdt_pub, lvdt))
        encoder = BaseEncoder()
        set_stamp(encoder.header.stamp, t_ns)
        encoder.header.frame_id = "base_encoder"
        counts, angle = self.encoder.read(out.motor_angle)
        encoder.counts = int(counts)
        encoder.motor_angle = float(angle)
        encoder.position = float(angle) * self.rig.meters_per_motor_rad
        messages.append((self._encoder_pub, encoder))
        self._step_messages = messages

    def _publish_step(self) -> None:
        for publisher, message in self._step_messages:
            publisher.publish(message)
        if self.timing is not None:
            self.timing.on_step(self.stepper.t_ns, self._steady.now().nanoseconds)
        if self.stepper.diagnostics_due():
            self._publish_diagnostics()

    def stall_s(self) -> float:
        """Steady time since the last step (or start-up) [s]."""
        return (self._steady.now().nanoseconds - self._last_step_steady_ns) * 1e-9

    def _health(self) -> tuple[int, str, list[tuple[str, str]]]:
        """Level, message and extra key-values of the plant's diagnostics."""
        counts = self.stepper.counts
        extra: list[tuple[str, str]] = []
        if self.mode == "lockstep" and self._started and not self.stepper.stopped:
            stall = self.stall_s()
            extra += [("stall_s", f"{stall:.3f}"), ("waiting_for", self.waiting_for_text() if self._stalled else "")]
            if self._stalled and stall > self.values["stall_error_s"]:
                return DiagnosticStatus.ERROR, f"lockstep stalled {stall:.1f} s: {self.waiting_for_text()}", extra
            if self._stalled:
                return DiagnosticStatus.WARN, f"lockstep stalled {stall:.1f} s: {self.waiting_for_text()}", extra
        if self.mode == "wall_clock":
            extra += [("command_timeouts", str(self.command_timeouts)),
                      ("command_timed_out", str(self._command_timed_out).lower())]
            if self._command_timed_out:
                return (DiagnosticStatus.WARN,
                        f"no command for more than command_timeout_s = {self.values['command_timeout_s']} s: "
                        "applying zero", extra)
        errors = counts.rejected[Verdict.FUTURE.value]
        warnings = (counts.rejected[Verdict.NON_FINITE.value] + counts.rejected[Verdict.OUT_OF_RANGE.value]
                    + counts.rejected_forces + counts.republished + self.command_timeouts)
        if errors:
            return DiagnosticStatus.ERROR, "commands stamped in the future", extra
        if warnings:
            return DiagnosticStatus.WARN, "rejected inputs or lockstep timeouts", extra
        return DiagnosticStatus.OK, "ok", extra

    def waiting_for_text(self) -> str:
        """What a stalled lockstep plant waits for."""
        publishers = self.count_publishers(topics.COMMAND)
        return (f"waiting for {topics.COMMAND} stamped t_k = {self.stepper.t_ns * 1e-9:.6f} s (step "
                f"{self.stepper.k}; {publishers} publisher{'s' if publishers != 1 else ''})")

    def _publish_diagnostics(self) -> None:
        counts = self.stepper.counts
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: plant simulator"
        status.hardware_id = "mmam_plant_sim"
        status.level, status.message, extra = self._health()
        pairs = [("mode", self.mode), ("sim_time_s", f"{self.stepper.t_ns * 1e-9:.6f}")] + extra
        pairs += [(f"clock_{k}", str(n)) for k, n in self.clock_guard.counts.items() if k != "accepted"]
        status.values = [KeyValue(key=k, value=val) for k, val in pairs + counts.as_key_values()]
        self._last_diagnostics_ns = self.stepper.t_ns
        array = DiagnosticArray()
        set_stamp(array.header.stamp, self.stepper.t_ns)
        array.status = [status]
        self._diag_pub.publish(array)

    def _after_step(self) -> None:
        self._started = True
        self._last_step_steady_ns = self._steady.now().nanoseconds
        self._build_step_messages()
        self._publish_step()
        if self._stalled:
            self._stalled = False
            self.get_logger().info(f"plant: lockstep goes on at step {self.stepper.k}")
            if self._last_diagnostics_ns != self.stepper.t_ns:
                self._publish_diagnostics()
        if self._timeout_timer is not None:
            self._timeout_timer.reset()
        if self.stepper.stopped:
            self._on_stopped()

    # ------------------------------------------------------------------ callbacks
    def _subscribers_ready(self) -> bool:
        reasons = []
        if self._truth_pub.get_subscription_count() < self.values["wait_truth_subscribers"]:
            reasons.append(f"{topics.TRUTH}: fewer than {self.values['wait_truth_subscribers']} subscribers")
        if self._lvdt_pub.get_subscription_count() < self.values["wait_lvdt_subscribers"]:
            reasons.append(f"{topics.SENSOR_LVDT}: fewer than {self.values['wait_lvdt_subscribers']} subscribers")
        if self.readiness is not None:
            reasons += unmatched_endpoints(self.readiness.current_reports(), self._wait_for_nodes)
        self.waiting_for = reasons
        if reasons:
            now = self._steady.now().nanoseconds
            if now >= self._next_wait_log_ns:
                if self._next_wait_log_ns:
                    self.get_logger().info(f"waiting to start: {'; '.join(reasons)}")
                self._next_wait_log_ns = now + 2_000_000_000
        return not reasons

    def _on_start(self) -> None:
        if not self._started and not self._subscribers_ready():
            return  # the start timer fires again
        self._start_timer.cancel()
        if self._started:
            return
        self._started = True
        waited = (self._steady.now().nanoseconds - self._created_ns) * 1e-9
        self.get_logger().info(f"plant: step 0 published ({waited:.2f} s after start-up)")
        self._publish_step()
        if self.stepper.stopped:
            self._on_stopped()

    def _on_command(self, msg: ActuatorCommand) -> None:
        if self.mode != "lockstep":
            if self.timing is not None:
                self.timing.on_command(stamp_to_ns(msg.header.stamp), self._steady.now().nanoseconds)
            verdict = self.stepper.hold_command(msg.coil_voltage, msg.base_voltage)
            if verdict is not Verdict.ACCEPTED:
                self._warn_rejected(verdict, msg)
                return
            if self._last_command_steady_ns is None:
                self.get_logger().info("plant: first command received")
            elif self._command_timed_out:
                self.get_logger().info("plant: commands are back")
            self._last_command_steady_ns = self._steady.now().nanoseconds
            self._command_timed_out = False
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        verdict = self.stepper.on_lockstep_command(stamp_ns, msg.coil_voltage, msg.base_voltage)
        if verdict in (Verdict.ACCEPTED, Verdict.NON_FINITE, Verdict.OUT_OF_RANGE):
            if verdict is not Verdict.ACCEPTED:
                self._warn_rejected(verdict, msg)
            self._after_step()
        elif verdict is Verdict.FUTURE:
            self.log_throttled("error", f"command stamped {stamp_ns} ns is ahead of the plant's step t_k = "
                f"{self.stepper.t_ns} ns; ignored (a controller must answer the step it was given)", 1.0)

    def _warn_rejected(self, verdict: Verdict, msg: ActuatorCommand) -> None:
        self.log_throttled("warning", f"command rejected ({verdict.value}): coil {msg.coil_voltage!r} V, base "
            f"{msg.base_voltage!r} V; holding coil {self.stepper.coil_voltage} V, base "
            f"{self.stepper.base_voltage} V", 1.0)

    def _on_force(self, msg: ExternalForce) -> None:
        if not self.stepper.add_force(stamp_to_ns(msg.header.stamp), msg.duration, msg.force):
            self.log_throttled("warning", f"external force rejected: force {msg.force!r} N, duration {msg.duration!r} s "
                f"(|force| <= {MAX_EXTERNAL_FORCE_N:g} N, 0 <= duration <= {MAX_FORCE_DURATION_S:g} s, "
                f"at most {MAX_PENDING_PULSES} pulses pending)", 1.0)

    def _on_lockstep_timeout(self) -> None:
        if self.stepper.stopped or not self._started:
            return
        self.stepper.counts.republished += 1
        self._stalled = True
        self.log_throttled("warning", f"no command stamped t_k = {self.stepper.t_ns} ns within "
            f"{self.values['lockstep_timeout_s']} s; re-publishing step {self.stepper.k}", 5.0)
        # Say so first: a re-publish towards a peer that died can block in the middleware
        # (reliable, shared memory) for longer than the WARN window.
        self._publish_diagnostics()
        for publisher, message in self._step_messages:
            publisher.publish(message)

    def _on_free_run_tick(self) -> None:
        if not self._started:
            self._on_start()
            if not self._started:
                return
        if self.stepper.stopped:
            self._on_stopped()
            return
        if self.timing is not None:
            self.timing.on_advance(self.stepper.t_ns)
        if self.mode == "wall_clock":
            self._check_command_timeout()
        self.stepper.advance()
        self._after_step()

    def _check_command_timeout(self) -> None:
        """wall_clock: apply zero once no command came for ``command_timeout_s`` (counted once per silence)."""
        since = self._last_command_steady_ns if self._last_command_steady_ns is not None else self._created_ns
        silent_s = (self._steady.now().nanoseconds - since) * 1e-9
        if silent_s <= self.values["command_timeout_s"] or self._command_timed_out:
            return
        if self._last_command_steady_ns is None and self.stepper.coil_voltage == 0 == self.stepper.base_voltage:
            return  # no controller yet: the plant holds zero already
        self._command_timed_out = True
        self.command_timeouts += 1
        self.stepper.hold_command(0.0, 0.0)
        self.get_logger().warning(
            f"no command for {silent_s:.3f} s (> command_timeout_s = {self.values['command_timeout_s']} s): "
            "applying zero until the next command")
        self._publish_diagnostics()

    def _on_stopped(self) -> None:
        if self._stop_handled:
            return
        self._stop_handled = True
        for timer in (self._step_timer, self._timeout_timer):
            if timer is not None:
                timer.cancel()
        if self._last_diagnostics_ns != self.stepper.t_ns:
            self._publish_diagnostics()
        self.get_logger().info(f"plant: stopped at t = {self.stepper.t_ns * 1e-9:g} s after {self.stepper.k} steps")
        if self.timing is not None:
            self.get_logger().info(f"plant: timing {json.dumps(self.timing.report())}")
        if self.values["exit_on_stop"]:
            self._exit_timer = self.create_timer(_EXIT_DELAY_S, self._exit, clock=self._steady)

    def _exit(self) -> None:
        cast(Timer, self._exit_timer).cancel()  # set by _on_stopped, which created this timer
        self.get_logger().info("plant: exit_on_stop: shutting down")
        self.context.try_shutdown()


main = node_script(PlantNode, "plant")


if __name__ == "__main__":
    raise SystemExit(main())
