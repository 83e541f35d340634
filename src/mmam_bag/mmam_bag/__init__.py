"""Crash-safe rosbag2 recorder, deterministic lockstep player and checked reader for the MMAM graph.
Re-exported here: the pure cores (the nodes import rclpy).

Each module's ``__all__`` is re-exported (the modules are listed bottom up); ``__all__`` is their union.
"""

from __future__ import annotations

from mmam_bag import (
    cdr_stamps,
    completeness,
    errors,
    graph_types,
    mcap_scan,
    metadata,
    playback,
    reader,
    repair,
    typestore,
    writer,
)
from mmam_bag.cdr_stamps import *  # noqa: F403
from mmam_bag.completeness import *  # noqa: F403
from mmam_bag.errors import *  # noqa: F403
from mmam_bag.graph_types import *  # noqa: F403
from mmam_bag.mcap_scan import *  # noqa: F403
from mmam_bag.metadata import *  # noqa: F403
from mmam_bag.playback import *  # noqa: F403
from mmam_bag.reader import *  # noqa: F403
from mmam_bag.repair import *  # noqa: F403
from mmam_bag.typestore import *  # noqa: F403
from mmam_bag.writer import *  # noqa: F403

_MODULES = (errors, typestore, reader, writer, cdr_stamps, completeness, repair, metadata, playback, mcap_scan,
    graph_types)
"""The storage readers (mcap_storage, sqlite3_storage) and the wording of completeness
(completeness_text) are the reader's and the completeness check's parts, not API of their own."""
_SUBMODULES = {"bag_check", "cdr_stamps", "completeness", "completeness_text", "errors", "graph_types", "mcap_scan",
    "mcap_storage", "metadata", "playback", "player_node", "reader", "recorder_node", "repair", "sqlite3_storage",
    "typestore", "writer"}
__all__ = sorted({name for module in _MODULES for name in module.__all__} - {"main", "build_parser"} - _SUBMODULES)
"""Names of the modules above, except a name that is also a submodule here (it stays the module)."""
