"""The wording of the completeness problems and notes (:mod:`mmam_bag.completeness`): times in
seconds printed exactly, counted words, and lists of ranges or stamps cut at
:data:`MAX_LISTED_RANGES` (pure).
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["MAX_LISTED_RANGES", "seconds_decimals", "plural", "format_ranges", "format_stamps"]

MAX_LISTED_RANGES = 3
"""Missing ranges (or stamps) named in one problem line; the rest are counted."""


def seconds_decimals(*values_ns: int) -> int:
    """Decimals of seconds that print every multiple of ``values_ns`` exactly (3, 6 or 9)."""
    for decimals in (3, 6):
        unit = 10 ** (9 - decimals)
        if all(value % unit == 0 for value in values_ns):
            return decimals
    return 9


def plural(count: int, word: str) -> str:
    """``1 step``, ``2 steps``."""
    return f"{count} {word}{'' if count == 1 else 's'}"


def format_ranges(ranges_ns: Sequence[tuple[int, int]], decimals: int) -> str:
    """``[a, b], [c, d] and [e, f] s (+ n more ranges)`` of the first :data:`MAX_LISTED_RANGES`."""
    shown = [f"[{a * 1e-9:.{decimals}f}, {b * 1e-9:.{decimals}f}]" for a, b in ranges_ns[:MAX_LISTED_RANGES]]
    text = shown[0] if len(shown) == 1 else ", ".join(shown[:-1]) + " and " + shown[-1]
    text += " s"
    if len(ranges_ns) > MAX_LISTED_RANGES:
        more = len(ranges_ns) - MAX_LISTED_RANGES
        text += f" (+ {more} more range{'s' if more > 1 else ''})"
    return text


def format_stamps(stamps_ns: Sequence[int], decimals: int) -> str:
    """``0.500, 0.502 s (+ n more)`` of the first :data:`MAX_LISTED_RANGES` stamps."""
    text = ", ".join(f"{s * 1e-9:.{decimals}f}" for s in stamps_ns[:MAX_LISTED_RANGES]) + " s"
    if len(stamps_ns) > MAX_LISTED_RANGES:
        text += f" (+ {len(stamps_ns) - MAX_LISTED_RANGES} more)"
    return text
