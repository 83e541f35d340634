"""The whole graph in one process with a fault injector: the fault suite's and the soak's graph.

:class:`FaultGraph` runs the five nodes of the impulse experiment (plant, accelerometer, vision,
estimator, controller; :func:`mmam_experiments.case.node_parameters`) on an isolated, claimed
ROS domain (:class:`mmam_common.ros.in_process.InProcessGraph`), plus an ``injector`` node that
publishes on every topic and records commands, controller status and ``/diagnostics``. A
fault test injects one message (:meth:`FaultGraph.inject`), drops one (:meth:`drop_next`),
removes a node (:meth:`kill`) or adds a new one (:meth:`restart`), and spins the graph until
a condition holds. Figures of the fault suite: docs/reliability.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from mmam_common.rig.plausibility import FRAMES
from mmam_common.rig.stamps import set_stamp
from mmam_common.ros import qos, topics
from mmam_common.ros.in_process import InProcessGraph
from mmam_controller.controller_node import ControllerNode
from mmam_estimator.estimator_node import EstimatorNode
from mmam_experiments.case import node_parameters, paper_case
from mmam_msgs.msg import (
    ActuatorCommand,
    BaseEncoder,
    ControllerStatus,
    EndPointEstimate,
    ExternalForce,
    LvdtStroke,
    PlantState,
    TipAcceleration,
    VisionPosition,
)
from mmam_plant_sim.accelerometer_node import AccelerometerNode
from mmam_plant_sim.plant_node import PlantNode
from mmam_plant_sim.vision_node import VisionNode

__all__ = ["NODE_NAMES", "TOPIC_KINDS", "FaultGraph"]

NODE_NAMES = ("plant", "accelerometer", "vision", "estimator", "controller")
"""The nodes a :class:`FaultGraph` runs (in creation order; the plant last)."""

TOPIC_KINDS = {
    "truth": topics.TRUTH,
    "lvdt": topics.SENSOR_LVDT,
    "encoder": topics.SENSOR_ENCODER,
    "accel": topics.SENSOR_ACCEL,
    "vision": topics.SENSOR_VISION,
    "estimate": topics.ESTIMATE,
    "command": topics.COMMAND,
    "force": topics.EXTERNAL_FORCE,
    "clock": topics.CLOCK,
}
"""Every topic a node of the graph subscribes to, by a short name."""


def _message_types() -> dict[str, Any]:
    return {"truth": PlantState, "lvdt": LvdtStroke, "encoder": BaseEncoder, "accel": TipAcceleration,
            "vision": VisionPosition, "estimate": EndPointEstimate, "command": ActuatorCommand,
            "force": ExternalForce, "clock": Clock}


class FaultGraph:
    """The graph plus an injector (module docstring).

    Parameters
    ----------
    duration_s : float
        The plant's ``stop_after_s`` (0: run until closed).
    overrides : dict, optional
        ``{node: {parameter: value}}`` on top of the case's parameters.
    strike_time_s : float
        The case's tip strike (0.05 N s).
    keep_messages : bool
        Keep every command, status and diagnostics message received (False: count them only,
        in ``received``; the soak's memory stays flat).
    """

    def __init__(self, duration_s: float = 0.0, overrides: dict[str, dict[str, Any]] | None = None,
                 strike_time_s: float = 0.05, keep_messages: bool = True) -> None:

        case = paper_case("mmam", strike_time_s=strike_time_s,
                          duration_s=duration_s if duration_s > strike_time_s else strike_time_s + 1.0)
        params = node_parameters(case, separate_processes=False)
        params["plant"]["stop_after_s"] = float(duration_s)
        # Short enough for quick tests, long against a loaded machine's slowest step.
        params["controller"]["input_timeout_s"] = 0.5
        params["plant"]["lockstep_timeout_s"] = 0.75
        params["plant"]["stall_error_s"] = 2.0
        for name, values in (overrides or {}).items():
            params[name].update(values)
        self.params = params
        self._parameter = Parameter
        self.types = _message_types()
        self.graph = InProcessGraph()
        self.nodes: dict[str, Any] = {}
        self.commands: list[Any] = []
        self.statuses: list[Any] = []
        self.diagnostics: list[Any] = []
        self._drops: dict[str, int] = {}
        self.keep_messages = keep_messages
        self.received = {"command": 0, "status": 0, "diagnostics": 0}
        self._killed: list[Any] = []
        try:
            self._build()
        except BaseException:
            self.graph.close()
            raise

    # ------------------------------------------------------------------ set-up
    def _make(self, name: str) -> Any:
        classes = {"plant": PlantNode, "accelerometer": AccelerometerNode, "vision": VisionNode,
                   "estimator": EstimatorNode, "controller": ControllerNode}
        overrides = [self._parameter(k, value=v) for k, v in self.params[name].items()]
        return classes[name](**self.graph.node_kwargs, parameter_overrides=overrides)

    def _build(self) -> None:

        injector = Node("injector", **self.graph.node_kwargs)
        profiles = {"command": qos.COMMAND_QOS, "force": qos.COMMAND_QOS, "clock": qos.CLOCK_QOS}
        self.publishers = {kind: injector.create_publisher(self.types[kind], topic, profiles.get(kind, qos.SENSOR_QOS))
                           for kind, topic in TOPIC_KINDS.items()}
        def keeper(kind: str, store: list[Any]) -> Callable[[Any], None]:
            def callback(msg: Any) -> None:
                self.received[kind] += 1
                if self.keep_messages or kind == "diagnostics":
                    store.append(msg)
                    if not self.keep_messages:
                        del store[:-1]  # the last one only
            return callback

        injector.create_subscription(ActuatorCommand, topics.COMMAND, keeper("command", self.commands),
                                     qos.COMMAND_QOS)
        injector.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, keeper("status", self.statuses),
                                     qos.STATUS_QOS)
        injector.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, keeper("diagnostics", self.diagnostics),
                                     qos.STATUS_QOS)
        self.injector = self.graph.add(injector)
        for name in NODE_NAMES[1:]:
            self.nodes[name] = self.graph.add(self._make(name))
        plant = self._make("plant")
        self.nodes["plant"] = plant
        wanted = {"/" + t for t in TOPIC_KINDS.values() if t != topics.CLOCK} | {"/" + topics.CONTROLLER_STATUS}
        publishers = [pub for node in self.graph.nodes + [plant] for pub in node.publishers
                      if pub.topic_name in wanted]
        if not self.graph.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers),
                                     wall_timeout_s=30.0):
            unmatched = sorted({p.topic_name for p in publishers if p.get_subscription_count() == 0})
            raise RuntimeError(f"fault graph: discovery incomplete within 30 s: {', '.join(unmatched)}")
        self.graph.add(plant)

    # ------------------------------------------------------------------ access
    @property
    def plant(self) -> Any:
        """The plant node."""
        return self.nodes["plant"]

    @property
    def t_s(self) -> float:
        """The plant's simulated time [s]."""
        return float(self.plant.stepper.t_ns) * 1e-9

    def run_until(self, condition: Callable[[], bool], wall_timeout_s: float = 60.0) -> bool:
        """Spin until ``condition()``; False if the wall timeout (a safety net) passed first."""
        return self.graph.spin_until(condition, max_callbacks=2**62, wall_timeout_s=wall_timeout_s)

    def run_to(self, t_s: float, wall_timeout_s: float = 60.0) -> bool:
        """Spin until the plant's time reaches ``t_s`` [s]."""
        t_ns = int(round(t_s * 1e9))
        return self.run_until(lambda: self.plant.stepper.t_ns >= t_ns, wall_timeout_s)

    # ------------------------------------------------------------------ faults
    def message(self, kind: str, t_ns: int | None = None, frame_id: str | None = None, **fields: Any) -> Any:
        """A message of topic ``kind`` stamped ``t_ns`` (default: the plant's next step), with
        the topic's frame (or ``frame_id``) and ``fields``."""
        msg = self.types[kind]()
        if t_ns is None:
            t_ns = self.plant.stepper.t_ns + self.plant.period_ns
        if kind == "clock":
            msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        else:
            if t_ns >= 0:
                set_stamp(msg.header.stamp, t_ns)
            else:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
            msg.header.frame_id = frame_id if frame_id is not None else FRAMES.get(kind, "")
        for name, value in fields.items():
            setattr(msg, name, value)
        return msg

    def inject(self, kind: str, msg: Any | None = None, count: int = 1, **fields: Any) -> Any:
        """Publish ``msg`` (default :meth:`message` with ``fields``) ``count`` times on ``kind``."""
        if msg is None:
            msg = self.message(kind, **fields)
        for _ in range(count):
            self.publishers[kind].publish(msg)
        return msg

    def drop_next(self, node: str, attribute: str, count: int = 1) -> None:
        """Drop the next ``count`` messages of publisher ``node.<attribute>`` (a lost message)."""
        publisher = getattr(self.nodes[node], attribute)
        original = publisher.publish
        key = f"{node}.{attribute}"
        self._drops[key] = count

        def publish(msg: Any) -> None:
            if self._drops[key] > 0:
                self._drops[key] -= 1
                return
            original(msg)

        publisher.publish = publish

    def kill(self, name: str) -> None:
        """Stop node ``name`` at once, as SIGKILL does: its callbacks never run again, its
        endpoints stay until :meth:`close` (a killed process's stay until discovery drops them)."""
        node = self.nodes.pop(name)
        self.graph.executor.remove_node(node)
        self._killed.append(node)

    def restart(self, name: str) -> Any:
        """A new node ``name`` with the same parameters (after :meth:`kill`)."""
        node = self.graph.add(self._make(name))
        self.nodes[name] = node
        return node

    def plant_status(self) -> Any:
        """The plant's last DiagnosticStatus received (None before the first)."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if "plant simulator" in status.name:
                    return status
        return None

    def close(self) -> None:
        """Destroy every node and free the domain."""
        for node in self._killed:
            node.destroy_node()
        self._killed.clear()
        self.graph.close()

    def __enter__(self) -> FaultGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
