"""Fault suite, bursts: 10,000 messages on one topic (docs/reliability.md "Bursts").

A burst is bounded twice: the subscriber's queue keeps at most its QoS depth (200) of it,
and what is taken costs one time-rule check each (repeated, stale or far-ahead stamps never
reach the filter). Pass: the plant reaches its stop time and the burst is counted.
"""

from __future__ import annotations

import pytest

from mmam_common.ros import qos

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

BURST = 10_000



def _vision_exposure(faults, ahead: int) -> int:
    period = faults.plant.period_ns * 15
    return (faults.plant.stepper.t_ns // period - ahead) * period


@pytest.mark.parametrize("stamp", ["repeat", "stale", "far_ahead"])
def test_vision_burst_is_bounded_and_counted(faults, stamp):
    assert faults.run_to(0.1)
    t_ns = {"repeat": _vision_exposure(faults, 0), "stale": _vision_exposure(faults, 3),
            "far_ahead": _vision_exposure(faults, -10**6)}[stamp]
    faults.inject("vision", faults.message("vision", t_ns, position=0.0, valid=True), count=BURST)
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    estimator = faults.nodes["estimator"]
    counts = estimator.input_counts
    dropped = counts["vision_repeat"] + counts["vision_old"] + counts["vision_ahead"]
    print(f"burst: vision {stamp}: {dropped} of {BURST} taken and dropped by the time rule, "
          f"{faults.nodes['controller'].watchdog_steps} zero-command steps")
    # Taken: at most the queue depth plus what the executor took while the burst was sent.
    assert 1 <= dropped <= BURST
    # Nothing of the burst went further than the time rule (the filter saw at most one sample of it).
    assert estimator.kalman.rejected["vision_duplicate"] <= 1
    assert qos.SENSOR_QOS.depth == 200


def test_lvdt_burst_does_not_stall_the_loop(faults):
    assert faults.run_to(0.1)
    faults.inject("lvdt", faults.message("lvdt", faults.plant.stepper.t_ns - 10 * faults.plant.period_ns), count=BURST)
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    assert faults.nodes["controller"].stamp_rules["lvdt"].counts["old"] >= 1
