"""Start-up handshake of the lockstep graph: step 0 only once every endpoint has matched.

Pure module (no rclpy). In a multi-process graph, DDS discovery takes 0.1-2 s per pair of
endpoints and finishes in no fixed order. A reliable, volatile publisher drops what it
publishes before it has matched a subscription: a bag was found whose first 0.9 s of
commands were missing although the plant had waited for *its own* subscribers. The rule here
covers every pair of the graph:

* every node reports its data endpoints and their matched-peer counts on
  ``mmam/graph/endpoints`` (:class:`NodeReport`, sent by ``mmam_common.ros.endpoint_reporter``);
* the plant starts stepping when every node of its ``wait_for_nodes`` list has reported and,
  for every topic, each publisher has matched every subscription the reports (and the plant's
  own endpoints) hold on that topic, and each subscription every publisher
  (:func:`unmatched_endpoints` returns nothing).

Matched counts come from both sides (``Publisher.get_subscription_count``,
``Subscription.get_publisher_count``) because a reliable writer delivers to a reader only once
both have matched each other.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

__all__ = ["Endpoint", "NodeReport", "unmatched_endpoints", "parse_node_list"]

IGNORED_TOPICS = frozenset(("/rosout", "/parameter_events", "/clock"))
"""Infrastructure topics not part of the handshake (``/clock`` is the plant's own output,
and a node's time source subscribes to it outside its own endpoint list)."""


@dataclasses.dataclass(frozen=True)
class Endpoint:
    """One publisher or subscription of a node.

    Attributes
    ----------
    topic : str
        Fully qualified topic name.
    is_publisher : bool
        True for a publisher.
    matched : int
        Peers matched (subscriptions for a publisher, publishers for a subscription).
    """

    topic: str
    is_publisher: bool
    matched: int


@dataclasses.dataclass(frozen=True)
class NodeReport:
    """What one node reported: its name and its endpoints."""

    node: str
    endpoints: tuple[Endpoint, ...]


def parse_node_list(text: str) -> tuple[str, ...]:
    """Node names from a comma-separated parameter value ("" -> no node); duplicates kept once."""
    names: list[str] = []
    for part in text.split(","):
        name = part.strip().lstrip("/")
        if name and name not in names:
            names.append(name)
    return tuple(names)


def unmatched_endpoints(reports: Mapping[str, NodeReport], expected_nodes: Iterable[str]) -> list[str]:
    """Why the graph is not ready yet; an empty list means ready.

    Parameters
    ----------
    reports : mapping of str to NodeReport
        The latest report of each node (the plant's own included), by node name.
    expected_nodes : iterable of str
        Nodes that must have reported.

    Returns
    -------
    list of str
        One line per missing node or short endpoint, e.g.
        ``"controller: publisher /mmam/command matched 1 of 2 subscriptions"``.
    """
    reasons = [f"{name}: no report yet" for name in expected_nodes if name not in reports]
    publishers: dict[str, int] = {}
    subscriptions: dict[str, int] = {}
    for report in reports.values():
        for endpoint in report.endpoints:
            if endpoint.topic in IGNORED_TOPICS:
                continue
            side = publishers if endpoint.is_publisher else subscriptions
            side[endpoint.topic] = side.get(endpoint.topic, 0) + 1
    for name in sorted(reports):
        for endpoint in reports[name].endpoints:
            if endpoint.topic in IGNORED_TOPICS:
                continue
            if endpoint.is_publisher:
                needed, role, peers = subscriptions.get(endpoint.topic, 0), "publisher", "subscriptions"
            else:
                needed, role, peers = publishers.get(endpoint.topic, 0), "subscription", "publishers"
            if endpoint.matched < needed:
                reasons.append(f"{name}: {role} {endpoint.topic} matched {endpoint.matched} of {needed} {peers}")
    return reasons
