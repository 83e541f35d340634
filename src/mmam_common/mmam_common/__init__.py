"""Shared floor of the MMAM graph: the rig's domain (mmam_common.rig, pure) and the tool layer
(mmam_common.cli). The ROS runtime (mmam_common.ros) is not re-exported here: importing this package never loads rclpy.

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_common import cli, rig
from mmam_common.cli import *  # noqa: F403
from mmam_common.rig import *  # noqa: F403

_MODULES = (rig, cli)
_SUBMODULES = {"bench", "cli", "plotting", "rig", "ros"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
