"""LQR output-feedback controller with observer, integral action, anti-windup and watchdog (Section 6).
Re-exported here: the pure cores and the registry of control designs (the node imports rclpy).

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_controller import controller, design, designs, inputs, margins, mpc, node_params, observer, reference
from mmam_controller.controller import *  # noqa: F403
from mmam_controller.design import *  # noqa: F403
from mmam_controller.designs import *  # noqa: F403
from mmam_controller.inputs import *  # noqa: F403
from mmam_controller.margins import *  # noqa: F403
from mmam_controller.mpc import *  # noqa: F403
from mmam_controller.node_params import *  # noqa: F403
from mmam_controller.observer import *  # noqa: F403
from mmam_controller.reference import *  # noqa: F403

_MODULES = (design, observer, reference, controller, mpc, designs, inputs, node_params, margins)
_SUBMODULES = {"controller", "controller_node", "design", "designs", "inputs", "margins", "mpc",
    "node_params", "observer", "reference"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
