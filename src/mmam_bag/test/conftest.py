"""Shared fixtures of the mmam_bag tests."""

from __future__ import annotations

import pytest

from mmam_bag.typestore import get_typestore


def _accel_message(k: int, value: float | None = None):
    store = get_typestore()
    time_cls = store.types["builtin_interfaces/msg/Time"]
    header_cls = store.types["std_msgs/msg/Header"]
    accel_cls = store.types["mmam_msgs/msg/TipAcceleration"]
    sec, nanosec = divmod(k * 2_000_000, 1_000_000_000)
    return accel_cls(header_cls(time_cls(sec, nanosec), "tip"), float(k if value is None else value))


@pytest.fixture
def accel_message():
    """Factory: a rosbags TipAcceleration stamped k * 2 ms with acceleration ``value`` (default k)."""
    return _accel_message
