"""Pure tests of the plant's stepping logic (mmam_plant_sim.lockstep), no rclpy."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from mmam_common.rig.validation import ParameterError
from mmam_plant_sim.lockstep import (
    ForcePulse,
    ForceSchedule,
    PlantStepper,
    StampFilter,
    StampVerdict,
    Verdict,
    check_period,
    make_pulse,
)

T_NS = 2_000_000


class RecordingSimulator:
    """Records every step call; reports the end-stop/stiction flags it is told to."""

    def __init__(self, at_stop=False, stuck=False):
        self.calls = []
        self.flags = SimpleNamespace(stroke_at_stop=at_stop, base_stuck=stuck)

    def step(self, period_s, coil_voltage, base_voltage, external_force=0.0):
        self.calls.append((period_s, coil_voltage, base_voltage, external_force))
        return self.flags

    def outputs(self):
        return self.flags


def test_pulse_inside_one_step_gives_its_mean_force():
    schedule = ForceSchedule()
    schedule.add(ForcePulse(start_ns=500_000, end_ns=1_500_000, force=10.0))
    assert schedule.mean_force(0, T_NS) == pytest.approx(10.0 * 1e6 / T_NS)
    assert schedule.pending == ()


def test_straddling_pulse_keeps_its_impulse_across_steps():
    rng = np.random.default_rng(4)
    schedule = ForceSchedule()
    start, length, force = int(rng.integers(0, 10 * T_NS)), int(rng.integers(1, 7 * T_NS)), 3.5
    schedule.add(ForcePulse(start, start + length, force))
    impulse = sum(schedule.mean_force(k * T_NS, (k + 1) * T_NS) * T_NS * 1e-9 for k in range(20))
    assert impulse == pytest.approx(force * length * 1e-9, rel=1e-12)
    assert schedule.pending == ()


def test_overlapping_pulses_add():
    schedule = ForceSchedule()
    schedule.add(ForcePulse(0, T_NS, 1.0))
    schedule.add(ForcePulse(0, T_NS // 2, 4.0))
    assert schedule.mean_force(0, T_NS) == pytest.approx(1.0 + 2.0)


def test_empty_pulse_and_step_are_errors():
    schedule = ForceSchedule()
    with pytest.raises(ValueError, match="not after start"):
        schedule.add(ForcePulse(5, 5, 1.0))
    with pytest.raises(ValueError, match="empty"):
        schedule.mean_force(10, 10)


def test_make_pulse_zero_duration_is_one_period():
    pulse = make_pulse(4 * T_NS, 0.0, 25.0, T_NS)
    assert (pulse.start_ns, pulse.end_ns, pulse.force) == (4 * T_NS, 5 * T_NS, 25.0)


@pytest.mark.parametrize(
    ("duration", "force", "match"),
    [(-1e-3, 1.0, "duration"), (math.nan, 1.0, "duration"), (1e-3, math.inf, "force")],
)
def test_make_pulse_rejects_bad_requests(duration, force, match):
    with pytest.raises(ValueError, match=match):
        make_pulse(0, duration, force, T_NS)


def test_lockstep_command_for_t_k_advances_with_zoh_force():
    sim = RecordingSimulator()
    stepper = PlantStepper(sim, T_NS)
    stepper.add_force(T_NS + T_NS // 4, 0.001, 8.0)
    assert stepper.on_lockstep_command(0, 1.5, -2.0) is Verdict.ACCEPTED
    assert stepper.on_lockstep_command(T_NS, 0.5, 0.25) is Verdict.ACCEPTED
    assert sim.calls == [(0.002, 1.5, -2.0, 0.0), (0.002, 0.5, 0.25, 8.0 * 0.001 / 0.002)]
    assert (stepper.k, stepper.t_ns, stepper.counts.steps) == (2, 2 * T_NS, 2)


def test_stale_and_future_commands_are_counted_and_do_not_step():
    sim = RecordingSimulator()
    stepper = PlantStepper(sim, T_NS)
    stepper.on_lockstep_command(0, 1.0, 1.0)
    assert stepper.on_lockstep_command(0, 9.0, 9.0) is Verdict.STALE
    assert stepper.on_lockstep_command(5 * T_NS, 9.0, 9.0) is Verdict.FUTURE
    assert len(sim.calls) == 1 and stepper.t_ns == T_NS
    assert stepper.counts.rejected["stale"] == 1 and stepper.counts.rejected["future"] == 1


def test_non_finite_command_releases_the_step_with_the_last_valid_command():
    sim = RecordingSimulator()
    stepper = PlantStepper(sim, T_NS)
    stepper.on_lockstep_command(0, 1.25, -0.5)
    assert stepper.on_lockstep_command(T_NS, math.nan, 0.0) is Verdict.NON_FINITE
    assert stepper.on_lockstep_command(2 * T_NS, 0.0, math.inf) is Verdict.NON_FINITE
    assert [c[1:3] for c in sim.calls] == [(1.25, -0.5)] * 3
    assert stepper.counts.rejected["non_finite"] == 2


def test_hold_command_rejects_non_finite_and_keeps_the_last():
    stepper = PlantStepper(RecordingSimulator(), T_NS)
    assert stepper.hold_command(2.0, 3.0) is Verdict.ACCEPTED
    assert stepper.hold_command(math.inf, 3.0) is Verdict.NON_FINITE
    assert (stepper.coil_voltage, stepper.base_voltage) == (2.0, 3.0)


def test_stop_after_stops_stepping():
    sim = RecordingSimulator()
    stepper = PlantStepper(sim, T_NS, stop_after_ns=3 * T_NS)
    for _ in range(3):
        assert not stepper.stopped
        stepper.advance()
    assert stepper.stopped
    assert stepper.on_lockstep_command(3 * T_NS, 0.0, 0.0) is Verdict.STOPPED
    with pytest.raises(RuntimeError, match="stopped"):
        stepper.advance()
    assert len(sim.calls) == 3


def test_late_force_request_applies_its_remainder_and_is_counted():
    sim = RecordingSimulator()
    stepper = PlantStepper(sim, T_NS)
    stepper.advance()
    stepper.advance()
    assert stepper.add_force(T_NS, 0.004, 2.0)  # [T, 3T): only [2T, 3T) is left
    assert stepper.counts.late_forces == 1
    stepper.advance()
    assert sim.calls[-1][3] == pytest.approx(2.0)
    assert not stepper.add_force(0, -1.0, 1.0)
    assert stepper.counts.rejected_forces == 1


def test_residence_times_on_stops_and_stiction():
    stepper = PlantStepper(RecordingSimulator(at_stop=True, stuck=False), T_NS)
    for _ in range(7):
        stepper.advance()
    assert stepper.counts.stroke_at_stop_s == pytest.approx(7 * 0.002)
    assert stepper.counts.base_stuck_s == 0.0
    keys = dict(stepper.counts.as_key_values())
    assert keys["steps"] == "7" and keys["stroke_at_stop_time_s"] == "0.014000"


def test_diagnostics_due_once_per_simulated_second():
    stepper = PlantStepper(RecordingSimulator(), T_NS)
    due = [stepper.diagnostics_due()]
    for _ in range(1500):
        stepper.advance()
        due.append(stepper.diagnostics_due())
    assert [k for k, d in enumerate(due) if d] == [0, 500, 1000, 1500]


def test_check_mode_and_period():
    from mmam_common.rig.validation import validate_values
    from mmam_plant_sim.node_params import PLANT_PARAMS

    assert validate_values(PLANT_PARAMS, {"mode": "free_run"})["mode"] == "free_run"
    with pytest.raises(ParameterError, match="^mode: .* is not one of lockstep"):
        validate_values(PLANT_PARAMS, {"mode": "fast"})
    assert check_period(0.002) == T_NS
    with pytest.raises(ParameterError, match="^period_s"):
        check_period(1.5e-10)


def test_stepper_rejects_bad_construction():
    with pytest.raises(ValueError, match="period_ns"):
        PlantStepper(RecordingSimulator(), 0)
    with pytest.raises(ValueError, match="stop_after_ns"):
        PlantStepper(RecordingSimulator(), T_NS, stop_after_ns=-1)


def test_stamp_filter():
    f = StampFilter(10)
    assert f.check(10, 1.0) is StampVerdict.NEW
    assert f.check(10, 1.0) is StampVerdict.DUPLICATE
    assert f.check(5, 1.0) is StampVerdict.OLD
    assert f.check(20, math.nan) is StampVerdict.NON_FINITE
    assert f.check(20, 2.0) is StampVerdict.NEW
    assert (f.accepted, f.last_ns) == (2, 20)
    # The time rule: a stamp more than 5 periods ahead is rejected and does not move now.
    assert f.check(20 + 5 * 10 + 1, 1.0) is StampVerdict.OLD
    assert f.check(30, 1.0) is StampVerdict.NEW and f.last_ns == 30
