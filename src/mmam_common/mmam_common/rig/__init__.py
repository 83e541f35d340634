"""The rig's domain, pure (numpy only, no rclpy): arrays, units, parameters, validation, plausibility, stamps, the time rule.

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_common.rig import arrays, loop_params, params, plausibility, stamps, time_rule, units, validation
from mmam_common.rig.arrays import *  # noqa: F403
from mmam_common.rig.loop_params import *  # noqa: F403
from mmam_common.rig.params import *  # noqa: F403
from mmam_common.rig.plausibility import *  # noqa: F403
from mmam_common.rig.stamps import *  # noqa: F403
from mmam_common.rig.time_rule import *  # noqa: F403
from mmam_common.rig.units import *  # noqa: F403
from mmam_common.rig.validation import *  # noqa: F403

_MODULES = (arrays, units, validation, params, plausibility, stamps, time_rule, loop_params)
_SUBMODULES = {"arrays", "loop_params", "params", "plausibility", "stamps", "time_rule", "units", "validation"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
