"""The rig emulator's device: arming, its command watchdog, sensor readings, the strike."""

import pytest

from mmam_bridge.emulator_core import DeviceConstants, EmulatorConfig, RigEmulatorCore
from mmam_bridge.errors import BridgeError
from mmam_bridge.protocol import COMMAND_ARM, STATUS_ARMED, STATUS_WATCHDOG, CommandFrame
from mmam_common.rig.params import load_rig_parameters

T = 2_000_000
RIG = load_rig_parameters()


def _core(**changes):
    return RigEmulatorCore(RIG, EmulatorConfig(**changes))


def test_at_rest_the_sensors_read_their_offsets():
    core = _core(device=DeviceConstants(accel_noise_mps2=0.0, lvdt_noise_m=0.0))
    frame, _, truth = core.tick()
    d = core.config.device
    assert frame.seq == 1 and frame.device_time_ns == T
    assert frame.accel_v == pytest.approx(d.accel_bias_v)
    assert frame.lvdt_v == pytest.approx(d.lvdt_zero_v)
    assert frame.encoder_counts == d.encoder_home_counts
    assert frame.status == 0 and not truth.armed and truth.coil_command == 0.0


def test_commands_act_only_while_armed_and_new():
    core = _core()
    core.tick()
    assert core.on_command(CommandFrame(1, 1, 2.0, 1.0, 0), core.t_ns)
    _, _, truth = core.tick()
    assert (truth.coil_command, truth.base_command, truth.armed) == (0.0, 0.0, False)
    assert core.on_command(CommandFrame(2, 2, 2.0, 1.0, COMMAND_ARM), core.t_ns)
    frame, _, truth = core.tick()
    assert (truth.coil_command, truth.base_command, truth.armed) == (2.0, 1.0, True)
    assert frame.status & STATUS_ARMED
    assert not core.on_command(CommandFrame(2, 3, 9.0, 9.0, COMMAND_ARM), core.t_ns)  # duplicate
    assert not core.on_command(CommandFrame(1, 3, 9.0, 9.0, COMMAND_ARM), core.t_ns)  # received before
    _, _, truth = core.tick()
    assert truth.coil_command == 2.0
    assert core.commands.counts.duplicate == 2 and core.commands.counts.late == 0


def test_the_watchdog_zeroes_the_outputs_after_its_timeout():
    timeout = 10 * T
    core = _core(watchdog_timeout_ns=timeout)
    core.tick()
    core.on_command(CommandFrame(1, 1, 3.0, 0.0, COMMAND_ARM), core.t_ns)
    last_command_ns = core.t_ns
    rows = [core.tick() for _ in range(20)]
    applied = [(f.device_time_ns, t.coil_command, bool(f.status & STATUS_WATCHDOG)) for f, _, t in rows]
    # Tick k integrates [t_{k-1}, t_k) with the command in effect at t_{k-1}.
    for t_ns, coil, tripped in applied:
        start = t_ns - T
        assert tripped == (start - last_command_ns > timeout)
        assert coil == (0.0 if tripped else 3.0)
    assert core.watchdog_trips == 1
    assert core.watchdog_trips_in_run == 0  # no command since: the host may have stopped
    core.on_command(CommandFrame(2, 2, 3.0, 0.0, COMMAND_ARM), core.t_ns)
    frame, _, truth = core.tick()
    assert truth.coil_command == 3.0 and not frame.status & STATUS_WATCHDOG
    assert core.watchdog_trips_in_run == 1  # the host came back: the trip was in the run


def test_the_strike_moves_the_tip_at_its_time():
    core = _core(strike_time_ns=10 * T, clamp_proof_mass=True)
    positions = [core.tick()[2].tip_position for _ in range(20)]
    assert all(p == 0.0 for p in positions[:10]) and positions[12] != 0.0


def test_camera_frames_come_at_the_camera_period_in_pixels():
    core = _core(device=DeviceConstants(camera_noise_m=0.0))
    vision = [v for _ in range(31) for v in core.tick()[1]]
    assert [v.exposure_ns for v in vision] == [30_000_000, 60_000_000]
    assert all(v.valid and v.u_px == pytest.approx(320.0) for v in vision)


def test_bad_config_is_refused():
    with pytest.raises(BridgeError, match="strike_impulse_Ns"):
        EmulatorConfig(strike_impulse_Ns=float("nan"))
