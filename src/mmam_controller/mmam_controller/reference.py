"""The end-point setpoint of the controller and the state reference it makes. Pure: numpy only.

A setpoint is the tip position ``y_ref`` [m] and, optionally, its rate ``y_ref_dot`` [m/s]
(``mmam/setpoint``). The design model (Eq. 29) gives the state and the input that hold the tip
there (docs/controller.md, "Reference input"):

* at rest at ``y_ref``: the slide is there, the beam undeflected, the proof mass centred,
  ``x_ref = y_ref e_X`` (``q = 0``, ``s = 0``). The slide has no spring, so ``(A - I) e_X = 0``
  and no input holds it: ``u_ref = 0``;
* moving at ``y_ref_dot``: the same shape translating, ``x_ref += y_ref_dot e_Xdot``; the
  slide's viscous damping (back-EMF included) needs the base voltage ``u_ff`` that solves
  ``B u_ff = T y_ref_dot e_X - (A - I) y_ref_dot e_Xdot`` (exact for the zero-order hold: a
  constant voltage and a uniform translation solve the continuous model exactly);
* a *planned* step of a trajectory (two-degree-of-freedom tracking): the whole design state
  ``x*(k)`` and the inputs ``u*(k)`` of a trajectory planned on the design model itself
  (``x*(k+1) = A x*(k) + B u*(k)``; the move experiment's time-optimal feed-forward,
  ``mmam_experiments.studies.move_trajectory``), carried by the :class:`Reference` of the step:
  ``x_ref = x*(k)``, ``u_ff = u*(k)``, and ``y_ref = C_y x*(k)`` for the integral.

:class:`ReferenceModel` derives ``N_x`` (state per metre), ``M_x`` (state per m/s) and ``N_u``
(volts per m/s) from a :class:`~mmam_controller.design.DesignPlant` and checks each of the
equations above on it (a model where they fail raises :class:`SetpointError`).
:func:`check_setpoint` refuses a setpoint that is non-finite or outside the slide's travel.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from mmam_common.rig.arrays import FloatArray
from mmam_controller.design import DesignError, DesignPlant

__all__ = ["Reference", "ZERO_REFERENCE", "ReferenceModel", "SetpointError", "SetpointSchedule", "check_setpoint"]

MODEL_TOLERANCE = 1e-9
"""Largest residual of the steady-state equations on the design model, relative to the
matrices' scale [-]: they hold exactly in exact arithmetic (module docstring), so anything
above rounding (1e-16 per entry, a few hundred entries) means the model is not the one assumed."""


class SetpointError(DesignError):
    """A setpoint that cannot be used (non-finite, outside the travel), or a model without the reference."""


@dataclasses.dataclass(frozen=True)
class Reference:
    """The end-point setpoint of one control period (SI).

    Attributes
    ----------
    position_m : float
        ``y_ref`` [m], absolute tip position.
    rate_mps : float
        ``y_ref_dot`` [m/s] (0: a setpoint to hold).
    state : tuple of float, optional
        A planned step's design state ``x*(k)`` (design model's state order and units); None:
        ``x_ref`` from the position and rate (module docstring).
    feed_forward_v : tuple of float, optional
        A planned step's inputs ``u*(k)`` [V] (design model's input order); None: ``N_u y_ref_dot``.
    """

    position_m: float = 0.0
    rate_mps: float = 0.0
    state: tuple[float, ...] | None = None
    feed_forward_v: tuple[float, ...] | None = None

    @property
    def is_zero(self) -> bool:
        """All 0 and nothing planned: the regulator of the paper, computed exactly as without a reference."""
        return self.position_m == 0.0 and self.rate_mps == 0.0 and self.state is None and self.feed_forward_v is None


ZERO_REFERENCE = Reference()
"""No setpoint received: the tip regulated to 0 (the paper's experiment)."""


def check_setpoint(position_m: float, rate_mps: float, *, travel_m: float, max_rate_mps: float = math.inf,
                   state: Sequence[float] | None = None, feed_forward_v: Sequence[float] | None = None) -> Reference:
    """The :class:`Reference` of a received setpoint, or :class:`SetpointError` saying why not.

    Parameters
    ----------
    position_m : float
        ``y_ref`` [m]; must be finite and within ``+/-travel_m`` (the tip at rest is over the
        slide, so a setpoint beyond the travel cannot be reached).
    rate_mps : float
        ``y_ref_dot`` [m/s]; finite, at most ``max_rate_mps`` in magnitude.
    travel_m : float
        The slide's half-travel [m] (rig file ``sensors.slide_travel``).
    max_rate_mps : float
        Largest rate accepted [m/s] (the node: the plausible tip velocity of the rig).
    state, feed_forward_v : sequence of float, optional
        A planned step's ``x*(k)`` and ``u*(k)`` (:class:`Reference`); each entry finite (their
        lengths are checked against the design model when the controller uses them).
    """
    values = [("position", position_m), ("velocity", rate_mps)]
    planned: dict[str, tuple[float, ...] | None] = {"state": None, "feed_forward_v": None}
    for key, seq in (("state", state), ("feed_forward_v", feed_forward_v)):
        if seq is not None:
            entries = tuple(seq)
            if not entries:
                raise SetpointError(f"setpoint refused: {key} is empty")
            values += [(f"{key}[{i}]", v) for i, v in enumerate(entries)]
            planned[key] = tuple(float(v) for v in entries if not isinstance(v, bool) and isinstance(v, (int, float)))
    for name, value in values:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SetpointError(f"setpoint refused: {name} {value!r} is not a finite number")
    if abs(position_m) > travel_m:
        raise SetpointError(f"setpoint refused: position {position_m:.6g} m is outside the slide's travel "
                            f"+/-{travel_m:.6g} m")
    if abs(rate_mps) > max_rate_mps:
        raise SetpointError(f"setpoint refused: velocity {rate_mps:.6g} m/s is beyond +/-{max_rate_mps:.6g} m/s")
    return Reference(float(position_m), float(rate_mps), planned["state"], planned["feed_forward_v"])


class ReferenceModel:
    """``x_ref = N_x y_ref + M_x y_ref_dot`` and ``u_ff = N_u y_ref_dot`` of one design model.

    Parameters
    ----------
    plant : DesignPlant
        Needs the states ``X``, ``X_dot`` and the output ``y``.

    Raises
    ------
    SetpointError
        If the model lacks those or the steady-state equations (module docstring) fail on it.
    """

    def __init__(self, plant: DesignPlant) -> None:
        for name in ("X", "X_dot"):
            if name not in plant.state_names:
                raise SetpointError(f"reference: the design model has no state {name!r} (the slide is held)")
        n = plant.A.shape[0]
        e_x = np.zeros(n)
        e_x[plant.state_names.index("X")] = 1.0
        e_v = np.zeros(n)
        e_v[plant.state_names.index("X_dot")] = 1.0
        a_minus_i = plant.A - np.eye(n)
        scale = max(1.0, float(np.abs(plant.A).max()))
        y_row = plant.output_row("y")
        if float(np.abs(a_minus_i @ e_x).max()) > MODEL_TOLERANCE * scale or abs(float(y_row @ e_x) - 1.0) > MODEL_TOLERANCE:
            raise SetpointError("reference: the slide position is not a rest state with y = X in the design model")
        rhs = plant.dt * e_x - a_minus_i @ e_v
        n_u, *_ = np.linalg.lstsq(plant.B, rhs, rcond=None)
        residual = float(np.abs(plant.B @ n_u - rhs).max())
        if residual > MODEL_TOLERANCE * max(scale, float(np.abs(rhs).max())):
            raise SetpointError(f"reference: no input holds a uniform slide velocity (residual {residual:.3g})")
        if "s" in plant.output_names and abs(float(plant.output_row("s") @ e_x)) > MODEL_TOLERANCE:
            raise SetpointError("reference: the proof mass is not centred at the slide's rest state")
        self.N_x: FloatArray = e_x
        self.M_x: FloatArray = e_v
        self.N_u: FloatArray = np.asarray(n_u, dtype=float)

    def state(self, reference: Reference) -> FloatArray:
        """``x_ref`` [design state units] of ``reference`` (a planned step: its ``state``).

        Raises
        ------
        SetpointError
            If a planned state has not the model's number of states.
        """
        if reference.state is not None:
            return self._planned("state", reference.state, self.N_x.size)
        return np.asarray(self.N_x * reference.position_m + self.M_x * reference.rate_mps, dtype=float)

    def feed_forward(self, reference: Reference) -> FloatArray:
        """``u_ff`` [V] in the model's input order (a planned step: its ``feed_forward_v``).

        Raises
        ------
        SetpointError
            If a planned feed-forward has not the model's number of inputs.
        """
        if reference.feed_forward_v is not None:
            return self._planned("feed_forward_v", reference.feed_forward_v, self.N_u.size)
        return np.asarray(self.N_u * reference.rate_mps, dtype=float)

    @staticmethod
    def _planned(name: str, values: tuple[float, ...], size: int) -> FloatArray:
        if len(values) != size:
            raise SetpointError(f"setpoint refused: {name} has {len(values)} entries, the design model {size}")
        return np.asarray(values, dtype=float)


MAX_PENDING_SETPOINTS = 100_000
"""Setpoints held for later steps at most (200 s of a trajectory streamed every 2 ms ahead of
time); one more is refused (:class:`SetpointError`), not silently dropped."""


class SetpointSchedule:
    """Setpoints by stamp: each applies from the first control step stamped at or after it.

    A setpoint stamped in the future waits for its step (a step published ahead of time lands
    on the step of its stamp, in lockstep as on the wall clock); one stamped in the past applies
    at the next step. Pure: stamps are integer nanoseconds passed in.
    """

    def __init__(self) -> None:
        self._pending: list[tuple[int, int, Reference]] = []
        self._count = 0
        self.current = ZERO_REFERENCE

    def add(self, stamp_ns: int, reference: Reference) -> None:
        """Hold ``reference`` for the steps from ``stamp_ns`` on (raises SetpointError when full)."""
        if len(self._pending) >= MAX_PENDING_SETPOINTS:
            raise SetpointError(f"setpoint refused: {MAX_PENDING_SETPOINTS} setpoints already wait for later steps")
        self._count += 1
        bisect.insort(self._pending, (int(stamp_ns), self._count, reference), key=lambda e: (e[0], e[1]))

    def at(self, stamp_ns: int) -> Reference:
        """The reference of the control step stamped ``stamp_ns`` (the latest setpoint due by then)."""
        due = 0
        while due < len(self._pending) and self._pending[due][0] <= stamp_ns:
            due += 1
        if due:
            self.current = self._pending[due - 1][2]
            del self._pending[:due]
        return self.current

    @property
    def pending(self) -> int:
        """Setpoints waiting for a later step."""
        return len(self._pending)
