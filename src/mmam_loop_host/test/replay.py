"""Shared by the loop host's tests: a recorded frame sequence (a bridge frame log) and its
replay through a :class:`LoopCore`."""

from __future__ import annotations

import itertools
from pathlib import Path

from rclpy.parameter import Parameter

from mmam_bridge.emulator_core import EmulatorConfig, RigEmulatorCore
from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, HOST_TO_DEVICE, FrameLogWriter, read_frame_log
from mmam_bridge.protocol import CommandFrame, decode, encode
from mmam_bridge.transport import DEFAULT_SOURCES
from mmam_common.rig.params import load_rig_parameters
from mmam_loop_host.loop_core import LoopCore, loop_settings

PERIOD_NS = 2_000_000
DELAY_NS = 300_000
"""Host arrival after the device's sample instant [ns]."""
START_NS = 1_700_000_000_000_000_000
"""The host's (system) clock at the device's time 0 [ns]: stamps in ROS time, as on a rig."""

PARTS = {
    "bridge": {"sensor_timeout_s": 1.0, "command_timeout_s": 1.0, "input_depth": 200},
    "estimator": {"input_order": "arrival", "input_depth": 200, "max_ahead_periods": 50},
    "controller": {"sync_mode": "lockstep", "input_depth": 200, "max_ahead_periods": 50, "input_timeout_s": 60.0},
}
"""The replay's parameters: the rig's (config/rig_host.yaml) with every queue deep and every
timeout far beyond the replay's pace, so that nothing is shed or zeroed."""


def settings(mode: str, **bridge: object):
    parts = {k: dict(v) for k, v in PARTS.items()}
    parts["controller"]["mode"] = mode
    parts["bridge"].update(bridge)
    return loop_settings(parts)


def fake_clock():
    """Monotonic seconds that advance 1 us per call (stroke_aware's solve budget, injected)."""
    counter = itertools.count()
    return lambda: next(counter) * 1e-6


def inject_clock(controller, clock) -> None:
    if hasattr(controller, "mpc"):
        controller.mpc.clock = clock


def record(path: Path, mode: str, frames: int = 400, strike_ns: int = 300_000_000) -> Path:
    """A frame log of a closed loop: the emulator's device core and a loop core, ``frames`` periods."""
    rig = load_rig_parameters()
    device = RigEmulatorCore(rig, EmulatorConfig(clamp_proof_mass=mode not in ("mmam", "lqr_pareto", "stroke_aware"),
                                                 strike_time_ns=strike_ns, strike_impulse_Ns=0.05))
    core = LoopCore(settings(mode, auto_arm=True))
    inject_clock(core.controller, fake_clock())
    log = FrameLogWriter(path)
    for _ in range(frames):
        frame, vision, _truth = device.tick()
        now = START_NS + frame.device_time_ns + DELAY_NS
        for v in vision:
            log.write(CAMERA_TO_HOST, now, encode(v), DEFAULT_SOURCES["camera"])
            core.on_datagram("camera", encode(v), now, now, DEFAULT_SOURCES["camera"])
        data = encode(frame)
        log.write(DEVICE_TO_HOST, now, data, DEFAULT_SOURCES["device"])
        for out in core.on_datagram("device", data, now, now, DEFAULT_SOURCES["device"]).frames:
            log.write(HOST_TO_DEVICE, now, out)
            command = decode(out)
            assert isinstance(command, CommandFrame)
            device.on_command(command, device.t_ns)
    log.close()
    return path


def inputs(path: Path) -> list[tuple[str, int, bytes]]:
    """The host's inputs of a frame log: (channel, arrival time, datagram)."""
    records = list(read_frame_log(path))
    return [("device" if r.direction == DEVICE_TO_HOST else "camera", r.t_ns, r.data)
            for r in records if r.direction != HOST_TO_DEVICE]


def device_frames(path: Path, mode: str, frames: int) -> list[bytes]:
    """The device's datagrams, in order, of a closed loop recorded at ``path`` (:func:`record`)."""
    return [r.data for r in read_frame_log(record(path, mode, frames=frames)) if r.direction == DEVICE_TO_HOST]


def host_parameters(values: dict[str, object]) -> list[Parameter]:
    """The loop host node's parameter overrides: no real-time scheduling (inside the test
    process), the replay's :data:`PARTS` (as ``part.name``), then ``values``."""
    merged: dict[str, object] = {"fifo_priority": 0, "side_priority": 0}
    for part, section in PARTS.items():
        merged.update({f"{part}.{k}": v for k, v in section.items()})
    merged.update(values)
    return [Parameter(k, value=v) for k, v in merged.items()]
