"""Hardware bridge of the MMAM graph: frame protocol, bridge node, rig emulator.
Re-exported here: the pure cores (the nodes import rclpy).

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_bridge import bridge_core, calibration, clock_map, emulator_core, errors, faults, protocol, sequence
from mmam_bridge.bridge_core import *  # noqa: F403
from mmam_bridge.calibration import *  # noqa: F403
from mmam_bridge.clock_map import *  # noqa: F403
from mmam_bridge.emulator_core import *  # noqa: F403
from mmam_bridge.errors import *  # noqa: F403
from mmam_bridge.faults import *  # noqa: F403
from mmam_bridge.protocol import *  # noqa: F403
from mmam_bridge.sequence import *  # noqa: F403

_MODULES = (errors, protocol, sequence, clock_map, faults, calibration, emulator_core, bridge_core)
_SUBMODULES = {"bridge_core", "bridge_node", "calibrate", "calibration", "camera_emulator_node",
    "camera_params", "camera_vision_node", "clock_map", "emulator_core", "errors", "faults", "frame_log",
    "landmark", "node_params", "protocol", "replay_frames", "rig_emulator", "sequence", "stray_sender", "transport"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
