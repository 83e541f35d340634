"""rosbag2 ``metadata.yaml`` (format version 9) and offered-QoS descriptions.

Pure module (no rclpy). ``ros2 bag info`` (Jazzy) and rosbags' readers read the file this
module writes; the field set is rosbag2's ``rosbag2_storage::BagMetadata`` version 9.
"""

from __future__ import annotations

import dataclasses
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import yaml

__all__ = [
    "METADATA_FILE",
    "METADATA_VERSION",
    "ROS_DISTRO",
    "TopicRecord",
    "FileRecord",
    "qos_dicts",
    "qos_yaml",
    "build_metadata",
    "write_metadata_file",
    "metadata_yaml_text",
]

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
# rosbag2 writes "infinite" durations (rmw's RMW_DURATION_INFINITE) as this sec/nsec pair.
_INFINITE = {"sec": 9223372036, "nsec": 854775807}


@dataclasses.dataclass
class TopicRecord:
    """One topic of a bag, as the writer and ``metadata.yaml`` know it.

    Attributes
    ----------
    topic : str
        Topic name as recorded (fully qualified, e.g. ``/mmam/accel``).
    msgtype : str
        ``package/msg/Name``.
    type_hash : str
        ``RIHS01_...`` type description hash.
    offered_qos : list of dict
        Offered QoS profiles in the version-9 dict form (:func:`qos_dicts`).
    message_count : int
        Messages written so far.
    serialization_format : str
        Always ``cdr`` here.
    """

    topic: str
    msgtype: str
    type_hash: str
    offered_qos: list[dict[str, Any]]
    message_count: int = 0
    serialization_format: str = "cdr"


@dataclasses.dataclass
class FileRecord:
    """One storage file of a bag (an entry of ``metadata.yaml``'s ``files``).

    Attributes
    ----------
    path : str
        The file's name, relative to the bag directory (``<bag>_<i>.mcap``).
    start_ns, end_ns : int
        Earliest and latest record time [ns] of its messages (0 when it has none).
    message_count : int
    """

    path: str
    start_ns: int = 0
    end_ns: int = 0
    message_count: int = 0

    def add(self, timestamp_ns: int) -> None:
        """Count one message recorded at ``timestamp_ns``."""
        self.start_ns = timestamp_ns if not self.message_count else min(self.start_ns, timestamp_ns)
        self.end_ns = timestamp_ns if not self.message_count else max(self.end_ns, timestamp_ns)
        self.message_count += 1

    def entry(self) -> dict[str, Any]:
        """The ``files`` entry of ``metadata.yaml``."""
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": self.start_ns if self.message_count else 0},
            "duration": {"nanoseconds": max(0, self.end_ns - self.start_ns) if self.message_count else 0},
            "message_count": self.message_count,
        }


def _duration_dict(duration: Any) -> dict[str, int]:
    nanoseconds = getattr(duration, "nanoseconds", None)
    if nanoseconds is None or nanoseconds <= 0:
        return dict(_INFINITE)
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _policy_name(policy: Any, default: str) -> str:
    if policy is None:
        return default
    if isinstance(policy, str):
        return policy.lower()
    name = getattr(policy, "name", None)
    return name.lower() if isinstance(name, str) else default


def qos_dicts(qos: Any = None) -> list[dict[str, Any]]:
    """Offered QoS profiles in rosbag2's version-9 form.

    Parameters
    ----------
    qos : None, Mapping, sequence of Mapping, or QoS-profile-like object
        ``None``: reliable, keep-last 200, volatile (the graph's sensor QoS). A mapping or a
        list of mappings is taken as already in the v9 form. Anything else is read through
        the attributes of an ``rclpy.qos.QoSProfile`` (``history``, ``depth``,
        ``reliability``, ``durability``, ``deadline``, ``lifespan``, ``liveliness``,
        ``liveliness_lease_duration``, ``avoid_ros_namespace_conventions``).

    Returns
    -------
    list of dict
    """
    if isinstance(qos, Mapping):
        return [dict(qos)]
    if isinstance(qos, Sequence) and not isinstance(qos, str):
        return [dict(item) for item in qos]
    return [
        {
            "history": _policy_name(getattr(qos, "history", None), "keep_last"),
            "depth": int(getattr(qos, "depth", 200) or 0),
            "reliability": _policy_name(getattr(qos, "reliability", None), "reliable"),
            "durability": _policy_name(getattr(qos, "durability", None), "volatile"),
            "deadline": _duration_dict(getattr(qos, "deadline", None)),
            "lifespan": _duration_dict(getattr(qos, "lifespan", None)),
            "liveliness": _policy_name(getattr(qos, "liveliness", None), "automatic"),
            "liveliness_lease_duration": _duration_dict(getattr(qos, "liveliness_lease_duration", None)),
            "avoid_ros_namespace_conventions": bool(getattr(qos, "avoid_ros_namespace_conventions", False)),
        }
    ]


def qos_yaml(profiles: list[dict[str, Any]]) -> str:
    """The YAML string form of offered QoS profiles (MCAP channel metadata, sqlite3 topics)."""
    return cast(str, yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip())


def build_metadata(
    *,
    storage_identifier: str,
    file_name: str | None = None,
    topics: Sequence[TopicRecord],
    start_ns: int,
    end_ns: int,
    custom_data: Mapping[str, str] | None = None,
    files: Sequence[FileRecord] | None = None,
) -> dict[str, Any]:
    """The ``metadata.yaml`` document of a bag (one storage file, or several of a split bag).

    Parameters
    ----------
    storage_identifier : {"mcap", "sqlite3"}
    file_name : str, optional
        A single-file bag's storage file name, relative to the bag directory (its entry holds
        every message); give either this or ``files``.
    topics : sequence of TopicRecord
        With their message counts.
    start_ns, end_ns : int
        Earliest and latest message timestamp [ns]; ignored when there is no message.
    custom_data : mapping of str to str, optional
    files : sequence of FileRecord, optional
        The storage files in order, with their own counts and times (a split bag).

    Returns
    -------
    dict
        ``{"rosbag2_bagfile_information": {...}}``.
    """
    count = sum(t.message_count for t in topics)
    start = int(start_ns) if count else 0
    duration = max(0, int(end_ns) - int(start_ns)) if count else 0
    if (file_name is None) == (files is None):
        raise ValueError("build_metadata: give either file_name or files")
    if files is None:
        files = [FileRecord(str(file_name), start, start + duration, count)]
    info = {
        "version": METADATA_VERSION,
        "storage_identifier": storage_identifier,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.topic,
                    "type": t.msgtype,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": t.offered_qos,
                    "type_description_hash": t.type_hash,
                },
                "message_count": t.message_count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [f.entry() for f in files],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }
    return {"rosbag2_bagfile_information": info}


def metadata_yaml_text(document: Mapping[str, Any]) -> str:
    """YAML text of a metadata document (block style, field order kept)."""
    stream = io.StringIO()
    yaml.safe_dump(dict(document), stream, default_flow_style=False, sort_keys=False)
    return stream.getvalue()


def write_metadata_file(bag_dir: str | os.PathLike[str], document: Mapping[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file + rename + fsync); returns its path."""
    target = Path(bag_dir) / METADATA_FILE
    temporary = target.with_suffix(".yaml.tmp")
    with open(temporary, "w", encoding="utf-8") as stream:
        stream.write(metadata_yaml_text(document))
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, target)
    return target
