"""The bridge core: samples in SI with one stamp, commands saturated and safety-checked,
the arming rules, e-stop, soft limits, timeouts, device loss, counts."""

import math

import pytest

from mmam_bridge.bridge_core import BridgeConfig, BridgeCore, SafetyState
from mmam_bridge.calibration import Calibration
from mmam_bridge.protocol import (
    COMMAND_ARM,
    STATUS_AMP_FAULT,
    STATUS_END_STOP,
    CommandFrame,
    SensorFrame,
    VisionFrame,
    decode,
    encode,
)
from mmam_bridge.sequence import RESYNC_FRAMES
from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

T = 2_000_000
CAL = Calibration(accel_volts_per_mps2=0.01, accel_bias_v=0.5, lvdt_volts_per_m=1000.0, lvdt_zero_v=0.1,
                  encoder_counts_per_rev=2000, encoder_home_counts=100, camera_px_per_m=2000.0, camera_u0_px=320.0)
MPR = 0.0381 / 76.4385


def _core(**changes):
    return BridgeCore(CAL, BridgeConfig(meters_per_motor_rad=MPR, **changes))


def _sensor(core, k, *, lvdt_v=0.1, counts=100, status=0, arrival=None):
    frame = SensorFrame(k, k * T, 0.5, lvdt_v, counts, status)
    return core.on_sensor_datagram(encode(frame), k * T + 300_000 if arrival is None else arrival)


def _command(data):
    frame = decode(data)
    assert isinstance(frame, CommandFrame)
    return frame


def test_a_sample_is_converted_with_the_calibration_and_one_stamp():
    core = _core()
    s = _sensor(BridgeCore(CAL, BridgeConfig(meters_per_motor_rad=MPR)), 1)
    assert s.stroke_m == pytest.approx(0.0, abs=1e-9) and s.acceleration_mps2 == pytest.approx(0.0, abs=1e-6)
    assert s.encoder_counts == 0
    frame = SensorFrame(1, T, 0.5 + 0.01 * 9.81, 0.1 + 1000 * 0.001, 100 + 500, 0)
    s = core.on_sensor_datagram(encode(frame), T + 300_000)
    assert s.acceleration_mps2 == pytest.approx(9.81, rel=1e-6)  # float32 on the wire
    assert s.stroke_m == pytest.approx(0.001, rel=1e-6)
    assert s.encoder_counts == 500
    assert s.motor_angle_rad == pytest.approx(500 * 2 * math.pi / 2000)
    assert s.base_position_m == pytest.approx(500 * 2 * math.pi / 2000 * MPR)
    assert s.stamp_ns == T + 300_000  # device time + the one delay seen so far


def test_junk_late_and_duplicate_frames_are_counted_and_not_published():
    core = _core()
    assert core.on_sensor_datagram(b"MB", 0) is None
    assert _sensor(core, 1) is not None
    assert _sensor(core, 3) is not None
    assert _sensor(core, 2) is None  # late: its stamp would go back
    assert _sensor(core, 3) is None  # duplicate
    r = core.report()
    assert r["sensor_drops"]["wrong_length"] == 1
    assert r["sensor_frames"]["late"] == 1 and r["sensor_frames"]["duplicate"] == 1
    assert r["sensor_frames"]["lost"] == 0


def test_amplifiers_start_disarmed_and_commands_are_zero_until_armed():
    core = _core()
    assert core.state == SafetyState.DISARMED
    s = _sensor(core, 1)
    cmd = _command(core.on_command(s.stamp_ns, 3.0, -2.0, 2 * T))
    assert (cmd.coil_v, cmd.base_v, cmd.flags & COMMAND_ARM, cmd.answers_seq) == (0.0, 0.0, 0, 1)
    ok, message = core.arm(2 * T)
    assert ok, message
    cmd = _command(core.on_command(s.stamp_ns, 3.0, -2.0, 2 * T))
    assert (cmd.coil_v, cmd.base_v, cmd.flags & COMMAND_ARM) == (3.0, -2.0, COMMAND_ARM)
    assert [e.state for e in core.events] == [SafetyState.ARMED]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({}, "no live sensor frames"),
    ({"lvdt_v": 0.1 + 1000 * 0.003}, "stroke 3.000 mm outside"),
    ({"counts": 100 + 2000 * 50}, "slide at .* outside the soft limits"),
    ({"status": STATUS_AMP_FAULT}, "amplifier fault"),
    ({"status": STATUS_END_STOP}, "end-stop switch"),
])
def test_arming_is_refused_unless_every_condition_holds(kwargs, match):
    core = _core()
    if kwargs:
        _sensor(core, 1, **kwargs)
    ok, message = core.arm(2 * T)
    assert not ok and core.state == SafetyState.DISARMED
    assert message.startswith("not armed: ") and __import__("re").search(match, message)


def test_arming_needs_recent_sensors():
    core = _core()
    _sensor(core, 1)
    assert not core.arm(T + core.config.sensor_timeout_ns + 400_000)[0]


def test_saturation_and_non_finite_commands():
    core = _core()
    s = _sensor(core, 1)
    core.arm(2 * T)
    cmd = _command(core.on_command(s.stamp_ns, 25.0, -11.0, 2 * T))
    assert (cmd.coil_v, cmd.base_v) == (10.0, -10.0)
    cmd = _command(core.on_command(s.stamp_ns, math.nan, 1.0, 2 * T))
    assert (cmd.coil_v, cmd.base_v) == (10.0, -10.0)  # the last valid one held
    assert core.counts["commands_non_finite"] == 1 and core.counts["commands_saturated"] == 2


def test_positive_base_voltage_moves_the_slide_positive():
    # The soft-limit rule below zeroes outward commands; "outward" rests on this sign.
    sim = PlantSimulator(load_rig_parameters(), 3, NonlinearOptions.linear())
    for _ in range(50):
        out = sim.step(0.002, 0.0, 5.0)
    assert out.base_position > 0


def test_soft_limits_zero_only_the_outward_base_command():
    core = _core(slide_soft_limit_m=0.001)
    counts_at = 100 + int(0.0005 / (2 * math.pi / 2000 * MPR))  # inside
    s = _sensor(core, 1, counts=counts_at)
    assert core.arm(2 * T)[0]
    beyond = 100 + int(0.002 / (2 * math.pi / 2000 * MPR))
    s = _sensor(core, 2, counts=beyond)
    assert _command(core.on_command(s.stamp_ns, 1.0, 4.0, 3 * T)).base_v == 0.0
    assert _command(core.on_command(s.stamp_ns, 1.0, -4.0, 3 * T)).base_v == -4.0
    s = _sensor(core, 3, counts=200 - beyond)
    assert _command(core.on_command(s.stamp_ns, 1.0, -4.0, 4 * T)).base_v == 0.0
    assert core.counts["soft_limit_zeroed"] == 2


def test_estop_disarms_at_once_and_holds_until_released():
    core = _core()
    s = _sensor(core, 1)
    core.arm(2 * T)
    zero = _command(core.estop(2 * T, held=True, source="e-stop topic"))
    assert (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    assert core.state == SafetyState.ESTOP
    assert _command(core.on_command(s.stamp_ns, 5.0, 5.0, 2 * T)).flags == 0
    assert core.arm(2 * T) == (False, "not armed: the e-stop is held")
    core.release_estop()
    assert core.state == SafetyState.ESTOP  # still disarmed
    assert core.arm(2 * T)[0]


def test_a_fault_bit_while_armed_disarms():
    core = _core()
    _sensor(core, 1)
    core.arm(2 * T)
    _sensor(core, 2, status=STATUS_END_STOP)
    assert core.state == SafetyState.FAULT and "end-stop" in core.reason


def test_command_timeout_sends_zero_and_device_loss_is_reported():
    core = _core(sensor_timeout_ns=200_000_000)
    s = _sensor(core, 1)
    core.arm(2 * T)
    core.on_command(s.stamp_ns, 1.0, 1.0, 2 * T)
    assert core.on_tick(2 * T + core.config.command_timeout_ns) is None
    zero = _command(core.on_tick(2 * T + core.config.command_timeout_ns + 1))
    assert (zero.coil_v, zero.base_v) == (0.0, 0.0)
    assert core.counts["command_timeouts"] == 1
    # No sensor frame for longer than sensor_timeout: device_lost, disarmed, zero commands.
    lost_at = T + 300_000 + core.config.sensor_timeout_ns + 1
    zero = _command(core.on_tick(lost_at))
    assert core.state == SafetyState.DEVICE_LOST and zero.flags == 0 and zero.coil_v == 0.0
    assert core.counts["device_lost"] == 1
    _sensor(core, 2, arrival=lost_at + T)
    assert core.state == SafetyState.DISARMED and core.reason.startswith("device back")


def test_a_device_back_with_a_far_jump_is_followed_after_the_resync_count():
    core = _core(sensor_timeout_ns=200_000_000)
    _sensor(core, 1)
    lost_at = T + 300_000 + core.config.sensor_timeout_ns + 1
    core.on_tick(lost_at)
    assert core.state == SafetyState.DEVICE_LOST
    # The device kept counting while it was away: 40 is far ahead, a candidate until
    # RESYNC_FRAMES consistent frames have come.
    taken = [_sensor(core, 40 + i, arrival=lost_at + (i + 1) * T) for i in range(RESYNC_FRAMES)]
    assert taken[:-1] == [None] * (RESYNC_FRAMES - 1) and taken[-1] is not None
    assert core.state == SafetyState.DISARMED and "moved over to 47" in core.reason
    assert core.sensor_seq.counts.restarts == 1 and core.sensor_seq.counts.candidate == RESYNC_FRAMES - 1
    assert core.report()["sensor_frames"]["restarts"] == 1


def test_a_command_answers_the_sequence_of_its_stamp_and_latency_is_measured():
    core = _core()
    s1 = _sensor(core, 1)
    _sensor(core, 2)
    core.arm(3 * T)
    cmd = _command(core.on_command(s1.stamp_ns, 0.0, 0.0, T + 300_000 + 700_000))
    assert cmd.answers_seq == 1
    assert core.report()["command_latency"]["max_ms"] == pytest.approx(0.7)
    core.on_command(12345, 0.0, 0.0, 3 * T)
    assert core.counts["commands_unmatched"] == 1


def test_vision_is_stamped_at_exposure_and_invalid_stays_invalid():
    core = _core()
    assert core.on_vision_datagram(encode(VisionFrame(1, 0, 330.0, 0.0, True)), 0) is None  # no clock yet
    _sensor(core, 1)
    v = core.on_vision_datagram(encode(VisionFrame(2, 0, 330.0, 0.0, True)), 3 * T)
    assert v.valid and v.position_m == pytest.approx(10 / 2000) and v.stamp_ns == 300_000
    v = core.on_vision_datagram(encode(VisionFrame(3, T, 0.0, 0.0, False)), 3 * T)
    assert not v.valid and math.isnan(v.position_m)
