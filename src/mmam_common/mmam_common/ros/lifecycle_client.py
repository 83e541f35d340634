"""A client of one lifecycle node's ``change_state`` and ``get_state`` (lifecycle_msgs), for the
tools and tests that drive the rig's managed nodes (``run_rig``, the lifecycle tests).

It spins through the caller's ``spin_until(condition, wall_timeout_s=...)`` (an
:class:`~mmam_common.ros.in_process.InProcessGraph`'s, or the test harness's): one executor, no
sleeps. Every transition asked for is kept in :attr:`LifecycleClient.log` with its answer and
the state after it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node

__all__ = ["LifecycleClient", "TransitionAsked"]

SpinUntil = Callable[..., bool]


class TransitionAsked(NamedTuple):
    """One ``change_state`` call: the transition's label, its answer, the state after it, when
    (host time, ns) and how long the call took [s]."""

    transition: str
    success: bool
    state: str
    t_ns: int
    took_s: float

    def as_dict(self) -> dict[str, Any]:
        return self._asdict()


class LifecycleClient:
    """``change_state`` / ``get_state`` of the lifecycle node ``target`` (its name, e.g.
    ``loop_host``, or a fully qualified ``/ns/name``) from ``node``."""

    def __init__(self, node: Node, target: str) -> None:
        base = target if target.startswith("/") else f"/{target}"
        self.target = base
        self.change_client = node.create_client(ChangeState, f"{base}/change_state")
        self.get_client = node.create_client(GetState, f"{base}/get_state")
        self.log: list[TransitionAsked] = []

    def _call(self, client: Any, request: Any, spin_until: SpinUntil, timeout_s: float) -> Any:
        if not spin_until(client.service_is_ready, wall_timeout_s=timeout_s):
            raise TimeoutError(f"{client.srv_name}: no service within {timeout_s:g} s")
        future = client.call_async(request)
        if not spin_until(future.done, wall_timeout_s=timeout_s):
            raise TimeoutError(f"{client.srv_name}: no answer within {timeout_s:g} s")
        return future.result()

    def state(self, spin_until: SpinUntil, timeout_s: float = 30.0) -> str:
        """The node's current state label (``unconfigured``, ``inactive``, ``active``, ``finalized``)."""
        response = self._call(self.get_client, GetState.Request(), spin_until, timeout_s)
        return str(response.current_state.label)

    def change(self, transition: str | int, spin_until: SpinUntil, timeout_s: float = 30.0) -> bool:
        """Ask for ``transition`` (a label such as ``configure``, or a ``lifecycle_msgs/Transition``
        id); its ``success``. The call and the state after it go to :attr:`log`."""
        request = ChangeState.Request()
        if isinstance(transition, str):
            request.transition = Transition(label=transition)
        else:
            request.transition = Transition(id=int(transition))
        started = time.monotonic()
        response = self._call(self.change_client, request, spin_until, timeout_s)
        took = time.monotonic() - started
        state = self.state(spin_until, timeout_s)
        self.log.append(TransitionAsked(str(transition), bool(response.success), state, time.time_ns(), took))
        return bool(response.success)
