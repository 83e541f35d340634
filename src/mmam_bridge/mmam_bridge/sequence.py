"""Counting lost, late and duplicated frames from their sequence numbers. Pure.

A sequence number is 32-bit and wraps. :class:`SequenceTracker` keeps the highest number
seen, ``h``. A frame ``s`` (difference ``d = s - h`` taken modulo 2^32 as a signed number):

* ``d > 0``: new; the ``d - 1`` numbers skipped are *missing* (counted as lost for now);
* ``d == 0``, or ``d < 0`` for a number already received: a *duplicate*;
* ``d < 0`` for a missing number: *late* (reordered): no longer lost;
* ``d < -window``: too old to tell; counted *late* (``stale`` too).

So a reordered frame counts as late, not lost, and every number between the first and the
highest received is either received or lost: ``received + lost = h - first + 1``.
"""

from __future__ import annotations

import dataclasses
from collections import deque

from mmam_bridge.errors import BridgeError

__all__ = ["SequenceTracker", "SequenceCounts", "Arrival"]

_MOD = 2**32


@dataclasses.dataclass
class SequenceCounts:
    """Frame counts of one stream since start (see the module docstring)."""

    received: int = 0
    lost: int = 0
    late: int = 0
    duplicate: int = 0
    stale: int = 0

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Arrival:
    """What one frame's sequence number was: ``new``, ``late`` or ``duplicate``, and the
    numbers it showed missing (``gap``)."""

    kind: str
    gap: int = 0

    @property
    def fresh(self) -> bool:
        """A frame to use (new or late, not a duplicate)."""
        return self.kind != "duplicate"


class SequenceTracker:
    """Lost / late / duplicate counts of one frame stream.

    Parameters
    ----------
    window : int
        How many numbers behind the highest are remembered (received or missing) [frames].
    """

    def __init__(self, window: int = 4096) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise BridgeError(f"window: expected an integer >= 1, got {window!r}")
        self.window = window
        self.counts = SequenceCounts()
        self.highest: int | None = None
        self._missing: set[int] = set()
        self._recent: deque[int] = deque()
        self._recent_set: set[int] = set()

    def _remember(self, s: int) -> None:
        self._recent.append(s)
        self._recent_set.add(s)
        while len(self._recent) > self.window:
            self._recent_set.discard(self._recent.popleft())

    def on_frame(self, seq: int) -> Arrival:
        """Count the frame numbered ``seq`` (0..2^32-1)."""
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < _MOD:
            raise BridgeError(f"seq: expected an integer in 0..2^32-1, got {seq!r}")
        if self.highest is None:
            self.highest = seq
            self.counts.received += 1
            self._remember(seq)
            return Arrival("new")
        d = (seq - self.highest) % _MOD
        if d >= _MOD // 2:
            d -= _MOD
        if d > 0:
            gap = d - 1
            self.counts.lost += gap
            for i in range(1, min(gap, self.window) + 1):
                self._missing.add((seq - i) % _MOD)
            self.highest = seq
            self._forget_old()
            self.counts.received += 1
            self._remember(seq)
            return Arrival("new", gap)
        if seq in self._missing:
            self._missing.discard(seq)
            self.counts.lost -= 1
            self.counts.late += 1
            self.counts.received += 1
            self._remember(seq)
            return Arrival("late")
        if d == 0 or seq in self._recent_set:
            self.counts.duplicate += 1
            return Arrival("duplicate")
        # Older than anything remembered: cannot be told from a duplicate; use it, say stale.
        self.counts.late += 1
        self.counts.stale += 1
        self.counts.received += 1
        return Arrival("late")

    def _forget_old(self) -> None:
        assert self.highest is not None
        h = self.highest
        for s in [s for s in self._missing if (h - s) % _MOD > self.window]:
            self._missing.discard(s)
