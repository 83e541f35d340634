"""The rosbags type store of the MMAM graph: ROS 2 Jazzy types plus every ``mmam_msgs`` message.

Pure module (no rclpy). The ``.msg`` files are found through the ament index
(``<prefix>/share/mmam_msgs/msg/*.msg`` for each prefix of ``AMENT_PREFIX_PATH``), falling
back to ``src/mmam_msgs/msg`` of the source tree, so the same definitions serve the recorder,
the reader and offline tools.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rosbags.typesys import Stores, get_types_from_msg
from rosbags.typesys import get_typestore as _rosbags_typestore
from rosbags.typesys.store import Typestore

from mmam_bag.errors import BagError

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict

__all__ = ["get_typestore", "stamped_header", "message_definition", "type_hash", "mmam_msg_dir", "TypestoreError"]

MMAM_PACKAGE = "mmam_msgs"


class TypestoreError(BagError, LookupError):
    """A message type is unknown to the type store (the message names it)."""


def mmam_msg_dir() -> Path:
    """The folder holding ``mmam_msgs``'s ``.msg`` files.

    Returns
    -------
    Path
        ``<prefix>/share/mmam_msgs/msg`` of the first ament prefix that has it, else the
        source tree's ``src/mmam_msgs/msg``.

    Raises
    ------
    TypestoreError
        If neither exists.
    """
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidate = Path(prefix) / "share" / MMAM_PACKAGE / "msg"
            if any(candidate.glob("*.msg")):
                return candidate
    for parent in Path(__file__).resolve().parents:
        candidate = parent / "src" / MMAM_PACKAGE / "msg"
        if any(candidate.glob("*.msg")):
            return candidate
    raise TypestoreError(
        f"cannot find the {MMAM_PACKAGE} .msg files (no share/{MMAM_PACKAGE}/msg on "
        "AMENT_PREFIX_PATH and no src/mmam_msgs/msg in the source tree)"
    )


@functools.lru_cache(maxsize=1)
def get_typestore() -> Typestore:
    """The ROS 2 Jazzy type store with every ``mmam_msgs/msg/*`` type registered (cached).

    Returns
    -------
    rosbags.typesys.store.Typestore
    """
    store = _rosbags_typestore(Stores.ROS2_JAZZY)
    types: Typesdict = {}
    for path in sorted(mmam_msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{MMAM_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def stamped_header(stamp_ns: int, frame_id: str = "") -> Any:
    """A rosbags ``std_msgs/msg/Header`` of the type store, stamped ``stamp_ns``.

    Parameters
    ----------
    stamp_ns : int
        The stamp [ns]; ``sec, nanosec = divmod(stamp_ns, 10**9)`` (``0 <= nanosec < 10**9``).
    frame_id : str
        The header's frame.
    """
    types = get_typestore().types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return types["std_msgs/msg/Header"](types["builtin_interfaces/msg/Time"](sec, nanosec), frame_id)


def _check_known(msgtype: str) -> Typestore:
    store = get_typestore()
    if msgtype not in store.fielddefs:
        raise TypestoreError(
            f"unknown message type {msgtype!r} (expected 'package/msg/Name', e.g. "
            "'mmam_msgs/msg/TipAcceleration')"
        )
    return store


@functools.lru_cache(maxsize=256)
def message_definition(msgtype: str) -> str:
    """The full ``ros2msg`` definition text of ``msgtype``, dependencies included.

    The format is rosbag2's: the type's own fields, then for each dependency a line of 80
    ``=``, ``MSG: <pkg>/<Name>`` and its fields (e.g. ``std_msgs/Header`` and
    ``builtin_interfaces/Time``). It is what MCAP schemas (encoding ``ros2msg``) and the
    sqlite3 ``message_definitions`` table hold.

    Parameters
    ----------
    msgtype : str
        Like ``"mmam_msgs/msg/PlantState"``.

    Raises
    ------
    TypestoreError
        If the type is unknown.
    """
    store = _check_known(msgtype)
    text, _md5 = store.generate_msgdef(msgtype, ros_version=2)
    return text


@functools.lru_cache(maxsize=256)
def type_hash(msgtype: str) -> str:
    """The ROS 2 type description hash (``RIHS01_<sha256>``) of ``msgtype``.

    Raises
    ------
    TypestoreError
        If the type is unknown.
    """
    return _check_known(msgtype).hash_rihs01(msgtype)
