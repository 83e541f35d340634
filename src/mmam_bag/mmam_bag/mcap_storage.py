"""Reading one MCAP storage file of a rosbag2 bag (pure, no rclpy): the intact messages of its
chunks (:mod:`mmam_bag.mcap_scan` checks every CRC) and what is wrong with it.
:mod:`mmam_bag.reader` puts the files of a bag together and checks what is common to both storages.
"""

from __future__ import annotations

from pathlib import Path
from typing import TypeAlias

from mmam_bag.errors import BagError
from mmam_bag.mcap_scan import McapScan, scan_mcap

__all__ = ["StoredMessage", "read_mcap_storage"]

StoredMessage: TypeAlias = tuple[int, str, str, bytes]
"""One message as a storage file holds it: (record time [ns], topic, msgtype, CDR bytes)."""


def read_mcap_storage(file: Path, topics: dict[str, str], problems: list[str]) -> tuple[list[StoredMessage], bool]:
    """The messages of one MCAP storage file whose CRCs hold, in file order, and whether it was
    closed (has its footer). Adds ``{topic: msgtype}`` of its ros2 CDR channels to ``topics`` and
    what is wrong to ``problems`` (each naming the file); a file it cannot open raises BagError."""
    out: list[StoredMessage] = []
    try:
        scan: McapScan = scan_mcap(file)
    except OSError as exc:
        raise BagError(f"{file}: cannot read: {exc.strerror}") from None
    problems.extend(f"{file}: {text}" for text in scan.problems)
    if scan.profile and scan.profile != "ros2":
        problems.append(f"{file}: MCAP profile is {scan.profile!r}, not ros2")
    names = {}
    for channel in scan.channels.values():
        schema = scan.schemas.get(channel.schema_id)
        if schema is None or channel.message_encoding != "cdr":
            problems.append(f"{file}: channel {channel.topic} has no ros2 schema or is not CDR; skipped")
            continue
        topics.setdefault(channel.topic, schema.name)
        names[channel.id] = (channel.topic, schema.name)
    for channel_id, log_time, payload in scan.messages:
        if channel_id in names:
            topic, msgtype = names[channel_id]
            out.append((log_time, topic, msgtype, payload))
    return out, scan.has_footer
