"""Shared by the loop host's tests: this folder on ``sys.path`` (for :mod:`replay`, whatever the
import mode or the test file run first) and the device's UDP socket of the process tests."""

from __future__ import annotations

import socket
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def device() -> Iterator[socket.socket]:
    """A UDP socket on a free loopback port, non-blocking: the device a loop host is pinned to
    (``bridge.device_port`` = its port); closed after the test."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    yield sock
    sock.close()
