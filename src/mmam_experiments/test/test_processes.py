"""The six-process graph: a run, its refusal of a used directory, and bounded shutdown cycles."""

from __future__ import annotations

import random
import signal
import subprocess
import sys

import pytest

from mmam_common.rig.validation import ParameterError
from mmam_experiments.case import paper_case
from mmam_experiments.checks import stress_shutdown
from mmam_experiments.runners.processes import RESEND_S, NodeExit, ProcessGraph
from mmam_experiments.runners.run_graph import run_graph_case


def test_classify_a_node_exit():
    ok = NodeExit("vision", 0, 0.4, False, False)
    assert stress_shutdown._classify(ok, "", "stepping") == (None, False)
    slow = NodeExit("vision", 0, 2.3, False, False)
    assert stress_shutdown._classify(slow, "", "stepping")[0] == "vision: took 2.30 s (bound 2 s)"
    killed = NodeExit("vision", None, 3.0, True, False)
    assert "killed" in stress_shutdown._classify(killed, "", "stepping")[0]
    forced = NodeExit("vision", 3, 1.7, False, True)
    assert "deadline guard" in stress_shutdown._classify(forced, "", "stepping")[0]
    early = NodeExit("vision", -signal.SIGTERM, 0.1, False, False)
    assert stress_shutdown._classify(early, "", "startup") == (None, True)  # before main(): Python's own end
    assert stress_shutdown._classify(early, "", "stepping")[0] == f"vision: exit code {-signal.SIGTERM}"
    # SIGINT inside rclpy's C extension import (CI smoke, cycle 7): exit 1, the KeyboardInterrupt
    # as the cause of an ImportError, and spin_node's name in an import line only: before main.
    during_import = ("KeyboardInterrupt\n\nThe above exception was the direct cause of the following exception:\n"
                     '  File ".../accelerometer_node.py", line 19, in <module>\n'
                     "    from mmam_common.ros.node_main import spin_node\n"
                     "ImportError: initialization failed\n")
    one = NodeExit("accelerometer", 1, 0.3, False, False)
    assert stress_shutdown._classify(one, during_import, "startup") == (None, True)
    in_spin = 'Traceback:\n  File ".../node_main.py", line 80, in spin_node\nKeyboardInterrupt\n'
    assert stress_shutdown._classify(one, in_spin, "startup")[0] == "accelerometer: exit code 1"
    again = NodeExit("vision", 0, 0.6, False, False, resent=1)
    assert stress_shutdown._classify(again, "", "startup") == (None, False)  # lost in its imports: listed
    assert stress_shutdown._classify(again, "", "stepping")[0] == (
        "vision: exited only after the signal was sent again (1x)")


_LOSES_THE_FIRST_SIGINT = """
import signal, sys, time
seen = []
signal.signal(signal.SIGINT, lambda *_: seen.append(1))  # as a swallowed KeyboardInterrupt: lost
print("ready", flush=True)
while len(seen) < 2:
    time.sleep(0.01)
"""


@pytest.mark.graph
def test_stop_sends_the_signal_again_to_a_node_that_lost_it(tmp_path):
    graph = ProcessGraph(tmp_path, {})
    try:
        child = subprocess.Popen([sys.executable, "-c", _LOSES_THE_FIRST_SIGINT], stdout=subprocess.PIPE,
                                 text=True, start_new_session=True)
        graph.processes["vision"] = child
        (graph.logs / "vision.log").write_text("")
        assert child.stdout.readline().strip() == "ready"
        exits = graph.stop(signum=signal.SIGINT)
    finally:
        graph.close()
    assert exits["vision"].returncode == 0 and not exits["vision"].killed
    assert exits["vision"].resent == 1
    assert RESEND_S <= exits["vision"].seconds


@pytest.mark.graph
@pytest.mark.slow
def test_shutdown_cycles_in_each_state(tmp_path):
    # One cycle per state; scripts/stress_shutdown.sh (CI) runs 30.
    rng = random.Random(0)
    for index, (state, signum) in enumerate((("startup", signal.SIGINT), ("stepping", signal.SIGTERM),
                                            ("after_plant", signal.SIGINT))):
        result = stress_shutdown.run_cycle(index, state, signum, tmp_path, rng)
        assert result.failures == [], result.failures
        assert result.slowest_s < 2.0


@pytest.mark.slow
def test_a_used_output_directory_is_refused(tmp_path):
    (tmp_path / "bag").mkdir()
    with pytest.raises(ParameterError, match="exists; choose another --out"):
        run_graph_case(paper_case("mmam", duration_s=1.0), tmp_path)
