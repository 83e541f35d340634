"""The experiments of the MMAM graph (the top layer: it may import every other package).
Re-exported here: the shared floor (a case, its analysis, the closed loop and its compiled twin, the tuning
model); the tools live in runners/, studies/, reports/, checks/ (docs/architecture.md, "The tree").

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_experiments import analysis, case, closed_loop, errors, fast_loop, simulation, tuning
from mmam_experiments.analysis import *  # noqa: F403
from mmam_experiments.case import *  # noqa: F403
from mmam_experiments.closed_loop import *  # noqa: F403
from mmam_experiments.errors import *  # noqa: F403
from mmam_experiments.fast_loop import *  # noqa: F403
from mmam_experiments.simulation import *  # noqa: F403
from mmam_experiments.tuning import *  # noqa: F403

_MODULES = (errors, case, analysis, closed_loop, simulation, fast_loop, tuning)
_SUBMODULES = {"analysis", "case", "checks", "closed_loop", "errors", "fast_kernel", "fast_loop", "reports", "runners",
    "simulation", "studies", "tuning"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
