"""The one rule for time of every node: which stamps an input stream accepts (docs/reliability.md).

Pure module (no rclpy). Each node keeps one :class:`StampRule` per input stream (the truth
stream of a sensor node; the estimate, LVDT and encoder streams of the controller; the
accelerometer and vision streams of the estimator). The stream's *now* is the stamp of the
last sample the rule accepted; the node never takes its notion of time from anything else.

The rule, for a sample stamped ``t`` on a stream of nominal period ``P`` whose now is ``n``:

* ``t < 0``: rejected (``negative``); a stamp never is.
* no sample accepted yet: accepted, ``t`` becomes now (the first sample sets the reference).
* ``t == n``: ``repeat`` (a lockstep re-send: the node answers it again, it does not move now).
* ``n < t <= n + A``: accepted (``new``), now = ``t``. ``A = MAX_AHEAD_PERIODS * P``.
* ``t > n + A``: rejected (``ahead``); ``t < n``: rejected (``old``). Neither moves now.
* Re-synchronisation: when :data:`RESYNC_SAMPLES` rejected samples in a row each advance on
  the one before by at most ``A`` (a stream that really restarted or jumped, not one stray
  stamp), the last of them is accepted (``resync``) and becomes now.

Why ``A = 5 P``: in lockstep the plant publishes step ``k + 1`` only after it has the command
of step ``k``, so a stream's next stamp is its last plus one period; a larger gap means
samples were lost. Five periods admit four samples lost in a row (each such loss costs the
controller one watchdog step, ``input_timeout_s``). A stamp beyond that is not a step the
protocol can produce; a real jump (a restarted plant, a stream lost for longer) is taken up
after three consistent samples, which a single stray message cannot fake.

``/clock`` has its own rule (:func:`clock_verdict`): a negative clock is ignored; a clock that
goes backwards is a reset (a restarted plant or a looping player), passed on and counted.
"""

from __future__ import annotations

import enum

__all__ = [
    "MAX_AHEAD_PERIODS",
    "WALL_CLOCK_MAX_AHEAD_PERIODS",
    "RESYNC_SAMPLES",
    "TimeVerdict",
    "StampRule",
    "ClockVerdict",
    "clock_verdict",
]

MAX_AHEAD_PERIODS = 5
"""A stamp may lead the stream's now by at most this many nominal periods (module docstring)."""

WALL_CLOCK_MAX_AHEAD_PERIODS = 50
"""The bound ``A`` on the wall clock (a rig, ``run_graph --wall-clock``; the nodes'
``max_ahead_periods`` parameter). There a gap is samples lost on the wire or shed by a shallow
input queue (``qos.WALL_CLOCK_INPUT_DEPTH``), not a step the protocol cannot produce: with 5 %
frame loss and a loaded host, gaps of 6-10 periods came every second and each cost three
rejected samples before the re-synchronisation. 50 periods (0.1 s at 2 ms) is the estimator's
``max_accel_gap_s``, past which it restarts its filter anyway; a stamp further ahead than that
is still rejected."""

RESYNC_SAMPLES = 3
"""Consistent rejected samples in a row after which a stream is re-synchronised to them."""


class TimeVerdict(enum.Enum):
    """What :meth:`StampRule.check` decided for one stamp."""

    NEW = "new"
    """Accepted: the stream's now moved to the stamp."""
    REPEAT = "repeat"
    """The stream's now again (a re-sent step): not a new sample."""
    OLD = "old"
    """Before the stream's now: rejected."""
    AHEAD = "ahead"
    """More than the bound ahead of the stream's now: rejected."""
    NEGATIVE = "negative"
    """A negative stamp: rejected."""
    RESYNC = "resync"
    """Accepted after :data:`RESYNC_SAMPLES` consistent rejected samples: now moved (back or on)."""

    @property
    def accepted(self) -> bool:
        """Whether the sample is a new one to use (NEW or RESYNC)."""
        return self in (TimeVerdict.NEW, TimeVerdict.RESYNC)


class StampRule:
    """The time rule for one input stream (module docstring).

    Parameters
    ----------
    period_ns : int
        Nominal period of the stream [ns], > 0.
    max_ahead_periods : int
        The bound ``A`` in periods (default :data:`MAX_AHEAD_PERIODS`).
    resync_samples : int
        Default :data:`RESYNC_SAMPLES`.

    Attributes
    ----------
    now_ns : int or None
        The last accepted stamp [ns].
    counts : dict of str to int
        Samples per verdict (``new``, ``repeat``, ``old``, ``ahead``, ``negative``, ``resync``).
    """

    def __init__(self, period_ns: int, max_ahead_periods: int = MAX_AHEAD_PERIODS,
                 resync_samples: int = RESYNC_SAMPLES) -> None:
        for name, value in (("period_ns", period_ns), ("max_ahead_periods", max_ahead_periods),
                            ("resync_samples", resync_samples)):
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        self.period_ns = period_ns
        self.max_ahead_ns = max_ahead_periods * period_ns
        self.resync_samples = resync_samples
        self.now_ns: int | None = None
        self.counts = {v.value: 0 for v in TimeVerdict}
        self._candidate_ns: int | None = None
        self._candidate_count = 0

    @property
    def rejected(self) -> int:
        """Samples rejected so far (old, ahead, negative)."""
        return self.counts["old"] + self.counts["ahead"] + self.counts["negative"]

    def check(self, t_ns: int) -> TimeVerdict:
        """Classify the stamp ``t_ns`` [ns] and update the stream's now (module docstring)."""
        verdict = self._classify(int(t_ns))
        self.counts[verdict.value] += 1
        return verdict

    def _classify(self, t_ns: int) -> TimeVerdict:
        if t_ns < 0:
            return TimeVerdict.NEGATIVE
        now = self.now_ns
        if now is None or now < t_ns <= now + self.max_ahead_ns:
            self._accept(t_ns)
            return TimeVerdict.NEW
        if t_ns == now:
            return TimeVerdict.REPEAT
        if t_ns == self._candidate_ns:
            return TimeVerdict.OLD if t_ns < now else TimeVerdict.AHEAD
        candidate = self._candidate_ns
        if candidate is not None and candidate < t_ns <= candidate + self.max_ahead_ns:
            self._candidate_count += 1
        else:
            self._candidate_count = 1
        self._candidate_ns = t_ns
        if self._candidate_count >= self.resync_samples:
            self._accept(t_ns)
            return TimeVerdict.RESYNC
        return TimeVerdict.OLD if t_ns < now else TimeVerdict.AHEAD

    def _accept(self, t_ns: int) -> None:
        self.now_ns = t_ns
        self._candidate_ns = None
        self._candidate_count = 0


class ClockVerdict(enum.Enum):
    """What the ``/clock`` rule decided for one clock sample."""

    ACCEPTED = "accepted"
    """At or after the last clock: passed on."""
    RESET = "reset"
    """Before the last clock: a reset (restarted plant, looping player), passed on and counted."""
    NEGATIVE = "negative"
    """Negative: ignored (the node's clock keeps its last value)."""


def clock_verdict(t_ns: int, last_ns: int | None) -> ClockVerdict:
    """The ``/clock`` rule for a clock sample ``t_ns`` after the last passed-on ``last_ns``."""
    if t_ns < 0:
        return ClockVerdict.NEGATIVE
    if last_ns is not None and t_ns < last_ns:
        return ClockVerdict.RESET
    return ClockVerdict.ACCEPTED
