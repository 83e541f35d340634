"""``run_rig``'s lifecycle manager: the rig's managed node (``loop_host``, or the ``bridge`` of
the node layout) driven through lifecycle_msgs' ``change_state`` and ``get_state``, and armed
through ``mmam/bridge/arm``, from an rclpy node in run_rig's own process on the run's ROS domain
(docs/hardware_protocol.md, "Lifecycle").

A run: ``configure`` (the node loads the calibration, opens the transport and sees the emulator
answer) -> ``activate`` -> arm -> (strike, run) -> ``deactivate`` (zero commands, disarmed) ->
``shutdown`` (transport closed); then the processes are stopped as before. Every call, its answer
and the state after it go to the log and to ``results.json`` (``lifecycle``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from std_srvs.srv import Trigger

from mmam_common.ros import services
from mmam_common.ros.in_process import InProcessGraph
from mmam_common.ros.lifecycle_client import LifecycleClient

__all__ = ["RigManager", "BRING_UP", "BRING_DOWN", "ARM_TIMEOUT_S"]

BRING_UP = ("configure", "activate")
BRING_DOWN = ("deactivate", "shutdown")
ARM_TIMEOUT_S = 10.0
"""How long the manager asks again when arming is refused (the arming conditions are checked on
live frames: right after activate the stroke may still ring outside its limit) [s]."""
ARM_RETRY_S = 0.1


def _after(t_s: float) -> Callable[[], bool]:
    """A condition true once the monotonic clock passed ``t_s``."""
    return lambda: time.monotonic() >= t_s


class RigManager:
    """The lifecycle manager of one rig node (module docstring).

    Parameters
    ----------
    domain_id : int
        The run's ROS domain (claimed by its process graph).
    target : str
        The managed node's name (``loop_host`` or ``bridge``).
    log : callable
        Where each step is told (run_rig's log).
    """

    def __init__(self, domain_id: int, target: str, log: Callable[[str], object]) -> None:
        self.target = target
        self.log = log
        self.graph = InProcessGraph(domain_id=domain_id)
        self.node = self.graph.add(Node("rig_manager", **self.graph.node_kwargs))
        self.client = LifecycleClient(self.node, target)
        self._arm = self.node.create_client(Trigger, services.BRIDGE_ARM)
        self.arm_answers: list[dict[str, Any]] = []

    def transition(self, name: str, timeout_s: float) -> str | None:
        """Ask for transition ``name``; None when it succeeded, else the error."""
        try:
            ok = self.client.change(name, self.graph.spin_until, timeout_s)
        except TimeoutError as exc:
            self.log(f"run_rig: lifecycle {name}: no answer ({exc})")
            return f"{self.target}: {name}: {exc}"
        asked = self.client.log[-1]
        self.log(f"run_rig: lifecycle {self.target} {name}: {'ok' if ok else 'FAILED'} -> {asked.state} "
                 f"({asked.took_s:.2f} s)")
        return None if ok else f"{self.target}: {name} failed, the node is {asked.state} (its log says why)"

    def arm(self, timeout_s: float = ARM_TIMEOUT_S) -> str | None:
        """``mmam/bridge/arm`` until it succeeds (asked again every 0.1 s while refused, up to
        ``timeout_s``); None when armed, else the last refusal."""
        if not self.graph.spin_until(self._arm.service_is_ready, wall_timeout_s=timeout_s):
            return f"{services.BRIDGE_ARM}: no service within {timeout_s:g} s"
        deadline = time.monotonic() + timeout_s
        message = ""
        while time.monotonic() < deadline:
            future = self._arm.call_async(Trigger.Request())
            if not self.graph.spin_until(future.done, wall_timeout_s=max(0.1, deadline - time.monotonic())):
                break
            response = future.result()
            message = response.message
            self.arm_answers.append({"t_ns": time.time_ns(), "success": bool(response.success), "message": message})
            if response.success:
                self.log(f"run_rig: arm: {message}")
                return None
            self.graph.spin_until(_after(time.monotonic() + ARM_RETRY_S), wall_timeout_s=ARM_RETRY_S + 1.0)
        self.log(f"run_rig: arm refused: {message}")
        return f"{services.BRIDGE_ARM} refused within {timeout_s:g} s: {message}"

    def bring_up(self, timeout_s: float) -> list[str]:
        """configure -> activate -> arm; the errors (the first failing step ends it)."""
        for name in BRING_UP:
            error = self.transition(name, timeout_s)
            if error:
                return [error]
        error = self.arm()
        return [error] if error else []

    def bring_down(self, timeout_s: float) -> list[str]:
        """deactivate -> shutdown (each tried: a failed deactivate still shuts down); the errors."""
        errors = []
        for name in BRING_DOWN:
            error = self.transition(name, timeout_s)
            if error:
                errors.append(error)
        return errors

    def record(self) -> dict[str, Any]:
        """What goes to ``results.json``'s ``lifecycle``: every call with its answer and the state after it."""
        return {"node": self.target, "transitions": [asked.as_dict() for asked in self.client.log],
                "arm": list(self.arm_answers)}

    def close(self) -> None:
        self.graph.close()
