"""The header stamp of a recorded message, read straight from its CDR bytes (pure, no rclpy).

Plain CDR puts the stamp's ``int32 sec, uint32 nanosec`` right after the 4-byte encapsulation
header when the message's first field is ``std_msgs/Header``; reading them there costs no
deserialisation, which the completeness check of a long bag would spend most of its time on.
"""

from __future__ import annotations

import functools
import struct
from typing import Any, cast

from mmam_bag.typestore import get_typestore

__all__ = ["header_stamp_ns"]


@functools.cache
def _header_is_first_field(msgtype: str) -> bool:
    fielddef = get_typestore().fielddefs.get(msgtype)
    return bool(fielddef and fielddef[1] and fielddef[1][0][0] == "header")


_CDR_BYTE_ORDER = {b"\x00\x00": ">", b"\x00\x01": "<"}


def header_stamp_ns(msgtype: str, rawdata: bytes, message: Any = None) -> int:
    """The ``header.stamp`` [ns] of a CDR message whose first field is ``std_msgs/Header``.

    Read straight from the bytes (plain CDR: the stamp's ``int32 sec, uint32 nanosec`` follow
    the 4-byte encapsulation header); otherwise from the deserialized message.

    Parameters
    ----------
    msgtype : str
        ``package/msg/Name``.
    rawdata : bytes
        The CDR bytes.
    message : object, optional
        The deserialized message (or a zero-argument callable returning it), used when the
        bytes cannot be read directly.

    Raises
    ------
    ValueError
        If the stamp cannot be read (too short, no header, nanosec out of range).
    """
    order = _CDR_BYTE_ORDER.get(bytes(rawdata[:2]))
    if order is not None and len(rawdata) >= 12 and _header_is_first_field(msgtype):
        sec, nanosec = struct.unpack_from(order + "iI", rawdata, 4)
    else:
        decoded = message() if callable(message) else message
        if decoded is None or not hasattr(decoded, "header"):
            raise ValueError(f"cannot read the header stamp of a {msgtype} message")
        sec, nanosec = decoded.header.stamp.sec, decoded.header.stamp.nanosec
    if not 0 <= nanosec < 1_000_000_000:
        raise ValueError(f"header stamp nanosec {nanosec} is out of range [0, 1e9)")
    return cast(int, sec * 1_000_000_000 + nanosec)
