"""The stray sender: bounded, loopback only, and what it sends is what a pinned bridge drops."""

import socket

import pytest

from mmam_bridge.bridge_core import BridgeCore, Peers
from mmam_bridge.calibration import Calibration
from mmam_bridge.errors import BridgeError
from mmam_bridge.stray_sender import send_strays


@pytest.mark.parametrize("address", ["10.0.0.1", "192.168.1.2", "example.org", "::1"])
def test_only_loopback_targets(address):
    with pytest.raises(BridgeError, match="loopback"):
        send_strays((address, 47101), 100.0, 0.01)


def test_rate_and_count_are_bounded():
    with pytest.raises(BridgeError, match="rate_hz"):
        send_strays(("127.0.0.1", 47101), 1e6, 0.01)
    with pytest.raises(BridgeError, match="duration_s"):
        send_strays(("127.0.0.1", 47101), 5000.0, 1e4)


def test_every_stray_is_foreign_to_a_pinned_bridge():
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(2.0)
    port = receiver.getsockname()[1]
    try:
        summary = send_strays(("127.0.0.1", port), 5000.0, 0.02, seed=3)
        core = BridgeCore(Calibration(), peers=Peers(("127.0.0.1", 47100)))
        got = 0
        while got < summary.total:
            data, source = receiver.recvfrom(256)
            assert source[1] == summary.source_port
            assert core.on_sensor_datagram(data, got, source) is None
            got += 1
    finally:
        receiver.close()
    assert summary.total == 100 and min(summary.forged_next, summary.far_jump, summary.random) > 0
    assert core.sensor_drops.by_reason["foreign_source"] == 100
