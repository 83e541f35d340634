"""Lockstep input assembly and the steady-clock watchdog (pure)."""

from __future__ import annotations

import pytest

from mmam_controller.inputs import FreshnessWatchdog, LockstepInputs

MS = 1_000_000
TIMEOUT = 100 * MS


def test_step_ready_when_all_three_arrive():
    sync = LockstepInputs(TIMEOUT)
    assert sync.add("lvdt", 2 * MS, 1.0, 0) is None
    assert sync.add("encoder", 2 * MS, 2.0, 0) is None
    decision = sync.add("estimate", 2 * MS, 3.0, 0)
    assert decision.compute and decision.stamp_ns == 2 * MS
    assert decision.values == {"lvdt": 1.0, "encoder": 2.0, "estimate": 3.0}
    # A late duplicate for a finished step is counted, not used.
    assert sync.add("estimate", 2 * MS, 3.0, 0) is None
    assert sync.late_inputs == 1


def test_missing_estimate_trips_after_timeout_then_answers_each_step_at_once():
    sync = LockstepInputs(TIMEOUT)
    sync.add("lvdt", 0, 0.0, steady_ns=0)
    sync.add("encoder", 0, 0.0, steady_ns=0)
    assert sync.poll(TIMEOUT) is None  # not yet longer than the timeout
    decision = sync.poll(TIMEOUT + 1)
    assert not decision.compute and decision.stamp_ns == 0
    assert decision.missing == ("estimate",)
    assert "no estimate" in decision.reason
    assert sync.tripped
    # Next step: the live inputs suffice for an immediate zero answer.
    assert sync.add("lvdt", 2 * MS, 0.0, TIMEOUT + 2) is None
    decision = sync.add("encoder", 2 * MS, 0.0, TIMEOUT + 2)
    assert not decision.compute and decision.stamp_ns == 2 * MS
    # A late estimate for an answered step shows it is alive: the trip clears, next step waits.
    assert sync.add("estimate", 2 * MS, 0.0, TIMEOUT + 2) is None
    assert not sync.tripped
    sync.add("lvdt", 4 * MS, 0.0, TIMEOUT + 3)
    assert sync.add("encoder", 4 * MS, 0.0, TIMEOUT + 3) is None
    # Recovery: the step completes and computes again.
    decision = sync.add("estimate", 4 * MS, 0.0, TIMEOUT + 3)
    assert decision.compute and decision.stamp_ns == 4 * MS and not sync.tripped


def test_incomplete_older_steps_are_dropped_by_a_newer_complete_one():
    sync = LockstepInputs(TIMEOUT)
    sync.add("lvdt", 0, 0.0, 0)
    for kind in ("lvdt", "encoder", "estimate"):
        decision = sync.add(kind, 2 * MS, 0.0, 0)
    assert decision.compute and decision.stamp_ns == 2 * MS
    assert sync.poll(10 * TIMEOUT) is None


def test_freshness_watchdog():
    watchdog = FreshnessWatchdog(TIMEOUT, start_ns=0)
    assert watchdog.stale(TIMEOUT) == ()
    for kind in ("estimate", "lvdt", "encoder"):
        watchdog.feed(kind, 50 * MS)
    watchdog.feed("lvdt", 200 * MS)
    watchdog.feed("encoder", 200 * MS)
    assert watchdog.stale(150 * MS + 1) == ("estimate",)
    assert "no estimate" in watchdog.reason(150 * MS + 1)
    assert watchdog.reason(100 * MS) == ""


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"input_timeout: must be a positive integer"):
        LockstepInputs(0)
    with pytest.raises(ValueError, match=r"input kind 'gps' is not one of"):
        LockstepInputs(TIMEOUT).add("gps", 0, 0.0, 0)


def test_watchdog_trips_against_a_plant_that_keeps_stepping():
    """A wall-clock plant steps on: the newest step is always fresh, the oldest one's age trips."""
    from mmam_controller.inputs import LockstepInputs

    timeout = 100
    inputs = LockstepInputs(timeout)
    decision = None
    for k in range(200):  # lvdt and encoder every 2 ns of steady time, the estimate never
        inputs.add("lvdt", k, 0.0, 2 * k)
        inputs.add("encoder", k, 0.0, 2 * k)
        decision = inputs.poll(2 * k) or decision
        if decision:
            break
    assert decision is not None and decision.missing == ("estimate",)
    assert decision.stamp_ns == timeout // 2 + 1  # the newest step, when the oldest passed the timeout


def test_a_stray_single_input_is_not_taken_for_the_step():
    from mmam_controller.inputs import LockstepInputs

    inputs = LockstepInputs(100)
    inputs.add("estimate", 10**12, 0.0, 0)  # one stray estimate, far ahead
    inputs.add("lvdt", 0, 0.0, 0)
    inputs.add("encoder", 0, 0.0, 0)
    decision = inputs.poll(1000)
    assert decision.stamp_ns == 0 and decision.missing == ("estimate",)
    inputs.resync("estimate", 2)  # the time rule re-synchronised the estimate stream
    assert inputs.poll(10**6) is None  # the stray is gone
