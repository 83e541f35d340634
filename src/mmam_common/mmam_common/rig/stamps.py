"""Conversions between builtin_interfaces/Time and integer nanoseconds / float seconds.

Pure (works on any object with ``sec`` and ``nanosec``). Inside the graph, time is kept as
integer nanoseconds so that the 2 ms lockstep never drifts by floating-point rounding.
"""

from __future__ import annotations

from typing import Protocol, SupportsInt

__all__ = [
    "NS_PER_S",
    "StampLike",
    "MutableStamp",
    "stamp_to_ns",
    "ns_to_sec_nsec",
    "set_stamp",
    "ns_to_s",
    "s_to_ns",
]

NS_PER_S = 1_000_000_000


class StampLike(Protocol):
    """Read access to a builtin_interfaces/Time: ``sec`` and ``nanosec``."""

    @property
    def sec(self) -> SupportsInt: ...

    @property
    def nanosec(self) -> SupportsInt: ...


class MutableStamp(Protocol):
    """A builtin_interfaces/Time that :func:`set_stamp` writes into."""

    sec: int
    nanosec: int


def stamp_to_ns(stamp: StampLike) -> int:
    """builtin_interfaces/Time (or anything with sec, nanosec) -> int nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_sec_nsec(t_ns: int) -> tuple[int, int]:
    """int nanoseconds -> (sec, nanosec); negative times are rejected."""
    if t_ns < 0:
        raise ValueError(f"time {t_ns} ns is negative")
    return divmod(int(t_ns), NS_PER_S)


def set_stamp(stamp: MutableStamp, t_ns: int) -> None:
    """Write int nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = ns_to_sec_nsec(t_ns)


def ns_to_s(t_ns: int) -> float:
    """int nanoseconds -> float seconds."""
    return t_ns / NS_PER_S


def s_to_ns(t_s: float) -> int:
    """float seconds -> int nanoseconds (rounded to the nearest)."""
    return int(round(t_s * NS_PER_S))
