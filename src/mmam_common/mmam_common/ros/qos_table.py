"""Every topic of the graph with its endpoints and their QoS, declared once.

:data:`ENDPOINTS` says, for each topic, which node publishes or subscribes with which named
profile of :mod:`mmam_common.ros.qos`. :func:`markdown` makes the table of docs/interfaces.md
("Topics and QoS", between ``reproduce:topic_qos`` markers: ``scripts/reproduce.sh
topic_qos`` writes it, the suite checks it). ``test/faults/test_qos_graph.py`` starts the nodes in
one process and checks the declaration against the real graph (every endpoint there, with
these profiles, and nothing undeclared) and that every publisher/subscriber pair is
compatible (``rclpy.qos.qos_check_compatible``).

Run ``python -m mmam_common.ros.qos_table`` to print the table.
"""

from __future__ import annotations

import dataclasses

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mmam_common.ros import qos, topics

__all__ = ["ENDPOINTS", "PROFILES", "TOPIC_TYPES", "Endpoint", "markdown", "profile"]

TIME_SOURCE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
"""rclpy's own ``/clock`` subscription (``rclpy.time_source``) in every node with ``use_sim_time``."""

PROFILES: dict[str, QoSProfile] = {
    "SENSOR_QOS": qos.SENSOR_QOS,
    "COMMAND_QOS": qos.COMMAND_QOS,
    "SETPOINT_QOS": qos.SETPOINT_QOS,
    "STATUS_QOS": qos.STATUS_QOS,
    "CLOCK_QOS": qos.CLOCK_QOS,
    "RECORDER_QOS": qos.RECORDER_QOS,
    "READINESS_QOS": qos.READINESS_QOS,
    "READINESS_READER_QOS": qos.READINESS_READER_QOS,
    "time source (rclpy)": TIME_SOURCE_QOS,
}
"""Profile name (as in :mod:`mmam_common.ros.qos`) -> profile."""


@dataclasses.dataclass(frozen=True)
class Endpoint:
    """One node's publisher or subscription on a topic.

    Attributes
    ----------
    node : str
        The node's default name (``*`` for "every graph node").
    role : str
        ``publisher`` or ``subscriber``.
    profile : str
        A key of :data:`PROFILES`.
    when : str
        The condition under which the endpoint exists ("" = always).
    """

    node: str
    role: str
    profile: str
    when: str = ""


def _pub(node: str, name: str, when: str = "") -> Endpoint:
    return Endpoint(node, "publisher", name, when)


def _sub(node: str, name: str, when: str = "") -> Endpoint:
    return Endpoint(node, "subscriber", name, when)


_RECORDED = _sub("recorder", "RECORDER_QOS")
_PLAYED = _pub("player", "SENSOR_QOS", "when in the bag")

TOPIC_TYPES: dict[str, str] = {
    topics.CLOCK: "rosgraph_msgs/Clock",
    topics.TRUTH: "mmam_msgs/PlantState",
    topics.SENSOR_LVDT: "mmam_msgs/LvdtStroke",
    topics.SENSOR_ENCODER: "mmam_msgs/BaseEncoder",
    topics.SENSOR_ACCEL: "mmam_msgs/TipAcceleration",
    topics.SENSOR_VISION: "mmam_msgs/VisionPosition",
    topics.COMMAND: "mmam_msgs/ActuatorCommand",
    topics.EXTERNAL_FORCE: "mmam_msgs/ExternalForce",
    topics.ESTIMATE: "mmam_msgs/EndPointEstimate",
    topics.SETPOINT: "mmam_msgs/Setpoint",
    topics.CONTROLLER_STATUS: "mmam_msgs/ControllerStatus",
    topics.GRAPH_ENDPOINTS: "mmam_msgs/NodeEndpoints",
    topics.DIAGNOSTICS: "diagnostic_msgs/DiagnosticArray",
    topics.BEAM: "visualization_msgs/MarkerArray",
}

ENDPOINTS: dict[str, tuple[Endpoint, ...]] = {
    topics.CLOCK: (
        _pub("plant", "CLOCK_QOS", "clocks lockstep, free_run"),
        _pub("player", "CLOCK_QOS", "publish_clock"),
        _sub("*", "time source (rclpy)", "use_sim_time"),
        _sub("recorder", "RECORDER_QOS", "include_clock"),
    ),
    topics.TRUTH: (
        _pub("plant", "SENSOR_QOS"), _PLAYED,
        _sub("accelerometer", "SENSOR_QOS"), _sub("vision", "SENSOR_QOS"),
        _sub("prbs", "SENSOR_QOS", "trigger truth"), _sub("beam_view", "SENSOR_QOS"), _RECORDED,
    ),
    topics.SENSOR_LVDT: (
        _pub("plant", "SENSOR_QOS"), _PLAYED,
        _sub("controller", "SENSOR_QOS"), _sub("prbs", "SENSOR_QOS", "trigger lvdt"), _RECORDED,
    ),
    topics.SENSOR_ENCODER: (
        _pub("plant", "SENSOR_QOS"), _PLAYED,
        _sub("controller", "SENSOR_QOS"), _sub("prbs", "SENSOR_QOS", "trigger encoder"), _RECORDED,
    ),
    topics.SENSOR_ACCEL: (_pub("accelerometer", "SENSOR_QOS"), _PLAYED, _sub("estimator", "SENSOR_QOS"), _RECORDED),
    topics.SENSOR_VISION: (_pub("vision", "SENSOR_QOS"), _PLAYED, _sub("estimator", "SENSOR_QOS"),
                           _sub("beam_view", "SENSOR_QOS"), _RECORDED),
    topics.COMMAND: (
        _pub("controller", "COMMAND_QOS"), _pub("prbs", "COMMAND_QOS"), _pub("player", "COMMAND_QOS", "when in the bag"),
        _sub("plant", "COMMAND_QOS"), _RECORDED,
    ),
    topics.EXTERNAL_FORCE: (
        _pub("player", "COMMAND_QOS", "when in the bag"), _sub("plant", "COMMAND_QOS"), _RECORDED,
    ),
    topics.ESTIMATE: (
        _pub("estimator", "SENSOR_QOS"), _PLAYED,
        _sub("controller", "SENSOR_QOS"), _sub("player", "SENSOR_QOS", "lockstep ack"), _RECORDED,
    ),
    topics.SETPOINT: (
        _pub("setpoint source", "SETPOINT_QOS", "an application, step_experiment --graph, tests"),
        _sub("controller", "SETPOINT_QOS"), _RECORDED,
    ),
    topics.CONTROLLER_STATUS: (
        _pub("controller", "STATUS_QOS"), _pub("player", "STATUS_QOS", "when in the bag"),
        _sub("beam_view", "STATUS_QOS"), _RECORDED,
    ),
    topics.BEAM: (
        _pub("beam_view", "STATUS_QOS"), _pub("player", "STATUS_QOS", "when in the bag"),
        _sub("recorder", "RECORDER_QOS", "when in topics (run_graph --record-beam)"),
    ),
    topics.GRAPH_ENDPOINTS: (
        _pub("*", "READINESS_QOS", "every node but plant and player"), _sub("plant", "READINESS_READER_QOS", "wait_for_nodes"),
    ),
    topics.DIAGNOSTICS: (
        _pub("plant", "STATUS_QOS"), _pub("estimator", "STATUS_QOS"),
        _pub("player", "STATUS_QOS", "when in the bag"), _sub("recorder", "RECORDER_QOS", "when in topics"),
    ),
}
"""``{topic: endpoints}``: the graph's topics (names as in :mod:`mmam_common.ros.topics`)."""


def profile(name: str) -> QoSProfile:
    """The profile named ``name`` (a key of :data:`PROFILES`)."""
    return PROFILES[name]


def _deadline(value: Duration | None) -> str:
    """A deadline as printed: ``none`` for rmw's default (0 = no deadline, or the infinite one)."""
    nanoseconds = 0 if value is None else int(value.nanoseconds)
    return "none" if nanoseconds <= 0 or nanoseconds >= 2**63 - 1 else f"{nanoseconds / 1e9:g} s"


def describe(profile_: QoSProfile) -> tuple[str, str, str, str]:
    """(reliability, durability, history and depth, deadline) as printed in the table."""
    reliability = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best effort"}
    durability = {DurabilityPolicy.VOLATILE: "volatile", DurabilityPolicy.TRANSIENT_LOCAL: "transient local"}
    history = "keep all" if profile_.history == HistoryPolicy.KEEP_ALL else f"keep last {profile_.depth}"
    return (reliability.get(profile_.reliability, str(profile_.reliability)),
            durability.get(profile_.durability, str(profile_.durability)), history, _deadline(profile_.deadline))


def markdown() -> str:
    """The topic/QoS table: one row per topic and profile, the endpoints using it."""
    lines = [
        "| topic | type | profile | publishers | subscribers | reliability | durability | history | deadline |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for topic, endpoints in ENDPOINTS.items():
        names = list(dict.fromkeys(e.profile for e in endpoints))
        for name in names:
            who = {role: ", ".join(f"{e.node} ({e.when})" if e.when else e.node
                                   for e in endpoints if e.profile == name and e.role == role) or "-"
                   for role in ("publisher", "subscriber")}
            cells = describe(profile(name))
            lines.append(f"| `{topic}` | {TOPIC_TYPES[topic]} | `{name}` | {who['publisher']} | {who['subscriber']} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown(), end="")
