"""Fault suite, time: far-ahead, repeated, backwards and negative stamps; a bad /clock.

Each test runs the whole lockstep graph (mmam_experiments.runners.fault_graph) on its own claimed ROS
domain and injects one fault. "No stall" is: the plant reaches its stop time (every step was
answered); the wall timeouts are safety nets only. docs/reliability.md "Time".
"""

from __future__ import annotations

import pytest

from mmam_experiments.runners.fault_graph import FaultGraph

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

AHEAD_NS = 100 * 10**9  # the case: a stamp 100 s ahead

# (topic, node whose stream rule must count the stamp, how to read its counts)
STREAMS = {
    "truth": ("accelerometer", lambda n: n.filter.rule.counts),
    "lvdt": ("controller", lambda n: n.stamp_rules["lvdt"].counts),
    "encoder": ("controller", lambda n: n.stamp_rules["encoder"].counts),
    "estimate": ("controller", lambda n: n.stamp_rules["estimate"].counts),
    "accel": ("estimator", lambda n: n.stamp_rules["accel"].counts),
    "vision": ("estimator", lambda n: n.stamp_rules["vision"].counts),
}



@pytest.mark.parametrize("kind", sorted(STREAMS))
def test_one_far_future_stamp_is_rejected_and_counted_and_lockstep_goes_on(faults, kind):
    assert faults.run_to(0.1)
    node_name, counts = STREAMS[kind]
    t_ns = faults.plant.stepper.t_ns + AHEAD_NS
    faults.inject(kind, faults.message(kind, t_ns))
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    assert counts(faults.nodes[node_name])["ahead"] == 1
    assert faults.nodes["controller"].watchdog_steps == 0


@pytest.mark.parametrize("kind", ["lvdt", "estimate", "truth"])
@pytest.mark.parametrize("offset_steps", [0, -10])
def test_repeated_and_backwards_stamps_do_not_stall(faults, kind, offset_steps):
    assert faults.run_to(0.1)
    t_ns = faults.plant.stepper.t_ns + offset_steps * faults.plant.period_ns
    faults.inject(kind, faults.message(kind, t_ns), count=5)
    assert faults.run_until(lambda: faults.plant.stepper.stopped), f"stalled at {faults.t_s} s"
    node_name, counts = STREAMS[kind]
    rule = counts(faults.nodes[node_name])
    assert rule["repeat"] + rule["old"] >= 5


@pytest.mark.parametrize("clock_ns, verdict", [(-5 * 10**9, "negative"), (1, "reset")])
def test_negative_or_backwards_clock_kills_no_node(clock_ns, verdict):
    nodes = ("plant", "accelerometer", "vision", "estimator", "controller")
    with FaultGraph(duration_s=0.3, overrides={n: {"use_sim_time": True} for n in nodes}) as faults:
        assert faults.run_to(0.1)
        faults.inject("clock", faults.message("clock", clock_ns))
        # A node that raised in its /clock callback would end the spin with the exception.
        assert faults.run_until(lambda: faults.plant.stepper.stopped)
        assert faults.run_until(lambda: all(faults.nodes[n].clock_guard.counts[verdict] >= 1 for n in nodes))
