"""``run_rig``: the graph against a rig over the frame protocol (by default the rig emulator).

::

    run_rig [--mode base|base_integral|mmam] [--out DIR] [--layout loop_host|nodes|bare] [--duration S]
            [--impulse NS] [--settle S]
            [--loss P] [--corrupt P] [--duplicate P] [--reorder P] [--jitter S] [--delay S]
            [--fault-seed N] [--watchdog-timeout S] [--domain ID] [--compose A,B,...|none]
            [--input-depth N] [--device-priority N] [--key-file F] [--attack] [--record-beam]
            [--integrate-on-tick] [--json]

Starts ``rig_emulator`` (the device: the plant core behind the protocol, 2 ms real time,
loopback UDP, the faults asked for), then the recorder and the loop: by default (``--layout
loop_host``) the ``loop_host`` node (``mmam_loop_host``: the bridge, estimator and controller
cores in one real-time thread); ``--layout nodes`` the estimator, controller (the case's
wall-clock parameters, :func:`mmam_experiments.case.node_parameters` with ``wall_clock=True``)
and ``bridge`` nodes, composed in one process as ``--compose`` says; ``--layout bare`` the
loop host's loop with no ROS at all (``bare_loop``, the benchmark's limit). The ``beam_view``
node draws ``mmam/beam`` from the controller's estimate (recorded with ``--record-beam``).

The rig's node (the loop host, or the bridge of ``--layout nodes``) is a lifecycle node started
with ``autostart: false``: run_rig is its manager (:mod:`~mmam_experiments.runners.rig_lifecycle`)
and drives ``configure`` -> ``activate`` -> arm (``mmam/bridge/arm``) -> strike, run ->
``deactivate`` -> ``shutdown`` through lifecycle_msgs' ``change_state`` / ``get_state``, each step
in its log and in ``results.json`` (``lifecycle``). ``--layout bare`` has no ROS: its loop arms
itself (``auto_arm``). Defaults: mode ``mmam``, output under ``output/rig/`` (a new directory per run).

Once the controller is up and ``--settle`` seconds have passed, it asks the emulator to strike
the tip (``--impulse``), runs ``--duration`` seconds more, stops the nodes (SIGINT) and the
emulator, and prints the impulse metrics of the demo computed from the **emulator's truth log**
(the reference sensor; the bridge publishes no truth), plus the bridge's counts and latencies,
the loop's latency and deadline misses, and what the emulator injected. The ROS nodes never
see the truth.

``--key-file F`` runs protocol version 2 (keyed frames, docs/hardware_protocol.md) with the key
in ``F`` on both sides. ``--attack`` sends foreign datagrams from the strike on for
:data:`ATTACK_DURATION_S` (:mod:`mmam_bridge.stray_sender`: forged next frames, far jumps and random
bytes, from ports that are not the peers'): :data:`ATTACK_RATES_HZ` to the host's sensor port, the
camera port and the device's command port. The bridge's ``foreign_source`` counts and the
datagrams sent go into ``results.json`` (``attack``); docs/reliability.md shows the run.

Exit 0 when every process ended cleanly, 1 when one failed or the graph did not come up, 2 for
bad arguments.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mmam_bridge.emulator_core import TRUTH_FIELDS
from mmam_bridge.protocol import load_key
from mmam_bridge.stray_sender import send_strays
from mmam_common.cli import (
    MAX_SEED,
    ArgumentParser,
    add_standard_options,
    name_list,
    number_in,
    positive_seconds,
    print_json,
    probability,
    run_tool,
    spec_type,
)
from mmam_common.rig.params import default_config_dir
from mmam_common.rig.validation import ParameterError
from mmam_common.ros.domains import MAX_DOMAIN_ID
from mmam_common.ros.qos import LOOP_INPUT_DEPTH_MAX, WALL_CLOCK_INPUT_DEPTH
from mmam_controller.design import LQR_DESIGNS
from mmam_experiments.analysis import compute_metrics
from mmam_experiments.case import ImpulseCase, merged_parameters, node_parameters, paper_case
from mmam_experiments.runners.processes import COMPOSED_PROCESS, EXECUTABLES, ProcessGraph, composed_processes, repo_root
from mmam_experiments.runners.rig_lifecycle import RigManager
from mmam_loop_host.node_params import LOOP_HOST_PARAMS, loop_host_section
from mmam_plant_sim.node_params import PLANT_PARAMS

__all__ = ["RIG_NODES", "RigRun", "read_truth", "rig_metrics", "run_rig", "main"]

_TAG = "run_rig"

RIG_NODES = ("recorder", "estimator", "controller", "bridge")
"""The ROS nodes of a rig run, in start order (the bridge replaces plant, accelerometer, vision)."""

RIG_EXECUTABLES = {**EXECUTABLES, "bridge": ("mmam_bridge", "bridge"), "camera": ("mmam_bridge", "camera_emulator"),
                   "camera_vision": ("mmam_bridge", "camera_vision")}
LOOP_NODES = ("estimator", "controller", "bridge")
"""The nodes of the 2 ms loop. ``--compose`` (default all three) runs the ones it names in one
process, ``compose ...`` (:mod:`mmam_experiments.runners.compose`), its log ``logs/loop.log``;
``--compose none``: one process per node, four process hops per sample."""
LAYOUTS = ("loop_host", "nodes", "bare")
"""How the loop runs: the loop host node (default), the separate (or composed) nodes, or the
loop host's loop without ROS (``bare_loop``)."""
ATTACK_RATES_HZ = {"host": 5_000.0, "camera": 1_000.0, "device": 1_000.0}
"""``--attack``: foreign datagrams per second to each port (the issue's 5 kHz at the sensor port,
where the loop reads; 1 kHz at the camera's and the device's, which drop them alike)."""
ATTACK_DURATION_S = 1.0
"""``--attack``: how long the foreign datagrams come [s]."""
LOOP_HOST_PROCESS = "loop_host"
"""The process (and log) of the loop host, and its node's parameter section."""
LOOP_HOST_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1"}
"""The loop host's process environment: OpenBLAS without worker threads. Its idle workers (one
for numpy's, one for scipy's copy) spin after each call and took 10-14 % of a core each in a
loop host process; with them the bare loop's p99 was 5.5-6.1 ms, without them 1.1-1.3 ms
(docs/benchmarks.md, "The loop host"). The loop's matrices are 10 x 10: nothing to share out."""
CAMERA_NODES = ("camera", "camera_vision")
"""With ``--camera image``: the emulated camera driver (images of the landmark) and the camera
vision node, instead of the smart-camera frames into the bridge."""

DEVICE_PRIORITY = 20
"""The emulator's SCHED_FIFO priority by default (``rig_emulator --fifo-priority``): the device's
tick is a hardware timer on a real rig; only the emulator gets it, never the ROS nodes
(docs/benchmarks.md: a blanket ``chrt`` on every node starved this machine). Where the kernel
refuses it, the emulator says so in its report (``scheduling``) and runs normally."""

UP_TIMEOUT_S = 90.0
"""Wall time for the graph to come up (processes start slowly on a loaded 2-core machine) [s]."""


_IMPULSE = next(spec for spec in PLANT_PARAMS if spec.name == "strike_impulse_Ns")

SETTLE_S = 2.0
"""The wait between the graph being up (armed) and the strike [s] (``--settle``): the
estimator has converged and the controller engaged, long before it."""
MAX_FRAME_DELAY_S = 0.1
"""Longest injected delay or jitter [s]: 50 periods, where the loop is long past useful."""


def ports_for(domain_id: int) -> dict[str, int]:
    """The run's UDP ports, from its (claimed, exclusive) ROS domain: runs in parallel never collide."""
    base = 40_000 + 10 * int(domain_id)
    return {"device": base, "host": base + 1, "camera": base + 2, "control": base + 3, "camera-source": base + 4}


def read_truth(path: str | Path) -> dict[str, np.ndarray]:
    """The emulator's truth CSV as arrays by field (``TRUTH_FIELDS``)."""
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        if tuple(header) != TRUTH_FIELDS:
            raise ParameterError(f"{path}: not a truth log (header {header[:3]}...)")
        rows = [r for r in reader if len(r) == len(header)]
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def rig_metrics(truth: dict[str, np.ndarray], strike_time_s: float, before_s: float = 0.5,
                end_s: float | None = None) -> dict[str, Any]:
    """The demo's impulse metrics (:func:`compute_metrics`) over ``[strike - before_s, end_s]``
    (``end_s`` None: to the log's end), plus the rig's own: end-stop contact after the start, the
    final |y| against the peak."""
    window = truth["t_s"] >= strike_time_s - before_s
    if end_s is not None:
        window &= truth["t_s"] <= end_s
    t = truth["t_s"][window]
    metrics = compute_metrics(t, truth["tip_position"][window], truth["stroke"][window],
                              truth["coil_command"][window], truth["base_command"][window], strike_time_s)
    y0 = float(truth["tip_position"][window][0])
    tail = np.abs(truth["tip_position"][window][t >= t[-1] - 0.1] - y0)
    out: dict[str, Any] = dict(metrics)
    out["end_stop_contact"] = bool(np.any(truth["stroke_at_stop"][window] > 0))
    out["final_abs_y_m"] = float(np.max(tail))
    out["final_over_peak"] = float(np.max(tail) / metrics["peak_y_m"]) if metrics["peak_y_m"] > 0 else math.nan
    out["watchdog_ticks_after_strike"] = int(np.sum(truth["watchdog"][window] > 0))
    out["peak_base_position_m"] = float(np.max(np.abs(truth["base_position"][window])))
    return out


class RigRun:
    """A rig run's processes (module docstring); usable step by step by the tests."""

    def __init__(self, mode: str, out: str | Path, *, faults: dict[str, float] | None = None,
                 fault_seed: int = 0, watchdog_timeout_s: float = 0.1, domain_id: int | None = None,
                 log: Callable[[str], object] = print, case: ImpulseCase | None = None,
                 serial: bool = False, camera: str = "smart", compose: Sequence[str] = LOOP_NODES,
                 input_depth: int = WALL_CLOCK_INPUT_DEPTH, device_priority: int = DEVICE_PRIORITY,
                 layout: str = "loop_host", loop_host_params: dict[str, Any] | None = None,
                 key_file: str | None = None, record_beam: bool = False, integrate_on_tick: bool = False,
                 recorder_params: dict[str, Any] | None = None) -> None:
        self.out = Path(out)
        self.integrate_on_tick = integrate_on_tick
        self.key_file = key_file
        # The rig's node waits for its manager (this run) in unconfigured (rig_lifecycle).
        self.loop_host_params = {**dict(loop_host_params or {}), "autostart": False}
        if layout not in LAYOUTS:
            raise ParameterError(f"layout: {layout!r} is not one of {', '.join(LAYOUTS)}")
        self.layout = layout
        self.serial = serial
        if camera not in ("smart", "image"):
            raise ParameterError(f"camera: {camera!r} is not one of smart, image")
        composed_processes(LOOP_NODES, compose, {})  # refuses a name not in the loop, or one twice
        self.compose = tuple(n for n in LOOP_NODES if n in compose) if len(compose) > 1 else ()
        loop, loop_executables = composed_processes(LOOP_NODES, self.compose, RIG_EXECUTABLES)
        if layout != "nodes":
            self.compose = ()
            loop = [LOOP_HOST_PROCESS]
            loop_executables[LOOP_HOST_PROCESS] = ("mmam_loop_host", "loop_host" if layout == "loop_host" else "bare_loop")
        self.nodes = ("recorder", *loop) + (CAMERA_NODES if camera == "image" else ()) \
            + (("beam_view",) if layout != "bare" else ())
        self.manager: RigManager | None = None
        self.duration_s: float | None = None
        """The run after the strike [s]: the metrics' window ends there (the deactivate follows)."""
        if (self.out / "bag").exists():
            raise ParameterError(f"--out: {self.out / 'bag'} exists; choose another --out")
        self.mode = mode
        self.log = log
        case = case or paper_case(mode)
        if case.mode != mode:
            raise ParameterError(f"case: mode {case.mode!r} is not the run's {mode!r}")
        params = node_parameters(case, separate_processes=True, bag_dir=str(self.out / "bag"), wall_clock=True,
                                 record_beam=record_beam)
        params["recorder"].update(recorder_params or {})
        for name in ("plant", "accelerometer", "vision"):
            params.pop(name)
        environment = {LOOP_HOST_PROCESS: dict(LOOP_HOST_ENVIRONMENT)} if layout != "nodes" else {}
        self.graph = ProcessGraph(self.out, params, domain_id=domain_id, executables=loop_executables,
                                  environment=environment)
        # The ports follow from the domain the graph claimed: add the bridge's section now.
        self.ports = ports_for(self.graph.domain_id)
        for name in ("estimator", "controller"):
            params[name]["input_depth"] = int(input_depth)
        params["bridge"] = {"use_sim_time": False, "auto_arm": layout == "bare", "input_depth": int(input_depth),
                            "device_port": self.ports["device"],
                            "listen_port": self.ports["host"], "camera_port": self.ports["camera"],
                            "camera_source_port": self.ports["camera-source"],
                            "frame_log": str(self.out / "frames.log"), "report_file": str(self.out / "bridge.json")}
        if layout == "nodes":
            params["bridge"]["autostart"] = False
        if key_file:
            params["bridge"]["key_file"] = str(key_file)
        if camera == "image":
            params["bridge"]["camera_port"] = 0
            params["camera"] = {"use_sim_time": False, "camera_port": self.ports["camera"],
                                "camera_source_port": self.ports["camera-source"]}
            params["camera_vision"] = {"use_sim_time": False}
        self.params = params
        self._write_params()
        self.faults = dict(faults or {})
        self.fault_seed = fault_seed
        self.watchdog_timeout_s = watchdog_timeout_s
        self.device_priority = int(device_priority)
        self.emulator: subprocess.Popen[bytes] | None = None
        self.truth_log = self.out / "truth.csv"
        self.emulator_report = self.out / "emulator.json"

    def _write_params(self) -> None:
        defaults_file = default_config_dir() / "nodes.yaml"
        document = merged_parameters(self.params, defaults_file)
        if self.layout != "nodes":
            defaults = yaml.safe_load(defaults_file.read_text(encoding="utf-8")) or {}
            parts = {name: self.params[name] for name in LOOP_NODES}
            document[LOOP_HOST_PROCESS] = {"ros__parameters": loop_host_section(parts, self.loop_host_params,
                                                                                 defaults=defaults)}
        self.graph.params_file.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")

    # ------------------------------------------------------------------ processes
    def start_emulator(self) -> None:
        argv = [str(repo_root() / "scripts" / "ros2run"), "mmam_bridge", "rig_emulator", "--mode", self.mode,
                "--truth-log", str(self.truth_log), "--report", str(self.emulator_report),
                "--watchdog-timeout", repr(self.watchdog_timeout_s), "--fault-seed", str(self.fault_seed),
                "--fifo-priority", str(self.device_priority)]
        for name, port in self.ports.items():
            argv += [f"--{name}-port", str(port)]
        for name, value in self.faults.items():
            argv += [f"--{name}", repr(float(value))]
        if self.serial:
            argv.append("--serial")
        if self.integrate_on_tick:
            argv.append("--integrate-on-tick")
        if self.key_file:
            argv += ["--key-file", str(self.key_file)]
        self._emulator_log = open(self.graph.logs / "emulator.log", "wb")
        # The device's process too: a SCHED_FIFO tick that waits on OpenBLAS's workers (normal
        # priority, behind any other load) stalled for up to 0.7 s (docs/benchmarks.md).
        self.emulator = subprocess.Popen(argv, stdout=self._emulator_log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True,
                                         env=dict(os.environ, **LOOP_HOST_ENVIRONMENT))
        self.emulator_started_ns = time.monotonic_ns()

    def emulator_log(self) -> str:
        return (self.graph.logs / "emulator.log").read_text(encoding="utf-8", errors="replace")

    def start(self) -> list[str]:
        """Emulator, then the nodes; bring the rig's node up (configure, activate, arm: not with
        ``--layout bare``, which arms itself); wait until the bridge is armed and the controller is up."""
        self.start_emulator()
        errors = []
        if self.serial:
            path = self._serial_path()
            if path is None:
                return [f"rig_emulator did not open its pseudo-terminal (see {self.graph.logs / 'emulator.log'})"]
            self.params["bridge"].update({"transport": "serial", "serial_port": path})
            self._write_params()
        self.graph.start_all(self.nodes)
        if self.layout != "bare":
            target = LOOP_HOST_PROCESS if self.layout == "loop_host" else "bridge"  # the managed node's name
            self.manager = RigManager(self.graph.domain_id, target, self.log)
            errors += self.manager.bring_up(UP_TIMEOUT_S)
            if errors:
                return errors
        for name, text in (("controller", "controller: mode"), ("bridge", "state armed")):
            name = self.process_of(name)
            if not self.graph.wait_for_log(name, text, UP_TIMEOUT_S):
                errors.append(f"{name} did not log {text!r} within {UP_TIMEOUT_S:g} s (see {self.graph.logs})")
        return errors

    def process_of(self, node: str) -> str:
        """The process (a key of the graph's processes) that runs ``node``."""
        if self.layout != "nodes" and node in LOOP_NODES:
            return LOOP_HOST_PROCESS
        return COMPOSED_PROCESS if node in self.compose else node

    def _serial_path(self, timeout_s: float = 30.0) -> str | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in self.emulator_log().splitlines():
                if line.startswith("rig_emulator: serial on "):
                    return line.split(" on ", 1)[1].strip()
            if self.emulator is not None and self.emulator.poll() is not None:
                return None
            time.sleep(0.05)
        return None

    def strike(self, impulse_Ns: float, duration_s: float = 0.002) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(f"strike {impulse_Ns!r} {duration_s!r}".encode("ascii"), ("127.0.0.1", self.ports["control"]))

    def stop_emulator(self, signum: int = signal.SIGINT) -> int | None:
        if self.emulator is None:
            return None
        if self.emulator.poll() is None:
            try:
                os.killpg(self.emulator.pid, signum)
            except ProcessLookupError:
                pass
        try:
            return self.emulator.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            os.killpg(self.emulator.pid, signal.SIGKILL)
            self.emulator.wait()
            return None

    def bring_down(self) -> list[str]:
        """deactivate -> shutdown of the rig's node (its manager's errors); nothing for ``bare``."""
        return self.manager.bring_down(UP_TIMEOUT_S) if self.manager is not None else []

    def close(self) -> None:
        if self.manager is not None:
            self.manager.close()
        self.graph.close()
        if self.emulator is not None and self.emulator.poll() is None:
            self.stop_emulator(signal.SIGKILL)
        if self.emulator is not None:
            self._emulator_log.close()

    def attack(self) -> Callable[[], dict[str, Any]]:
        """Start ``--attack``'s senders (module docstring), one thread per port; a function that
        waits for them and gives what each sent."""
        # The forged frames claim the device's next numbers: about one per period since its start.
        first_seq = (time.monotonic_ns() - self.emulator_started_ns) // 2_000_000
        sent: dict[str, Any] = {}

        def one(port_name: str, seed: int) -> None:
            summary = send_strays(("127.0.0.1", self.ports[port_name]), ATTACK_RATES_HZ[port_name], ATTACK_DURATION_S,
                                  seed=seed, first_seq=int(first_seq))
            sent[port_name] = {**dataclasses.asdict(summary), "total": summary.total}

        threads = [threading.Thread(target=one, args=(name, seed), daemon=True)
                   for seed, name in enumerate(ATTACK_RATES_HZ)]
        for thread in threads:
            thread.start()

        def wait() -> dict[str, Any]:
            for thread in threads:
                thread.join()
            return {"rates_hz": dict(ATTACK_RATES_HZ), "duration_s": ATTACK_DURATION_S, "sent": sent}
        return wait

    # ------------------------------------------------------------------ results
    def results(self) -> dict[str, Any]:
        emulator = json.loads(self.emulator_report.read_text(encoding="utf-8"))
        bridge_file = self.out / "bridge.json"
        bridge = json.loads(bridge_file.read_text(encoding="utf-8")) if bridge_file.exists() else None
        truth = read_truth(self.truth_log)
        out: dict[str, Any] = {"mode": self.mode, "faults": self.faults, "emulator": emulator, "bridge": bridge}
        if self.manager is not None:
            out["lifecycle"] = self.manager.record()
        if emulator.get("strikes"):
            strike = float(emulator["strikes"][-1]["t_s"])
            out["metrics"] = rig_metrics(truth, strike, end_s=None if self.duration_s is None else strike + self.duration_s)
        if bridge is not None:
            out["counts_check"] = counts_check(bridge, emulator)
            out["loop_latency_ms"] = loop_latency_ms(bridge)
        out["deadline_miss_fraction"] = deadline_miss_fraction(emulator)
        out["failure"] = run_failure(bridge)
        out["failed"] = out["failure"] is not None
        return out


def run_failure(bridge: dict[str, Any] | None) -> str | None:
    """Why a run is not a result, or None: the bridge armed once and must end the run armed (the
    run ends at the lifecycle's deactivate: the state it left active in, ``deactivated_from``); a
    disarm on the way (a lost device, a fault, a moved sequence) leaves the rest of the run
    commanding zero (docs/hardware_protocol.md, "Device loss and re-arming")."""
    if bridge is None:
        return "no bridge report"
    ended = bridge.get("deactivated_from") or bridge
    if ended.get("state") != "armed":
        return f"the bridge ended {ended.get('state')}: {ended.get('reason')}"
    return None


def attack_drops(results: dict[str, Any]) -> dict[str, int]:
    """The foreign datagrams dropped by source, per receiver: the bridge's sensor and camera
    sockets, the emulator's command socket (a datagram lost in a full socket buffer is counted
    by nobody: the sum may fall short of what was sent)."""
    bridge, emulator = results.get("bridge") or {}, results.get("emulator") or {}
    return {"host": int((bridge.get("sensor_drops") or {}).get("foreign_source", 0)),
            "camera": int((bridge.get("vision_drops") or {}).get("foreign_source", 0)),
            "device": int((emulator.get("command_drops") or {}).get("foreign_source", 0))}


def deadline_miss_fraction(emulator: dict[str, Any]) -> float | None:
    """Of the device's ticks since the first command, the fraction at which the command answering
    the previous sensor frame had not arrived (the emulator counts it; None from an older one)."""
    ticks = emulator.get("deadline_ticks")
    if not ticks:
        return None
    return float(emulator["deadline_misses"]) / float(ticks)


def loop_latency_ms(bridge: dict[str, Any]) -> dict[str, float]:
    """Sensor frame's arrival at the host to the command's send, p50 / p99 / max [ms]: the loop
    host's own measurement (``loop_host.latency``, taken after the send); for the node layouts the
    bridge's ``command_latency`` (arrival to the command's ``on_command``, right before its send)."""
    loop = bridge.get("loop_host")
    latency = loop["latency"] if loop else bridge["command_latency"]
    return {"p50": latency.get("p50_ms", math.nan), "p99": latency.get("p99_ms", math.nan),
            "max": latency.get("max_ms", math.nan), "n": latency.get("n", 0)}


def counts_check(bridge: dict[str, Any], emulator: dict[str, Any]) -> dict[str, Any]:
    """The bridge's sensor counts against what the emulator injected (the foreign datagrams of
    ``--attack`` are not the device's: ``attack`` counts them). Frames still in flight
    when the bridge stopped (sent after its last one received) cannot be known lost: the
    difference ``unseen`` is reported, not hidden."""
    frames, drops, injected = bridge["sensor_frames"], bridge["sensor_drops"], emulator["sensor_faults"]
    return {
        "duplicate": [frames["duplicate"], injected["duplicated"]],
        "late": [frames["late"], injected["reordered"]],
        "corrupt_dropped": [sum(n for reason, n in drops.items() if reason != "foreign_source"), injected["corrupted"]],
        "lost": [frames["lost"], injected["lost"] + injected["corrupted"]],
        "unseen": injected["frames"] - frames["received"] - frames["lost"],
    }


def run_rig(mode: str, out: str | Path, *, duration_s: float = 4.5, impulse_Ns: float = 0.05, settle_s: float = SETTLE_S,
            faults: dict[str, float] | None = None, fault_seed: int = 0, domain_id: int | None = None,
            log: Callable[[str], object] = print, case: ImpulseCase | None = None,
            serial: bool = False, camera: str = "smart",
            compose: Sequence[str] = LOOP_NODES,
            input_depth: int = WALL_CLOCK_INPUT_DEPTH,
            device_priority: int = DEVICE_PRIORITY, layout: str = "loop_host",
            loop_host_params: dict[str, Any] | None = None, key_file: str | None = None,
            attack: bool = False, record_beam: bool = False,
            integrate_on_tick: bool = False,
            recorder_params: dict[str, Any] | None = None) -> tuple[dict[str, Any], list[str]]:
    """One rig run (module docstring); (results, errors). ``case``: the controller's weights
    (default the paper's for ``mode``); its strike and duration are not used (the run's are).
    ``recorder_params``: the recorder's parameters beside the run's (``max_bag_duration``, ...)."""
    run = RigRun(mode, out, faults=faults, fault_seed=fault_seed, domain_id=domain_id, log=log, case=case,
                 serial=serial, camera=camera, compose=compose, input_depth=input_depth,
                 device_priority=device_priority, layout=layout, loop_host_params=loop_host_params,
                 key_file=key_file, record_beam=record_beam, integrate_on_tick=integrate_on_tick,
                 recorder_params=recorder_params)
    run.duration_s = duration_s
    errors: list[str] = []
    attacked: dict[str, Any] | None = None
    try:
        transport = "serial (pty)" if serial else "UDP"
        processes = (f"{', '.join(run.compose)} in one process" if run.compose else "one process per node") \
            if layout == "nodes" else ("the loop host" if layout == "loop_host" else "the bare loop (no ROS)")
        log(f"{_TAG}: mode {mode}, {transport}, {processes}, faults {faults or {}}, ROS_DOMAIN_ID {run.graph.domain_id}, "
            f"ports {run.ports}, logs in {run.graph.logs}")
        errors += run.start()
        if not errors:
            time.sleep(settle_s)
            run.strike(impulse_Ns)
            if attack:
                started = time.monotonic()
                attacked = run.attack()()
                time.sleep(max(0.0, duration_s - (time.monotonic() - started)))
            else:
                time.sleep(duration_s)
        errors += run.bring_down()
        exits = run.graph.stop(list(run.nodes))
        for name, node_exit in exits.items():
            if not node_exit.clean:
                errors.append(f"{name} did not exit cleanly ({node_exit}) (see {run.graph.logs / (name + '.log')})")
        rc = run.stop_emulator()
        if rc != 0:
            errors.append(f"rig_emulator exited with {rc} (see {run.graph.logs / 'emulator.log'})")
        results = run.results() if run.emulator_report.exists() else {}
        if attacked is not None:
            results["attack"] = {**attacked, "foreign_source_dropped": attack_drops(results)}
    finally:
        run.close()
    return results, errors


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog=_TAG, description="The graph against the rig emulator over the frame protocol.")
    p.add_argument("--mode", default="mmam", choices=LQR_DESIGNS, help="controller mode (mmam)")
    add_standard_options(p, "out", "json", out="", out_holds="the run (default: output/rig/<date-time>, a new one)")
    p.add_argument("--layout", default=None, choices=LAYOUTS,
                   help="loop_host: the loop host node (default); nodes: the bridge, estimator and controller "
                        "nodes (--compose); bare: the loop host's loop without ROS")
    p.add_argument("--duration", type=positive_seconds, default=4.5, metavar="S", help="run after the strike [s] (4.5)")
    p.add_argument("--settle", type=positive_seconds, default=SETTLE_S, metavar="S",
                   help="wait after the graph is up, before the strike [s] (2)")
    p.add_argument("--impulse", type=spec_type(_IMPULSE), default=0.05, metavar="NS",
                   help="strike impulse; [-10, 10] N s, the plant's strike_impulse_Ns range (0.05)")
    for name in ("loss", "corrupt", "duplicate", "reorder"):
        p.add_argument(f"--{name}", type=probability, default=0.0, metavar="P", help=f"{name} probability per frame; [0, 1) (0)")
    p.add_argument("--jitter", type=number_in(0.0, MAX_FRAME_DELAY_S, "s"), default=0.0, metavar="S",
                   help=f"sensor-frame jitter 0..S; [0, {MAX_FRAME_DELAY_S:g}] s (0)")
    p.add_argument("--delay", type=number_in(0.0, MAX_FRAME_DELAY_S, "s"), default=0.0, metavar="S",
                   help=f"sensor-frame delay; [0, {MAX_FRAME_DELAY_S:g}] s (0)")
    p.add_argument("--fault-seed", type=number_in(0, MAX_SEED, integer=True), default=0, metavar="N",
                   help=f"seed of the injected faults; [0, {MAX_SEED}] (0)")
    p.add_argument("--domain", type=number_in(0, MAX_DOMAIN_ID, integer=True), metavar="ID",
                   help=f"ROS domain; [0, {MAX_DOMAIN_ID}] (default: a free one of 215-232)")
    p.add_argument("--serial", action="store_true",
                   help="sensor and command frames over a pseudo-terminal pair (pyserial) instead of UDP")
    p.add_argument("--camera", default="smart", choices=("smart", "image"),
                   help="smart: the emulator's camera frames into the bridge; image: rendered sensor_msgs/Image "
                        "frames (camera_emulator) and the camera_vision node")
    p.add_argument("--compose", type=name_list(LOOP_NODES, none="none"), default=None, metavar="A,B,...|none",
                   help=f"with --layout nodes (implied): loop nodes run in one process (`compose`); of "
                        f"{','.join(LOOP_NODES)}, or none for one process each (default: all three)")
    p.add_argument("--input-depth", type=number_in(1, LOOP_INPUT_DEPTH_MAX, integer=True), default=WALL_CLOCK_INPUT_DEPTH,
                   metavar="N", help=f"history depth of the loop's input subscriptions; [1, {LOOP_INPUT_DEPTH_MAX}] "
                                     f"({WALL_CLOCK_INPUT_DEPTH}: qos.WALL_CLOCK_INPUT_DEPTH)")
    p.add_argument("--device-priority", type=number_in(0, 99, integer=True), default=DEVICE_PRIORITY, metavar="N",
                   help=f"the emulator's SCHED_FIFO priority, as a device's hardware timer; 0 = normal "
                        f"scheduling; [0, 99] ({DEVICE_PRIORITY})")
    p.add_argument("--key-file", default=None, metavar="F",
                   help="protocol version 2 with the key in F (mode 0600) on the emulator and the bridge")
    p.add_argument("--attack", action="store_true",
                   help=f"foreign datagrams for {ATTACK_DURATION_S:g} s from the strike on ("
                        + ", ".join(f"{r:g} Hz to the {n} port" for n, r in ATTACK_RATES_HZ.items()) + ")")
    p.add_argument("--record-beam", action="store_true",
                   help="also record mmam/beam (the beam_view node's markers, ~30 Hz)")
    p.add_argument("--integrate-on-tick", action="store_true",
                   help="the emulator integrates each period at its tick, the frame leaving after it "
                        "(rig_emulator --integrate-on-tick; the comparison of docs/benchmarks.md)")
    p.add_argument("--loop-param", action="append", default=[], metavar="NAME=VALUE",
                   help="a loop host parameter (mmam_loop_host.node_params.LOOP_HOST_PARAMS), e.g. "
                        "switch_interval_s=0.005; repeatable")
    return p


def loop_host_params(items: Sequence[str]) -> dict[str, Any]:
    """``NAME=VALUE`` items as validated loop host parameters (ParameterError naming a bad one)."""
    specs = {spec.name: spec for spec in LOOP_HOST_PARAMS}
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in specs:
            raise ParameterError(f"--loop-param: expected NAME=VALUE with NAME one of {', '.join(specs)}, got {item!r}")
        value = yaml.safe_load(text)
        out[name] = specs[name].check(value)
    return out


def summary_lines(results: dict[str, Any]) -> list[str]:
    """The human-readable summary of a run."""
    lines = []
    m = results.get("metrics")
    if m:
        lines.append(f"impulse response (emulator truth): peak {m['peak_y_m'] * 1e3:.3f} mm, rms "
                     f"{m['rms_y_m'] * 1e3:.3f} mm, settling {m['settling_s']:.3f} s (settled {m['settled']}), "
                     f"final |y| {100 * m['final_over_peak']:.1f} % of peak, peak stroke "
                     f"{m['peak_stroke_m'] * 1e3:.3f} mm, end-stop contact {m['end_stop_contact']}, "
                     f"peak V_m {m['peak_vm_v']:.2f} V, peak V_b {m['peak_vb_v']:.2f} V")
    b = results.get("bridge")
    if b:
        lines.append(f"bridge: sensor frames {b['sensor_frames']}, drops {b['sensor_drops']}")
        lines.append(f"bridge: commands {b['commands']}")
        lines.append(f"bridge: sample-to-command latency {b['command_latency']}, clock {b['clock']}")
        if b.get("loop_host"):
            h = b["loop_host"]
            collector = h.get("collector", {}).get("passes_by_generation")
            lines.append(f"loop host: {h.get('counts')}, {h.get('scheduling')}, hand-off drops "
                         f"{h.get('channel', {}).get('dropped')}, collector {collector}, "
                         f"loop CPU {h.get('cpu_share', 0.0):.2f}, loop in a {h.get('process', 'process')}")
    if "loop_latency_ms" in results:
        lat = results["loop_latency_ms"]
        lines.append(f"loop latency (arrival to send): p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, "
                     f"max {lat['max']:.3f} ms")
    if results.get("deadline_miss_fraction") is not None:
        causes = ((results.get("emulator") or {}).get("deadline_trace") or {}).get("misses_by_cause")
        lines.append(f"deadline misses (device ticks without the previous frame's answer): "
                     f"{100 * results['deadline_miss_fraction']:.2f} %" + (f", by cause {causes}" if causes else ""))
    e = results.get("emulator")
    if e:
        lines.append(f"emulator: injected {e['sensor_faults']}, commands {e['commands']}, watchdog trips "
                     f"{e.get('watchdog_trips_in_run', e['watchdog_trips'])} while the host ran "
                     f"({e['watchdog_trips']} in all), late ticks {e['late_ticks']} of {e['ticks']} "
                     f"({e.get('scheduling', 'normal')})")
    if "counts_check" in results:
        lines.append(f"counts (bridge, injected): {results['counts_check']}")
    if results.get("attack"):
        a = results["attack"]
        sent = {name: one["total"] for name, one in a["sent"].items()}
        lines.append(f"attack: foreign datagrams sent {sent}, dropped as foreign {a['foreign_source_dropped']}")
    lc = results.get("lifecycle")
    if lc:
        steps = ", ".join(f"{t['transition']} {'ok' if t['success'] else 'FAILED'} -> {t['state']}" for t in lc["transitions"])
        lines.append(f"lifecycle of {lc['node']}: {steps}")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``run_rig``."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run_tool(_TAG, lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    faults = {k: getattr(args, k) for k in ("loss", "corrupt", "duplicate", "reorder", "jitter", "delay")
              if getattr(args, k)}
    layout = args.layout or ("nodes" if args.compose is not None else "loop_host")
    if args.compose is not None and layout != "nodes":
        raise ParameterError(f"argument --compose: only with --layout nodes (not {layout})")
    compose = LOOP_NODES if args.compose is None else args.compose
    own = loop_host_params(args.loop_param)
    if args.key_file:
        load_key(args.key_file)  # refused here, with the reason, before anything starts
    out = args.out or str(repo_root() / "output" / "rig" / time.strftime("%Y%m%d-%H%M%S"))
    results, errors = run_rig(args.mode, out, duration_s=args.duration, impulse_Ns=args.impulse,
                              settle_s=args.settle, faults=faults, fault_seed=args.fault_seed,
                              domain_id=args.domain, log=(lambda s: print(s, file=sys.stderr)),
                              serial=args.serial, camera=args.camera, compose=compose,
                              input_depth=args.input_depth, device_priority=args.device_priority, layout=layout,
                              loop_host_params=own, key_file=args.key_file, attack=args.attack,
                              record_beam=args.record_beam, integrate_on_tick=args.integrate_on_tick)
    Path(out, "results.json").write_text(json.dumps(results, indent=1, sort_keys=True), encoding="utf-8")
    if args.json:
        if print_json(results, "run_rig", sort_keys=True):
            return 1
    else:
        print("\n".join(summary_lines(results)))
    if results.get("failed"):
        errors = [*errors, f"a failed run, not a result: {results['failure']}"]
    for error in errors:
        print(f"{_TAG}: ERROR: {error}", file=sys.stderr)
    return 1 if errors else 0
