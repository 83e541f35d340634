"""``compose``: several of the graph's nodes in one process, on one executor.

::

    compose NODE [NODE ...] [--ros-args --params-file FILE ...]

Each node stays a ROS node of its own (its name, its parameter section, its topics and
services), exactly as ``ros2 run <pkg> <node>`` would start it; only the process is shared.
Messages between composed nodes still go through the middleware, but the callbacks run in one
thread of one events executor, so a hop costs no process switch and no wake-up of another
process. On a 2-core machine running a 2 ms loop that is the difference between a sample-to-
command latency of a few milliseconds and of tens (docs/benchmarks.md, "Composition").

This is ROS 2's composition, by hand: rclpy has no component container, and ``launch`` is not
on PyPI. A real Jazzy install runs the nodes the same way (``ros2 run mmam_experiments compose
estimator controller bridge --ros-args --params-file ...``).

Exit codes as :func:`mmam_common.ros.node_main.spin_nodes`; 2 for an unknown or repeated node name.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence

from rclpy.node import Node

from mmam_common.ros.node_main import spin_nodes

__all__ = ["COMPOSABLE_NODES", "node_factories", "parse_arguments", "main"]

_TAG = "compose"

COMPOSABLE_NODES: dict[str, str] = {
    "plant": "mmam_plant_sim.plant_node:PlantNode",
    "accelerometer": "mmam_plant_sim.accelerometer_node:AccelerometerNode",
    "vision": "mmam_plant_sim.vision_node:VisionNode",
    "beam_view": "mmam_plant_sim.beam_view_node:BeamViewNode",
    "estimator": "mmam_estimator.estimator_node:EstimatorNode",
    "controller": "mmam_controller.controller_node:ControllerNode",
    "recorder": "mmam_bag.recorder_node:RecorderNode",
    "prbs": "mmam_ident.prbs_node:PrbsNode",
    "bridge": "mmam_bridge.bridge_node:BridgeNode",
    "camera_vision": "mmam_bridge.camera_vision_node:CameraVisionNode",
    "camera_emulator": "mmam_bridge.camera_emulator_node:CameraEmulatorNode",
}
"""Node name -> ``module:class`` of every node ``compose`` can start (the node names are the
executables' names, and the classes' default node names)."""

USAGE = f"usage: {_TAG} NODE [NODE ...] [--ros-args ...]; NODE one of {', '.join(COMPOSABLE_NODES)}"


class ComposeError(ValueError):
    """Bad ``compose`` arguments (the message says which)."""


def parse_arguments(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` (without the program name) into the node names and the ROS arguments.

    Raises
    ------
    ComposeError
        No node, an unknown node, or one named twice.
    """
    argv = list(argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    names, ros_args = argv[:split], argv[split:]
    if not names:
        raise ComposeError(f"no node given; {USAGE}")
    for name in names:
        if name not in COMPOSABLE_NODES:
            raise ComposeError(f"unknown node {name!r}; {USAGE}")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ComposeError(f"node {repeated[0]!r} named twice (two nodes of one name in one graph)")
    return names, ros_args


def node_factories(names: Sequence[str]) -> list[Callable[[], Node]]:
    """One factory per node name (imports the node's module now, builds the node when called)."""
    factories = []
    for name in names:
        module_name, class_name = COMPOSABLE_NODES[name].split(":")
        factories.append(getattr(importlib.import_module(module_name), class_name))
    return factories


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``compose``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__.split("\n\n")[0].strip())
        print(USAGE)
        return 0
    try:
        names, ros_args = parse_arguments(argv)
    except ComposeError as exc:
        print(f"error: {_TAG}: {exc}", file=sys.stderr)
        return 2
    print(f"{_TAG}: {', '.join(names)} in one process (one executor)", file=sys.stderr, flush=True)
    return spin_nodes(node_factories(names), [sys.argv[0], *ros_args])


if __name__ == "__main__":
    raise SystemExit(main())
