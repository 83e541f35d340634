"""``bare_loop``: the loop host's loop with no ROS at all, the benchmark's limit.

::

    bare_loop [--params FILE] [--report F] [--ros-args --params-file FILE]

The same :class:`~mmam_loop_host.runner.LoopRunner` and :class:`~mmam_loop_host.loop_core.LoopCore`
over the same transport, with the parameters of a loop host's section of a params file
(``loop_host: ros__parameters:``, as ``run_rig`` writes it; ``--params`` or, as ``ros2 run``
passes it, ``--ros-args --params-file``; parameters of no part are ignored, as the node
ignores overrides it does not declare), but nothing handed off, published,
or logged per frame: the work per frame is the cores' and nothing else. It prints the lines the
run tools wait for (``controller: mode``, ``state armed``) and at exit (SIGINT / SIGTERM) the
report, which ``--report`` also writes (the bridge's report with ``loop_host``, as ``bridge.json``).

Exit 0 on SIGINT/SIGTERM, 2 on bad arguments or parameters.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from mmam_bridge.transport import SerialTransport, Transport, UdpTransport
from mmam_common.cli import ArgumentParser, fail
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import shutdown
from mmam_common.ros.runtime import settle_garbage_collector
from mmam_loop_host.loop_core import PARTS, LoopCore, LoopSettings, loop_settings
from mmam_loop_host.node_params import LOOP_HOST_PARAMS
from mmam_loop_host.runner import LoopRunner

__all__ = ["main", "read_section", "settings_from_section"]

_TAG = "bare_loop"

REPORT_PREFIX = "bridge: report "
"""The bridge node's report line (``mmam_bridge.bridge_node.REPORT_PREFIX``; not imported from
there: that module imports rclpy, whose threads would share this process's GIL)."""


def read_section(path: str | Path, node: str = "loop_host") -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` in a params file (ParameterError if absent)."""
    try:
        document = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f"--params: cannot read {path}: {exc}") from None
    section = (document.get(node) or {}).get("ros__parameters")
    if not isinstance(section, dict):
        raise ParameterError(f"--params: {path} has no '{node}: ros__parameters:' section")
    return section


def settings_from_section(section: dict[str, Any]) -> LoopSettings:
    """The loop settings of a loop host's ``ros__parameters`` (each part's own parameters; others
    ignored, as the node ignores overrides it does not declare)."""
    parts = {}
    for part, specs in PARTS.items():
        names = {spec.name for spec in specs}
        parts[part] = {k: v for k, v in (section.get(part) or {}).items() if k in names}
    return loop_settings(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``bare_loop``."""
    p = ArgumentParser(prog=_TAG, description="The loop host's loop without ROS (the limit).")
    p.add_argument("--params", default="", help="params file with a loop_host section")
    p.add_argument("--report", default="", help="JSON report file at exit (default: the bridge's report_file)")
    argv = list(sys.argv[1:] if argv is None else argv)
    ros = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    args = p.parse_args(argv[:len(argv) - len(ros)])
    params = args.params
    if not params and "--params-file" in ros and ros.index("--params-file") + 1 < len(ros):
        params = ros[ros.index("--params-file") + 1]
    request = shutdown.install()
    try:
        if not params:
            raise ParameterError("--params: a params file is required (or --ros-args --params-file FILE)")
        section = read_section(params)
        own = validate_values(LOOP_HOST_PARAMS, {s.name: section.get(s.name, s.default) for s in LOOP_HOST_PARAMS})
        settings = settings_from_section(section)
        bv = settings.bridge.values
        transport: Transport
        if bv["transport"] == "udp":
            transport = UdpTransport(bv["listen_address"], bv["listen_port"], bv["camera_port"], bv["device_address"],
                                     bv["device_port"])
        else:
            transport = SerialTransport(bv["serial_port"], bv["serial_baud"], key=settings.bridge.key)
    except ParameterError as exc:
        return fail(str(exc))
    except OSError as exc:
        return fail(f"cannot open the transport: {exc.strerror or exc}")
    core = LoopCore(settings, command_clock=time.time_ns)
    runner = LoopRunner(core, transport, period_ns=int(round(settings.controller["period_s"] * 1e9)))
    print(f"controller: mode {settings.controller['mode']}, sync lockstep (bare loop)", flush=True)
    settle_garbage_collector()
    seen = [0]

    def state_changes() -> None:  # rare (arming), and the run tools wait for the line
        events = core.bridge.events
        if len(events) > seen[0]:
            for event in events[seen[0]:]:
                print(f"state {event.state}: {event.reason}", flush=True)
            seen[0] = len(events)

    runner.after_receive = state_changes
    cpu0, wall0 = time.process_time(), time.monotonic()
    # The loop in this, the process's only thread (as the loop host's loop process).
    runner.run(lambda: not request.requested, int(own["fifo_priority"]), int(own["cpu"]), receive_timeout_s=0.002)
    with runner.lock:
        report = core.bridge.report()
    report["send_errors"] = getattr(transport, "send_errors", 0)
    report["loop_host"] = {**runner.report(), "process": "bare"}
    transport.close()
    line = json.dumps(report, sort_keys=True)
    print(REPORT_PREFIX + line, flush=True)
    report_file = args.report or bv["report_file"]
    if report_file:
        Path(report_file).write_text(line + "\n", encoding="utf-8")
    wall = time.monotonic() - wall0
    cpu = time.process_time() - cpu0
    print(f"mmam-cpu: {cpu:.3f} s in {wall:.3f} s ({100 * cpu / max(wall, 1e-9):.1f} %)", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
