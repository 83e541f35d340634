"""The rig_emulator and replay_frames executables over loopback UDP (processes; counts, not timing)."""

import json
import socket
import subprocess
import time

import pytest

from mmam_bridge.frame_log import DEVICE_TO_HOST, FrameLogWriter
from mmam_bridge.protocol import Drop, SensorFrame, decode, encode
from mmam_bridge.replay_frames import main as replay_main
from mmam_experiments.runners.processes import repo_root

ROS2RUN = str(repo_root() / "scripts" / "ros2run")


def _socket():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    return sock, sock.getsockname()[1]


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.graph
def test_rig_emulator_sends_every_tick_through_its_faults(tmp_path):
    sock, port = _socket()
    report = tmp_path / "report.json"
    argv = [ROS2RUN, "mmam_bridge", "rig_emulator", "--duration", "0.4", "--loss", "0.1", "--corrupt", "0.05",
            "--duplicate", "0.05", "--fault-seed", "9", "--host-port", str(port), "--device-port", str(_free_port()),
            "--camera-port", str(_free_port()), "--control-port", str(_free_port()), "--report", str(report)]
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    frames, drops = 0, 0
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            result = decode(sock.recv(256))
        except TimeoutError:
            if process.poll() is not None:
                break
            continue
        if isinstance(result, Drop):
            drops += 1
        elif isinstance(result, SensorFrame):
            frames += 1
    out = process.communicate(timeout=30)[0].decode()
    sock.close()
    assert process.returncode == 0, out
    r = json.loads(report.read_text())
    injected = r["sensor_faults"]
    assert r["ticks"] == injected["frames"] == 200  # 0.4 s of 2 ms ticks, late or not
    assert drops == injected["corrupted"]
    assert frames == injected["frames"] - injected["lost"] - injected["corrupted"] + injected["duplicated"]
    assert "rig_emulator: report {" in out


@pytest.mark.graph
def test_rig_emulator_bad_arguments_are_one_line():
    result = subprocess.run([ROS2RUN, "mmam_bridge", "rig_emulator", "--loss", "1.5"], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "error: argument --loss: must be in [0, 1), got 1.5"]


def test_replay_sends_the_device_datagrams_at_their_pace(tmp_path, capsys):
    writer = FrameLogWriter(tmp_path / "f.log")
    for k in range(20):
        writer.write(DEVICE_TO_HOST, k * 2_000_000, encode(SensorFrame(k, k, 0.0, 0.0, 0)))
        writer.write(1, k * 2_000_000 + 1, b"command")
    writer.close()
    sock, port = _socket()
    assert replay_main([str(writer.path), "--send", str(port), "--speed", "10"]) == 0
    got = []
    try:
        while True:
            got.append(decode(sock.recv(256)).seq)
    except TimeoutError:
        pass
    sock.close()
    assert got == list(range(20))
    assert json.loads(capsys.readouterr().out) == {"sent": 20}


@pytest.mark.graph
def test_rig_emulator_says_how_it_was_scheduled(tmp_path):
    from mmam_bridge.rig_emulator import set_fifo_priority

    assert set_fifo_priority(0) == "normal"
    report = tmp_path / "report.json"
    argv = [ROS2RUN, "mmam_bridge", "rig_emulator", "--duration", "0.2", "--fifo-priority", "5",
            "--host-port", str(_free_port()), "--device-port", str(_free_port()), "--camera-port", str(_free_port()),
            "--control-port", str(_free_port()), "--report", str(report)]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    scheduling = json.loads(report.read_text())["scheduling"]
    # Granted (CAP_SYS_NICE) or refused and said; either way the run went on, and says which.
    assert scheduling == "SCHED_FIFO 5" or scheduling.startswith("normal (SCHED_FIFO 5 refused: ")
    assert f"rig_emulator: scheduling {scheduling}" in result.stdout
