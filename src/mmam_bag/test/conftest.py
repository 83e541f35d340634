"""Shared fixtures of the mmam_bag tests."""

from __future__ import annotations

import pytest

from mmam_bag.typestore import get_typestore, stamped_header


def _accel_message(k: int, value: float | None = None):
    accel_cls = get_typestore().types["mmam_msgs/msg/TipAcceleration"]
    return accel_cls(stamped_header(k * 2_000_000, "tip"), float(k if value is None else value))


@pytest.fixture
def accel_message():
    """Factory: a rosbags TipAcceleration stamped k * 2 ms with acceleration ``value`` (default k)."""
    return _accel_message
