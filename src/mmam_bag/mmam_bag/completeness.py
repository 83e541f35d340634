"""Completeness of lockstep bags: one message per step on every per-step topic (pure, no rclpy).

A **lockstep bag** is recorded from the simulated graph: the plant steps on a grid
``t_k = t_0 + k T`` (T = 2 ms) and every per-step topic (:data:`PER_STEP_TOPICS`) carries
a message stamped ``t_k`` for every step. Measured on bags of the graph
(``scripts/run_graph.sh --mode mmam --duration 0.5`` and ``scripts/identify_actuator.sh
--record-all --duration 0.3``): every per-step topic there, ``/mmam/command`` and
``/mmam/controller/status`` included, runs from 0.000 s to 0.500 s, 251 stamps 2 ms apart:
the controller (or the PRBS node) also answers the plant's last step ``t_N``, which the
stopped plant ignores. So the rule is the same for every per-step topic:

* the step period ``T`` is the median difference of the ``/mmam/truth`` stamps (or those of
  the first per-step topic present, when the check is forced on a bag without truth), or
  given; it must be a positive whole number of nanoseconds;
* the grid phase ``t_0 mod T`` is the one most of those stamps share; a stamp off the grid
  is a problem;
* the run spans ``[first, last]``: the smallest and largest on-grid stamp over all
  per-step topics; every per-step topic must have every stamp of it, so a topic that starts
  late or ends early has a gap, which is a problem naming the topic and the missing time
  ranges;
* identical re-sends (same stamp, same CDR bytes: the plant re-publishes its step after a
  lockstep timeout, the sensors answer it again) are counted, not problems; the same stamp
  with different bytes is a problem;
* every ``/mmam/command`` stamp must have its ``/mmam/truth`` stamp (the plant state the
  command answers);
* ``/mmam/vision`` comes every N steps: its stamps must be on the step grid (a problem
  otherwise); its spacing N T, the samples missing from its own grid over the run and samples
  off that grid are only reported as notes;
* ``/mmam/beam`` (:data:`OPTIONAL_TOPICS`: the ``beam_view`` node's markers, recorded only
  when asked, ~30 Hz of stamp time) and ``/mmam/setpoint`` (recorded by default, sent only for
  a move) are not per-step topics: a bag with or without them is complete alike; their counts
  are notes.

The rule is here; the header stamps are read from the CDR bytes by :mod:`mmam_bag.cdr_stamps`
and the problem lines are worded by :mod:`mmam_bag.completeness_text`.

Whether a bag is a lockstep bag is decided from the data (:func:`check_completeness`):
``/mmam/truth`` must be there with at least 2 stamps, at least
:data:`MIN_ON_GRID_FRACTION` of them on one grid, and the plant's ``/diagnostics`` (when
recorded) must not name another mode. Topics with no message are not checked.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from mmam_bag.cdr_stamps import header_stamp_ns
from mmam_bag.completeness_text import (
    MAX_LISTED_RANGES,
    format_ranges,
    format_stamps,
    plural,
    seconds_decimals,
)
from mmam_bag.errors import BagError
from mmam_bag.graph_types import GRAPH_TOPIC_TYPES

__all__ = [
    "PER_STEP_TOPICS",
    "OPTIONAL_TOPICS",
    "VISION_TOPIC",
    "TRUTH_TOPIC",
    "COMMAND_TOPIC",
    "DIAGNOSTICS_TOPIC",
    "MIN_ON_GRID_FRACTION",
    "MAX_LISTED_RANGES",
    "MAX_REPORTED_RANGES",
    "CompletenessError",
    "TopicCompleteness",
    "CompletenessReport",
    "graph_topic_types",
    "select_checked_topics",
    "period_ns_from_seconds",
    "infer_period_ns",
    "check_completeness",
    "header_stamp_ns",
    "plant_mode_from_diagnostics",
    "check_bag_completeness",
]

TRUTH_TOPIC = "/mmam/truth"
COMMAND_TOPIC = "/mmam/command"
VISION_TOPIC = "/mmam/vision"
DIAGNOSTICS_TOPIC = "/diagnostics"

PER_STEP_TOPICS = (
    TRUTH_TOPIC,
    "/mmam/lvdt",
    "/mmam/encoder",
    "/mmam/accel",
    "/mmam/estimate",
    COMMAND_TOPIC,
    "/mmam/controller/status",
)
"""Topics (as recorded, fully qualified) with one message stamped ``t_k`` per plant step."""

OPTIONAL_TOPICS = ("/mmam/beam", "/mmam/setpoint")
"""Topics (fully qualified) that a complete bag may or may not hold, and that are not per step:
``/mmam/beam``, the drawing of the rig, decimated to ~30 Hz and recorded only when asked;
``/mmam/setpoint``, recorded by default but sent only when someone asks for a move (none, one
step, or a trajectory streamed every step ahead of time)."""

MIN_ON_GRID_FRACTION = 0.9
"""Share of the ``/mmam/truth`` stamps that must lie on one grid for a bag to count as lockstep."""

MAX_REPORTED_RANGES = 100
"""Missing ranges listed per topic in :meth:`TopicCompleteness.to_dict` (all are counted)."""

PLANT_HARDWARE_ID = "mmam_plant_sim"
"""``hardware_id`` of the plant simulator's ``/diagnostics`` status (its ``mode`` value)."""

StampedPayload = tuple[int, bytes]
"""``(header stamp [ns], CDR bytes)`` of one message."""


class CompletenessError(BagError):
    """Bad input to the completeness check (a period that is not a positive whole number of ns)."""

def graph_topic_types() -> dict[str, str]:
    """``{fully qualified topic: msgtype}`` of the graph's topics (``/mmam/truth``, ...)."""
    return {"/" + name.lstrip("/"): msgtype for name, msgtype in GRAPH_TOPIC_TYPES.items()}


def select_checked_topics(topic_types: Mapping[str, str]) -> tuple[list[str], list[str]]:
    """The per-step and vision topics of a bag whose type is the graph's, and notes on the others.

    Parameters
    ----------
    topic_types : mapping of str to str
        ``{topic as recorded: msgtype}`` of the bag.

    Returns
    -------
    checked : list of str
        Topics of :data:`PER_STEP_TOPICS` and :data:`VISION_TOPIC` present with the graph's type.
    notes : list of str
        One line per such topic present with another type (not checked).
    """
    expected = graph_topic_types()
    checked, notes = [], []
    for topic in (*PER_STEP_TOPICS, VISION_TOPIC):
        if topic not in topic_types:
            continue
        if topic_types[topic] == expected[topic]:
            checked.append(topic)
        else:
            notes.append(f"{topic} has type {topic_types[topic]}, not the graph's {expected[topic]}: not checked")
    return checked, notes


def period_ns_from_seconds(period_s: float) -> int:
    """A step period given in seconds as whole nanoseconds.

    Parameters
    ----------
    period_s : float
        Step period [s].

    Returns
    -------
    int
        The period [ns].

    Raises
    ------
    CompletenessError
        If it is not finite and positive, or not a whole number of nanoseconds.
    """
    if not isinstance(period_s, (int, float)) or not math.isfinite(period_s) or period_s <= 0:
        raise CompletenessError(f"the step period must be a positive number of seconds, got {period_s!r}")
    period_ns = round(period_s * 1e9)
    if period_ns < 1 or abs(period_s * 1e9 - period_ns) > 1e-3:
        raise CompletenessError(f"the step period {period_s!r} s is not a whole number of nanoseconds")
    return int(period_ns)


def infer_period_ns(stamps_ns: Iterable[int]) -> int:
    """The step period of a stream of stamps: the median difference of its distinct stamps.

    Parameters
    ----------
    stamps_ns : iterable of int
        Header stamps [ns], any order, repeats allowed.

    Returns
    -------
    int
        Period [ns].

    Raises
    ------
    CompletenessError
        With fewer than 2 distinct stamps, or when the median is not a whole number of ns.
    """
    unique = sorted(set(stamps_ns))
    if len(unique) < 2:
        raise CompletenessError(f"cannot infer a step period from {len(unique)} distinct stamp(s)")
    median = statistics.median(b - a for a, b in zip(unique, unique[1:]))
    if median != int(median):
        raise CompletenessError(f"the median stamp difference {median} ns is not a whole number of nanoseconds")
    return int(median)


@dataclasses.dataclass
class TopicCompleteness:
    """Completeness of one topic of a lockstep bag.

    Attributes
    ----------
    messages : int
        Messages on the topic.
    unique_stamps : int
        Distinct header stamps.
    duplicates : int
        Identical re-sends: messages equal (stamp and bytes) to an earlier one.
    missing_steps : int
        Grid stamps of the run without a message (vision: samples missing from its own grid).
    missing_ranges_ns : list of (int, int)
        ``(first, last)`` missing stamp of each gap [ns], inclusive, in time order.
    conflicting_stamps : int
        Stamps carried by messages with different bytes.
    off_grid_stamps : int
        Distinct stamps off the step grid.
    every_steps : int or None
        Vision only: its spacing in steps (None for per-step topics, or when unknown).
    off_own_grid_stamps : int
        Vision only: on-step-grid stamps off its own every-N-steps grid.
    """

    messages: int
    unique_stamps: int
    duplicates: int
    missing_steps: int = 0
    missing_ranges_ns: list[tuple[int, int]] = dataclasses.field(default_factory=list)
    conflicting_stamps: int = 0
    off_grid_stamps: int = 0
    every_steps: int | None = None
    off_own_grid_stamps: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (times in seconds; at most :data:`MAX_REPORTED_RANGES` ranges listed)."""
        result: dict[str, Any] = {
            "messages": self.messages,
            "unique_stamps": self.unique_stamps,
            "duplicates": self.duplicates,
            "missing_steps": self.missing_steps,
            "missing_ranges_s": [[a * 1e-9, b * 1e-9] for a, b in self.missing_ranges_ns[:MAX_REPORTED_RANGES]],
            "missing_range_count": len(self.missing_ranges_ns),
            "conflicting_stamps": self.conflicting_stamps,
            "off_grid_stamps": self.off_grid_stamps,
        }
        if self.every_steps is not None or self.off_own_grid_stamps:
            result["every_steps"] = self.every_steps
            result["off_own_grid_stamps"] = self.off_own_grid_stamps
        return result


@dataclasses.dataclass
class CompletenessReport:
    """Result of :func:`check_completeness`.

    Attributes
    ----------
    lockstep : bool
        Whether the bag was checked as a lockstep bag.
    reason : str
        Why it is (or is not) taken as one.
    period_ns : int or None
        Step period T [ns].
    first_stamp_ns, last_stamp_ns : int or None
        First and last on-grid stamp over the per-step topics [ns].
    steps : int
        Grid stamps in ``[first, last]``.
    per_topic : dict of str to TopicCompleteness
        The checked topics (per-step topics with messages, and vision).
    commands_without_truth : int
        Distinct ``/mmam/command`` stamps with no ``/mmam/truth`` message.
    problems : list of str
        Completeness problems (each names the topic, and the stamps or ranges in seconds).
    notes : list of str
        Information that is not a problem (vision gaps, topics not checked, ...).
    """

    lockstep: bool
    reason: str
    period_ns: int | None = None
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None
    steps: int = 0
    per_topic: dict[str, TopicCompleteness] = dataclasses.field(default_factory=dict)
    commands_without_truth: int = 0
    problems: list[str] = dataclasses.field(default_factory=list)
    notes: list[str] = dataclasses.field(default_factory=list)

    @property
    def duplicates(self) -> dict[str, int]:
        """``{topic: identical re-sends}`` of every checked topic."""
        return {topic: entry.duplicates for topic, entry in self.per_topic.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (times in seconds)."""

        def seconds(ns: int | None) -> float | None:
            return None if ns is None else ns * 1e-9

        return {
            "lockstep": self.lockstep,
            "reason": self.reason,
            "period_s": seconds(self.period_ns),
            "first_stamp_s": seconds(self.first_stamp_ns),
            "last_stamp_s": seconds(self.last_stamp_ns),
            "steps": self.steps,
            "duplicates": self.duplicates,
            "commands_without_truth": self.commands_without_truth,
            "per_topic": {topic: entry.to_dict() for topic, entry in self.per_topic.items()},
            "problems": list(self.problems),
            "notes": list(self.notes),
        }


def _runs(sorted_stamps_ns: Sequence[int], period_ns: int) -> list[tuple[int, int]]:
    """Maximal runs of stamps ``period_ns`` apart, as ``(first, last)`` pairs."""
    runs: list[tuple[int, int]] = []
    for stamp in sorted_stamps_ns:
        if runs and stamp - runs[-1][1] == period_ns:
            runs[-1] = (runs[-1][0], stamp)
        else:
            runs.append((stamp, stamp))
    return runs


def _missing_on_grid(
    present_ns: Iterable[int], first_ns: int, last_ns: int, spacing_ns: int
) -> tuple[int, list[tuple[int, int]]]:
    """Stamps ``first + j * spacing`` in ``[first, last]`` absent from ``present_ns`` (on that grid).

    Returns
    -------
    count : int
        Missing stamps.
    ranges : list of (int, int)
        ``(first, last)`` missing stamp of each gap [ns], inclusive.
    """
    indices = sorted({(s - first_ns) // spacing_ns for s in present_ns if first_ns <= s <= last_ns})
    total = (last_ns - first_ns) // spacing_ns + 1
    ranges: list[tuple[int, int]] = []
    previous = -1
    for index in [*indices, total]:
        if index > previous + 1:
            ranges.append((first_ns + (previous + 1) * spacing_ns, first_ns + (index - 1) * spacing_ns))
        previous = index
    return total - len(indices), ranges


def _grid_phase(stamps_ns: Iterable[int], period_ns: int) -> tuple[int, float]:
    """The residue ``stamp mod period`` most stamps share, and the share of distinct stamps having it."""
    unique = set(stamps_ns)
    counts: dict[int, int] = {}
    for stamp in unique:
        counts[stamp % period_ns] = counts.get(stamp % period_ns, 0) + 1
    phase = min(counts, key=lambda residue: (-counts[residue], residue))
    return phase, counts[phase] / len(unique)


def _group_by_stamp(messages: Sequence[StampedPayload]) -> tuple[dict[int, list[bytes]], int]:
    """``{stamp: distinct payloads in arrival order}`` and the number of identical re-sends."""
    by_stamp: dict[int, list[bytes]] = {}
    duplicates = 0
    for stamp, payload in messages:
        payloads = by_stamp.setdefault(int(stamp), [])
        if bytes(payload) in payloads:
            duplicates += 1
        else:
            payloads.append(bytes(payload))
    return by_stamp, duplicates


def _topic_basics(
    topic: str, by_stamp: dict[int, list[bytes]], duplicates: int, messages: int,
    period_ns: int, phase_ns: int, decimals: int, problems: list[str],
) -> tuple[TopicCompleteness, list[int]]:
    """Counts, conflict and off-grid problems of one topic; returns its on-grid stamps too."""
    conflicts = sorted(s for s, payloads in by_stamp.items() if len(payloads) > 1)
    off_grid = sorted(s for s in by_stamp if s % period_ns != phase_ns)
    if conflicts:
        problems.append(
            f"{topic}: {plural(len(conflicts), 'stamp')} with different messages (same stamp, different content): "
            + format_stamps(conflicts, 9)
        )
    if off_grid:
        problems.append(
            f"{topic}: {plural(len(off_grid), 'stamp')} off the {period_ns * 1e-9:g} s step grid "
            f"(t mod T = {phase_ns * 1e-9:.{decimals}f} s): " + format_stamps(off_grid, 9)
        )
    entry = TopicCompleteness(
        messages=messages, unique_stamps=len(by_stamp), duplicates=duplicates,
        conflicting_stamps=len(conflicts), off_grid_stamps=len(off_grid),
    )
    on_grid = sorted(s for s in by_stamp if s % period_ns == phase_ns)
    return entry, on_grid


def _check_vision(
    messages: Sequence[StampedPayload], period_ns: int, phase_ns: int, first_ns: int, last_ns: int,
    decimals: int, report: CompletenessReport,
) -> None:
    by_stamp, duplicates = _group_by_stamp(messages)
    entry, on_grid = _topic_basics(
        VISION_TOPIC, by_stamp, duplicates, len(messages), period_ns, phase_ns, decimals, report.problems
    )
    report.per_topic[VISION_TOPIC] = entry
    if len(on_grid) < 2:
        report.notes.append(f"{VISION_TOPIC}: {plural(len(on_grid), 'on-grid sample')}: spacing not checked")
        return
    spacing_ns = infer_period_ns(on_grid)
    if spacing_ns % period_ns:
        report.notes.append(
            f"{VISION_TOPIC}: median spacing {spacing_ns * 1e-9:g} s is not a whole number of steps: "
            "gaps not checked"
        )
        return
    entry.every_steps = spacing_ns // period_ns
    own_phase = on_grid[0] % spacing_ns
    on_own_grid = [s for s in on_grid if s % spacing_ns == own_phase]
    entry.off_own_grid_stamps = len(on_grid) - len(on_own_grid)
    start = first_ns + (own_phase - first_ns) % spacing_ns  # first own-grid stamp of the run
    if start <= last_ns:
        entry.missing_steps, entry.missing_ranges_ns = _missing_on_grid(on_own_grid, start, last_ns, spacing_ns)
    if entry.missing_steps:
        report.notes.append(
            f"{VISION_TOPIC}: missing {plural(entry.missing_steps, 'sample')} of its "
            f"every-{entry.every_steps}-steps grid in " + format_ranges(entry.missing_ranges_ns, decimals)
            + " (information, not a problem)"
        )
    if entry.off_own_grid_stamps:
        report.notes.append(
            f"{VISION_TOPIC}: {plural(entry.off_own_grid_stamps, 'sample')} off its "
            f"every-{entry.every_steps}-steps grid"
        )


def check_completeness(
    stamped_topics: Mapping[str, Sequence[StampedPayload]],
    period_ns: int | None = None,
    lockstep: bool | None = None,
    plant_mode: str | None = None,
) -> CompletenessReport:
    """Check that a lockstep bag has one message per step on every per-step topic.

    Parameters
    ----------
    stamped_topics : mapping of str to sequence of (int, bytes)
        ``{topic: [(header stamp [ns], CDR bytes), ...]}`` of the topics to check (only those
        of :data:`PER_STEP_TOPICS` and :data:`VISION_TOPIC` are looked at, in any order;
        the caller has checked their types, :func:`select_checked_topics`). Topics with no
        message are not checked.
    period_ns : int, optional
        Step period T [ns]; default: inferred (:func:`infer_period_ns`) from ``/mmam/truth``,
        else from the first per-step topic present.
    lockstep : bool, optional
        ``None``: decide from the data (module docstring); ``True``: check as a lockstep bag
        whatever the data; ``False``: do not check.
    plant_mode : str, optional
        The plant's ``mode`` from its ``/diagnostics``, when recorded; a mode other than
        ``lockstep`` makes the automatic decision "not lockstep".

    Returns
    -------
    CompletenessReport

    Raises
    ------
    CompletenessError
        If ``period_ns`` is not a positive integer, or the period inferred from a forced
        check's reference topic is not a whole number of ns (or it has fewer than 2 stamps).
    """
    if period_ns is not None and (isinstance(period_ns, bool) or not isinstance(period_ns, int) or period_ns < 1):
        raise CompletenessError(f"the step period must be a positive whole number of ns, got {period_ns!r}")
    if lockstep is False:
        return CompletenessReport(lockstep=False, reason="completeness check switched off")
    present = [t for t in PER_STEP_TOPICS if stamped_topics.get(t)]
    if not present:
        return CompletenessReport(lockstep=False, reason="no per-step topic with messages: not a lockstep bag")
    if lockstep is None:
        if TRUTH_TOPIC not in present:
            return CompletenessReport(lockstep=False, reason=f"no {TRUTH_TOPIC} messages: not a lockstep bag")
        if plant_mode is not None and plant_mode != "lockstep":
            return CompletenessReport(
                lockstep=False, reason=f"the plant's {DIAGNOSTICS_TOPIC} say mode {plant_mode}: not a lockstep bag"
            )
    reference = TRUTH_TOPIC if TRUTH_TOPIC in present else present[0]
    reference_stamps = [s for s, _payload in stamped_topics[reference]]
    if period_ns is None:
        try:
            period_ns = infer_period_ns(reference_stamps)
        except CompletenessError as exc:
            if lockstep is None:
                return CompletenessReport(lockstep=False, reason=f"{reference}: {exc}: not a lockstep bag")
            raise CompletenessError(f"{reference}: {exc}") from None
        source = f"the median step of {reference}"
    else:
        source = "given"
    phase_ns, on_grid_share = _grid_phase(reference_stamps, period_ns)
    if lockstep is None and on_grid_share < MIN_ON_GRID_FRACTION:
        return CompletenessReport(
            lockstep=False, period_ns=period_ns,
            reason=(f"only {on_grid_share:.0%} of the {reference} stamps lie on one {period_ns * 1e-9:g} s grid: "
                    "not a lockstep bag"),
        )
    report = CompletenessReport(
        lockstep=True, period_ns=period_ns,
        reason=(f"{reference} stamps on one {period_ns * 1e-9:g} s grid, period {source}" if lockstep is None
                else f"checked as asked, period {source}"),
    )
    grouped = {topic: _group_by_stamp(stamped_topics[topic]) for topic in present}
    on_grid_all = [s for by_stamp, _dup in grouped.values() for s in by_stamp if s % period_ns == phase_ns]
    first_ns, last_ns = min(on_grid_all), max(on_grid_all)
    report.first_stamp_ns, report.last_stamp_ns = first_ns, last_ns
    report.steps = (last_ns - first_ns) // period_ns + 1
    decimals = seconds_decimals(period_ns, first_ns)
    for topic in present:
        by_stamp, duplicates = grouped[topic]
        entry, on_grid = _topic_basics(
            topic, by_stamp, duplicates, len(stamped_topics[topic]), period_ns, phase_ns, decimals, report.problems
        )
        entry.missing_steps, entry.missing_ranges_ns = _missing_on_grid(on_grid, first_ns, last_ns, period_ns)
        if entry.missing_steps:
            report.problems.append(
                f"{topic}: missing {plural(entry.missing_steps, 'step')} in "
                + format_ranges(entry.missing_ranges_ns, decimals)
            )
        report.per_topic[topic] = entry
    if COMMAND_TOPIC in present and TRUTH_TOPIC in present:
        truth_stamps = grouped[TRUTH_TOPIC][0]
        orphans = sorted(s for s in grouped[COMMAND_TOPIC][0] if s not in truth_stamps)
        report.commands_without_truth = len(orphans)
        if orphans:
            report.problems.append(
                f"{COMMAND_TOPIC}: {plural(len(orphans), 'command stamp')} with no {TRUTH_TOPIC} message "
                "(the plant state a command answers) in " + format_ranges(_runs(orphans, period_ns), decimals)
            )
    if stamped_topics.get(VISION_TOPIC):
        _check_vision(stamped_topics[VISION_TOPIC], period_ns, phase_ns, first_ns, last_ns, decimals, report)
    return report


# ---------------------------------------------------------------------------------- bag wiring
def plant_mode_from_diagnostics(messages: Iterable[Any]) -> str | None:
    """The plant simulator's ``mode`` from deserialized ``diagnostic_msgs/DiagnosticArray`` messages.

    Returns
    -------
    str or None
        The first ``mode`` value of a status with ``hardware_id`` :data:`PLANT_HARDWARE_ID`;
        None if there is none.
    """
    for array in messages:
        for status in getattr(array, "status", []):
            if getattr(status, "hardware_id", "") != PLANT_HARDWARE_ID:
                continue
            for pair in getattr(status, "values", []):
                if pair.key == "mode":
                    return str(pair.value)
    return None


def check_bag_completeness(
    contents: Any, period_ns: int | None = None, lockstep: bool | None = None
) -> CompletenessReport:
    """:func:`check_completeness` of a read bag (a :class:`mmam_bag.reader.BagContents`).

    Takes the header stamps and CDR bytes of the per-step and vision topics that have the
    graph's types (others get a note), and the plant's mode from ``/diagnostics`` if
    recorded. A message whose stamp cannot be read is a problem (and is left out).

    Raises
    ------
    CompletenessError
        As :func:`check_completeness`.
    """
    checked, type_notes = select_checked_topics(contents.topics)
    stamped: dict[str, list[StampedPayload]] = {topic: [] for topic in checked}
    unreadable: dict[str, int] = {}
    diagnostics = []
    diagnostics_type = graph_topic_types()[DIAGNOSTICS_TOPIC]
    for message in contents.messages:
        if message.topic in stamped:
            try:
                stamp = header_stamp_ns(message.msgtype, message.rawdata, lambda m=message: m.message)
            except Exception:  # noqa: BLE001 - BagError, ValueError, struct.error: all "unreadable"
                unreadable[message.topic] = unreadable.get(message.topic, 0) + 1
                continue
            stamped[message.topic].append((stamp, message.rawdata))
        elif message.topic == DIAGNOSTICS_TOPIC and message.msgtype == diagnostics_type:
            try:
                diagnostics.append(message.message)
            except Exception:  # noqa: BLE001 - an undecodable diagnostics message only loses the hint
                continue
    report = check_completeness(
        stamped, period_ns=period_ns, lockstep=lockstep, plant_mode=plant_mode_from_diagnostics(diagnostics)
    )
    if report.lockstep:
        report.problems[:0] = [
            f"{topic}: {plural(count, 'message')} whose header stamp cannot be read (left out)"
            for topic, count in unreadable.items()
        ]
    report.notes[:0] = type_notes
    empty = [topic for topic in checked if not stamped[topic] and topic not in unreadable]
    if report.lockstep and empty:
        report.notes.append(f"no messages on {', '.join(empty)}: not checked")
    counts = {topic: 0 for topic in OPTIONAL_TOPICS if topic in contents.topics}
    for message in contents.messages:
        if message.topic in counts:
            counts[message.topic] += 1
    if report.lockstep:
        report.notes += [f"{topic}: {plural(count, 'message')} (optional, not per step: not checked)"
                         for topic, count in counts.items()]
    return report
