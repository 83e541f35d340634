"""CommandTiming: latency, missed periods and the start-up backlog, in closed form."""

import math

import pytest

from mmam_plant_sim.timing import CommandTiming

T = 2_000_000  # ns


def test_latency_and_missed_periods_count_from_the_loops_start():
    ms = 1_000_000
    timing = CommandTiming()
    timing.on_step(0, 0)
    timing.on_advance(0)  # no answer yet: the estimator waits for its first camera frame
    timing.on_step(T, T)
    timing.on_advance(T)
    timing.on_step(2 * T, 2 * T)
    for k in range(3):  # the backlog, answered at once while step 2 is current
        timing.on_command(k * T, 2 * T + ms // 10)
    timing.on_advance(2 * T)  # the loop's first period: its command is in
    timing.on_step(3 * T, 3 * T)
    timing.on_command(3 * T, 3 * T + ms // 2)
    timing.on_advance(3 * T)
    timing.on_step(4 * T, 4 * T)
    timing.on_advance(4 * T)  # step 4's command is late: missed
    timing.on_step(5 * T, 5 * T)
    timing.on_command(4 * T, 4 * T + 5 * ms // 2)
    timing.on_command(5 * T, 5 * T + ms // 2)
    timing.on_advance(5 * T)
    timing.on_step(6 * T, 6 * T)
    report = timing.report()
    assert report["startup_steps"] == 2 and report["periods"] == 4
    assert report["missed"] == 1 and report["missed_fraction"] == pytest.approx(0.25)
    # latencies 0.1, 0.5, 2.5, 0.5 ms (the backlog's steps 0 and 1 not counted)
    assert report["latency_ms"]["n"] == 4 and report["latency_ms"]["max"] == pytest.approx(2.5)
    assert report["latency_ms"]["p50"] == pytest.approx(0.5)
    assert report["period_ms"]["p50"] == pytest.approx(2.0) and report["unmatched_commands"] == 0


def test_an_empty_run_reports_nan_not_an_error():
    report = CommandTiming().report()
    assert report["periods"] == 0 and math.isnan(report["missed_fraction"])
    assert report["latency_ms"]["n"] == 0 and math.isnan(report["latency_ms"]["p99"])
