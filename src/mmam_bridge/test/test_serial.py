"""The serial transport (pyserial) over a pseudo-terminal pair: frames found among junk in
both directions, the baud checked against the protocol's need."""

import os
import tty

import pytest

from mmam_bridge.node_params import bridge_settings
from mmam_bridge.protocol import CommandFrame, SensorFrame, decode, encode
from mmam_bridge.transport import SerialTransport
from mmam_common.rig.validation import ParameterError


@pytest.fixture()
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def test_frames_cross_a_pty_both_ways_and_junk_is_counted(pty_pair):
    master, path = pty_pair
    transport = SerialTransport(path, 460_800)
    frames = [SensorFrame(k, k * 2_000_000, 0.25 * k, 0.0, k, 0) for k in range(1, 41)]  # exact in float32
    stream = b"".join((b"\x00junk" if k % 7 == 0 else b"") + encode(f) for k, f in enumerate(frames))
    os.write(master, stream)
    got = []
    for _ in range(200):
        got += [decode(d.data) for d in transport.receive(0.05)]
        if len(got) == len(frames):
            break
    assert got == frames
    assert transport.deframer.counts.skipped_bytes == 5 * (39 // 7 + 1)
    command = CommandFrame(1, 40, 1.5, -2.0, 1)
    transport.send(encode(command))
    os.set_blocking(master, True)
    assert decode(os.read(master, 64)) == command
    transport.close()


def test_serial_settings_are_checked():
    with pytest.raises(ParameterError, match="serial_port: required"):
        bridge_settings({"transport": "serial"})
    with pytest.raises(ParameterError, match="serial_baud: 115200 Bd is below the 360000 Bd"):
        bridge_settings({"transport": "serial", "serial_port": "/dev/null", "serial_baud": 115200})
