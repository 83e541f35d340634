"""run_graph's controller line (issue 15): the stroke_aware solve times and fallbacks read back
from the recorded controller status."""

from __future__ import annotations

import numpy as np

from mmam_bag.typestore import get_typestore
from mmam_bag.writer import BagWriter
from mmam_common.ros import topics
from mmam_experiments.runners.run_graph import controller_report

TIMING = "stroke_aware: per step p50 20 us, p99 90 us, max 120 us; 3 QP solves in 500 steps, p50 80, p99 95, max 99; 1 fallbacks"


def _status_bag(path, reasons):
    store = get_typestore()
    time_cls, header = store.types["builtin_interfaces/msg/Time"], store.types["std_msgs/msg/Header"]
    status = store.types["mmam_msgs/msg/ControllerStatus"]
    name = "/" + topics.CONTROLLER_STATUS
    with BagWriter(path) as writer:
        writer.add_topic(name, "mmam_msgs/msg/ControllerStatus")
        for k, reason in enumerate(reasons):
            t_ns = k * 2_000_000
            writer.write_message(name, 1_000_000_000 + t_ns, status(
                header(time_cls(0, t_ns), "base_link"), 0, reason, "stroke_aware", 0.0, 0.0, False, False, 0.0,
                np.zeros(9), 0))
    return path


def test_the_last_timing_line_and_the_fallbacks_are_reported(tmp_path):
    bag = _status_bag(tmp_path / "sa", ["", "fallback to LQR: QP infeasible; x", f"ok; {TIMING}", "",
                                        "fallback to LQR: solve took 900 us > budget 500 us", f"ok; {TIMING} (2)"])
    notes = controller_report(bag)
    assert notes == {"solve_timing": TIMING + " (2)", "fallback_steps": 2, "first_fallback": "fallback to LQR: QP infeasible"}


def test_a_plain_lqr_run_reports_nothing(tmp_path):
    assert controller_report(_status_bag(tmp_path / "lqr", ["", "", ""])) == {}
