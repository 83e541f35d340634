"""The rig nodes' lifecycle (``bridge``, ``loop_host``): the managed-node state machine and its
decisions, without rclpy. Pure.

The nodes are ``rclpy.lifecycle`` nodes: rcl keeps the state machine and serves
``<node>/change_state`` and ``<node>/get_state`` (lifecycle_msgs); the node's transition
callbacks do the work and :class:`RigLifecycle` keeps what they decide, so that it is tested
without ROS (docs/hardware_protocol.md, "Lifecycle"):

================  ==============================================================================
state             what the node does
================  ==============================================================================
``unconfigured``  nothing: no transport, no loop; arming refused (the reason says so)
``inactive``      configured: calibration loaded and checked, transport open, the device answered;
                  sensors published (plain publishers), every command frame zero, arming refused
``active``        arming allowed (``mmam/bridge/arm``, ``auto_arm``); the e-stop works as ever
``finalized``     shut down: transport closed
================  ==============================================================================

Transitions (the standard ones): ``configure`` (fails back to ``unconfigured`` with the reason:
bad calibration, a transport that does not open, a device that does not answer within
``device_timeout_s``), ``activate``, ``deactivate`` (zero commands, disarmed), ``cleanup`` and
``shutdown`` (transport closed). A **transport failure** (the socket or the serial port fails
while configured) is the lifecycle's error: the node runs its own ``deactivate`` (from
``active``) or ``cleanup`` (from ``inactive``), whose callback answers ERROR, so rcl goes
through ``errorprocessing`` (the node's ``on_error``: zero commands, transport closed, the
reason on ``/diagnostics``) to ``unconfigured``. A **device loss** is not a lifecycle error:
the node stays where it is (``active``: disarmed, waiting for the device, re-armed only by
request; docs/hardware_protocol.md, "Device loss and re-arming").
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

from mmam_common.rig.validation import ParamSpec

__all__ = ["UNCONFIGURED", "INACTIVE", "ACTIVE", "FINALIZED", "ERROR_PROCESSING", "PRIMARY_STATES",
           "TRANSITIONS", "SUCCESS", "FAILURE", "ERROR", "LIFECYCLE_PARAMS", "DEFAULT_DEVICE_TIMEOUT_S",
           "TransitionRecord", "LifecycleError", "RigLifecycle", "next_state"]

UNCONFIGURED = "unconfigured"
INACTIVE = "inactive"
ACTIVE = "active"
FINALIZED = "finalized"
ERROR_PROCESSING = "errorprocessing"
PRIMARY_STATES = (UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED)
"""The primary states, labelled as rcl_lifecycle labels them (``get_state``)."""

SUCCESS, FAILURE, ERROR = "success", "failure", "error"
"""A transition callback's outcomes (rclpy's ``TransitionCallbackReturn``)."""

TRANSITIONS: dict[str, tuple[str, ...]] = {
    "configure": (UNCONFIGURED,),
    "cleanup": (INACTIVE,),
    "activate": (INACTIVE,),
    "deactivate": (ACTIVE,),
    "shutdown": (UNCONFIGURED, INACTIVE, ACTIVE),
}
"""Each transition (its ``change_state`` label) and the states it starts from."""

_GOAL = {"configure": INACTIVE, "cleanup": UNCONFIGURED, "activate": ACTIVE, "deactivate": INACTIVE,
         "shutdown": FINALIZED}

DEFAULT_DEVICE_TIMEOUT_S = 2.0
"""``configure``'s wait for the device's first sensor frame [s]. A device that is there sends one
every 2 ms; the rest is the host: the loop host's loop process starts (imports) before it
listens, and on this loaded 2-core machine separate processes lagged up to about 1 s
(``mmam_experiments.case.GRAPH_INPUT_TIMEOUT_S``)."""

LIFECYCLE_PARAMS = (
    ParamSpec("autostart", True, description="configure and activate at start, without a lifecycle manager, and "
              "without waiting for the device (it counts as lost until it answers); false: wait in unconfigured "
              "for change_state (docs/hardware_protocol.md, \"Lifecycle\")"),
    ParamSpec("device_timeout_s", DEFAULT_DEVICE_TIMEOUT_S, 0.01, 60.0, "s",
              "configure (through change_state) fails unless the device's first sensor frame comes within this"),
)
"""The lifecycle parameters of the ``bridge`` and ``loop_host`` nodes (top level)."""


class LifecycleError(Exception):
    """A transition that the state machine does not have from the current state."""


def next_state(state: str, transition: str, outcome: str) -> str:
    """The state after ``transition`` from ``state`` whose callback answered ``outcome``
    (``errorprocessing`` for ERROR: :meth:`RigLifecycle.error_processed` ends it)."""
    if transition not in TRANSITIONS:
        raise LifecycleError(f"{transition!r} is not a transition (one of {', '.join(TRANSITIONS)})")
    if state not in TRANSITIONS[transition]:
        raise LifecycleError(f"{transition} is not possible from {state} (only from {', '.join(TRANSITIONS[transition])})")
    if outcome == SUCCESS:
        return _GOAL[transition]
    if outcome == FAILURE:
        return state
    if outcome == ERROR:
        return ERROR_PROCESSING
    raise LifecycleError(f"{outcome!r} is not an outcome (success, failure, error)")


class TransitionRecord(NamedTuple):
    """One transition as it ended: when (host time, ns), which, from, to, its outcome and why."""

    t_ns: int
    transition: str
    start: str
    goal: str
    outcome: str
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return self._asdict()


@dataclasses.dataclass
class RigLifecycle:
    """The rig node's lifecycle state, what its transitions decided and why (module docstring).

    Attributes
    ----------
    state : str
        The current primary state (or ``errorprocessing`` inside :meth:`error_processed`).
    reason : str
        Why the node is in it (a failed configure's reason, the transport failure, ...).
    history : list of TransitionRecord
        Every transition, in order (the run's log, ``results.json``).
    transport_failure : str
        The pending transport failure's reason ('' = none): set by :meth:`fail_transport`,
        answered by the node's own transition (:meth:`error_transition`).
    """

    state: str = UNCONFIGURED
    reason: str = "not configured yet"
    history: list[TransitionRecord] = dataclasses.field(default_factory=list)
    transport_failure: str = ""

    def finish(self, transition: str, outcome: str, reason: str, t_ns: int) -> str:
        """Record ``transition``'s ``outcome`` (its callback's answer) and move; the new state."""
        start = self.state
        goal = next_state(start, transition, outcome)
        self.state = goal
        self.reason = reason
        self.history.append(TransitionRecord(int(t_ns), transition, start, goal, outcome, reason))
        return goal

    def error_processed(self, recovered: bool, reason: str, t_ns: int) -> str:
        """``errorprocessing`` ended: ``unconfigured`` when it recovered (the transport closed, the
        node may be configured again), else ``finalized``."""
        if self.state != ERROR_PROCESSING:
            raise LifecycleError(f"error processing is not under way (state {self.state})")
        goal = UNCONFIGURED if recovered else FINALIZED
        self.history.append(TransitionRecord(int(t_ns), "error_processing", ERROR_PROCESSING, goal,
                                             SUCCESS if recovered else FAILURE, reason))
        self.state, self.reason = goal, reason
        return goal

    def fail_transport(self, reason: str) -> str | None:
        """The transport failed (``reason``): the transition the node runs itself to reach error
        processing (``deactivate`` from active, ``cleanup`` from inactive), or None where there
        is none to run (not configured: nothing is open; or a failure already pending)."""
        if self.transport_failure or self.state not in (INACTIVE, ACTIVE):
            return None
        self.transport_failure = reason
        return self.error_transition()

    def error_transition(self) -> str | None:
        """The node's own transition that answers a pending transport failure with ERROR."""
        if not self.transport_failure:
            return None
        return {ACTIVE: "deactivate", INACTIVE: "cleanup"}.get(self.state)

    def clear_failure(self) -> str:
        """Take the pending transport failure's reason (error processing handled it)."""
        reason, self.transport_failure = self.transport_failure, ""
        return reason

    @property
    def configured(self) -> bool:
        return self.state in (INACTIVE, ACTIVE)

    @property
    def active(self) -> bool:
        return self.state == ACTIVE

    def arm_refusal(self) -> str:
        """'' in active; else why arming is refused (the node answers ``mmam/bridge/arm`` with it)."""
        if self.state == ACTIVE:
            return ""
        what = {UNCONFIGURED: "configure, then activate it", INACTIVE: "activate it"}.get(self.state, "start it again")
        return f"not armed: the node is {self.state} (lifecycle), arming is allowed only when active: {what}"

    def level(self) -> int:
        """The ``/diagnostics`` level of the lifecycle status: 0 OK (inactive, active, or
        unconfigured by request), 2 ERROR (a failed configure, a transport failure, finalized by
        an error)."""
        last = self.history[-1] if self.history else None
        if last is not None and last.outcome in (FAILURE, ERROR) or self.transport_failure:
            return 2
        if last is not None and last.transition == "error_processing":
            return 2
        return 0

    def report(self) -> dict[str, Any]:
        """State, reason and every transition (the node's report and ``/diagnostics``)."""
        return {"state": self.state, "reason": self.reason,
                "transitions": [record.as_dict() for record in self.history]}
