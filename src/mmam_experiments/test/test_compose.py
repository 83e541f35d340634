"""Composition: several nodes in one process, the same numbers as one process each."""

from __future__ import annotations

import numpy as np
import pytest

from mmam_common.rig.validation import ParameterError
from mmam_experiments.case import GRAPH_NODES
from mmam_experiments.runners import compose
from mmam_experiments.runners.run_graph import COMPOSED_PROCESS, graph_processes


def test_arguments_split_into_nodes_and_ros_arguments():
    names, ros = compose.parse_arguments(["estimator", "controller", "--ros-args", "-p", "x:=1"])
    assert names == ["estimator", "controller"]
    assert ros == ["--ros-args", "-p", "x:=1"]


@pytest.mark.parametrize(("argv", "match"), [
    ([], "no node given"),
    (["--ros-args"], "no node given"),
    (["estimator", "kalman"], "unknown node 'kalman'"),
    (["controller", "controller"], "node 'controller' named twice"),
])
def test_bad_node_lists_are_refused(argv, match):
    with pytest.raises(compose.ComposeError, match=match):
        compose.parse_arguments(argv)


def test_the_entry_point_says_what_is_wrong_in_one_line(capsys):
    assert compose.main(["estimator", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: compose: unknown node 'nope'")


def test_every_graph_node_is_composable_and_its_class_is_found():
    assert set(GRAPH_NODES) <= set(compose.COMPOSABLE_NODES)
    for name, factory in zip(compose.COMPOSABLE_NODES, compose.node_factories(list(compose.COMPOSABLE_NODES))):
        assert factory.__name__ == compose.COMPOSABLE_NODES[name].split(":")[1]


def test_the_composed_process_starts_where_its_first_node_would():
    processes, executables = graph_processes(("controller", "estimator"))
    assert processes == ["recorder", COMPOSED_PROCESS, "accelerometer", "vision", "beam_view", "plant"]
    assert executables[COMPOSED_PROCESS] == ("mmam_experiments", "compose", "estimator", "controller")
    assert graph_processes(())[0] == list(GRAPH_NODES)
    with pytest.raises(ParameterError, match="'kalman' is not one of"):
        graph_processes(("kalman",))
    with pytest.raises(ParameterError, match="named twice"):
        graph_processes(("plant", "plant"))


@pytest.mark.graph
@pytest.mark.slow
def test_a_composed_lockstep_graph_gives_the_separate_processes_numbers_bit_for_bit(tmp_path):
    # Lockstep is deterministic (docs/architecture.md): composition changes the processes, not
    # one message, so every recorded series is the same.
    from mmam_bag.reader import read_messages
    from mmam_experiments.analysis import series_from_messages
    from mmam_experiments.case import paper_case
    from mmam_experiments.runners.run_graph import run_graph_case

    case = paper_case("mmam", strike_time_s=0.2, duration_s=0.6, lvdt_seed=11, accel_seed=12, vision_seed=13)
    series = []
    for label, nodes in (("separate", ()), ("composed", ("estimator", "controller"))):
        result = run_graph_case(case, tmp_path / label, log=lambda _line: None, compose=nodes)
        assert result.ok, result.errors
        assert sorted(result.exits) == sorted(graph_processes(nodes)[0])
        grouped: dict[str, list] = {}
        for record in read_messages(result.bag):
            grouped.setdefault(record.topic, []).append(record.message)
        series.append(series_from_messages(grouped["/mmam/truth"], grouped["/mmam/command"],
                                           vision=grouped["/mmam/vision"], estimates=grouped["/mmam/estimate"]))
    assert len(series[0]["t"]) > 250
    for key in ("t", "y", "y_dot", "stroke", "base_position", "coil_voltage", "base_voltage",
                "estimate_t", "estimate_y", "estimate_y_dot", "vision_t", "vision_y"):
        np.testing.assert_array_equal(series[0][key], series[1][key], err_msg=key)


def test_rig_bench_summarises_runs_as_median_and_range():
    from mmam_experiments.checks.rig_bench import FIGURES, markdown, summarise

    runs = [dict.fromkeys(FIGURES, float(v)) for v in (3.0, 1.0, 2.0)]
    summary = summarise(runs)
    assert summary["latency_p99_ms"] == {"median": 2.0, "min": 1.0, "max": 3.0}
    table = markdown({"composed": summary}, [1.5, 2.5], runs=3)
    assert "| composed | 2.00 [1.00, 3.00] | 2.00 [1.00, 3.00] | 2.00 [1.00, 3.00] | 200.00% [100.00%, 300.00%] |" in table
    assert "Load average (1 min) at the runs: 1.5-2.5." in table


def test_rig_bench_refuses_an_unknown_variant(usage_error):
    from mmam_experiments.checks import rig_bench

    assert "expected distinct names of bare,loop_host," in usage_error(rig_bench.main, ["--variants", "composed,fast"])


def test_rig_bench_core_reference_is_the_rig_case_from_the_paper_seeds_and_spreads_over_others():
    import numpy as np

    from mmam_experiments.case import paper_case
    from mmam_experiments.checks.rig_bench import core_reference
    from mmam_experiments.closed_loop import run_case

    ref = core_reference("base", 2, settle_s=1.0, duration_s=2.0)
    # The rig's case: the strike 1 s in, the rms after it of y less its last value before it.
    s = run_case(paper_case("base", strike_time_s=1.0, duration_s=3.0)).series
    window = s["t"] >= 0.5
    t, y = s["t"][window], s["y"][window]
    after = t >= 1.0 - 1e-12
    y0 = y[~after][-1]
    assert ref["paper_seeds_rms_y_mm"] == pytest.approx(1e3 * np.sqrt(np.mean((y[after] - y0) ** 2)), rel=1e-9)
    assert ref["settle_s"] == 1.0
    assert ref["rms_y_mm"][0] != ref["rms_y_mm"][1]  # another noise draw, another rms
    assert ref["min"] <= ref["median"] <= ref["max"]
