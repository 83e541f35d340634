"""``prbs`` node: the PRBS excitation of the identification experiments (Section 4, Fig. 8).

It is the command source of the lockstep plant (docs/architecture.md "Time and lockstep"):
on every plant step stamped ``t_k`` (a message on ``mmam/lvdt``, ``mmam/encoder`` or
``mmam/truth``, parameter ``trigger``) it publishes ``mmam/command`` stamped ``t_k`` with the
PRBS value on the chosen channel and 0 V on the other. Sample k counts from the first
trigger stamp ``t_0`` answered: ``k = (t_k - t_0) / T``; with ``wait_for_recorder`` the
node first waits (answering nothing, so the lockstep plant stays at rest and re-publishes
its first step) until a recorder subscribes, so that the bag holds the whole experiment
from rest. The value depends on the stamp only, so a
re-published step gets the same answer. After ``duration_s`` it sends zeros; with
``exit_on_done`` it shuts down once ``zeros_after_s`` more have passed, or when the trigger
topic loses its publisher (the plant or bridge has exited).
"""

from __future__ import annotations

from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.timer import Timer

from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.rig.validation import ParameterError, ParamSpec
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read
from mmam_ident.prbs import PrbsSignal

# The ignore is for mypy run from src/, where src/mmam_msgs (no Python) shadows the built package.
from mmam_msgs.msg import ActuatorCommand, BaseEncoder, LvdtStroke, PlantState

__all__ = ["PRBS_PARAMS", "PrbsNode", "main", "TRIGGERS", "CHANNELS"]

TRIGGERS = {
    "lvdt": (LvdtStroke, topics.SENSOR_LVDT),
    "encoder": (BaseEncoder, topics.SENSOR_ENCODER),
    "truth": (PlantState, topics.TRUTH),
}
"""Trigger name -> (message type, topic) of the per-step plant message the node answers."""

CHANNELS = ("coil", "base")

PRBS_PARAMS = (
    ParamSpec("channel", "coil", description="coil (V_m, MMAM actuator) | base (V_b, slide motor)", choices=CHANNELS),
    ParamSpec("amplitude", 1.0, 1e-6, 10.0, "V", "PRBS level +/-amplitude (paper: 1 V)"),
    ParamSpec("bit_steps", 1, 1, 10000, "", "PRBS clock as a whole number of periods (1: 2 ms)"),
    ParamSpec("order", 0, 0, 20, "", "LFSR order 2..20; 0 = smallest whose period covers the experiment"),
    ParamSpec("lfsr_state", 1, 1, 2**20 - 1, "", "initial LFSR register (non-zero; selects the phase)"),
    ParamSpec("duration_s", 8.0, 0.002, 3600.0, "s", "length of the excitation (paper: 8 s)"),
    ParamSpec("period_s", 0.002, 1e-4, 0.1, "s", "plant step T"),
    ParamSpec("trigger", "lvdt", description="per-step plant topic answered: lvdt | encoder | truth",
              choices=tuple(TRIGGERS)),
    ParamSpec("zeros_after_s", 0.2, 0.0, 3600.0, "s", "zeros sent after the excitation before exit_on_done exits"),
    ParamSpec("exit_on_done", False, description="shut the node down when the experiment is over"),
    ParamSpec(
        "wait_for_recorder", False,
        description="answer no step until a recorder subscribes to the trigger and command topics "
        "(the lockstep plant re-publishes the unanswered first step)",
    ),
    ParamSpec(
        "recorder_settle_s", 1.0, 0.0, 60.0, "s",
        "with wait_for_recorder: steady time from seeing the recorder to starting, for its "
        "subscriptions to match every publisher",
    ),
)
"""ROS parameters of the node (validated with ``mmam_common.rig.validation.validate_values``)."""

_EXIT_DELAY_S = 0.2
"""Steady time between the end and the shutdown, so reliable delivery can finish."""

_WATCH_PERIOD_S = 0.5
"""Steady-time period of the check for a vanished trigger publisher (exit only)."""


def check_choices(values: dict[str, Any]) -> None:
    """Checks beyond the ranges and choices of :data:`PRBS_PARAMS` (raises ParameterError)."""
    if values["order"] == 1:
        raise ParameterError("order: 1 is not a valid LFSR order; use 2..20 or 0 (automatic)")


class PrbsNode(Node):
    """PRBS command source, answering each plant step (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (tests pass ``context=``).

    Attributes
    ----------
    signal : PrbsSignal
        The excitation.
    finished : bool
        True once the experiment (excitation + zeros) is over.
    published : int
        Commands published so far.

    Raises
    ------
    ParameterError
        On an invalid parameter, naming it.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("prbs", **kwargs)
        v = declare_and_read(self, PRBS_PARAMS)
        check_choices(v)
        self.values = v
        self.period_ns = int(round(v["period_s"] * 1e9))
        n_samples = int(round(v["duration_s"] / v["period_s"]))
        try:
            self.signal = PrbsSignal(v["amplitude"], n_samples, v["bit_steps"], v["order"], v["lfsr_state"])
        except ValueError as exc:
            raise ParameterError(str(exc).replace("initial_state", "lfsr_state")) from None
        self.end_step = n_samples + int(round(v["zeros_after_s"] / v["period_s"]))
        self.t0_ns: int | None = None
        self.finished = False
        self.published = 0
        self._trigger_seen = False
        self._recorder_seen_ns: int | None = None
        self._exit_timer: Timer | None = None
        msg_type, topic = TRIGGERS[v["trigger"]]
        self._trigger_topic = topic
        # COMMAND_QOS is depth 200: a reliable KEEP_LAST writer drops unacknowledged samples
        # once its history is full, and a recorder on a busy machine fell more than 50
        # lockstep steps behind (67 commands lost in an 8 s run at the former depth 50).
        self._pub = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
        self.create_subscription(msg_type, topic, self._on_step, qos.SENSOR_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._watch_timer = self.create_timer(_WATCH_PERIOD_S, self._watch_trigger, clock=self._steady)
        self.endpoint_reporter = EndpointReporter(self)
        self.clock_guard = guard_clock(self)  # /clock rule: docs/reliability.md "Time"
        self.get_logger().info(
            f"prbs: +/-{v['amplitude']:g} V on the {v['channel']}, bit {v['bit_steps']} x {v['period_s'] * 1e3:g} ms, "
            f"order {self.signal.order} (period {self.signal.period_bits} bits), {v['duration_s']:g} s, "
            f"answering {topic}"
        )

    def command_for(self, step: int) -> tuple[float, float]:
        """(coil_voltage, base_voltage) [V] for sample ``step`` (0 outside the excitation)."""
        value = self.signal.value(step)
        return (value, 0.0) if self.values["channel"] == "coil" else (0.0, value)

    def recorder_ready(self) -> bool:
        """True when another node (the recorder) subscribes to the trigger topic and the
        command topic has a second subscriber besides the plant: both streams get recorded."""
        return self.count_subscribers(self._trigger_topic) >= 2 and self.count_subscribers(topics.COMMAND) >= 2

    def _recorder_settled(self) -> bool:
        # Seeing the recorder's subscription in the graph is not yet its match with the
        # plant's publishers (a run lost 1.8 s of encoder samples that way): allow a settle time.
        now = self._steady.now().nanoseconds
        if not self.recorder_ready():
            self._recorder_seen_ns = None
            return False
        if self._recorder_seen_ns is None:
            self._recorder_seen_ns = now
        return now - self._recorder_seen_ns >= self.values["recorder_settle_s"] * 1e9

    def _on_step(self, msg: LvdtStroke | BaseEncoder | PlantState) -> None:
        t_ns = stamp_to_ns(msg.header.stamp)
        self._trigger_seen = True
        if self.t0_ns is None:
            if self.values["wait_for_recorder"] and not self._recorder_settled():
                return  # the plant holds this step and re-publishes it
            self.t0_ns = t_ns
        step = (t_ns - self.t0_ns + self.period_ns // 2) // self.period_ns
        coil, base = self.command_for(step)
        command = ActuatorCommand()
        set_stamp(command.header.stamp, t_ns)
        command.coil_voltage = coil
        command.base_voltage = base
        self._pub.publish(command)
        self.published += 1
        if step >= self.end_step and not self.finished:
            self._finish("experiment over")

    def _watch_trigger(self) -> None:
        if self._trigger_seen and not self.finished and self.count_publishers(self._trigger_topic) == 0:
            self._finish(f"{self._trigger_topic} has no publisher any more")

    def _finish(self, reason: str) -> None:
        self.finished = True
        self.get_logger().info(f"prbs: done ({reason}) after {self.published} commands")
        if self.values["exit_on_done"] and self._exit_timer is None:
            self._exit_timer = self.create_timer(_EXIT_DELAY_S, self._exit, clock=self._steady)

    def _exit(self) -> None:
        assert self._exit_timer is not None  # this is its callback
        self._exit_timer.cancel()
        self.get_logger().info("prbs: exit_on_done: shutting down")
        self.context.try_shutdown()


main = node_script(PrbsNode, "prbs")


if __name__ == "__main__":
    raise SystemExit(main())
