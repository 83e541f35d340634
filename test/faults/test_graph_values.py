"""Fault suite, values: NaN, +-inf, 1e300, spikes, wrong sizes and frames on every subscribed topic.

Each case injects one message stamped with the plant's next step (so it is taken for that
step: the real sample then comes as a repeat) into the whole lockstep graph on its own domain.
Pass: no node dies, the plant reaches its stop time, the commands stay finite and within the
amplifiers, and the fault is counted where it was received (docs/reliability.md).
"""

from __future__ import annotations

import math

import pytest

from mmam_msgs.msg import ControllerStatus

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

BAD = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "1e300": 1e300, "spike": 1.0}
"""The bad values; ``spike`` is +1 m (or +1 m/s^2 on the accelerometer: within its range)."""

FIELDS = {"lvdt": "stroke", "encoder": "position", "estimate": "position", "accel": "acceleration",
          "vision": "position", "truth": "tip_position"}


def _controller_counts(node, kind):
    return node.implausible[kind] + node.rejected_inputs + node.wrong_frame[kind]



def _settle(faults, kind):
    """Spin until the controller's ``kind`` stream has the plant's current step, so that a
    message stamped with the next step is taken for it (the real one then comes as a repeat)."""
    rule = faults.nodes["controller"].stamp_rules[kind]
    assert faults.run_until(lambda: rule.now_ns == faults.plant.stepper.t_ns)


def _finish(faults):
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    assert faults.run_until(lambda: len(faults.commands) > faults.plant.stepper.k, 10.0)
    assert all(math.isfinite(c.coil_voltage) and math.isfinite(c.base_voltage) for c in faults.commands)
    assert all(abs(c.coil_voltage) <= 10.0 and abs(c.base_voltage) <= 10.0 for c in faults.commands)


@pytest.mark.parametrize("value", sorted(BAD))
@pytest.mark.parametrize("kind", ["lvdt", "encoder", "estimate"])
def test_bad_controller_input_is_rejected_reported_and_never_drives_a_command(faults, kind, value):
    assert faults.run_to(0.1)
    _settle(faults, kind)
    faults.inject(kind, **{FIELDS[kind]: BAD[value]})
    _finish(faults)
    assert _controller_counts(faults.nodes["controller"], kind) >= 1
    # The status says so (it is sent on every change of state).
    invalid = [s for s in faults.statuses if s.state == ControllerStatus.STATE_INVALID_INPUT]
    assert invalid and invalid[0].rejected_inputs >= 1 and "input ignored" in invalid[0].reason
    assert faults.statuses[-1].state != ControllerStatus.STATE_INVALID_INPUT  # and it cleared


@pytest.mark.parametrize("kind", ["lvdt", "encoder", "estimate"])
def test_wrong_frame_is_counted_by_the_controller(faults, kind):
    assert faults.run_to(0.1)
    _settle(faults, kind)
    faults.inject(kind, faults.message(kind, frame_id="somewhere_else"))
    _finish(faults)
    assert faults.nodes["controller"].wrong_frame[kind] == 1


@pytest.mark.parametrize("value", sorted(BAD))
def test_bad_accelerometer_sample_is_rejected_by_the_estimator(faults, value):
    assert faults.run_to(0.1)
    faults.inject("accel", acceleration=BAD[value] if value != "spike" else 1e3)  # 1e3 m/s^2: > 61 g
    _finish(faults)
    rejected = faults.nodes["estimator"].kalman.rejected
    assert rejected["accel_nonfinite"] + rejected["accel_out_of_range"] >= 1


@pytest.mark.parametrize("value", sorted(BAD))
def test_bad_vision_sample_is_rejected_by_the_estimator(faults, value):
    assert faults.run_to(0.1)
    # The camera's next exposure (on its grid): a fake one, taken before the real one.
    period = faults.plant.period_ns * faults.params["vision"].get("period_steps", 15)
    t_ns = (faults.plant.stepper.t_ns // period + 1) * period
    faults.inject("vision", faults.message("vision", t_ns, position=BAD[value], valid=True))
    _finish(faults)
    estimator = faults.nodes["estimator"]
    rejected = estimator.kalman.rejected
    gate = estimator.kalman.gate_statistics()
    # +1 m is inside nothing the camera sees (its field is +-6 in): out of range like 1e300.
    assert rejected["vision_nonfinite"] + rejected["vision_out_of_range"] + gate.gated >= 1


def test_wrong_frame_on_the_estimator_inputs_is_counted(faults):
    assert faults.run_to(0.1)
    faults.inject("accel", faults.message("accel", frame_id="elsewhere"))
    faults.inject("vision", faults.message("vision", frame_id="elsewhere"))
    _finish(faults)
    counts = faults.nodes["estimator"].input_counts
    assert counts["accel_wrong_frame"] == 1 and counts["vision_wrong_frame"] == 1


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_non_finite_truth_is_ignored_by_the_sensor_nodes(faults, value):
    assert faults.run_to(0.1)
    faults.inject("truth", tip_position=BAD[value], tip_acceleration=BAD[value])
    _finish(faults)
    assert faults.nodes["accelerometer"].ignored == 1


def test_impossible_truth_is_measured_and_rejected_by_the_estimator(faults):
    assert faults.run_to(0.1)
    faults.inject("truth", tip_position=1e300, tip_acceleration=1e300)
    _finish(faults)
    assert faults.nodes["estimator"].kalman.rejected["accel_out_of_range"] == 1


def test_wrong_sizes_of_arrays_are_survived(faults):
    assert faults.run_to(0.1)
    faults.inject("truth", modal_coordinates=[0.0] * 1000, modal_velocities=[])
    _finish(faults)


@pytest.mark.parametrize("force, duration", [(1e300, 0.002), (1e308, 0.002), (-1e308, 0.002), (1.0, 1e300),
                                             (math.nan, 0.002), (1.0, -1.0), (1.0, math.inf)])
def test_extreme_external_force_is_refused_and_counted(faults, force, duration):
    assert faults.run_to(0.1)
    faults.inject("force", force=force, duration=duration)
    _finish(faults)
    assert faults.plant.stepper.counts.rejected_forces == 1


@pytest.mark.parametrize("volts", [1e308, math.nan, -math.inf])
def test_extreme_command_is_refused_and_the_plant_holds_the_last_one(faults, volts):
    assert faults.run_to(0.1)
    faults.inject("command", faults.message("command", faults.plant.stepper.t_ns), coil_voltage=volts,
                  base_voltage=volts)
    _finish(faults)
    rejected = faults.plant.stepper.counts.rejected
    assert rejected["out_of_range"] + rejected["non_finite"] + rejected["stale"] >= 1
