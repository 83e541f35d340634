"""Message types of the graph's topics, and message classes from a msgtype string (pure lookup).

The recorder subscribes to these without waiting for discovery; any other topic's type is
taken from the ROS graph once a publisher appears.
"""

from __future__ import annotations

import importlib
from typing import cast

from mmam_common.ros import topics

__all__ = ["GRAPH_TOPIC_TYPES", "message_class"]

GRAPH_TOPIC_TYPES: dict[str, str] = {
    topics.CLOCK: "rosgraph_msgs/msg/Clock",
    topics.COMMAND: "mmam_msgs/msg/ActuatorCommand",
    topics.EXTERNAL_FORCE: "mmam_msgs/msg/ExternalForce",
    topics.TRUTH: "mmam_msgs/msg/PlantState",
    topics.SENSOR_LVDT: "mmam_msgs/msg/LvdtStroke",
    topics.SENSOR_ENCODER: "mmam_msgs/msg/BaseEncoder",
    topics.SENSOR_ACCEL: "mmam_msgs/msg/TipAcceleration",
    topics.SENSOR_VISION: "mmam_msgs/msg/VisionPosition",
    topics.ESTIMATE: "mmam_msgs/msg/EndPointEstimate",
    topics.SETPOINT: "mmam_msgs/msg/Setpoint",
    topics.CONTROLLER_STATUS: "mmam_msgs/msg/ControllerStatus",
    topics.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    topics.BEAM: "visualization_msgs/msg/MarkerArray",
}
"""``{topic name as in mmam_common.ros.topics: msgtype}``."""


def message_class(msgtype: str) -> type:
    """The rosidl Python class of ``package/msg/Name`` (imports ``package.msg``).

    Raises
    ------
    ValueError
        If the name is malformed or the package/type is not installed.
    """
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"bad message type {msgtype!r}; expected 'package/msg/Name'")
    try:
        module = importlib.import_module(f"{parts[0]}.msg")
        return cast(type, getattr(module, parts[2]))
    except (ImportError, AttributeError):
        raise ValueError(f"message type {msgtype!r} is not installed (no {parts[0]}.msg.{parts[2]})") from None
