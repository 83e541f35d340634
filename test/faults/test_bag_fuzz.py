"""Seeded bag mutations through every bag-reading tool (mmam_experiments.checks.bag_fuzz; issue 13).

The default suite runs a small seeded subset; the full run (>= 1000 mutations, both storages)
is behind the ``faults_long`` marker and ``scripts/fault_bags.sh``, which writes the figures
of docs/reliability.md ("Bags and tools").
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from mmam_experiments.checks import bag_tool_runs
from mmam_experiments.checks.bag_fuzz import run_fuzz
from mmam_experiments.checks.bag_mutations import KINDS, make_base_bags, make_mutations
from mmam_experiments.checks.bag_tool_runs import FAILURES, ToolRun, classify

ROOT = Path(__file__).resolve().parents[2]
SUBSET = 20
FULL = int(os.environ.get("MMAM_FAULT_BAGS", "1000"))
SEED = 13


@pytest.fixture(scope="module")
def base_bags(tmp_path_factory):
    return make_base_bags(tmp_path_factory.mktemp("fuzz") / "base")


def test_mutations_are_seeded_and_cover_every_kind_and_both_storages():
    first, again = make_mutations(200, SEED), make_mutations(200, SEED)
    assert first == again and make_mutations(200, SEED + 1) != first
    assert {m.kind for m in first} == set(KINDS)
    assert {m.storage for m in first} == {"mcap", "sqlite3"}


def test_classification_names_every_failure(tmp_path):
    bag = tmp_path / "bag"
    reference = ToolRun(0, "", "", result={"x": 1})
    assert classify(ToolRun(0, "", "", result={"x": 1}), reference, bag, "mcap", []) == "correct"
    assert classify(ToolRun(0, "", "", result={"x": 2}), reference, bag, "mcap", []) == "silent"
    assert classify(ToolRun(2, "", f"error: {bag}: bad\n"), reference, bag, "mcap", []) == "refused"
    assert classify(ToolRun(2, "", "error: something\n"), reference, bag, "mcap", []) == "unclear"
    assert classify(ToolRun(None, "", "", crash="Traceback ..."), reference, bag, "mcap", []) == "crash"
    assert classify(ToolRun(0, "", "", result={"x": 2}, recovered=True), reference, bag, "mcap", []) == "recovered"


def test_a_tool_that_hangs_is_stopped_and_counted():
    started = time.monotonic()
    run = bag_tool_runs._call(lambda argv: time.sleep(60) or 0, [], timeout_s=0.2)
    assert run.hang and time.monotonic() - started < 30


@pytest.mark.graph
def test_a_seeded_subset_through_every_tool(base_bags, tmp_path):
    result = run_fuzz(make_mutations(SUBSET, SEED), base_bags, tmp_path)
    assert result.failures == []
    for tool, counts in result.counts.items():
        assert sum(counts.values()) == SUBSET, tool
        assert counts["refused"] + counts["recovered"] > 0, tool  # the mutations do reach the readers
    assert sum(result.counts["bag_check"][c] for c in FAILURES) == 0


@pytest.mark.faults_long
@pytest.mark.graph
def test_at_least_1000_mutations_through_every_tool(base_bags, tmp_path):
    assert FULL >= 1000 or os.environ.get("MMAM_FAULT_BAGS")
    result = run_fuzz(make_mutations(FULL, SEED), base_bags, tmp_path, progress=True)
    result.seed = SEED
    out = ROOT / "output" / "faults"
    out.mkdir(parents=True, exist_ok=True)
    (out / "bag_fuzz.json").write_text(json.dumps(result.to_dict(), indent=1), encoding="utf-8")
    (out / "bag_fuzz.md").write_text(result.markdown(), encoding="utf-8")
    assert result.failures == [], "\n".join(result.failures[:20])
