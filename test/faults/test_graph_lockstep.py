"""Fault suite, lockstep: lost messages, dead nodes, stall diagnostics (docs/reliability.md).

The plant re-sends its step after ``lockstep_timeout_s`` (0.75 s here) and says WARN on
/diagnostics; after ``stall_error_s`` (2 s here) ERROR, naming what it waits for.
"""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from mmam_experiments.runners.fault_graph import FaultGraph

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


def test_a_lost_command_is_answered_again_for_the_re_sent_step(faults):
    assert faults.run_to(0.1)
    faults.drop_next("controller", "_command_pub")
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    # (A loaded machine may add re-sends of slow steps: at least the lost one.)
    assert faults.nodes["controller"].resent_commands >= 1
    assert faults.plant.stepper.counts.republished >= 1


@pytest.mark.parametrize("node, publisher", [
    ("plant", "_lvdt_pub"), ("plant", "_encoder_pub"), ("plant", "_truth_pub"),
    ("accelerometer", "_pub"), ("estimator", "estimate_pub"),
])
def test_a_lost_sensor_message_costs_one_zero_command_step(faults, node, publisher):
    assert faults.run_to(0.1)
    faults.drop_next(node, publisher)
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    # The step waited input_timeout_s and was answered with zero; when the estimate was lost,
    # the next step is zero too if its LVDT and encoder came first (the trip clears with the
    # estimate's return: mmam_controller.inputs); every other step was computed.
    assert 1 <= faults.nodes["controller"].watchdog_steps <= 2


def test_dead_controller_stall_shows_warn_then_error_then_goes_on_when_it_is_back():
    with FaultGraph(duration_s=0.0) as faults:
        assert faults.run_to(0.1)
        faults.kill("controller")
        k = faults.plant.stepper.k

        def level(wanted):
            status = faults.plant_status()
            return status is not None and status.level == wanted

        assert faults.run_until(lambda: level(DiagnosticStatus.WARN))
        warn = faults.plant_status()
        assert "lockstep stalled" in warn.message and "mmam/command" in warn.message
        assert f"step {k};" in warn.message and "publisher" in warn.message
        assert faults.run_until(lambda: level(DiagnosticStatus.ERROR))
        error = faults.plant_status()
        values = {kv.key: kv.value for kv in error.values}
        assert float(values["stall_s"]) > faults.params["plant"]["stall_error_s"]
        assert faults.plant.stepper.k == k  # simulated time waited
        faults.restart("controller")
        assert faults.run_to(faults.t_s + 0.1)
        assert faults.run_until(lambda: level(DiagnosticStatus.WARN) and "stalled" not in faults.plant_status().message)


@pytest.mark.parametrize("name", ["estimator", "accelerometer", "vision"])
def test_a_dead_sensor_or_estimator_does_not_stop_the_plant(faults, name):
    assert faults.run_to(0.1)
    faults.kill(name)
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    # Without the camera the estimator waits vision_wait_timeout_s once, then goes on on the
    # accelerometer alone; without the others no estimate comes: the controller zeroes.
    assert faults.nodes["controller"].watchdog_steps > 0
