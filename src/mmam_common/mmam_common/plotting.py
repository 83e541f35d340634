"""matplotlib for the tools' figures, imported on the first figure only."""

from __future__ import annotations

from types import ModuleType

__all__ = ["pyplot"]


def pyplot() -> ModuleType:
    """``matplotlib.pyplot`` with the file-only ``Agg`` backend.

    Deferred import: matplotlib costs a few tenths of a second to import and a tool run without
    a figure never needs it; the backend must be chosen before pyplot is first imported.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
