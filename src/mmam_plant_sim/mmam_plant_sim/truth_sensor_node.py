"""The common part of the sensor nodes that sample the plant's truth stream (``accelerometer``,
``vision``): parameters, the time rule on the truth stamps, counters and publishing.

Each truth message's stamp goes through :class:`mmam_plant_sim.lockstep.StampFilter` (the time
rule of :mod:`mmam_common.rig.time_rule`, and a non-finite value refused): a new stamp is
sampled (:meth:`TruthSensorNode._sample`), a repeated one (the plant re-sent a lockstep step) is
handed to :meth:`TruthSensorNode._on_duplicate`, anything else is ignored, counted and warned
about (throttled).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node

from mmam_common.rig.stamps import stamp_to_ns
from mmam_common.rig.validation import ParamSpec
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.ros_params import apply_or_refuse, declare_and_read
from mmam_msgs.msg import PlantState
from mmam_plant_sim.lockstep import StampFilter, StampVerdict, check_period

__all__ = ["TruthSensorNode"]


class TruthSensorNode(Node):
    """A sensor on ``mmam/truth``; see the module docstring.

    Parameters
    ----------
    name : str
        The node's name.
    params : tuple of ParamSpec
        Its ROS parameters (``period_s`` among them: the plant period T [s]).
    message_type : type
        The message it publishes.
    topic : str
        Where it publishes.
    truth_field : str
        The ``PlantState`` field it samples (the time rule refuses a non-finite one).
    **kwargs
        Passed to ``rclpy.node.Node`` (tests pass ``context=``).

    Attributes
    ----------
    values : dict
        The validated parameters.
    period_ns : int
        The plant period T [ns].
    published : int
        Messages published.
    ignored : int
        Truth messages ignored (stamp older than the last one, or non-finite value).
    """

    def __init__(self, name: str, params: tuple[ParamSpec, ...], message_type: type, topic: str,
                 truth_field: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.log_throttled = ThrottledLog(self.get_logger())
        self.values = declare_and_read(self, params)
        self.period_ns = check_period(self.values["period_s"])
        self.filter = StampFilter(self.period_ns)
        self.clock_guard = guard_clock(self)
        self.published = 0
        self.ignored = 0
        self._params = params
        self._truth_field = truth_field
        self._pub = self.create_publisher(message_type, topic, qos.SENSOR_QOS)
        self.create_subscription(PlantState, topics.TRUTH, self._on_truth, qos.SENSOR_QOS)
        self.endpoint_reporter = EndpointReporter(self)

    def _changeable(self, setters: dict[str, Callable[[Any], None]]) -> None:
        """The parameters that can change at run time and how; every other one is refused."""
        apply_or_refuse(self, self._params, self.values, setters)

    def _on_truth(self, truth: PlantState) -> None:
        t_ns = stamp_to_ns(truth.header.stamp)
        verdict = self.filter.check(t_ns, getattr(truth, self._truth_field))
        if verdict is StampVerdict.DUPLICATE:
            self._on_duplicate(t_ns)
            return
        if verdict is not StampVerdict.NEW:
            self.ignored += 1
            self.log_throttled("warning", f"truth stamped {t_ns} ns ignored ({verdict.value})", 1.0)
            return
        self._sample(truth, t_ns)

    def _publish(self, msg: Any) -> None:
        self._pub.publish(msg)
        self.published += 1

    def _on_duplicate(self, t_ns: int) -> None:
        """A truth stamp seen before (the plant re-sent a step): nothing by default."""

    def _sample(self, truth: PlantState, t_ns: int) -> None:
        """A new truth message stamped ``t_ns`` [ns]."""
        raise NotImplementedError
