"""bench's tables and the bare graph (no timings asserted: the figures live in docs/benchmarks.md)."""

from __future__ import annotations

import pytest

from mmam_experiments.checks import bench, graph_speed
from mmam_experiments.runners.bare_graph import BareVariant, run_in_process


def _result() -> dict:
    wall = {"latency_p50_ms": 0.8, "latency_p99_ms": 2.5, "latency_max_ms": 9.0, "missed_fraction": 0.01,
            "period_p99_ms": 2.1, "recorder_dropped": 0, "cpu_share": {"plant": 0.3}, "peak_y_m": 0.01}
    return {
        "machine": {"cpu": "cpu", "cores": 2, "avx512": False, "python": "3.11", "load_average": [1.0, 1.0, 1.0],
                    "date": "2026-12-15 00:00 UTC"},
        "quick": True,
        "one_process": {"events": {"rtf": 2.0, "limit_rtf": 4.0, "of_limit": 0.5},
                        "single": {"rtf": 0.5, "limit_rtf": 0.6, "of_limit": 0.83}},
        "processes": {"rtf": 1.1, "limit_rtf": 2.2},
        "wall_clock": {"quiet": wall, "sched_fifo": "permitted"},
        "choices": {"graph": 4.0, "bundled": 5.0},
        "plant_step": {"baseline_us": 3.0, "linear_us": 15.0, "nonlinear_us": 60.0},
        "profile_one_process": {"plant simulator": 0.1, "executor": 0.5},
    }


def test_markdown_has_every_row_and_the_ratios():
    text = graph_speed.markdown(_result())
    assert "| 1. lockstep, one process, events executor [× real time] | 2.00 | 4.00 | 0.50 |" in text
    assert "| 2. lockstep, separate processes, recorder on [× real time] | 1.10 | 2.20 | 0.50 | ≥ 1 |" in text
    assert "| quiet | 0.80 / 2.50 / 9.0 | 1.0% | 2.10 | 0 | plant 30% |" in text
    assert "| bundled | 5.00 | 1.25 |" in text
    assert "| non-linear path (0.2 ms sub-steps) | 60.0 | 20.0 | ≤ 100 |" in text
    assert "| plant simulator | 10% |" in text and "| executor | 50% |" in text


def test_write_docs_replaces_only_the_marked_block(tmp_path):
    doc = tmp_path / "benchmarks.md"
    doc.write_text(f"head\n{graph_speed._BEGIN}\nold\n{graph_speed._END}\ntail\n", encoding="utf-8")
    graph_speed.write_docs("new\n", doc)
    assert doc.read_text(encoding="utf-8") == f"head\n{graph_speed._BEGIN}\nnew\n{graph_speed._END}\ntail\n"
    (tmp_path / "plain.md").write_text("no markers\n", encoding="utf-8")
    with pytest.raises(RuntimeError, match="no bench markers"):
        graph_speed.write_docs("new\n", tmp_path / "plain.md")


@pytest.mark.graph
@pytest.mark.parametrize("variant", [BareVariant(), BareVariant(bundled=True), BareVariant(sensor_depth=1)])
def test_bare_graph_completes_its_steps(variant):
    assert run_in_process(20, "events", variant=variant) > 0.0


def test_cli_refuses_a_bad_load(usage_error):
    assert "argument --load: must be in [0, 64], got -1" in usage_error(bench.main, ["--load", "-1"])
