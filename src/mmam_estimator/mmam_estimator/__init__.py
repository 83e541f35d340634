"""Multirate Kalman estimator of the end point from a 2 ms accelerometer and slow landmark vision (Section 5).
Re-exported here: the pure cores (the node imports rclpy).

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_estimator import config, core, equations, kalman, ordering
from mmam_estimator.config import *  # noqa: F403
from mmam_estimator.core import *  # noqa: F403
from mmam_estimator.equations import *  # noqa: F403
from mmam_estimator.kalman import *  # noqa: F403
from mmam_estimator.ordering import *  # noqa: F403

_MODULES = (config, equations, kalman, ordering, core)
_SUBMODULES = {"bag_estimation", "config", "core", "equations", "estimate_bag", "estimator_node", "kalman", "kalman_design",
    "ordering", "synthetic"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
