"""The lifecycle wiring shared by the rig's managed nodes (``bridge``, ``loop_host``).

:class:`ManagedRigNode` is an ``rclpy.lifecycle.LifecycleNode`` (rcl keeps the state machine and
serves ``<node>/change_state``, ``<node>/get_state``, ``<node>/get_available_transitions`` and
publishes ``<node>/transition_event``). What each transition decides is kept by the pure
:class:`~mmam_bridge.lifecycle.RigLifecycle`; a subclass does the work in
:meth:`~ManagedRigNode.configure_rig`, :meth:`~ManagedRigNode.activate_rig`,
:meth:`~ManagedRigNode.deactivate_rig` and :meth:`~ManagedRigNode.close_rig`, each raising
:class:`RigSetupError` (or ``ParameterError``, ``OSError``) with the reason to fail.

Four things rclpy does not do on its own:

* a ``change_state`` request for a transition the current state does not have (``activate``
  before ``configure``, by id) raises out of rclpy's service callback and would end the node's
  process: it is answered ``success = false`` and the refusal logged;
* a transport failure found by another thread (:meth:`~ManagedRigNode.fail_transport`) is taken
  by a timer on the executor (the events executor has no guard conditions), which runs the
  node's own ``deactivate`` or ``cleanup`` with an ERROR answer: error processing;
* the node's ``/diagnostics`` carry a ``lifecycle`` status: the state and why;
* ``destroy_node`` destroys the lifecycle state machine too (:meth:`~ManagedRigNode.destroy_node`).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from lifecycle_msgs.srv import ChangeState
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from mmam_bridge.lifecycle import ERROR, FAILURE, SUCCESS, LifecycleError, RigLifecycle, next_state
from mmam_common.rig.validation import ParameterError

__all__ = ["ManagedRigNode", "RigSetupError"]

FAILURE_POLL_S = 0.02
"""Period of the executor's check for a transport failure found by another thread [s]: the loop
has already disarmed and sent zero; this only moves the lifecycle."""

_RETURN = {SUCCESS: TransitionCallbackReturn.SUCCESS, FAILURE: TransitionCallbackReturn.FAILURE,
           ERROR: TransitionCallbackReturn.ERROR}
_LEVEL = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}


class RigSetupError(ValueError):
    """A transition could not do its work (the message is the reason: it goes to the log, the
    ``lifecycle`` diagnostics and the node's report). A ValueError: out of ``autostart`` it ends
    the process as one clear ``error:`` line (``spin_node``), as a bad parameter does."""


class ManagedRigNode(LifecycleNode):
    """A rig node with a lifecycle (module docstring)."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.lifecycle = RigLifecycle()
        self.autostarted = False
        """The node configured and activated itself (``autostart``): the configure did not wait for the device."""
        self._pending_failure = ""
        service = self._service_change_state
        self._rcl_change_state = service.callback
        service.callback = self._on_change_state
        self.create_timer(FAILURE_POLL_S, self._take_failure)

    # ------------------------------------------------------------------ for subclasses
    def configure_rig(self, wait_for_device: bool) -> str:
        """Load and check, open the transport, see the device answer (when ``wait_for_device``);
        the reason on success. Raise to fail: the subclass leaves nothing open then."""
        raise NotImplementedError

    def activate_rig(self) -> str:
        raise NotImplementedError

    def deactivate_rig(self, reason: str) -> str:
        """Zero commands, disarmed."""
        raise NotImplementedError

    def close_rig(self, reason: str) -> str:
        """Transport closed (cleanup, shutdown, error processing): never raises."""
        raise NotImplementedError

    def publish_diagnostics(self) -> None:
        """The node's ``/diagnostics``, with :meth:`lifecycle_status` among them."""
        raise NotImplementedError

    # ------------------------------------------------------------------ the transitions
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("configure", lambda: self.configure_rig(not self.autostarted))

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("activate", self.activate_rig)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("deactivate", lambda: self.deactivate_rig("deactivated"))

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("cleanup", lambda: self.close_rig("cleaned up"))

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("shutdown", lambda: self.close_rig("shut down"))

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        reason = self.lifecycle.clear_failure() or self.lifecycle.reason
        closed = self.close_rig(f"error processing: {reason}")
        self.lifecycle.error_processed(True, f"{reason} ({closed})", time.time_ns())
        self.get_logger().error(f"lifecycle: error processing -> unconfigured: {reason}; {closed}")
        self.publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def _transition(self, name: str, work: Callable[[], str]) -> TransitionCallbackReturn:
        failure = self.lifecycle.transport_failure
        if failure and name in ("deactivate", "cleanup"):
            # The node's own transition for a transport failure: answered ERROR (error processing).
            outcome, reason = ERROR, failure
            if name == "deactivate":
                self.deactivate_rig(failure)
        else:
            try:
                outcome, reason = SUCCESS, work()
            except (RigSetupError, ParameterError, OSError, ValueError) as exc:
                outcome, reason = FAILURE, f"{name} failed: {exc}"
                if name == "configure":
                    self.close_rig(reason)
            except Exception as exc:  # noqa: BLE001 - a fault of the node itself: error processing, said
                outcome, reason = ERROR, f"{name}: {type(exc).__name__}: {exc}"
                self.get_logger().error(f"lifecycle: {reason}\n{traceback.format_exc()}")
        start = self.lifecycle.state
        goal = self.lifecycle.finish(name, outcome, reason, time.time_ns())
        line = f"lifecycle: {name} {start} -> {goal} ({outcome}): {reason}"
        # (rclpy refuses two severities from one call site)
        if outcome == SUCCESS:
            self.get_logger().info(line)
        else:
            self.get_logger().error(line)
        if outcome != ERROR:
            self.publish_diagnostics()
        return _RETURN[outcome]

    def autostart(self) -> None:
        """``autostart``: configure and activate now, without waiting for the device; raises
        :class:`RigSetupError` with the reason when either fails (nobody else would move the node)."""
        self.autostarted = True
        try:
            self.trigger_configure()
            if self.lifecycle.configured:
                self.trigger_activate()
        finally:
            self.autostarted = False
        if not self.lifecycle.active:
            raise RigSetupError(f"autostart: {self.lifecycle.reason}")

    # ------------------------------------------------------------------ change_state, failures
    def _on_change_state(self, request: ChangeState.Request, response: ChangeState.Response) -> ChangeState.Response:
        available = {(t[0], t[1]) for t in self._state_machine.available_transitions}
        wanted = request.transition
        if not any((wanted.label and label == wanted.label) or (not wanted.label and tid == wanted.id)
                   for tid, label in available):
            label = wanted.label or {t[0]: t[1] for t in self._state_machine.transition_graph}.get(
                wanted.id, f"transition {wanted.id}")
            try:
                next_state(self.lifecycle.state, label, SUCCESS)
                why = f"not available from {self.lifecycle.state}"
            except LifecycleError as exc:
                why = str(exc)
            self.get_logger().warning(f"lifecycle: change_state refused: {why}")
            response.success = False
            return response
        result: ChangeState.Response = self._rcl_change_state(request, response)
        return result

    def fail_transport(self, reason: str) -> None:
        """From any thread: the transport failed; the executor moves the lifecycle (module docstring)."""
        self._pending_failure = self._pending_failure or reason

    def _take_failure(self) -> None:
        if not self._pending_failure:
            return
        reason, self._pending_failure = self._pending_failure, ""
        transition = self.lifecycle.fail_transport(reason)
        self.get_logger().error(f"lifecycle: {reason}" + (f": {transition} -> error processing" if transition else ""))
        if transition == "deactivate":
            self.trigger_deactivate()
        elif transition == "cleanup":
            self.trigger_cleanup()

    # ------------------------------------------------------------------ diagnostics, report
    def lifecycle_status(self) -> DiagnosticStatus:
        """The ``lifecycle`` status of ``/diagnostics``: the state, why, the last transition."""
        lc = self.lifecycle
        status = DiagnosticStatus(name=f"{self.get_fully_qualified_name()}: lifecycle", hardware_id="")
        status.level = _LEVEL[lc.level()]
        status.message = f"{lc.state}: {lc.reason}"
        values = {"state": lc.state, "reason": lc.reason, "transitions": str(len(lc.history))}
        if lc.history:
            last = lc.history[-1]
            values["last_transition"] = f"{last.transition} {last.start} -> {last.goal} ({last.outcome})"
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        return status

    def destroy_node(self) -> None:
        """Destroy the node and, now, its lifecycle state machine.

        rclpy's ``LifecycleNode`` leaves its state machine to the garbage collector, and the state
        machine holds the rcl node (its services and ``transition_event`` publisher are the rcl
        node's): after ``destroy_node`` the node stayed in the graph (measured: its name still
        listed). ``spin_node`` freezes start-up's objects (``gc.freeze``) and the node sits in
        reference cycles, so the state machine, and with it the rcl node, the DDS participant and
        its threads, were finalised at interpreter exit, after ``rclpy.try_shutdown``, in whatever
        order the interpreter's teardown took: the loop host's rare ``malloc_consolidate()`` abort at
        exit (docs/hardware_protocol.md). Destroyed here, it all goes while the context is up.
        """
        machine = self._state_machine
        super().destroy_node()
        machine.destroy_when_not_in_use()

    def finalize(self) -> None:
        """At exit (``destroy_node``): a node still configured is shut down (transport closed)."""
        if self.lifecycle.configured:
            try:
                self.trigger_shutdown()
            except Exception:  # noqa: BLE001 - the context is already gone: close without rcl
                self.close_rig("exit")
