"""Node side of the start-up handshake (:mod:`mmam_common.ros.readiness`).

:class:`EndpointReporter` looks at its node's publishers and subscriptions on a steady timer
and publishes a ``mmam_msgs/NodeEndpoints`` report on ``mmam/graph/endpoints`` whenever a
matched count changes, and once a second anyway (latched: transient local). Every graph node creates one at the end of
its constructor; the plant also listens to the reports (:class:`ReadinessMonitor`).
"""

from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from mmam_common.ros import qos, topics
from mmam_common.ros.readiness import IGNORED_TOPICS, Endpoint, NodeReport
from mmam_msgs.msg import NodeEndpoints

__all__ = ["EndpointReporter", "ReadinessMonitor", "REPORT_PERIOD_S"]

REPORT_PERIOD_S = 0.05
"""How often matched counts are looked at [s]: the handshake adds at most this to start-up."""

REFRESH_PERIOD_S = 1.0
"""An unchanged report is published again after this long [s], so that a report lost on the
way (the handshake must not hang on one message) is made good."""


def node_report(node: Node, *, exclude: tuple[str, ...] = ()) -> NodeReport:
    """The node's data endpoints and their matched counts now."""
    skip = IGNORED_TOPICS | {node.resolve_topic_name(topics.GRAPH_ENDPOINTS)} | set(exclude)
    endpoints = [Endpoint(p.topic_name, True, p.get_subscription_count())
                 for p in node.publishers if p.topic_name not in skip]
    endpoints += [Endpoint(s.topic_name, False, s.get_publisher_count())
                  for s in node.subscriptions if s.topic_name not in skip]
    return NodeReport(node.get_name(), tuple(sorted(endpoints, key=lambda e: (e.topic, not e.is_publisher))))


def report_message(report: NodeReport) -> NodeEndpoints:
    """The NodeEndpoints message of a report."""
    msg = NodeEndpoints()
    msg.node = report.node
    msg.topics = [e.topic for e in report.endpoints]
    msg.is_publisher = [e.is_publisher for e in report.endpoints]
    msg.matched = [int(e.matched) for e in report.endpoints]
    return msg


def report_from_message(msg: NodeEndpoints) -> NodeReport | None:
    """The report a NodeEndpoints message carries; None if its arrays disagree in length."""
    if not (len(msg.topics) == len(msg.is_publisher) == len(msg.matched)) or not msg.node:
        return None
    return NodeReport(msg.node, tuple(Endpoint(t, bool(p), int(m))
                                      for t, p, m in zip(msg.topics, msg.is_publisher, msg.matched)))


class EndpointReporter:
    """Publishes its node's :class:`NodeReport` whenever it changes (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node to report on (its endpoints are read at every tick, so endpoints created
        later are reported too).
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._last: NodeReport | None = None
        self._last_sent_ns = 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._publisher = node.create_publisher(NodeEndpoints, topics.GRAPH_ENDPOINTS, qos.READINESS_QOS)
        self._timer = node.create_timer(REPORT_PERIOD_S, self.tick, clock=self._steady)
        self.tick()

    def tick(self) -> None:
        """Publish the report if it changed since the last one (or is due for a refresh)."""
        report = node_report(self._node)
        now = self._steady.now()
        if report == self._last and now.nanoseconds - self._last_sent_ns < REFRESH_PERIOD_S * 1e9:
            return
        self._last = report
        self._last_sent_ns = now.nanoseconds
        msg = report_message(report)
        msg.header.stamp = now.to_msg()
        self._publisher.publish(msg)


class ReadinessMonitor:
    """Collects the reports of the graph (the plant's side of the handshake).

    Parameters
    ----------
    node : rclpy.node.Node
        The node that waits (its own endpoints count as a report).
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self.reports: dict[str, NodeReport] = {}
        self.bad_reports = 0
        node.create_subscription(NodeEndpoints, topics.GRAPH_ENDPOINTS, self._on_report, qos.READINESS_READER_QOS)

    def _on_report(self, msg: NodeEndpoints) -> None:
        report = report_from_message(msg)
        if report is None:
            self.bad_reports += 1
            return
        self.reports[report.node] = report

    def current_reports(self) -> dict[str, NodeReport]:
        """The latest report of every node, this node's own (read now) included."""
        return {**self.reports, self._node.get_name(): node_report(self._node)}
