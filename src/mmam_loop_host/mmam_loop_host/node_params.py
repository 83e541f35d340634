"""The loop host's own parameters, and the parameter document of a loop host. Pure (no rclpy).

Beside these, the loop host declares the parameters of the three nodes it replaces under their
names (``bridge.listen_port``, ``estimator.input_order``, ``controller.mode``:
:data:`mmam_loop_host.loop_core.PARTS`), so a params file's ``bridge:``, ``estimator:`` and
``controller:`` sections move under ``loop_host:`` unchanged (:func:`loop_host_section`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mmam_bridge.lifecycle import LIFECYCLE_PARAMS
from mmam_common.rig.validation import ParamSpec

__all__ = ["LOOP_HOST_PARAMS", "DEVICE_PRIORITY", "DEFAULT_LOOP_PRIORITY", "DEFAULT_SIDE_PRIORITY", "DEFAULT_SWITCH_INTERVAL_S",
           "loop_host_section"]

DEVICE_PRIORITY = 20
"""The device's SCHED_FIFO priority when it shares the machine (``run_rig --device-priority``,
the rig emulator): the device's tick stands for a hardware timer and comes first."""

DEFAULT_LOOP_PRIORITY = 10
"""The loop thread's SCHED_FIFO priority: below the device's (a device that shares the
machine ticks first; the loop answers it), above every normal process (the ROS side, the
recorder, other jobs)."""

DEFAULT_SIDE_PRIORITY = 1
"""The SCHED_FIFO priority of the loop host's other threads (docs/benchmarks.md, "The loop host":
the GIL's priority inversion)."""

DEFAULT_SWITCH_INTERVAL_S = 0.0002
"""``sys.setswitchinterval`` of the loop host's process [s]: how long the loop thread, woken by
a frame, waits for the GIL before it asks the publishing thread to drop it (CPython's default
is 5 ms, more than two periods). docs/benchmarks.md, "The loop host", gives the measurement."""

LOOP_HOST_PARAMS = (
    ParamSpec("fifo_priority", DEFAULT_LOOP_PRIORITY, 0, 99, "",
              f"the loop thread's SCHED_FIFO priority (0: normal scheduling); below the device's "
              f"{DEVICE_PRIORITY} when both share a machine. Refused without CAP_SYS_NICE: said, and run normally"),
    ParamSpec("side_priority", DEFAULT_SIDE_PRIORITY, 0, 99, "",
              "SCHED_FIFO priority of the process's other threads (the publishing thread, the executor), below "
              "fifo_priority (0: normal scheduling). They share the GIL with the loop thread: a normal thread "
              "preempted by other jobs while it holds the GIL stalls the loop for milliseconds"),
    ParamSpec("cpu", -1, -1, 1023, "", "pin the loop thread to this CPU (-1: any)"),
    ParamSpec("switch_interval_s", DEFAULT_SWITCH_INTERVAL_S, 1e-6, 0.1, "s",
              "sys.setswitchinterval of the process: the longest GIL wait of the loop thread behind the "
              "publishing thread (CPython default 0.005)"),
    ParamSpec("loop_process", True, description="run the loop in a process of its own (no other Python thread "
              "shares its GIL); false: in a thread of the node's process"),
    ParamSpec("publish", True, description="publish the loop's topics (false: services, e-stop, setpoints and "
              "diagnostics only; for measuring what publishing costs the loop)"),
    ParamSpec("handoff_depth", 64, 1, 100_000, "",
              "outputs waiting for the publishing thread before the oldest is dropped (counted)"),
    ParamSpec("frame_log_depth", 20_000, 1, 1_000_000, "",
              "frame-log records waiting for the writer before the oldest is dropped (counted)"),
    *LIFECYCLE_PARAMS,
)
"""The loop host's own parameters (top level, not under a part), its lifecycle's
(``autostart``, ``device_timeout_s``: :data:`mmam_bridge.lifecycle.LIFECYCLE_PARAMS`) included."""


def loop_host_section(parts: Mapping[str, Mapping[str, Any]], own: Mapping[str, Any] | None = None,
                      defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``ros__parameters`` of a loop host: ``parts`` (``{"bridge": {...}, "estimator": ...,
    "controller": ...}``, each over the same section of ``defaults``, a params document such as
    config/nodes.yaml) nested under their names, ``own`` at the top. ``use_sim_time`` is the
    node's, once (false: a rig runs on the host's clock)."""
    section: dict[str, Any] = {"use_sim_time": False, **dict(own or {})}
    for part in ("bridge", "estimator", "controller"):
        base = dict(((defaults or {}).get(part) or {}).get("ros__parameters") or {})
        base.update(parts.get(part, {}))
        base.pop("use_sim_time", None)
        section[part] = base
    return section
