"""A test client of one of the rig's lifecycle nodes: its ``change_state`` / ``get_state``
(:class:`~mmam_common.ros.lifecycle_client.LifecycleClient`), its ``transition_event``s, the
``lifecycle`` status of ``/diagnostics`` and ``mmam/bridge/arm``."""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from rclpy.node import Node
from std_srvs.srv import Trigger

from mmam_common.ros import qos, services, topics
from mmam_common.ros.in_process import InProcessGraph
from mmam_common.ros.lifecycle_client import LifecycleClient

__all__ = ["LifecycleTestClient"]


class LifecycleTestClient(Node):
    """The test's side of the lifecycle node ``target`` (module docstring)."""

    def __init__(self, target: str, **kwargs: Any) -> None:
        super().__init__("lifecycle_test_client", **kwargs)
        self.diagnostics: list[DiagnosticArray] = []
        self.events: list[TransitionEvent] = []
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, qos.STATUS_QOS)
        self.create_subscription(TransitionEvent, f"/{target}/transition_event", self.events.append, 50)
        self.arm_client = self.create_client(Trigger, services.BRIDGE_ARM)
        self.lifecycle = LifecycleClient(self, target)

    def arm(self, graph: InProcessGraph) -> Any:
        """Call ``mmam/bridge/arm``; its response."""
        assert graph.spin_until(self.arm_client.service_is_ready, wall_timeout_s=30)
        future = self.arm_client.call_async(Trigger.Request())
        assert graph.spin_until(future.done, wall_timeout_s=30)
        return future.result()

    def lifecycle_messages(self) -> list[str]:
        """The messages of every ``<node>: lifecycle`` status seen on ``/diagnostics``."""
        return [s.message for d in self.diagnostics for s in d.status if s.name.endswith(": lifecycle")]

    def went_through_error_processing(self) -> bool:
        """A ``transition_event`` from ``errorprocessing`` to ``unconfigured`` was seen."""
        return any(e.start_state.label == "errorprocessing" and e.goal_state.label == "unconfigured"
                   for e in self.events)
