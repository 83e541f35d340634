"""``/clock`` through the time rule: a node never exits on a bad clock (docs/reliability.md).

rclpy's ``TimeSource`` turns every ``/clock`` sample into a ``Time``, which raises
"Seconds value must not be negative" for a negative clock, inside the executor: the node
exits. :func:`guard_clock` puts :func:`mmam_common.rig.time_rule.clock_verdict` in front of it:
a negative clock is ignored, a clock going backwards is passed on as a reset, both counted.

The guard replaces the time source's callback on the node (an instance attribute, so a later
``use_sim_time`` change subscribes with it too) and re-creates a ``/clock`` subscription made
before it. That touches ``TimeSource`` internals (``clock_callback``, ``_clock_sub``,
``_subscribe_to_clock_topic``) of the pinned rclpy (Jazzy); ``test_graph_time`` checks it.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node

from mmam_common.rig.stamps import stamp_to_ns
from mmam_common.rig.time_rule import ClockVerdict, clock_verdict
from mmam_common.ros.log_throttle import ThrottledLog

__all__ = ["ClockGuard", "guard_clock"]


class ClockGuard:
    """The ``/clock`` filter of one node (see :func:`guard_clock`).

    Attributes
    ----------
    counts : dict of str to int
        Clock samples per :class:`~mmam_common.rig.time_rule.ClockVerdict` value.
    last_ns : int or None
        The last clock passed on [ns].
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._log = ThrottledLog(node.get_logger())
        source = node._time_source  # private: see the module docstring
        self._inner = source.clock_callback
        self.counts = {v.value: 0 for v in ClockVerdict}
        self.last_ns: int | None = None
        source.clock_callback = self.callback  # type: ignore[method-assign]
        if source._clock_sub is not None:
            node.destroy_subscription(source._clock_sub)
            source._clock_sub = None
            source._subscribe_to_clock_topic()

    def callback(self, msg: Any) -> None:
        """The guarded time-source callback."""
        t_ns = stamp_to_ns(msg.clock)
        verdict = clock_verdict(t_ns, self.last_ns)
        self.counts[verdict.value] += 1
        if verdict is ClockVerdict.NEGATIVE:
            self._log("warning", f"/clock of {t_ns} ns is negative: ignored (the clock stays at {self.last_ns} ns)", 1.0)
            return
        if verdict is ClockVerdict.RESET:
            self._log("warning", f"/clock went back from {self.last_ns} ns to {t_ns} ns: taken as a reset", 1.0)
        self.last_ns = t_ns
        self._inner(msg)


def guard_clock(node: Node) -> ClockGuard:
    """Put the ``/clock`` rule in front of ``node``'s time source; returns the guard."""
    return ClockGuard(node)
