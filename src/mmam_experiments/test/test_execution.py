"""The execution layer (mmam_experiments.execution): chunks, order, journal and --resume on the
local pool; on a local Dask cluster (scheduler and two workers as separate processes, the
commands of docs/scaling.md): the same results as the pool, a worker killed mid-run, a wrong
address."""

from __future__ import annotations

import functools
import json
import socket
from pathlib import Path

import pytest

from mmam_common.cli import EXIT_CONFIG, run_tool
from mmam_controller.design import paper_weights
from mmam_experiments import execution
from mmam_experiments.execution import (
    CONNECT_TIMEOUT_S,
    MAX_CHUNK,
    POOL_RESTARTS,
    ClusterError,
    Engine,
    PoolError,
    chunk_size,
    run_tasks,
)
from mmam_experiments.studies import ensemble
from mmam_experiments.studies.ensemble import Variant, run_ensemble, sample_cases
from mmam_testing.faults import FailAt, KillAt, KillOnce, Recorded


def square(x: int) -> int:
    return x * x


def test_the_chunk_rule():
    assert chunk_size(3000, 2) == MAX_CHUNK  # 3000 / 16 = 188, capped
    assert chunk_size(150, 2) == 10  # ceil(150 / 16)
    assert chunk_size(160, 1) == 20
    assert chunk_size(5, 2) == 1 and chunk_size(0, 2) == 1


def test_results_come_back_in_task_order_on_one_process(tmp_path):
    tasks = list(range(37))
    out = run_tasks(square, tasks, jobs=1, label="t", progress=False, engine=Engine(journal=tmp_path))
    assert out == [x * x for x in tasks]
    assert list(tmp_path.iterdir()) == []  # a finished sweep leaves no journal


def test_an_interrupted_sweep_keeps_what_it_finished_and_resume_skips_it(tmp_path):
    log, unless = tmp_path / "ran.log", tmp_path / "go"
    tasks = list(range(40))
    fn = Recorded(FailAt(square, (30,), unless), log)
    with pytest.raises(RuntimeError, match="task 30"):
        run_tasks(fn, tasks, jobs=1, label="t", progress=False, engine=Engine(journal=tmp_path / "j"))
    first = log.read_text().split()
    size = chunk_size(40, 1)  # 5: the chunks before the one of task 30 are on disk
    assert first == [str(x) for x in range(31)]
    unless.touch()
    log.unlink()
    out = run_tasks(fn, tasks, jobs=1, label="t", progress=False, engine=Engine(journal=tmp_path / "j", resume=True))
    assert out == [x * x for x in tasks]
    assert log.read_text().split() == [str(x) for x in range(30 // size * size, 40)]
    # without --resume the journal is dropped and everything runs again
    log.unlink()
    run_tasks(fn, tasks, jobs=1, label="t", progress=False, engine=Engine(journal=tmp_path / "j"))
    assert log.read_text().split() == [str(x) for x in range(40)]


@pytest.mark.graph
def test_a_local_worker_that_dies_mid_chunk_has_its_chunk_run_again(tmp_path):
    # The worker that reaches task 17 ends itself (os._exit) in the middle of its chunk: the pool
    # breaks instead of waiting for the lost chunk, and the unfinished chunks run on a fresh pool.
    log, marker = tmp_path / "ran.log", tmp_path / "killed"
    tasks = list(range(40))
    out = run_tasks(Recorded(KillAt(square, 17, marker), log), tasks, jobs=2, label="t", progress=False,
                    engine=Engine(journal=tmp_path / "j"))
    assert marker.exists()  # a worker did die
    assert out == [x * x for x in tasks]  # complete, in task order
    ran = [int(x) for x in log.read_text().split()]
    assert ran.count(17) == 2 and sorted(set(ran)) == tasks  # task 17 started twice, every task ran
    assert list((tmp_path / "j").iterdir()) == []  # a finished sweep leaves no journal


@pytest.mark.graph
def test_a_local_worker_that_always_dies_stops_the_sweep_with_one_error_line(tmp_path, capsys):
    # A chunk that kills every worker it runs on: POOL_RESTARTS fresh pools, then one error line
    # naming how the workers ended; the chunks finished are kept and --resume runs only the rest.
    log, marker = tmp_path / "ran.log", tmp_path / "fixed"
    tasks = list(range(40))
    fn = Recorded(KillAt(square, 17, marker, once=False), log)

    def sweep(resume: bool) -> int:
        out = run_tasks(fn, tasks, jobs=2, label="t", progress=False,
                        engine=Engine(journal=tmp_path / "j", resume=resume))
        assert out == [x * x for x in tasks]
        return 0

    assert run_tool("t", lambda: sweep(False)) == EXIT_CONFIG
    err = capsys.readouterr().err
    deaths = "; ".join(["exit code 70"] * (POOL_RESTARTS + 1))
    assert err.startswith(f"error: local pool: a worker process died {POOL_RESTARTS + 1} times ({deaths}); the ")
    assert "run again with --resume" in err and len(err.strip().splitlines()) == 1
    assert log.read_text().split().count("17") == POOL_RESTARTS + 1
    with pytest.raises(PoolError, match="died 3 times"):
        sweep(False)
    # The chunk of task 17 is the sixth of chunks of 3 (FIFO): when a worker takes it, the first
    # five have been taken and at most one (the other worker's) is unfinished.
    size = chunk_size(40, 2)
    marker.touch()
    log.unlink()
    assert run_tool("t", lambda: sweep(True)) == 0
    assert len(log.read_text().split()) <= len(tasks) - 4 * size


def test_a_rig_variant_is_written_by_its_content_and_loads(tmp_path):
    a, b = sample_cases(2, seed=3)
    variant = Variant("m", "mmam", paper_weights("mmam"))
    case_a = a.case(variant, tmp_path, 2.0)
    assert a.case(variant, tmp_path, 2.0).rig_file == case_a.rig_file  # the same content, the same file
    assert b.case(variant, tmp_path, 2.0).rig_file != case_a.rig_file
    assert Path(case_a.rig_file).read_text(encoding="utf-8") == a.rig_text()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary left
    assert Path(a.case(variant, None, 2.0).rig_file).parent == ensemble.rig_cache_dir()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_wrong_address_is_one_error_line_naming_it(capsys):
    address = f"127.0.0.1:{_free_port()}"  # nothing listens there
    code = ensemble.main(["--n", "1", "--duration", "1.5", "--quiet", "--cluster", address])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"error: cluster {address}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:g} s")
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_engine_from_the_environment(monkeypatch):
    monkeypatch.setenv(execution.CLUSTER_ENV, "127.0.0.1:1")
    parser = ensemble.build_parser()
    assert execution.engine_from_args(parser.parse_args([])).cluster == "127.0.0.1:1"
    assert execution.engine_from_args(parser.parse_args(["--cluster", "h:2", "--resume"])) == Engine("h:2", True)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    started = execution.start_local_cluster(2, tmp_path_factory.mktemp("cluster"))
    try:
        yield started
    finally:
        started.stop()


VARIANTS = [Variant("base", "base", paper_weights("base")), Variant("mmam", "mmam", paper_weights("mmam"))]


def _same(a: ensemble.EnsembleResult, b: ensemble.EnsembleResult) -> bool:
    # bit for bit: every float of every case's metrics (float.hex), and the bands
    return execution.bits(a.metrics) == execution.bits(b.metrics) and json.dumps(a.to_dict()) == json.dumps(b.to_dict())


def test_bits_tells_equal_results_bit_for_bit():
    assert execution.bits({"b": [1.0, (2, "x")], "a": float("nan")}) == execution.bits({"a": float("nan"),
                                                                                        "b": [1.0, (2, "x")]})
    assert execution.bits([0.1 + 0.2]) != execution.bits([0.3])
    assert execution.bits([0.0]) != execution.bits([-0.0])


@pytest.mark.graph
def test_an_ensemble_on_the_cluster_equals_the_local_pool(cluster):
    local = run_ensemble(VARIANTS, 3, seed=2, jobs=2, duration_s=1.5, progress=False)
    with execution.use_engine(Engine(cluster=cluster.address)):
        remote = run_ensemble(VARIANTS, 3, seed=2, duration_s=1.5, progress=False)
    assert _same(local, remote)


@pytest.mark.graph
def test_a_worker_killed_mid_run_gives_the_complete_equal_result(cluster, tmp_path):
    marker = tmp_path / "killed"
    runner = KillOnce(functools.partial(ensemble._run_core), marker, at_call=1)  # chunks of 1 task here
    pids = cluster.worker_pids()
    with execution.use_engine(Engine(cluster=cluster.address)):
        remote = run_ensemble(VARIANTS, 4, seed=4, duration_s=1.5, progress=False, runner=runner)
    assert marker.exists()  # a worker did end itself in the middle of a chunk
    assert cluster.worker_pids() != pids  # its nanny started a new one
    local = run_ensemble(VARIANTS, 4, seed=4, jobs=2, duration_s=1.5, progress=False)
    assert _same(local, remote)


@pytest.mark.graph
def test_a_scheduler_with_no_worker_is_one_clear_error(tmp_path):
    empty = execution.start_local_cluster(0, tmp_path)
    try:
        with pytest.raises(ClusterError, match=r"has no worker after 10 s; start some with 'dask worker tcp://"):
            with execution.use_engine(Engine(cluster=empty.address)):
                pass
    finally:
        empty.stop()
