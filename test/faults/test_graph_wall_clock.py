"""Fault suite, wall_clock: a dead controller is not obeyed for ever (docs/reliability.md).

The plant steps on its own 2 ms steady timer; once no command came for ``command_timeout_s``
it applies zero and says so on /diagnostics. A controller that comes back is obeyed again.
"""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from mmam_experiments.runners.fault_graph import FaultGraph

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


def test_dead_controller_gives_zero_and_a_warning_then_its_return_is_obeyed():
    with FaultGraph(duration_s=0.0, overrides={"plant": {"mode": "wall_clock"}}) as faults:
        plant = faults.plant
        controller = faults.nodes["controller"]
        # The controller acts: some command is non-zero (the base holds the slide).
        assert faults.run_until(lambda: any(c.base_voltage != 0.0 for c in faults.commands))
        faults.kill("controller")
        assert faults.run_until(lambda: plant.command_timeouts == 1)
        assert plant.stepper.coil_voltage == 0.0 and plant.stepper.base_voltage == 0.0
        assert faults.run_until(lambda: "applying zero" in getattr(faults.plant_status(), "message", ""))
        status = faults.plant_status()
        assert status.level == DiagnosticStatus.WARN
        values = {kv.key: kv.value for kv in status.values}
        assert values["command_timed_out"] == "true" and values["command_timeouts"] == "1"
        del controller
        faults.restart("controller")
        n = len(faults.commands)
        assert faults.run_until(lambda: len(faults.commands) > n + 10 and not plant._command_timed_out)
        assert plant.command_timeouts == 1
