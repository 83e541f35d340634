"""The experiment graph as separate processes, started the way ``ros2 run`` starts them.

No launch system (it is not on PyPI): :class:`ProcessGraph` starts every node with
``scripts/ros2run <pkg> <exe> --ros-args --params-file <run>/params.yaml``, each in its own
session with its log in ``<run>/logs/<node>.log``, on a ROS domain claimed for the run, and
stops them with a signal, timing each exit. The parameters file is config/nodes.yaml with the
case's values merged in (:func:`mmam_experiments.case.node_parameters`); it stays in the run
directory as the record of what ran.

``scripts/run_graph.sh`` (:mod:`mmam_experiments.runners.run_graph`), the shutdown stress test, the
CI smoke and the graph ensemble all use this one composition.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import yaml

from mmam_common.rig.params import default_config_dir
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import shutdown
from mmam_common.ros.domains import DomainLease, claim_run_domain
from mmam_experiments.case import GRAPH_NODES, merged_parameters

__all__ = ["COMPOSED_PROCESS", "EXECUTABLES", "NodeExit", "ProcessGraph", "STOP_BOUND_S", "composed_processes",
           "repo_root"]

EXECUTABLES = {
    "recorder": ("mmam_bag", "recorder"),
    "estimator": ("mmam_estimator", "estimator"),
    "controller": ("mmam_controller", "controller"),
    "accelerometer": ("mmam_plant_sim", "accelerometer"),
    "vision": ("mmam_plant_sim", "vision"),
    "beam_view": ("mmam_plant_sim", "beam_view"),
    "plant": ("mmam_plant_sim", "plant"),
    "prbs": ("mmam_ident", "prbs"),
}
"""(package, executable) of each node of :data:`mmam_experiments.case.GRAPH_NODES`, and the PRBS
command source of the identification experiment (:mod:`mmam_experiments.studies.identify_experiment`)."""

COMPOSED_PROCESS = "loop"
"""The process name (and log name) of the nodes a run composes in one process
(``mmam_experiments compose``)."""


def composed_processes(nodes: Sequence[str], compose: Sequence[str],
                       executables: Mapping[str, tuple[str, ...]]) -> tuple[list[str], dict[str, tuple[str, ...]]]:
    """The processes of ``nodes`` (in start order) with ``compose`` in one, and their executables.

    The composed process, :data:`COMPOSED_PROCESS`, runs its nodes in the order of ``nodes``
    (whatever the order given) and starts where the first of them would.

    Raises
    ------
    ParameterError
        A name of ``compose`` that is not in ``nodes``, or one given twice.
    """
    for name in compose:
        if name not in nodes:
            raise ParameterError(f"--compose: {name!r} is not one of {', '.join(nodes)}")
    if len(set(compose)) != len(compose):
        raise ParameterError(f"--compose: a node named twice in {','.join(compose)}")
    out = dict(executables)
    if not compose:
        return list(nodes), out
    out[COMPOSED_PROCESS] = ("mmam_experiments", "compose", *[n for n in nodes if n in compose])
    processes: list[str] = []
    for name in nodes:
        if name not in compose:
            processes.append(name)
        elif COMPOSED_PROCESS not in processes:
            processes.append(COMPOSED_PROCESS)
    return processes, out


STOP_BOUND_S = 2.0
"""The shutdown bound: every node exits within this time of SIGINT or SIGTERM [s]."""

RESEND_S = 0.8
"""While a signalled node is still running, the stop signal is sent again this often [s].

Longer than a node takes to die of a signal in its imports (a ``KeyboardInterrupt`` traceback:
slowest 0.6 s measured at start-up), so that a node already ending is rarely signalled again;
short enough to leave a node that lost the first one 1.2 s of the 2 s bound.

Before a node has installed its handlers (``mmam_common.ros.shutdown.install``), Python's default
SIGINT handler raises ``KeyboardInterrupt`` wherever the interpreter is; inside a C extension's
initialisation that becomes an ``ImportError``, which a library's optional-import guard
(``try: import _fast except ImportError: ...``) swallows, and the node spins on with the signal
lost. Measured here: in 3 of 138 starts of the seven-process graph, SIGINT 0.3-2.5 s after the
start, one node still spun 2.5 s later (gdb: its main thread in the normal spin loop, the request
never recorded); CI's ``stress_shutdown`` failed once so. As a user
presses Ctrl-C again, the launcher sends the signal again; a node that already has it ignores
the repeat (only the first signal counts). :attr:`NodeExit.resent` says how often it was needed."""

FORCED_EXIT_TEXT = "shutdown deadline exceeded"
"""What ``mmam_common.ros.shutdown`` prints when it had to force an exit."""


def repo_root() -> Path:
    """The checkout (``MMAM_ROOT`` from scripts/env.sh, else the parent of config/)."""
    env = os.environ.get("MMAM_ROOT")
    return Path(env) if env else default_config_dir().parent


@dataclasses.dataclass(frozen=True)
class NodeExit:
    """How one node process ended.

    Attributes
    ----------
    name : str
    returncode : int or None
        None: still running when given up on (then killed).
    seconds : float
        From the stop signal to the exit (0 if it had exited before) [s].
    killed : bool
        It had to be killed (SIGKILL) after the stop bound.
    forced : bool
        Its log says the shutdown deadline guard forced the exit.
    resent : int
        How often the stop signal was sent again before it exited (:data:`RESEND_S`).
    """

    name: str
    returncode: int | None
    seconds: float
    killed: bool
    forced: bool
    resent: int = 0

    @property
    def clean(self) -> bool:
        """Exited with 0, by itself, in time."""
        return self.returncode == 0 and not self.killed and not self.forced and self.seconds <= STOP_BOUND_S


class ProcessGraph(DomainLease):
    """Start and stop the experiment graph's nodes as processes (module docstring).

    Parameters
    ----------
    run_dir : path-like
        Output directory: ``params.yaml``, ``logs/``, the bag.
    parameters : mapping
        ``{node: {parameter: value}}`` merged over config/nodes.yaml.
    domain_id : int, optional
        ROS domain (claimed; an error if another run holds it); default: a free one of 215-232.
    extra_args : mapping, optional
        ``{node: [ros args]}`` appended after the params file (e.g. ``-p q1:=2.0``).
    executables : mapping, optional
        ``{node: (package, executable, *arguments)}`` instead of :data:`EXECUTABLES` (the bench's
        bare graph; a composed process: ``("mmam_experiments", "compose", "estimator", ...)``,
        whose name is then one process for several nodes).
    environment : mapping, optional
        ``{node: {variable: value}}`` added to that process's environment.
    """

    _domain_lock: IO[str] | None
    """The claim on :attr:`domain_id` (None once released by :meth:`close`)."""

    def __init__(self, run_dir: str | Path, parameters: Mapping[str, Mapping[str, Any]], *,
                 domain_id: int | None = None, extra_args: Mapping[str, Sequence[str]] | None = None,
                 executables: Mapping[str, tuple[str, ...]] | None = None,
                 environment: Mapping[str, Mapping[str, str]] | None = None) -> None:
        self.run_dir = Path(run_dir)
        self.environment = {k: dict(v) for k, v in (environment or {}).items()}
        self.logs = self.run_dir / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.domain_id, self._domain_lock = claim_run_domain(domain_id)
        root = repo_root()
        self._ros2run = root / "scripts" / "ros2run"
        self.params_file = self.run_dir / "params.yaml"
        document = merged_parameters(parameters, default_config_dir() / "nodes.yaml")
        self.params_file.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
        self._extra = {k: list(v) for k, v in (extra_args or {}).items()}
        self._executables = dict(executables or EXECUTABLES)
        self.processes: dict[str, subprocess.Popen[bytes]] = {}
        self._log_files: dict[str, IO[bytes]] = {}
        self.started_at: dict[str, float] = {}
        shutdown.on_forced_exit(id(self), self._kill_all)

    def _kill_all(self) -> None:
        """SIGKILL every child's process group (a forced exit of the launcher: no orphans)."""
        for process in self.processes.values():
            if process.poll() is None:
                try:
                    os.killpg(process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass

    # ------------------------------------------------------------------ start
    def start(self, name: str) -> None:
        """Start node ``name`` (a key of :data:`EXECUTABLES`)."""
        package, executable, *arguments = self._executables[name]
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id), **self.environment.get(name, {}))
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        log = open(self.logs / f"{name}.log", "wb")
        self._log_files[name] = log
        argv = [str(self._ros2run), package, executable, *arguments, "--ros-args", "--params-file", str(self.params_file),
                *self._extra.get(name, [])]
        if os.environ.get("MMAM_SCHED_FIFO"):
            # Real-time scheduling for every node (bench: what SCHED_FIFO buys); needs CAP_SYS_NICE.
            argv = ["chrt", "-f", os.environ["MMAM_SCHED_FIFO"], *argv]
        self.processes[name] = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL, start_new_session=True)
        self.started_at[name] = time.monotonic()

    def start_all(self, names: Sequence[str] = GRAPH_NODES) -> None:
        """Start ``names`` in order (by default the whole graph, the plant last)."""
        for name in names:
            self.start(name)

    # ------------------------------------------------------------------ watch
    def alive(self, name: str) -> bool:
        return name in self.processes and self.processes[name].poll() is None

    def log_text(self, name: str) -> str:
        """The node's log so far."""
        return (self.logs / f"{name}.log").read_text(encoding="utf-8", errors="replace")

    def wait_for_log(self, name: str, text: str, timeout_s: float) -> bool:
        """Wait until ``text`` appears in the node's log (or it exits, or the timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.log_text(name):
                return True
            if not self.alive(name):
                return text in self.log_text(name)
            time.sleep(0.05)
        return False

    def wait_exit(self, name: str, timeout_s: float) -> int | None:
        """Wait for the node to exit by itself; its return code, None on timeout."""
        try:
            return self.processes[name].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    # ------------------------------------------------------------------ stop
    def stop(self, names: Sequence[str] | None = None, signum: int = signal.SIGINT,
             bound_s: float = STOP_BOUND_S) -> dict[str, NodeExit]:
        """Signal the nodes still running, wait for each, kill what outlives ``bound_s``.

        Returns
        -------
        dict
            ``{name: NodeExit}`` for every node of ``names`` (default: all started).
        """
        names = list(self.processes) if names is None else list(names)
        sent: dict[str, float] = {}
        for name in names:
            process = self.processes[name]
            if process.poll() is None:
                try:
                    os.killpg(process.pid, signum)
                except ProcessLookupError:
                    pass
                sent[name] = time.monotonic()
        exits: dict[str, NodeExit] = {}
        pending = dict(sent)
        deadline = time.monotonic() + bound_s + 1.0
        exited_at: dict[str, float] = {}
        resent = dict.fromkeys(sent, 0)
        while pending and time.monotonic() < deadline:
            now = time.monotonic()
            for name in list(pending):
                process = self.processes[name]
                if process.poll() is not None:
                    exited_at[name] = now
                    del pending[name]
                elif now - sent[name] >= RESEND_S * (resent[name] + 1):
                    try:
                        os.killpg(process.pid, signum)
                    except ProcessLookupError:
                        pass
                    resent[name] += 1
            time.sleep(0.01)
        for name in names:
            process = self.processes[name]
            killed = False
            if name in pending:
                killed = True
                try:
                    os.killpg(process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                process.wait()
            seconds = (exited_at[name] - sent[name]) if name in exited_at else (bound_s + 1.0 if killed else 0.0)
            exits[name] = NodeExit(name, None if killed else process.returncode, seconds, killed,
                                   FORCED_EXIT_TEXT in self.log_text(name), resent.get(name, 0))
        return exits

    def close(self) -> None:
        """Kill anything left, close the logs, release the domain."""
        shutdown.on_forced_exit(id(self), None)
        self._kill_all()
        for process in self.processes.values():
            process.wait()
        for log in self._log_files.values():
            log.close()
        self.release_domain()
