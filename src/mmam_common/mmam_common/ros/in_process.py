"""A graph of nodes in one process: one isolated rclpy context, one executor.

Each :class:`InProcessGraph` owns a private ``rclpy`` context on its own ROS domain, so two
graphs in one machine share no state and see none of each other's traffic. Nodes are created
with ``context=graph.context`` (pass ``**graph.node_kwargs``) and spun by
:meth:`InProcessGraph.spin_until`, which runs the executor until a condition holds, never
sleeping for correctness.

Used by ``impulse_experiment`` (the whole experiment graph in one process); the tests use it
through ``mmam_testing.graph_harness``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import IO, Any

import rclpy
from rclpy.context import Context
from rclpy.node import Node

from mmam_common.ros.domains import DomainLease, claim_domain_id
from mmam_common.ros.executors import make_executor


class InProcessGraph(DomainLease):
    """An isolated rclpy context + one executor (:func:`~mmam_common.ros.executors.make_executor`),
    with a spin-until helper.

    Parameters
    ----------
    domain_id : int, optional
        ROS domain; when omitted, one claimed exclusively with :func:`claim_domain_id`
        (held until :meth:`close`).
    executor : {"events", "single"}, optional
        Executor kind (default: ``MMAM_EXECUTOR``, else the events executor).
    """

    def __init__(self, domain_id: int | None = None, executor: str | None = None) -> None:
        self._domain_lock: IO[str] | None = None
        if domain_id is None:
            domain_id, self._domain_lock = claim_domain_id()
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = make_executor(self.context, executor)
        self.nodes: list[Node] = []

    @property
    def node_kwargs(self) -> dict[str, Any]:
        """Keyword arguments every node of this graph must be built with."""
        return {"context": self.context}

    def add(self, node: Node) -> Node:
        """Add a node to the executor; returns it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node: Node) -> None:
        """Take a node out of the graph and destroy it (e.g. to kill a sensor)."""
        self.executor.remove_node(node)
        self.nodes.remove(node)
        close = getattr(node, "close", None)
        if callable(close):
            close()
        node.destroy_node()

    def spin_once(self, timeout_sec: float = 0.01) -> None:
        """Run at most one ready callback."""
        self.executor.spin_once(timeout_sec=timeout_sec)

    def spin_until(
        self,
        condition: Callable[[], bool],
        *,
        max_callbacks: int = 1_000_000,
        wall_timeout_s: float = 120.0,
    ) -> bool:
        """Spin until ``condition()`` is true.

        The bounds are for safety against a hung graph (a failing test), not for
        correctness: a passing test ends because its condition became true.

        Returns
        -------
        bool
            Whether the condition became true.
        """
        deadline = time.monotonic() + wall_timeout_s
        for _ in range(max_callbacks):
            if condition():
                return True
            if time.monotonic() > deadline:
                break
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def close(self) -> None:
        """Destroy every node and shut the context down."""
        for node in list(self.nodes):
            self.executor.remove_node(node)
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        self.release_domain()
