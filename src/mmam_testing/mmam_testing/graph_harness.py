"""The graph tests' harness: an :class:`~mmam_common.ros.in_process.InProcessGraph` on a test domain.

A :class:`GraphHarness` claims one of the test domains 1-100 exclusively
(:func:`mmam_common.ros.domains.claim_domain_id`), so two pytest processes never share one, and
adds the waits the tests use. Tests get one through the ``graph`` fixture
(:mod:`mmam_testing.pytest_fixtures`, loaded by pytest.ini).
"""

from __future__ import annotations

from typing import Any

from rclpy.client import Client
from rclpy.publisher import Publisher

from mmam_common.ros.domains import DOMAIN_LOCK_DIR, claim_domain_id, next_domain_id
from mmam_common.ros.in_process import InProcessGraph

__all__ = ["DOMAIN_LOCK_DIR", "GraphHarness", "claim_domain_id", "next_domain_id"]


class GraphHarness(InProcessGraph):
    """An isolated graph for one test (see :class:`~mmam_common.ros.in_process.InProcessGraph`)."""

    def wait_for_discovery(self, publisher: Publisher, count: int = 1, wall_timeout_s: float = 20.0) -> bool:
        """Spin until ``publisher`` has at least ``count`` matched subscriptions."""
        return self.spin_until(
            lambda: publisher.get_subscription_count() >= count, wall_timeout_s=wall_timeout_s
        )

    def call(self, client: Client, request: Any = None, wall_timeout_s: float = 30.0) -> Any:
        """Call the service of ``client`` (``request``, default an empty request of its type) and
        spin until the response is in; return it. Asserts that the service appears and answers."""
        assert self.spin_until(client.service_is_ready, wall_timeout_s=wall_timeout_s), f"{client.srv_name}: no service"
        srv_type: Any = client.srv_type  # a generated service class (rclpy types it as a protocol)
        future = client.call_async(srv_type.Request() if request is None else request)
        assert self.spin_until(future.done, wall_timeout_s=wall_timeout_s), f"{client.srv_name}: no response"
        return future.result()
