"""The loop host's pure parts: settings, the safety of the bridge in the loop (disarmed start, arm
and e-stop, soft limits, command timeout, the device's watchdog when the loop stops), the
hand-off, the runner's counts."""

import gc
import math

import pytest
from replay import DELAY_NS, START_NS, settings

from mmam_bridge.emulator_core import EmulatorConfig, RigEmulatorCore
from mmam_bridge.protocol import COMMAND_ARM, CommandFrame, SensorFrame, VisionFrame, decode, encode
from mmam_bridge.transport import (
    DEFAULT_SOURCES,
    QueueTransport,
)
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.validation import ParameterError
from mmam_controller import step_rules
from mmam_loop_host.loop_core import LoopCore, loop_settings
from mmam_loop_host.loop_process import ChannelOut
from mmam_loop_host.node_params import LOOP_HOST_PARAMS, loop_host_section
from mmam_loop_host.runner import CollectorWatch, LoopRunner
from mmam_msgs.msg import ControllerStatus

T = 2_000_000
BIAS, SENS = 0.0031, 0.0102  # the shipped calibration's accelerometer (the emulator's device)


def sensor(k, encoder=1000, lvdt=0.042, status=0):
    return encode(SensorFrame(k, k * T, BIAS, lvdt, encoder, status))


def commands(frames):
    out = [decode(f) for f in frames]
    assert all(isinstance(c, CommandFrame) for c in out)
    return out


def test_the_status_states_are_the_messages():
    assert (step_rules.STATE_OK, step_rules.STATE_WAITING, step_rules.STATE_INVALID_INPUT, step_rules.STATE_WATCHDOG) == (
        ControllerStatus.STATE_OK, ControllerStatus.STATE_WAITING, ControllerStatus.STATE_INVALID_INPUT,
        ControllerStatus.STATE_WATCHDOG)


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ParameterError, match=r"^estimator\.period_s"):
        loop_settings({"estimator": {"period_s": -1.0, "input_order": "arrival"}})
    with pytest.raises(ParameterError, match=r"^estimator\.input_order: the loop host takes inputs as they come"):
        loop_settings({})
    with pytest.raises(ParameterError, match=r"^controller\.sync_mode"):
        loop_settings({"estimator": {"input_order": "arrival"}, "controller": {"sync_mode": "wall_clock"}})
    with pytest.raises(ParameterError, match=r"^bridge\.no_such: not a parameter of the bridge"):
        loop_settings({"estimator": {"input_order": "arrival"}, "bridge": {"no_such": 1}})
    with pytest.raises(ParameterError, match=r"^plant: not one of the loop host's parts"):
        loop_settings({"plant": {}})
    with pytest.raises(ParameterError, match=r"^bridge\.serial_port: required"):
        loop_settings({"estimator": {"input_order": "arrival"}, "bridge": {"transport": "serial"}})


def test_the_section_nests_the_parts_over_their_defaults():
    defaults = {"estimator": {"ros__parameters": {"use_sim_time": True, "period_s": 0.002, "gate_threshold": 9.0}}}
    section = loop_host_section({"estimator": {"input_order": "arrival"}}, {"fifo_priority": 5}, defaults)
    assert section["use_sim_time"] is False and section["fifo_priority"] == 5
    assert section["estimator"] == {"period_s": 0.002, "gate_threshold": 9.0, "input_order": "arrival"}
    assert section["bridge"] == {} and section["controller"] == {}
    assert {spec.name for spec in LOOP_HOST_PARAMS} >= {"fifo_priority", "cpu", "switch_interval_s", "handoff_depth"}


def test_the_amplifiers_start_disarmed_and_arm_and_estop_as_the_bridge():
    core = LoopCore(settings("base", auto_arm=False))
    sent = []
    for k in range(1, 40):
        now = START_NS + k * T + DELAY_NS
        sent += commands(core.on_datagram("device", sensor(k), now, now, DEFAULT_SOURCES["device"]).frames)
    assert sent and all(c.flags == 0 and c.coil_v == 0.0 and c.base_v == 0.0 for c in sent)
    assert core.bridge.state == "disarmed"
    now = START_NS + 40 * T
    ok, message = core.arm(now)
    assert ok, message
    armed = commands(core.on_datagram("device", sensor(40), now + DELAY_NS, now, DEFAULT_SOURCES["device"]).frames)
    assert armed[-1].flags & COMMAND_ARM and armed[-1].answers_seq == 40
    zero = commands([core.estop(now + T, held=True, source="e-stop topic")])[0]
    assert (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    refused, why = core.arm(now + T)
    assert not refused and "e-stop is held" in why
    core.release_estop()
    assert core.arm(now + T)[0]


class _Outward:
    """A controller core that always drives the slide outwards (+5 V on the base)."""

    mode = "base"

    def _step(self, *_args):
        import numpy as np

        from mmam_controller.controller import ControlStep

        return ControlStep(1.0, 5.0, False, False, 0.0, False, np.zeros(6), 0)

    update = observe = coast = _step


def test_a_slide_beyond_the_soft_limit_is_never_driven_further_out():
    # X = counts * 2 pi / 2000 * r / N: put the slide 0.2 m out, beyond the 0.15 m soft limit.
    rig = load_rig_parameters()
    counts = int(0.2 / rig.meters_per_motor_rad / (2 * math.pi) * 2000)
    core = LoopCore(settings("base", auto_arm=True, slide_soft_limit_m=0.15))
    core.controller_stage.core = _Outward()
    out = []
    for k in range(1, 60):
        now = START_NS + k * T + DELAY_NS
        core.on_datagram("camera", encode(VisionFrame(k, k * T, 320.0 + 2000.0 * 0.001, 0.0, True)), now, now,
                         DEFAULT_SOURCES["camera"])
        encoder = 1000 + (counts if k > 30 else 0)  # armed at home, then the slide is out
        out += commands(core.on_datagram("device", sensor(k, encoder=encoder), now, now,
                                         DEFAULT_SOURCES["device"]).frames)
    assert core.bridge.armed
    inside = [c for c in out if c.answers_seq <= 30 and c.flags & COMMAND_ARM]
    beyond = [c for c in out if c.answers_seq > 30]
    assert inside and all(c.base_v == 5.0 for c in inside)
    assert beyond and all(c.base_v == 0.0 and c.coil_v == 1.0 for c in beyond)
    assert core.bridge.counts["soft_limit_zeroed"] == len(beyond)


def test_no_answer_for_command_timeout_s_gives_zero_commands():
    core = LoopCore(settings("base", auto_arm=False, command_timeout_s=0.05, sensor_timeout_s=1.0))
    now = START_NS
    for k in range(1, 5):
        now = START_NS + k * T
        core.on_datagram("device", sensor(k), now, now, DEFAULT_SOURCES["device"])
    core.arm(now)
    assert core.on_tick(now + 10 * T, now).frames == []
    zero = commands(core.on_tick(now + 26 * T, now).frames)
    assert (zero[0].coil_v, zero[0].base_v) == (0.0, 0.0)
    assert core.bridge.counts["command_timeouts"] == 1
    # and no sensor frame for sensor_timeout_s: device lost, disarmed
    core.on_tick(now + 600 * T, now)
    assert core.bridge.state == "device_lost"


def test_the_device_watchdog_trips_when_the_loop_stops():
    rig = load_rig_parameters()
    device = RigEmulatorCore(rig, EmulatorConfig(clamp_proof_mass=True, watchdog_timeout_ns=100_000_000))
    core = LoopCore(settings("base", auto_arm=True))
    for _ in range(200):
        frame, vision, truth = device.tick()
        now = START_NS + frame.device_time_ns + DELAY_NS
        for v in vision:
            core.on_datagram("camera", encode(v), now, now, DEFAULT_SOURCES["camera"])
        for c in commands(core.on_datagram("device", encode(frame), now, now, DEFAULT_SOURCES["device"]).frames):
            device.on_command(c, device.t_ns)
    assert truth.armed and not truth.watchdog and device.watchdog_trips == 0
    assert device.deadline_ticks > 190 and device.deadline_misses == 0
    waiting = []  # the frames the loop did not read meanwhile wait in its socket, in order
    for _ in range(49):  # the loop stopped: 98 ms without a command
        frame, _vision, truth = device.tick()
        waiting.append(frame)
    assert not truth.watchdog
    for _ in range(3):  # 104 ms: past the 100 ms (the check is made at the tick's start, strictly after)
        frame, _vision, truth = device.tick()
        waiting.append(frame)
    assert truth.watchdog and not truth.armed and device.watchdog_trips == 1
    assert (truth.coil_applied, truth.base_applied) == (0.0, 0.0)
    # The ticks after the loop's last command are not its deadline (the host stopped)
    assert device.deadline_misses == 0
    # The loop, back, reads the frames that waited and sees the watchdog bit while armed: fault, disarmed.
    now = START_NS + frame.device_time_ns + DELAY_NS
    for waited in waiting:
        core.on_datagram("device", encode(waited), now, now, DEFAULT_SOURCES["device"])
    assert core.bridge.state == "fault" and "watchdog" in core.bridge.reason


def test_the_hand_off_never_blocks_and_drops_the_oldest():
    import pickle
    import socket

    loop_end, node_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    loop_end.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    channel = ChannelOut(loop_end, depth=3)
    for i in range(400):  # the node reads nothing: the socket fills, then the outbox
        channel.put("out", i)
    assert channel.put_count == 400 and channel.dropped > 0
    received = []
    node_end.setblocking(False)
    while True:
        try:
            received.append(pickle.loads(node_end.recv(65536))[1])
        except BlockingIOError:
            channel.flush()
            try:
                received.append(pickle.loads(node_end.recv(65536))[1])
            except BlockingIOError:
                break
    # What got through: the oldest ones the socket took, then the newest: the dropped are the
    # oldest of the outbox, and every one is counted.
    assert received[-1] == 399 and received == sorted(received)
    assert len(received) + channel.dropped == 400
    loop_end.close()
    node_end.close()


class _Collect:
    def __init__(self):
        self.items = []

    def put(self, item):
        self.items.append(item)


def test_the_runner_answers_and_counts_late_answers():
    core = LoopCore(settings("base", auto_arm=True))
    transport = QueueTransport()
    clock = iter(range(0, 10**12, 700_000))  # 0.7 ms per reading: every answer 1.4 ms after its arrival...
    late = {"on": False}

    def steady():
        value = next(clock)
        return value + (5_000_000 if late["on"] else 0)

    outputs = _Collect()
    runner = LoopRunner(core, transport, outputs=outputs, steady_ns=steady, now_ns=lambda: START_NS)
    for k in range(1, 6):
        transport.inbox.put(("device", sensor(k)))
        runner._once(0.0)
    assert runner.counts["sensor_frames"] == 5 and runner.counts["late_answers"] == 0
    assert len(transport.sent) >= 5 and len(outputs.items) == 5
    original = runner._steady
    readings = iter([10_000_000, 13_000_000, 13_100_000, 13_200_000, 13_300_000])
    runner._steady = lambda: next(readings)  # ...and this one 3 ms after
    transport.inbox.put(("device", sensor(6)))
    runner._once(0.0)
    runner._steady = original
    assert runner.counts["late_answers"] == 1 and runner.counts["overruns"] == 1
    report = runner.report()
    assert report["latency"]["n"] == 6 and report["latency"]["max_ms"] == pytest.approx(3.0)


def test_the_collector_watch_counts_passes():
    watch = CollectorWatch()
    watch.start()
    try:
        gc.collect(0)
    finally:
        watch.stop()
    gc.collect(0)
    assert watch.passes[0] == 1 and watch.report()["passes_by_generation"][0] == 1
