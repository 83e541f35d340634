"""The loop host: the rig loop's cores in one real-time thread (docs/architecture.md).
Re-exported here: the pure parts (the loop core, its runner, its parameters); the node imports rclpy.

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_loop_host import loop_core, node_params, runner
from mmam_loop_host.loop_core import *  # noqa: F403
from mmam_loop_host.node_params import *  # noqa: F403
from mmam_loop_host.runner import *  # noqa: F403

_MODULES = (node_params, loop_core, runner)
_SUBMODULES = {"bare_loop", "loop_core", "loop_host_node", "loop_process", "node_params", "runner"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
