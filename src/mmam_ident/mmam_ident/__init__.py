"""PRBS identification experiments and ARX/ARMAX/OE identification of the rig's unmeasured parameters (Section 4).
Re-exported here: the pure cores (the PRBS node imports rclpy).

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_ident import greybox, models, physical, prbs, records, workflow
from mmam_ident.greybox import *  # noqa: F403
from mmam_ident.models import *  # noqa: F403
from mmam_ident.physical import *  # noqa: F403
from mmam_ident.prbs import *  # noqa: F403
from mmam_ident.records import *  # noqa: F403
from mmam_ident.workflow import *  # noqa: F403

_MODULES = (prbs, models, physical, greybox, records, workflow)
_SUBMODULES = {"greybox", "identify", "models", "physical", "prbs", "prbs_node", "records", "workflow"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
