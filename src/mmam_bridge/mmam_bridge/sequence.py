"""Counting lost, late and duplicated frames from their sequence numbers, and the rule that
no single frame can move the stream. Pure.

A sequence number is 32-bit and wraps. :class:`SequenceTracker` keeps the highest number of
the current stream, ``h``. A frame ``s`` (difference ``d = s - h`` taken modulo 2^32 as a
signed number) of the current stream (same boot number, where frames carry one):

* ``0 < d <= jump``: new; the ``d - 1`` numbers skipped are *missing* (counted as lost for now);
* ``d == 0``, or ``d < 0`` for a number already received: a *duplicate*;
* ``d < 0`` for a missing number: *late* (reordered): no longer lost;
* ``-window <= d < 0`` otherwise: too old to tell; counted *late* (``stale`` too);
* ``d > jump`` or ``d < -window``: a *candidate*: not taken, counted.

So a reordered frame counts as late, not lost, and every number between the first and the
highest received is either received or lost: ``received + lost = h - first + 1`` within one
stream.

**Moving over** (docs/hardware_protocol.md, "Sequence rule"). Candidates that follow each other
(each within ``jump`` ahead of the one before, same boot number) form a chain. The stream moves
over to the chain, counted as a *restart*, when both hold:

* the chain is ``resync`` frames long, or, for frames that carry a boot number (protocol
  version 2, authenticated), its first frame carries a boot number never seen before;
* no frame of the current stream has arrived for ``quiet_ns`` (the current source has gone
  quiet, as a rebooting device does). A frame of the current stream also breaks the chain.

A frame of a boot number seen before, other than the current one, is *replayed*: never taken.
So a stray frame, a forged far jump, or a stream injected beside a live device never moves the
stream; a device that restarts its count is followed after ``resync`` frames (or at once, at a
new authenticated boot number).
"""

from __future__ import annotations

import dataclasses
from collections import deque

from mmam_bridge.errors import BridgeError

__all__ = ["SequenceTracker", "SequenceCounts", "Arrival", "JUMP_FRAMES", "RESYNC_FRAMES", "QUIET_PERIODS"]

_MOD = 2**32

JUMP_FRAMES = 16
"""The largest forward step taken at once [frames]. 16 sensor periods are 32 ms, under the
bridge's 50 ms device-loss timeout: a forged frame inside the window can cost at most 15
samples and cannot by itself disarm; a real run of 16 lost frames at 5 % independent loss has
probability 0.05^16 = 1.5e-21 per frame."""

RESYNC_FRAMES = 8
"""Consecutive consistent candidates that move the stream [frames]: 16 ms of a restarted
device's frames, well under the 50 ms device-loss timeout, and 8 frames that each passed the
CRC (and the MAC, in version 2) in sequence, which noise does not make."""

QUIET_PERIODS = 3
"""How many periods without a frame of the current stream make it quiet: a live device sends
one every period, so 3 periods (6 ms for the sensor stream) leave room for jitter (2 ms in the
fault runs) and still follow a restart at once."""


@dataclasses.dataclass
class SequenceCounts:
    """Frame counts of one stream since start (see the module docstring)."""

    received: int = 0
    lost: int = 0
    late: int = 0
    duplicate: int = 0
    stale: int = 0
    candidate: int = 0
    replayed: int = 0
    restarts: int = 0

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Arrival:
    """What one frame's sequence number was: ``new``, ``late``, ``duplicate``, ``candidate``
    or ``replayed``, the numbers it showed missing (``gap``), and whether the stream moved
    over to it (``restart``: the frame is then ``new``)."""

    kind: str
    gap: int = 0
    restart: bool = False

    @property
    def fresh(self) -> bool:
        """A frame to use (new or late; not a duplicate, a candidate or a replay)."""
        return self.kind in ("new", "late")


@dataclasses.dataclass
class _Chain:
    boot: int | None
    last: int
    length: int
    new_boot: bool


class SequenceTracker:
    """Lost / late / duplicate counts of one frame stream, and its move-over rule.

    Parameters
    ----------
    window : int
        How many numbers behind the highest are remembered (received or missing) [frames].
    jump : int
        The largest forward step taken at once [frames] (``JUMP_FRAMES``).
    resync : int
        Chain length of consistent candidates that moves the stream [frames] (``RESYNC_FRAMES``).
    quiet_ns : int
        No frame of the current stream for this long makes it quiet [ns]; ``0`` treats the
        stream as always quiet (only the chain length counts).
    """

    def __init__(self, window: int = 4096, jump: int = JUMP_FRAMES, resync: int = RESYNC_FRAMES,
                 quiet_ns: int = QUIET_PERIODS * 2_000_000) -> None:
        for name, value, low in (("window", window, 1), ("jump", jump, 1), ("resync", resync, 1),
                                 ("quiet_ns", quiet_ns, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise BridgeError(f"{name}: expected an integer >= {low}, got {value!r}")
        if jump >= window:
            raise BridgeError(f"jump: expected less than window ({window}), got {jump}")
        self.window = window
        self.jump = jump
        self.resync = resync
        self.quiet_ns = quiet_ns
        self.counts = SequenceCounts()
        self.highest: int | None = None
        self.boot: int | None = None
        self._boots_seen: set[int] = set()
        self._missing: set[int] = set()
        self._recent: deque[int] = deque()
        self._recent_set: set[int] = set()
        self._chain: _Chain | None = None
        self._last_current_ns: int | None = None

    def _remember(self, s: int) -> None:
        self._recent.append(s)
        self._recent_set.add(s)
        while len(self._recent) > self.window:
            self._recent_set.discard(self._recent.popleft())

    def _start(self, seq: int, boot: int | None, arrival_ns: int | None) -> None:
        self.highest = seq
        self.boot = boot
        if boot is not None:
            self._boots_seen.add(boot)
        self._missing.clear()
        self._recent.clear()
        self._recent_set.clear()
        self._chain = None
        self._last_current_ns = arrival_ns
        self.counts.received += 1
        self._remember(seq)

    def on_frame(self, seq: int, arrival_ns: int | None = None, boot: int | None = None) -> Arrival:
        """Count the frame numbered ``seq`` (0..2^32-1).

        Parameters
        ----------
        seq : int
            The frame's sequence number.
        arrival_ns : int, optional
            When it arrived [ns] (any monotonic clock); without it the current stream is never
            quiet, so nothing moves it.
        boot : int, optional
            The frame's boot number (protocol version 2; ``None`` for version 1).
        """
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < _MOD:
            raise BridgeError(f"seq: expected an integer in 0..2^32-1, got {seq!r}")
        if boot is not None and (isinstance(boot, bool) or not isinstance(boot, int) or not 0 <= boot < _MOD):
            raise BridgeError(f"boot: expected an integer in 0..2^32-1 or None, got {boot!r}")
        if self.highest is None:
            self._start(seq, boot, arrival_ns)
            return Arrival("new")
        if boot != self.boot:
            if boot is not None and boot in self._boots_seen:
                self.counts.replayed += 1
                return Arrival("replayed")
            return self._candidate(seq, boot, arrival_ns, new_boot=boot is not None)
        d = (seq - self.highest) % _MOD
        if d >= _MOD // 2:
            d -= _MOD
        if d > self.jump or d < -self.window:
            return self._candidate(seq, boot, arrival_ns, new_boot=False)
        self._chain = None
        if arrival_ns is not None:
            self._last_current_ns = arrival_ns
        if d > 0:
            gap = d - 1
            self.counts.lost += gap
            for i in range(1, gap + 1):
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

    def _candidate(self, seq: int, boot: int | None, arrival_ns: int | None, new_boot: bool) -> Arrival:
        chain = self._chain
        if chain is not None and chain.boot == boot and 0 < (seq - chain.last) % _MOD <= self.jump:
            chain.last = seq
            chain.length += 1
        else:
            chain = self._chain = _Chain(boot, seq, 1, new_boot)
        quiet = self.quiet_ns == 0 or (arrival_ns is not None and self._last_current_ns is not None
                                       and arrival_ns - self._last_current_ns >= self.quiet_ns)
        if quiet and (chain.length >= self.resync or chain.new_boot):
            self.counts.restarts += 1
            self._start(seq, boot, arrival_ns)
            return Arrival("new", restart=True)
        self.counts.candidate += 1
        return Arrival("candidate")

    def _forget_old(self) -> None:
        assert self.highest is not None
        h = self.highest
        for s in [s for s in self._missing if (h - s) % _MOD > self.window]:
            self._missing.discard(s)
