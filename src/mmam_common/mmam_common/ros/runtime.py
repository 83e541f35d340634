"""Process-level settings for a process that holds a period (nodes, the rig emulator). Pure (no rclpy)."""

from __future__ import annotations

import gc

__all__ = ["settle_garbage_collector"]


def settle_garbage_collector() -> None:
    """Collect once, then move every object alive now out of the collector's sight (``gc.freeze``).

    Why: the cyclic collector scans the objects of a generation each time it runs; after start-up a
    node holds tens of thousands (rclpy, numpy, the message modules), and a 2 ms loop allocates
    enough to run it constantly. In the composed wall-clock loop it took half of the main
    thread's time (docs/benchmarks.md, "Composition"). Frozen objects are still alive and still
    freed by reference counting; only cycles among them are never collected, and start-up
    leaves none worth keeping (collected just before).
    """
    gc.collect()
    gc.freeze()
