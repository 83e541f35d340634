"""Soak: the whole lockstep graph for 10 minutes of simulated time (marker ``soak``; scripts/soak.sh).

Pass: every step answered (commands received = steps + 1); at most ``WATCHDOG_LIMIT`` of the
steps zeroed by the controller's watchdog, and no input rejected but the late ones those leave;
the process's resident memory flat: its growth from minute 1 to the end below
``RSS_GROWTH_LIMIT_MB``. ``MMAM_SOAK_S`` sets the simulated time (default 600 s).
"""

from __future__ import annotations

import os

import pytest

from mmam_experiments.runners.fault_graph import FaultGraph

SOAK_S = float(os.environ.get("MMAM_SOAK_S", "600"))

RSS_GROWTH_LIMIT_MB = 20.0
"""Stated before the run: 270,000 steps from minute 1 to minute 10; a leak of one 75-byte
object per step (the smallest Python object with a dict entry) would grow 20 MB."""


WATCHDOG_LIMIT = 1e-3
"""Stated before the run: the graph runs no fault, so a watchdog step is a stall of the one
executor longer than ``input_timeout_s`` (0.5 s here), which a loaded machine does now and
then; more than one step in a thousand would be a fault of the graph, not of the machine."""


def _rss_mb() -> float:
    with open("/proc/self/statm", encoding="ascii") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.soak
@pytest.mark.graph
def test_soak_in_sim_time():
    with FaultGraph(duration_s=SOAK_S, keep_messages=False) as faults:
        warm_s = min(60.0, SOAK_S / 10)
        assert faults.run_to(warm_s, wall_timeout_s=36 * SOAK_S)
        rss_warm = _rss_mb()
        assert faults.run_until(lambda: faults.plant.stepper.stopped, wall_timeout_s=36 * SOAK_S)
        steps = faults.plant.stepper.k
        assert faults.run_until(lambda: faults.received["command"] >= steps + 1, 30.0)
        rss_end = _rss_mb()
        controller = faults.nodes["controller"]
        report = {"sim_s": SOAK_S, "steps": steps, "commands": faults.received["command"],
                  "statuses": faults.received["status"], "watchdog_steps": controller.watchdog_steps,
                  "rejected_inputs": controller.rejected_inputs_total, "rss_warm_mb": round(rss_warm, 1),
                  "rss_end_mb": round(rss_end, 1)}
        print(f"soak: {report}")
        assert faults.received["command"] == steps + 1
        assert controller.watchdog_steps <= WATCHDOG_LIMIT * steps
        # A watchdog step leaves its late input behind (counted); nothing else is rejected.
        assert controller.rejected_inputs_total == controller.lockstep.late_inputs <= 3 * controller.watchdog_steps
        assert rss_end - rss_warm < RSS_GROWTH_LIMIT_MB
