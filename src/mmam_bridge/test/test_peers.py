"""Pinned peers: datagrams from anyone but the configured device and camera are dropped and
counted (``foreign_source``) before they are decoded, on the in-memory and UDP transports; the
frame log keeps each datagram's sender, so an attacked run replays offline to the same result."""

import select
import socket

import pytest

from mmam_bridge.bridge_core import BridgeCore, Peers
from mmam_bridge.calibration import Calibration
from mmam_bridge.emulator_core import RigEmulatorCore
from mmam_bridge.errors import BridgeError
from mmam_bridge.frame_log import (
    CAMERA_TO_HOST,
    DEVICE_TO_HOST,
    LOG_MAGIC_V1,
    FrameLogWriter,
    read_frame_log,
    replay_into_core,
)
from mmam_bridge.protocol import CommandFrame, Kind, SensorFrame, VisionFrame, decode, encode
from mmam_bridge.rig_emulator import _Emulator, build_parser
from mmam_bridge.transport import Datagram, QueueTransport, UdpTransport
from mmam_common.rig.params import load_rig_parameters
from mmam_testing.ports import free_udp_ports

T = 2_000_000
DEVICE = ("127.0.0.1", 47100)
CAMERA = ("127.0.0.1", 47104)
STRANGER = ("127.0.0.1", 51515)
CAL = Calibration()


def _sensor(k, lvdt_v=0.0):
    return encode(SensorFrame(k, k * T, 0.0, lvdt_v, 1000, 0))


def test_a_foreign_source_is_dropped_and_counted_before_decoding():
    core = BridgeCore(CAL, peers=Peers(DEVICE, CAMERA))
    assert core.on_sensor_datagram(_sensor(1), T, DEVICE) is not None
    # The stranger's frame claims the next number with another stroke: never taken.
    assert core.on_sensor_datagram(_sensor(2, lvdt_v=3.0), 2 * T, STRANGER) is None
    assert core.on_sensor_datagram(b"junk", 2 * T, STRANGER) is None
    assert core.on_vision_datagram(encode(VisionFrame(1, T, 320.0, 0.0, True)), 2 * T, DEVICE) is None
    sample = core.on_sensor_datagram(_sensor(2), 2 * T + 1, DEVICE)
    assert sample is not None and sample.stroke_m == CAL.stroke(0.0)
    report = core.report()
    assert report["sensor_drops"]["foreign_source"] == 2 and report["vision_drops"]["foreign_source"] == 1
    assert report["sensor_frames"]["duplicate"] == 0 and core.last_foreign_source == DEVICE


def test_no_pin_takes_any_source_and_a_pin_refuses_a_missing_one():
    assert BridgeCore(CAL).on_sensor_datagram(_sensor(1), T, STRANGER) is not None
    assert BridgeCore(CAL, peers=Peers(DEVICE)).on_sensor_datagram(_sensor(1), T, None) is None


def test_the_in_memory_transport_gives_each_datagram_a_source():
    fake = QueueTransport()
    fake.inbox.put(("device", b"a"))
    fake.inbox.put(("camera", b"b"))
    fake.inbox.put(Datagram("device", b"c", STRANGER))
    got = [fake.receive(0.1)[0] for _ in range(3)]
    assert got == [Datagram("device", b"a", DEVICE), Datagram("camera", b"b", CAMERA), Datagram("device", b"c", STRANGER)]




def test_udp_gives_the_sender_and_the_host_sends_from_its_listen_port():
    listen, device_port, stranger_port = free_udp_ports(3)
    device = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    device.bind(("127.0.0.1", device_port))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", stranger_port))
    transport = UdpTransport("127.0.0.1", listen, 0, "127.0.0.1", device_port)
    try:
        core = BridgeCore(CAL, peers=Peers(("127.0.0.1", device_port)))
        device.sendto(_sensor(1), ("127.0.0.1", listen))
        stranger.sendto(_sensor(2, lvdt_v=3.0), ("127.0.0.1", listen))
        device.sendto(_sensor(2), ("127.0.0.1", listen))
        got = []
        for _ in range(50):
            got += transport.receive(0.05)
            if len(got) == 3:
                break
        assert sorted(d.source[1] for d in got) == sorted([device_port, device_port, stranger_port])
        taken = [core.on_sensor_datagram(d.data, T * (i + 1), d.source) for i, d in enumerate(got)]
        assert sum(s is not None for s in taken) == 2 and all(s.stroke_m == CAL.stroke(0.0) for s in taken if s)
        assert core.sensor_drops.by_reason["foreign_source"] == 1
        # The command leaves from the listen port: the device pins the host by it.
        transport.send(encode(SensorFrame(9, 0, 0.0, 0.0, 0)))
        device.settimeout(2.0)
        data, source = device.recvfrom(256)
        assert source == ("127.0.0.1", listen) and decode(data, Kind.SENSOR).seq == 9
    finally:
        transport.close()
        device.close()
        stranger.close()


def test_the_frame_log_keeps_the_sender_and_reads_the_first_format(tmp_path):
    writer = FrameLogWriter(tmp_path / "frames.log")
    writer.write(DEVICE_TO_HOST, 1, b"abc", DEVICE)
    writer.write(CAMERA_TO_HOST, 2, b"de", None)
    writer.close()
    records = list(read_frame_log(tmp_path / "frames.log"))
    assert [(r.direction, r.t_ns, r.data, r.source) for r in records] == [(0, 1, b"abc", DEVICE), (2, 2, b"de", None)]
    with pytest.raises(BridgeError, match="source"):
        FrameLogWriter(tmp_path / "bad.log").write(DEVICE_TO_HOST, 1, b"x", ("not an address", 1))
    old = tmp_path / "v1.log"
    old.write_bytes(LOG_MAGIC_V1 + bytes([0]) + (5).to_bytes(8, "little") + (2).to_bytes(2, "little") + b"xy")
    assert [(r.t_ns, r.data, r.source) for r in read_frame_log(old)] == [(5, b"xy", None)]


def test_an_attacked_log_replays_to_the_same_samples_as_the_clean_one(tmp_path):
    attacked, clean = FrameLogWriter(tmp_path / "attacked.log"), FrameLogWriter(tmp_path / "clean.log")
    for k in range(1, 400):
        for log in (attacked, clean):
            log.write(DEVICE_TO_HOST, k * T, _sensor(k, lvdt_v=0.001 * k), DEVICE)
        # Ten foreign datagrams a period (5 kHz): forged frames, a far jump, junk.
        for j in range(10):
            forged = _sensor(k + 1, lvdt_v=3.0) if j % 3 == 0 else _sensor(2**31 + k) if j % 3 == 1 else b"\x00" * 36
            attacked.write(DEVICE_TO_HOST, k * T + 100 * (j + 1), forged, STRANGER)
    attacked.close()
    clean.close()
    peers = Peers(DEVICE, CAMERA)
    a = replay_into_core(tmp_path / "attacked.log", None, peers)
    c = replay_into_core(tmp_path / "clean.log", None, peers)
    assert a["samples"] == c["samples"] == 399
    assert a["sensor_frames"] == c["sensor_frames"] and a["sensor_drops"]["foreign_source"] == 3990


def test_the_emulator_takes_commands_and_strikes_only_from_the_host():
    device, host, camera, control, camera_source, stranger_port = free_udp_ports(6)
    args = build_parser().parse_args(["--device-port", str(device), "--host-port", str(host), "--camera-port",
                                      str(camera), "--control-port", str(control), "--camera-source-port",
                                      str(camera_source)])
    emulator = _Emulator(args, RigEmulatorCore(load_rig_parameters()))
    host_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host_sock.bind(("127.0.0.1", host))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", stranger_port))
    try:
        stranger.sendto(encode(CommandFrame(1, 0, 5.0, 5.0, 1)), ("127.0.0.1", device))
        host_sock.sendto(encode(CommandFrame(1, 0, 1.0, 0.0, 1)), ("127.0.0.1", device))
        # A strike request from the host's address is taken (any port on it).
        stranger.sendto(b"strike 0.05 0.002", ("127.0.0.1", control))
        for _ in range(100):
            emulator._receive(0, 0)
            if emulator.core.commands.counts.received + emulator.command_drops.total >= 2 and emulator.strikes:
                break
            select.select([emulator.rx, emulator.control], [], [], 0.05)  # wait for the datagrams
        assert emulator.command_drops.by_reason["foreign_source"] == 1
        assert emulator.core.commands.counts.received == 1 and emulator.core._command == (1.0, 0.0)
        assert len(emulator.strikes) == 1 and emulator.report()["control_foreign"] == 0
    finally:
        emulator.close()
        host_sock.close()
        stranger.close()


def test_an_open_discovery_range_is_named_in_a_warning():
    from mmam_bridge.bridge_core import network_exposure

    assert network_exposure({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}) == ""
    assert "SUBNET" in network_exposure({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert "unset" in network_exposure({}) and "mmam/bridge/arm" in network_exposure({})
