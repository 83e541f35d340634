"""The emulator integrates a period as soon as the command for it is in and sends the frame at
its due time: the same command drives the same period as when it integrates at the tick (the
runs differ in timing only), and every period run with an older command is a counted miss."""

import csv
import select
import socket
import threading

import pytest

from mmam_bridge.emulator_core import EmulatorConfig, RigEmulatorCore
from mmam_bridge.protocol import COMMAND_ARM, CommandFrame, Kind, decode, encode
from mmam_bridge.rig_emulator import _Emulator, build_parser
from mmam_common.rig.params import load_rig_parameters
from mmam_common.ros.shutdown import ShutdownRequest
from mmam_testing.ports import free_udp_ports

DURATION_S = 0.4


def _coil(seq: int) -> float:
    """The host's command answering frame ``seq``: distinct for neighbours, exact in float32 [V]."""
    return ((seq % 50) + 1) / 64


def _run(tmp_path, *extra: str) -> tuple[list[dict[str, str]], dict, int]:
    """Rows of the truth log, the report and the misses counted (all ticks after the first
    answer, the last ones included) of a 0.4 s run against a host that answers every frame."""
    device, host, camera, control, camera_source = free_udp_ports(5)
    truth = tmp_path / "truth.csv"
    args = build_parser().parse_args(["--device-port", str(device), "--host-port", str(host), "--camera-port",
                                      str(camera), "--control-port", str(control), "--camera-source-port",
                                      str(camera_source), "--duration", str(DURATION_S), "--strike-time", "-1",
                                      "--truth-log", str(truth), *extra])
    emulator = _Emulator(args, RigEmulatorCore(load_rig_parameters(), EmulatorConfig(watchdog_timeout_ns=10**10)))
    host_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host_sock.bind(("127.0.0.1", host))
    runner = threading.Thread(target=emulator.run, args=(ShutdownRequest(),))
    try:
        runner.start()
        seq = 0
        while runner.is_alive():
            if not select.select([host_sock], [], [], 0.05)[0]:
                continue
            frame = decode(host_sock.recv(256), Kind.SENSOR)
            seq += 1
            host_sock.sendto(encode(CommandFrame(seq, frame.seq, _coil(frame.seq), 0.0, COMMAND_ARM)),
                             ("127.0.0.1", device))
        runner.join()
        report = emulator.report()
        misses = emulator.core.misses_counted
    finally:
        emulator.close()
        host_sock.close()
    with open(truth, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f)), report, misses


@pytest.mark.graph
@pytest.mark.parametrize("extra", [(), ("--integrate-on-tick",)], ids=["on_answer", "on_tick"])
def test_each_period_runs_with_the_answer_to_its_frame_or_is_a_counted_miss(tmp_path, extra):
    rows, report, misses = _run(tmp_path, *extra)
    assert report["integration"] == ("on_tick" if extra else "on_answer")
    assert len(rows) == round(DURATION_S / 0.002)
    commands = [float(r["coil_command"]) for r in rows]
    first = next(i for i, coil in enumerate(commands) if coil != 0.0)  # the first tick after the first answer
    assert all(coil != 0.0 for coil in commands[first:])
    stale = 0
    answered = -1  # the frame whose answer drove the previous period
    for i in range(first, len(rows)):
        seq = int(rows[i]["seq"])
        # The frame j <= seq - 1 whose answer this is (_coil repeats every 50 frames).
        j = seq - 1 - (seq - 1 - (round(commands[i] * 64) - 1)) % 50
        assert _coil(j) == commands[i], f"frame {seq}: {commands[i]} V is no command the host sent"
        assert j >= answered, f"frame {seq}: an older command than the period before's"
        if j != seq - 1:
            stale += 1  # the answer to frame seq - 1 was not in: the latest one that was
        answered = j
    assert stale == misses
    assert stale < len(rows) - first  # the host answered: most periods ran with their answer
