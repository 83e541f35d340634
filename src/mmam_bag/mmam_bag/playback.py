"""Pure playback logic of the player: selection, remapping, steps, timing and lockstep.

No rclpy: :mod:`mmam_bag.player_node` feeds it the bag's messages and the current time and
publishes what it returns.

Steps
-----
The messages (in bag order, i.e. record time) are cut into *steps*. The step stamp of
message ``i`` is the running maximum ``S_i = max_{j <= i} s_j`` of the messages' stamps
``s_j`` (``header.stamp``, or the ``builtin_interfaces/Time`` first field of e.g.
``rosgraph_msgs/Clock``; the record time for types with neither). A step is a maximal run of
consecutive messages with the same ``S``. In a recorded lockstep simulation this is exactly
the architecture's step ``k`` (every message of step ``k`` is stamped ``t_k``); a late vision
sample stamped with its earlier exposure time stays in the step in which it was received.
Step stamps are strictly increasing.

Modes
-----
``wall``: step ``n`` is published at ``t_start + (r_n - r_0) / rate`` where ``r_n`` is the
record time of its first message: the original timing, scaled by ``rate``.

``lockstep``: step ``n`` is published (``/clock = S_n`` first, then its messages in bag order)
as soon as step ``n - 1`` is *acknowledged*: a message on the lockstep topic with stamp
``>= S_{n-1}`` has arrived. Steps without a message on a trigger topic need no
acknowledgement. If none arrives within ``timeout_s`` the player moves on and counts a
timeout (a consumer that publishes nothing for some input would otherwise stall replay).
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, cast

from mmam_bag.errors import BagError

__all__ = [
    "PlaybackItem",
    "Step",
    "PlaybackError",
    "parse_remap",
    "parse_topic_list",
    "cdr_stamp_ns",
    "prepare_items",
    "build_steps",
    "wall_schedule_ns",
    "WallPlayback",
    "LockstepPlayback",
]

_STAMP_TYPES = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


class PlaybackError(BagError):
    """Bad playback settings (remap syntax, rate, unknown topic); the message says which."""


@dataclasses.dataclass(frozen=True)
class PlaybackItem:
    """One message to publish.

    Attributes
    ----------
    topic : str
        Output topic (after remapping).
    source_topic : str
        Topic in the bag.
    msgtype : str
    timestamp_ns : int
        Record time [ns].
    stamp_ns : int
        Stamp used for steps [ns] (header stamp, Time field, or record time).
    rawdata : bytes
    """

    topic: str
    source_topic: str
    msgtype: str
    timestamp_ns: int
    stamp_ns: int
    rawdata: bytes


@dataclasses.dataclass(frozen=True)
class Step:
    """A group of messages published together.

    Attributes
    ----------
    stamp_ns : int
        The step stamp ``S`` [ns] (what ``/clock`` is set to).
    record_ns : int
        Record time of its first message [ns] (wall-mode schedule).
    items : tuple of PlaybackItem
    needs_ack : bool
        Whether lockstep waits for an acknowledgement after it.
    """

    stamp_ns: int
    record_ns: int
    items: tuple[PlaybackItem, ...]
    needs_ack: bool = True


def parse_topic_list(text: str) -> list[str]:
    """``"a, b,c"`` -> ``["a", "b", "c"]`` (empty string: empty list)."""
    return [part.strip() for part in text.split(",") if part.strip()]


def parse_remap(text: str) -> dict[str, str]:
    """Parse ``"from:=to,from2:=to2"`` into ``{from: to}``.

    Raises
    ------
    PlaybackError
        For an entry without ``:=`` or with an empty side.
    """
    result = {}
    for entry in parse_topic_list(text):
        source, sep, target = entry.partition(":=")
        if not sep or not source.strip() or not target.strip():
            raise PlaybackError(f"topic_remap: bad entry {entry!r}; expected 'from:=to'")
        result[_absolute(source.strip())] = target.strip()
    return result


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def cdr_stamp_ns(rawdata: bytes, first_field_type: str | None) -> int | None:
    """The stamp [ns] of a CDR message whose first field is a Header or a Time, else None.

    Both start with ``int32 sec, uint32 nanosec`` right after the 4-byte encapsulation
    header (CDR aligns from there, so no padding precedes them).
    """
    if first_field_type not in _STAMP_TYPES or len(rawdata) < 12:
        return None
    endian = "<" if rawdata[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(endian + "iI", rawdata, 4)
    return cast(int, sec * 1_000_000_000 + nanosec)


def prepare_items(
    messages: Iterable[Any],
    first_field_types: Mapping[str, str | None],
    topics: Sequence[str] | None = None,
    remap: Mapping[str, str] | None = None,
    available: Iterable[str] | None = None,
) -> list[PlaybackItem]:
    """Select and remap bag messages into playback items (bag order kept).

    Parameters
    ----------
    messages : iterable of BagMessage-like
        With ``topic``, ``msgtype``, ``timestamp_ns``, ``rawdata``; in bag order.
    first_field_types : mapping
        ``{msgtype: type of its first field}`` (for :func:`cdr_stamp_ns`).
    topics : sequence of str, optional
        Topics to play (leading ``/`` optional); ``None`` or empty: all.
    remap : mapping, optional
        ``{bag topic: output topic}``.
    available : iterable of str, optional
        The bag's topics, to reject unknown selections / remaps.

    Raises
    ------
    PlaybackError
        If a selected or remapped topic is not in ``available``.
    """
    remap = dict(remap or {})
    wanted = {_absolute(t) for t in topics} if topics else None
    if available is not None:
        have = set(available)
        for name in sorted((wanted or set()) | set(remap)):
            if name not in have:
                raise PlaybackError(f"topic {name!r} is not in the bag; it has: {', '.join(sorted(have)) or 'none'}")
    items = []
    for message in messages:
        if wanted is not None and message.topic not in wanted:
            continue
        stamp = cdr_stamp_ns(message.rawdata, first_field_types.get(message.msgtype))
        items.append(
            PlaybackItem(
                topic=remap.get(message.topic, message.topic),
                source_topic=message.topic,
                msgtype=message.msgtype,
                timestamp_ns=message.timestamp_ns,
                stamp_ns=message.timestamp_ns if stamp is None else stamp,
                rawdata=bytes(message.rawdata),
            )
        )
    return items


def build_steps(items: Sequence[PlaybackItem], trigger_topics: Iterable[str] | None = None) -> list[Step]:
    """Cut items into steps by the running maximum of their stamps (module docstring).

    Parameters
    ----------
    items : sequence of PlaybackItem
        In bag order.
    trigger_topics : iterable of str, optional
        Output topics whose presence makes a step need an acknowledgement; ``None``: all.
    """
    triggers = None if trigger_topics is None else {_absolute(t) for t in trigger_topics}
    steps: list[Step] = []
    current: list[PlaybackItem] = []
    running: int | None = None
    for item in items:
        stamp = item.stamp_ns if running is None else max(running, item.stamp_ns)
        if current and stamp != running:
            steps.append(_make_step(cast(int, running), current, triggers))  # set with the first item
            current = []
        running = stamp
        current.append(item)
    if current:
        steps.append(_make_step(cast(int, running), current, triggers))
    return steps


def _make_step(stamp: int, items: list[PlaybackItem], triggers: set[str] | None) -> Step:
    needs_ack = triggers is None or any(_absolute(i.topic) in triggers for i in items)
    return Step(stamp, items[0].timestamp_ns, tuple(items), needs_ack)


def wall_schedule_ns(steps: Sequence[Step], rate: float) -> list[int]:
    """Publication offsets [ns] after the start: ``(r_n - r_0) / rate``, rounded to ns.

    Raises
    ------
    PlaybackError
        If ``rate`` is not > 0.
    """
    if not rate > 0:
        raise PlaybackError(f"rate: must be > 0, got {rate!r}")
    if not steps:
        return []
    first = steps[0].record_ns
    return [round((step.record_ns - first) / rate) for step in steps]


class WallPlayback:
    """Wall-clock (rate-scaled) playback: which steps are due at a given time.

    Parameters
    ----------
    steps : sequence of Step
    rate : float
        Speed factor (> 0; 2 plays twice as fast).
    """

    def __init__(self, steps: Sequence[Step], rate: float = 1.0) -> None:
        self.steps = list(steps)
        self.offsets = wall_schedule_ns(self.steps, rate)
        self.start_ns: int | None = None
        self.next_index = 0

    def start(self, now_ns: int) -> None:
        """Start playback at wall time ``now_ns``."""
        self.start_ns = int(now_ns)

    @property
    def done(self) -> bool:
        """Whether every step has been returned by :meth:`due`."""
        return self.next_index >= len(self.steps)

    def due(self, now_ns: int) -> list[Step]:
        """Steps whose time has come (each returned once, in order)."""
        if self.start_ns is None:
            return []
        result = []
        while self.next_index < len(self.steps) and self.start_ns + self.offsets[self.next_index] <= now_ns:
            result.append(self.steps[self.next_index])
            self.next_index += 1
        return result

    def next_due_ns(self) -> int | None:
        """Wall time [ns] of the next step, None when done or not started."""
        if self.start_ns is None or self.done:
            return None
        return self.start_ns + self.offsets[self.next_index]


class LockstepPlayback:
    """The lockstep state machine: READY -> (publish step) -> WAITING -> (ack) -> READY ... DONE.

    Parameters
    ----------
    steps : sequence of Step
    timeout_s : float
        Longest wait for an acknowledgement [s] (> 0).
    """

    READY = "ready"
    WAITING = "waiting"
    DONE = "done"

    def __init__(self, steps: Sequence[Step], timeout_s: float = 5.0) -> None:
        if not timeout_s > 0:
            raise PlaybackError(f"lockstep_timeout: must be > 0 s, got {timeout_s!r}")
        self.steps = list(steps)
        self.timeout_ns = int(timeout_s * 1e9)
        self.next_index = 0
        self.waiting_for: int | None = None
        self.wait_started_ns = 0
        self.timeouts = 0
        self.acks = 0

    @property
    def state(self) -> str:
        """Current state."""
        if self.waiting_for is not None:
            return self.WAITING
        return self.DONE if self.next_index >= len(self.steps) else self.READY

    @property
    def done(self) -> bool:
        """Whether all steps are published and acknowledged (or timed out)."""
        return self.state == self.DONE

    def take_step(self, now_ns: int) -> Step | None:
        """In READY, return the next step to publish (and wait for its ack if it needs one)."""
        if self.state != self.READY:
            return None
        step = self.steps[self.next_index]
        self.next_index += 1
        if step.needs_ack:
            self.waiting_for = step.stamp_ns
            self.wait_started_ns = int(now_ns)
        return step

    def on_ack(self, stamp_ns: int) -> bool:
        """An acknowledgement stamped ``stamp_ns`` arrived; returns whether it released the wait."""
        if self.waiting_for is not None and stamp_ns >= self.waiting_for:
            self.waiting_for = None
            self.acks += 1
            return True
        return False

    def poll(self, now_ns: int) -> bool:
        """Check the timeout; returns whether the wait was abandoned now."""
        if self.waiting_for is not None and now_ns - self.wait_started_ns >= self.timeout_ns:
            self.waiting_for = None
            self.timeouts += 1
            return True
        return False
