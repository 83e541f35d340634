"""The execution layer of every sweep: one function, :func:`run_tasks`, on a local pool or a cluster.

Pure module (no rclpy). Every sweep of the experiments (``ensemble`` and the tools built on it,
``step_experiment``, ``pareto_tune``, ``rejection_bound --ensemble``, ``stroke_aware_grid``,
``move_experiment``, ``base_prbs_study``) hands its tasks to :func:`run_tasks`, which runs a
picklable module-level ``fn`` over them and returns the results **in the order of the tasks**:

* by default on a local pool (``concurrent.futures.ProcessPoolExecutor``, ``--jobs`` processes,
  forked, as before; ``--jobs 1``: in this process);
* with ``--cluster ADDRESS`` (or the environment variable ``MMAM_CLUSTER``) on a Dask
  ``distributed`` cluster: a ``dask scheduler`` on one machine, ``dask worker ADDRESS`` on each
  machine with the workspace installed (docs/scaling.md has the commands and the figures that
  chose the engine).

**Chunks.** A case takes milliseconds on the fast loop, a Dask task costs a few milliseconds of
scheduling, so the tasks travel in chunks (:func:`chunk_size`): ``ceil(n / (8 x workers))``
tasks, at least 1 and at most :data:`MAX_CHUNK`. Eight chunks per worker keep the idle tail at
the end of a sweep within about 1/16 of it on a quiet machine; the cap keeps the work lost
with a killed worker, and the step of the progress and of ``--resume``, small.

**Self-contained tasks.** A chunk carries its tasks (each with its rig variant as numbers,
:class:`~mmam_experiments.studies.ensemble.CaseSample`) and, on a cluster, the parent's
``config/`` folder as bytes (:func:`config_snapshot`): the worker writes it once, atomically,
into a folder named by its hash and points ``MMAM_CONFIG_DIR`` there, so a worker reads the same
rig and node defaults as the parent whatever its own environment. Rig variant files are written
by the worker itself, atomically, under names that are the hash of their content.

**Faults.** A worker that dies mid-run loses its running chunks; the scheduler runs them again
on another worker, and as every task is a pure function of its inputs (seeded), the results are
the same. On the local pool, a dead worker process breaks the pool (``BrokenProcessPool``: it
never hangs, as ``multiprocessing.Pool`` did, waiting for the lost chunk); the chunks not
finished run again on a fresh pool, at most :data:`POOL_RESTARTS` times, then
:class:`PoolError`. A scheduler that does not answer within :data:`CONNECT_TIMEOUT_S`, or is
lost mid-run, ends the sweep with :class:`ClusterError` (one ``error:`` line naming the
address). Every finished chunk is kept on disk (:class:`Journal`, under :func:`journal_root`)
until the tool succeeds; ``--resume`` takes those results instead of running their tasks again.

**Same answers.** The tasks, their seeds and their order are the same on both engines, and the
results come back in task order: a sweep on a cluster gives, case by case, the same metrics as
the local pool (bit for bit on one machine; on another CPU, the last bits may differ as on any
other machine). ``stroke_aware`` is the exception but for its sweeps' solve budget in
iterations (``fast_loop.SWEEP_MPC_ITERATIONS``): a wall-clock budget would make its results hang
on the load of the worker.

**Progress.** tqdm on stderr in both modes: cases done, failed, run again (a chunk started a
second time after its worker died), and the ETA.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import math
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from mmam_common.rig.params import default_config_dir
from mmam_common.rig.validation import ParameterError

__all__ = [
    "CLUSTER_ENV",
    "CONNECT_TIMEOUT_S",
    "CHUNKS_PER_WORKER",
    "MAX_CHUNK",
    "POOL_RESTARTS",
    "PoolError",
    "ProgressBar",
    "ClusterError",
    "Engine",
    "Journal",
    "bits",
    "chunk_size",
    "config_snapshot",
    "current_engine",
    "engine_from_args",
    "in_engine",
    "journal_root",
    "run_tasks",
    "use_engine",
    "warm_scheduler",
    "write_atomic",
]

CLUSTER_ENV = "MMAM_CLUSTER"
"""Environment variable of the scheduler's address (``--cluster`` wins)."""

JOURNAL_ENV = "MMAM_SWEEP_JOURNAL"
"""Environment variable of the folder of the sweeps' journals (default :func:`journal_root`)."""

CONNECT_TIMEOUT_S = 10.0
"""How long a sweep waits for the scheduler to answer (and for a first worker) [s]. A scheduler
on the same network answers in milliseconds; here, on a loaded 2-core machine, a scheduler and
two workers were ready 3-9 s after their start (docs/scaling.md). Ten seconds covers a scheduler
still starting on a loaded machine and still reports a wrong address well before Dask's own
30 s. A scheduler lost mid-run is reported after the client's reconnection tries (9-19 s here)."""

CHUNKS_PER_WORKER = 8
"""Chunks per worker (:func:`chunk_size`): the last chunk's idle tail is at most about 1/16 of a
balanced sweep on 2 workers."""

MAX_CHUNK = 64
"""Most tasks in a chunk: 64 fast-loop cases are about 1-2 s of work, against a few ms of the
engine per chunk (docs/scaling.md); a killed worker loses at most that."""

POOL_RESTARTS = 2
"""Fresh local pools a sweep starts after one of its worker processes died (killed, out of
memory, a crash in native code). A death from outside is rare and the rerun gives the same
results; a chunk that kills its worker every time would kill every fresh pool too: after
this many the sweep stops with :class:`PoolError` rather than loop."""


class ClusterError(ParameterError):
    """The cluster cannot run the sweep: no scheduler at the address, no worker, the scheduler
    lost mid-run. A setting to fix (the address, the cluster): every tool reports it as one
    ``error:`` line (``mmam_common.cli.run_tool``), the finished chunks kept for ``--resume``."""


class PoolError(ParameterError):
    """The local pool lost a worker process more than :data:`POOL_RESTARTS` times: one
    ``error:`` line naming how the workers ended (a ``ParameterError``, as :class:`ClusterError`,
    so that every tool reports it through ``run_tool``), the finished chunks kept for ``--resume``."""


@dataclasses.dataclass(frozen=True)
class Engine:
    """Where the sweeps of a tool run.

    Attributes
    ----------
    cluster : str or None
        A Dask scheduler's address (``tcp://HOST:PORT`` or ``HOST:PORT``); None: the local pool.
    resume : bool
        Take the results of the chunks an earlier, interrupted run of the same sweep finished.
    journal : Path or None
        The folder of the journals (None: :func:`journal_root`).
    """

    cluster: str | None = None
    resume: bool = False
    journal: Path | None = None


_STATE = threading.local()


def current_engine() -> Engine:
    """The engine set by the innermost :func:`use_engine` (default: the local pool)."""
    return getattr(_STATE, "engine", None) or Engine()


@contextlib.contextmanager
def use_engine(engine: Engine) -> Iterator[Engine]:
    """Run the sweeps inside on ``engine`` (a tool's ``main`` sets it from its options).

    With a cluster, the scheduler is asked at once, before any case runs: a wrong address is
    reported :data:`CONNECT_TIMEOUT_S` after the tool started asking, and the sweeps inside
    share one connection. On a normal exit the journals of the sweeps run inside are removed
    (the tool's results are written); on an error they stay for ``--resume``.

    Raises
    ------
    ClusterError
        No scheduler at ``engine.cluster`` or no worker (:func:`connect`).
    """
    saved = (getattr(_STATE, "engine", None), getattr(_STATE, "finished", None), getattr(_STATE, "client", None))
    finished: list[Path] = []
    client = connect(engine.cluster) if engine.cluster else None
    _STATE.engine, _STATE.finished, _STATE.client = engine, finished, client
    try:
        yield engine
        for path in finished:
            shutil.rmtree(path, ignore_errors=True)
    finally:
        _STATE.engine, _STATE.finished, _STATE.client = saved
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=2)


def connect(address: str) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` with at least one worker.

    Raises
    ------
    ClusterError
        No scheduler answered within :data:`CONNECT_TIMEOUT_S` (a wrong address, a scheduler
        not started or not reachable), or it had no worker within as long again.
    """
    import logging

    from distributed import Client

    # The client's own log lines (tracebacks) about a refused or lost connection would bury the
    # one error line of the tool; its loggers have levels of their own (dask's logging config).
    for name in [n for n in logging.root.manager.loggerDict if n.split(".")[0] == "distributed"] + ["distributed"]:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    target = address if "://" in address else f"tcp://{address}"
    try:
        client = Client(target, timeout=CONNECT_TIMEOUT_S, set_as_default=False)  # type: ignore[no-untyped-call]
    except Exception as exc:  # an unknown scheme, no route, refused, timed out: all the address's fault
        raise ClusterError(f"cluster {address}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:g} s "
                           f"({type(exc).__name__}: {exc}); start one with 'dask scheduler' "
                           f"(docs/scaling.md) or check --cluster / {CLUSTER_ENV}") from None
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except Exception:
        with contextlib.suppress(Exception):
            client.close(timeout=2)  # type: ignore[no-untyped-call]
        raise ClusterError(f"cluster {address}: the scheduler has no worker after {CONNECT_TIMEOUT_S:g} s; "
                           f"start some with 'dask worker {target} --nthreads 1' (docs/scaling.md)") from None
    with contextlib.suppress(Exception):  # speed only: without it, the sweep's first chunk waits for the import
        warm_scheduler(client, wait=False)
    return client


def _ready() -> bool:
    """A task that does nothing but name a function of this package."""
    return True


def warm_scheduler(client: Any, *, wait: bool) -> None:
    """Make the scheduler import this package now: Dask's scheduler unpickles every task it is
    given, so the first chunk sent to a fresh scheduler makes it import ``mmam_experiments``
    (1.1-1.9 s here, once per scheduler process), and the sweep waits. :func:`connect` asks
    without waiting (``wait=False``: a task nobody waits for), so that the import overlaps the
    tool's own preparation; ``wait=True`` returns once it is done (``sweep_bench``'s start-up)."""
    if wait:
        client.run_on_scheduler(_ready)
    else:
        client.submit(_ready, pure=False)


def in_engine(args: argparse.Namespace, body: Callable[[], int]) -> Callable[[], int]:
    """``body`` run inside :func:`use_engine` of the tool's ``--cluster`` and ``--resume``
    (:func:`engine_from_args`): what a tool hands to ``run_tool``, so that a
    :class:`ClusterError` becomes its one ``error:`` line."""

    def run() -> int:
        with use_engine(engine_from_args(args)):
            return body()
    return run


def engine_from_args(args: argparse.Namespace) -> Engine:
    """The :class:`Engine` of a tool's standard options ``--cluster`` and ``--resume``
    (``MMAM_CLUSTER`` when ``--cluster`` is not given)."""
    cluster = getattr(args, "cluster", None) or os.environ.get(CLUSTER_ENV) or None
    return Engine(cluster=cluster, resume=bool(getattr(args, "resume", False)))


def bits(result: Any) -> str:
    """A text of ``result`` that two results share exactly when they are equal bit for bit:
    every float (numpy's too) as ``float.hex``, dicts by sorted key, lists and tuples in order.
    (Pickled bytes are no such text: they also hold which equal objects are the same object.)"""
    if isinstance(result, float):
        return result.hex()
    if isinstance(result, dict):
        return "{" + ",".join(f"{k!r}:{bits(v)}" for k, v in sorted(result.items(), key=lambda kv: repr(kv[0]))) + "}"
    if isinstance(result, (list, tuple)):
        return "[" + ",".join(bits(v) for v in result) + "]"
    return repr(result)


def chunk_size(n_tasks: int, workers: int) -> int:
    """Tasks per chunk: ``ceil(n_tasks / (CHUNKS_PER_WORKER * workers))`` in ``[1, MAX_CHUNK]``."""
    return max(1, min(MAX_CHUNK, math.ceil(n_tasks / (CHUNKS_PER_WORKER * max(1, workers)))))


def journal_root() -> Path:
    """The folder of the sweeps' journals: ``MMAM_SWEEP_JOURNAL``, else ``~/.cache/mmam/sweeps``."""
    env = os.environ.get(JOURNAL_ENV)
    return Path(env) if env else Path.home() / ".cache" / "mmam" / "sweeps"


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


class Journal:
    """The finished tasks of one sweep on disk: ``ROOT/KEY/chunk_*.pkl``, each ``{task index:
    result}`` of one chunk, written atomically when the chunk is done. ``KEY`` is the hash of the sweep's
    label, function and tasks: the same sweep asked again finds its journal; any change of a
    task, a seed or the code's function name gives another."""

    def __init__(self, root: Path, key: str, *, resume: bool) -> None:
        self.path = root / key
        if not resume and self.path.exists():
            shutil.rmtree(self.path, ignore_errors=True)

    @staticmethod
    def key(label: str, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> str | None:
        """The sweep's key, or None when ``fn`` or a task cannot be pickled (no journal then)."""
        try:
            blob = pickle.dumps((label, fn, list(tasks)), protocol=4)
        except (pickle.PicklingError, TypeError, AttributeError):
            return None
        return hashlib.sha256(blob).hexdigest()[:24]

    def load(self) -> dict[int, Any]:
        """Every task result written so far (a chunk file that cannot be read is ignored: its tasks run again)."""
        done: dict[int, Any] = {}
        if not self.path.is_dir():
            return done
        for file in sorted(self.path.glob("chunk_*.pkl")):
            try:
                done.update(pickle.loads(file.read_bytes()))
            except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
                continue
        return done

    def save(self, results: dict[int, Any]) -> None:
        """Write one finished chunk's results, as ``chunk_<first task>_<tasks>.pkl`` (a chunk of
        a resumed run holds only tasks no file holds: it never replaces one)."""
        name = f"chunk_{min(results, default=0):08d}_{len(results)}.pkl"
        write_atomic(self.path / name, pickle.dumps(results, protocol=4))


def config_snapshot() -> tuple[str, dict[str, bytes]]:
    """This process's ``config/`` folder (``MMAM_CONFIG_DIR`` or the installed one) as
    ``(sha256, {relative path: bytes})``: what a cluster task carries so that a worker reads the
    parent's configuration."""
    root = default_config_dir()
    files = {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    digest = hashlib.sha256()
    for name, data in files.items():
        digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return digest.hexdigest()[:24], files


def _activate_config(snapshot: tuple[str, dict[str, bytes]]) -> None:
    """Write ``snapshot`` once into ``TMP/mmam_config_<hash>`` (a folder made elsewhere and
    renamed into place: atomic) and point ``MMAM_CONFIG_DIR`` at it (a worker runs one task at
    a time: ``dask worker --nthreads 1``)."""
    digest, files = snapshot
    target = Path(tempfile.gettempdir()) / f"mmam_config_{digest}"
    if not target.is_dir():
        staging = Path(tempfile.mkdtemp(prefix=f".mmam_config_{digest}_"))
        for name, data in files.items():
            (staging / name).parent.mkdir(parents=True, exist_ok=True)
            (staging / name).write_bytes(data)
        try:
            os.rename(staging, target)
        except OSError:  # another worker of this host was first: its copy is the same bytes
            shutil.rmtree(staging, ignore_errors=True)
    os.environ["MMAM_CONFIG_DIR"] = str(target)


def _run_chunk(fn: Callable[[Any], Any], items: Sequence[tuple[int, Any]],
               snapshot: tuple[str, dict[str, bytes]] | None = None, key: str = "") -> dict[int, Any]:
    """One chunk on a worker: ``{task index: fn(task)}``."""
    if snapshot is not None:
        _activate_config(snapshot)
    if key:
        with contextlib.suppress(Exception):  # the count of re-runs only; never fail a chunk for it
            from distributed import get_worker
            get_worker().log_event("mmam-sweep-start", {"key": key})
    return {index: fn(task) for index, task in items}


def _worker_init() -> None:
    # The parent handles Ctrl-C and terminates the pool; workers must not print tracebacks.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class ProgressBar:
    """tqdm on stderr: cases done, failed, run again, ETA (a terminal: redrawn; a log: a line
    every 30 s at most). ``step()`` for one case done here, ``update(n)`` for a chunk."""

    def __init__(self, total: int, label: str, enabled: bool = True) -> None:
        from tqdm import tqdm

        tty = sys.stderr.isatty()
        self.failed = self.rerun = 0
        self._bar = tqdm(total=total, desc=label, unit="case", disable=not enabled, file=sys.stderr,
                         mininterval=0.5 if tty else 30.0, dynamic_ncols=tty, ascii=not tty, leave=True)

    def update(self, done: int) -> None:
        self._bar.set_postfix_str(f"failed {self.failed}, re-run {self.rerun}", refresh=False)
        self._bar.update(done)

    def step(self) -> None:
        self.update(1)
        if self._bar.n >= (self._bar.total or 0):
            self.close()

    def close(self) -> None:
        self._bar.set_postfix_str(f"failed {self.failed}, re-run {self.rerun}", refresh=False)
        self._bar.close()


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], *, jobs: int | None = None, label: str,
              progress: bool = True, engine: Engine | None = None, start_method: str = "fork") -> list[Any]:
    """``fn`` over ``tasks`` on the current engine (module docstring); the results in task order.

    Parameters
    ----------
    fn : callable
        A picklable module-level function (or ``functools.partial`` of one) of one task.
    tasks : sequence
        Picklable tasks, each self-contained (module docstring).
    jobs : int, optional
        Local pool processes (None: every core; 1: this process). Ignored on a cluster.
    label : str
        The progress bar's label (and part of the journal's key).
    progress : bool
        The progress bar on stderr.
    engine : Engine, optional
        Default :func:`current_engine`.
    start_method : str
        The local pool's ``multiprocessing`` start method.

    Raises
    ------
    ClusterError
        No scheduler at the address within :data:`CONNECT_TIMEOUT_S`, no worker, or the
        scheduler lost mid-run (the finished chunks stay in the journal).
    PoolError
        A local worker process died more than :data:`POOL_RESTARTS` times (the finished chunks
        stay in the journal).
    """
    engine = engine or current_engine()
    tasks = list(tasks)
    key = Journal.key(label, fn, tasks)
    journal = Journal(engine.journal or journal_root(), key, resume=engine.resume) if key else None
    results: dict[int, Any] = journal.load() if journal is not None and engine.resume else {}
    pending = [(i, t) for i, t in enumerate(tasks) if i not in results]
    bar = ProgressBar(len(tasks), label, progress)
    bar.update(len(results))
    finished = getattr(_STATE, "finished", None)

    def done(chunk: dict[int, Any]) -> None:
        results.update(chunk)
        if journal is not None:
            journal.save(chunk)
        bar.update(len(chunk))

    try:
        if pending:
            if engine.cluster:
                _run_on_cluster(fn, pending, engine.cluster, label, key or "", bar, done)
            else:
                _run_on_pool(fn, pending, jobs, start_method, done, bar)
    except BaseException:
        bar.close()
        raise
    bar.close()
    if journal is not None:
        if finished is not None:
            finished.append(journal.path)
        else:
            shutil.rmtree(journal.path, ignore_errors=True)
    return [results[i] for i in range(len(tasks))]


def _chunks(pending: Sequence[tuple[int, Any]], workers: int) -> list[list[tuple[int, Any]]]:
    size = chunk_size(len(pending), workers)
    return [list(pending[i:i + size]) for i in range(0, len(pending), size)]


def _run_on_pool(fn: Callable[[Any], Any], pending: Sequence[tuple[int, Any]], jobs: int | None, start_method: str,
                 done: Callable[[dict[int, Any]], None], bar: ProgressBar) -> None:
    jobs = jobs or os.cpu_count() or 1
    if jobs == 1:
        for chunk in _chunks(pending, 1):
            done(_run_chunk(fn, chunk))
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    jobs = min(jobs, len(pending))
    chunks = _chunks(pending, jobs)
    remaining = dict(enumerate(chunks))
    deaths: list[str] = []
    for attempt in range(POOL_RESTARTS + 1):
        if attempt:
            bar.rerun += len(remaining)  # the chunks a dead worker took down run again on a fresh pool
        executor = ProcessPoolExecutor(min(jobs, len(remaining)), mp_context=multiprocessing.get_context(start_method),
                                       initializer=_worker_init)
        processes: list[Any] = []
        broken = False
        try:
            futures = {executor.submit(_run_chunk, fn, chunk): number for number, chunk in remaining.items()}
            # The pool's processes, for their exit codes (the executor keeps no other record of them).
            processes = list((getattr(executor, "_processes", None) or {}).values())
            for future in as_completed(futures):
                try:
                    result = future.result()
                except BrokenProcessPool:  # every chunk not finished when a worker died: run again
                    broken = True
                    continue
                done(result)
                del remaining[futures[future]]
        except BaseException:  # a task's own error or Ctrl-C: stop the other workers at once, as Pool did
            for process in processes:
                with contextlib.suppress(Exception):
                    process.terminate()
            executor.shutdown(wait=True, cancel_futures=True)
            raise
        executor.shutdown(wait=True)
        if not broken:
            return
        deaths.append(_death(processes))
    hint = " (SIGKILL: often the kernel's out-of-memory killer)" if any("SIGKILL" in d for d in deaths) else ""
    raise PoolError(f"local pool: a worker process died {len(deaths)} times ({'; '.join(deaths)}){hint}; "
                    f"the {len(chunks) - len(remaining)} of {len(chunks)} chunks finished are kept: "
                    f"run again with --resume")


def _death(processes: Sequence[Any]) -> str:
    """How the dead worker of a broken pool ended: its exit code or signal. The pool terminates
    its other workers (SIGTERM) once one has died; those are not the cause."""
    codes = [p.exitcode for p in processes if p.exitcode not in (None, -signal.SIGTERM)]
    if not codes:
        codes = [p.exitcode for p in processes if p.exitcode is not None][:1]
    if not codes:
        return "exit unknown"
    return ", ".join(_ended(c) for c in codes)


def _ended(code: int) -> str:
    if code >= 0:
        return f"exit code {code}"
    try:
        return f"killed by {signal.Signals(-code).name}"
    except ValueError:
        return f"killed by signal {-code}"


def _run_on_cluster(fn: Callable[[Any], Any], pending: Sequence[tuple[int, Any]], address: str, label: str,
                    key: str, bar: ProgressBar, done: Callable[[dict[int, Any]], None]) -> None:
    from distributed import as_completed

    own = getattr(_STATE, "client", None) is None or getattr(_STATE, "engine", Engine()).cluster != address
    client = connect(address) if own else _STATE.client
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        starts: dict[str, int] = {}

        def started(event: tuple[float, dict[str, str]]) -> None:
            name = event[1].get("key", "")
            starts[name] = starts.get(name, 0) + 1
            bar.rerun = sum(n - 1 for n in starts.values())

        with contextlib.suppress(Exception):
            client.subscribe_topic("mmam-sweep-start", started)
        snapshot = config_snapshot()
        chunks = _chunks(pending, workers)
        futures: list[Any] = []
        sizes: dict[str, int] = {}
        finished = 0
        try:
            for number, chunk in enumerate(chunks):
                name = f"mmam-{label.replace(' ', '_')}-{key[:10]}-{number}"
                future = client.submit(_run_chunk, fn, chunk, snapshot, name, key=name, pure=False)
                futures.append(future)
                sizes[future.key] = len(chunk)
            for future in as_completed(futures, loop=client.loop):  # type: ignore[no-untyped-call]
                if future.status == "error":  # the task itself raised: the sweep's own error, as on the pool
                    bar.failed += sizes.get(future.key, 0)
                    future.result()
                done(future.result())
                finished += 1
        except Exception as exc:
            if futures and any(f.status == "error" for f in futures):
                raise
            raise ClusterError(f"cluster {address}: lost the scheduler mid-run ({type(exc).__name__}); the "
                               f"{finished} of {len(chunks)} chunks finished are kept: run again with --resume"
                               ) from None
        finally:
            for future in futures:
                with contextlib.suppress(Exception):
                    future.release()
            with contextlib.suppress(Exception):
                client.unsubscribe_topic("mmam-sweep-start")
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close(timeout=2)


@dataclasses.dataclass
class LocalCluster:
    """A scheduler and workers on this machine as separate processes, started with the same
    commands as on several machines (docs/scaling.md): ``dask scheduler`` and ``dask worker
    ADDRESS --nthreads 1`` each (each with its nanny, which starts the worker again if it dies).

    Attributes
    ----------
    address : str
        The scheduler's ``tcp://127.0.0.1:PORT``.
    scheduler : subprocess.Popen
    workers : list of subprocess.Popen
        The ``dask worker`` processes (the nannies; each worker process is a child of its nanny).
    """

    address: str
    scheduler: Any
    workers: list[Any]

    def stop(self) -> None:
        """Stop the workers, then the scheduler (SIGTERM, then SIGKILL after 10 s)."""
        for process in [*self.workers, self.scheduler]:
            if process.poll() is None:
                process.terminate()
        for process in [*self.workers, self.scheduler]:
            try:
                process.wait(timeout=10)
            except Exception:
                process.kill()
                process.wait()

    def worker_pids(self) -> list[int]:
        """The pids of the worker processes (the nannies' children) that the scheduler knows."""
        from distributed import Client

        with Client(self.address, timeout=CONNECT_TIMEOUT_S, set_as_default=False) as client:  # type: ignore[no-untyped-call]
            return sorted(int(pid) for pid in client.run(os.getpid).values())


def start_local_cluster(workers: int, folder: str | Path, *, timeout_s: float = 120.0) -> LocalCluster:
    """Start ``dask scheduler`` on 127.0.0.1 (a free port, written to ``folder/scheduler.json``)
    and ``workers`` ``dask worker`` processes; return when all workers are registered.

    Raises
    ------
    ClusterError
        The scheduler or the workers not up within ``timeout_s`` (their logs are in ``folder``).
    """
    import json
    import subprocess
    import time

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    file = folder / "scheduler.json"
    file.unlink(missing_ok=True)
    dask = str(Path(sys.executable).with_name("dask"))
    with open(folder / "scheduler.log", "wb") as log:
        scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(file)], stdout=log, stderr=subprocess.STDOUT)
    cluster = LocalCluster("", scheduler, [])
    deadline = time.monotonic() + timeout_s
    try:
        while not file.exists() and time.monotonic() < deadline and scheduler.poll() is None:
            time.sleep(0.1)
        if not file.exists():
            raise ClusterError(f"local cluster: the scheduler did not start (log: {folder / 'scheduler.log'})")
        time.sleep(0.1)
        cluster.address = str(json.loads(file.read_text(encoding="utf-8"))["address"])
        for number in range(workers):
            with open(folder / f"worker_{number}.log", "wb") as log:
                cluster.workers.append(subprocess.Popen(
                    [dask, "worker", cluster.address, "--nthreads", "1", "--no-dashboard", "--name", f"w{number}"],
                    stdout=log, stderr=subprocess.STDOUT))
        if workers:
            from distributed import Client

            with Client(cluster.address, timeout=CONNECT_TIMEOUT_S, set_as_default=False) as client:  # type: ignore[no-untyped-call]
                client.wait_for_workers(workers, timeout=max(1.0, deadline - time.monotonic()))
    except BaseException as exc:
        cluster.stop()
        if isinstance(exc, ClusterError):
            raise
        raise ClusterError(f"local cluster: {workers} workers not up within {timeout_s:g} s ({exc!r}; logs in "
                           f"{folder})") from None
    return cluster
