"""Simulator of the flexible beam, MMAM proof-mass actuator and slide base (Section 3), with
accelerometer and landmark-vision sensor nodes. Re-exported here: the pure cores (the nodes import rclpy).

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_plant_sim import beam, constraints, errors, lockstep, model, node_params, sensors, simulator
from mmam_plant_sim.beam import *  # noqa: F403
from mmam_plant_sim.constraints import *  # noqa: F403
from mmam_plant_sim.errors import *  # noqa: F403
from mmam_plant_sim.lockstep import *  # noqa: F403
from mmam_plant_sim.model import *  # noqa: F403
from mmam_plant_sim.node_params import *  # noqa: F403
from mmam_plant_sim.sensors import *  # noqa: F403
from mmam_plant_sim.simulator import *  # noqa: F403

del frequency_response  # noqa: F821 - a submodule's name: mmam_plant_sim.frequency_response stays the module

_MODULES = (errors, beam, model, simulator, constraints, sensors, lockstep, node_params)
_SUBMODULES = {"accelerometer_node", "beam", "beam_view", "beam_view_node", "constraints", "dwell_response", "errors",
    "frequency_response", "lockstep", "modal_analysis", "model", "node_params", "plant_node", "sensors",
    "simulator", "timing", "truth_sensor_node", "vision_node"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
