"""Multirate Kalman filter of the end point: 2 ms accelerometer input, slow vision (Section 5).

Pure core (numpy/scipy only, no rclpy); time is passed in explicitly as integer nanoseconds.

Model (Eqs. 22-23), state ``x = [y, y_dot]`` (absolute tip position [m] and velocity [m/s]):

.. math::

    x_{k+1} = F x_k + G (u_k + w_k),\\quad F = [[1, T], [0, 1]],\\quad G = [T^2/2, T]^T

    z_{jN} = H x_{jN} + v_{jN},\\quad H = [1, 0]

where ``u_k`` is the accelerometer sample at ``t_k`` held over ``[t_k, t_{k+1})`` and ``z`` the
vision position. (The paper's Eq. 23 writes ``u`` for the measurement error in its first line;
it is ``v``, as its second line says.)

Noise conventions
-----------------
``R_w`` [m^2/s^4] is the variance of the error ``w_k`` of *each* 2 ms accelerometer sample
(the paper's ``R_w = E{w w^T}``, a per-sample variance, not a continuous-time density), and
``R_v`` [m^2] the variance of the error of *one* vision sample.

The estimator in three modules
------------------------------
:mod:`mmam_estimator.config` (:class:`KalmanConfig` and its validation),
:mod:`mmam_estimator.equations` (the paper's Eqs. 22-28 as functions, the periodic steady state
of ``kalman_design``) and this one: :class:`MultirateKalman`, the on-line filter with vision by
timestamp, late vision (re-propagation from a short history), dropouts, Mahalanobis gating,
the start at rest and input checks, with one gate-and-fuse for every vision sample. See
docs/estimator.md.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import deque
from typing import Any, NamedTuple, cast

import numpy as np

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.stamps import NS_PER_S
from mmam_estimator.config import KalmanConfig, validate_kalman_config
from mmam_estimator.equations import periodic_steady_state

__all__ = [
    "EVENT_NAMES",
    "REJECT_REASONS",
    "Estimate",
    "FilterStep",
    "GateStatistics",
    "MultirateKalman",
    "VisionResult",
]


REJECT_REASONS = (
    "accel_bad_stamp",
    "accel_repeated_stamp",
    "accel_backwards_stamp",
    "accel_wrong_size",
    "accel_nonfinite",
    "accel_out_of_range",
    "vision_bad_stamp",
    "vision_wrong_size",
    "vision_nonfinite",
    "vision_out_of_range",
    "vision_duplicate",
    "vision_too_late",
    "vision_too_early",
    "vision_before_start",
    "numerical",
)
"""Every reason an input can be rejected for; keys of :attr:`MultirateKalman.rejected`."""

EVENT_NAMES = (
    "accel_samples",
    "vision_samples",
    "vision_invalid",
    "accel_gap_resets",
    "replays",
    "replayed_steps",
)
"""Counters of :attr:`MultirateKalman.events` (not rejections)."""


class Estimate(NamedTuple):
    """The filter's output at one accelerometer stamp (immutable; a NamedTuple for speed).

    Attributes
    ----------
    t_ns : int
        Stamp of the estimate (the accelerometer sample's) [ns].
    position, velocity : float
        ``y`` [m] and ``y_dot`` [m/s].
    covariance : ndarray, shape (2, 2)
        Error covariance of ``[y, y_dot]``.
    time_since_vision_s : float
        Time since the exposure of the last fused vision sample (since the filter started
        when none yet) [s].
    vision_dropout : bool
        ``time_since_vision_s > dropout_after_s``: running on the accelerometer alone.
    vision_updated : bool
        A vision sample exposed in ``(t_previous, t_ns]`` was fused in this step.
    stepped : bool
        The filter advanced to ``t_ns`` (false when the stamp was rejected: the estimate
        returned is then the previous one).
    rejected : str or None
        Why the input was rejected (a key of :data:`REJECT_REASONS`), else None. With a bad
        sample value but a good stamp the filter still steps (``stepped`` true), holding the
        last good acceleration.
    """

    t_ns: int
    position: float
    velocity: float
    covariance: FloatArray
    time_since_vision_s: float
    vision_dropout: bool
    vision_updated: bool
    stepped: bool = True
    rejected: str | None = None


class VisionResult(NamedTuple):
    """What :meth:`MultirateKalman.vision_update` did with one vision sample.

    Attributes
    ----------
    status : str
        ``"fused"`` (fused now, possibly retroactively), ``"forced"`` (fused past the gate
        after too many consecutive gated samples), ``"gated"`` (Mahalanobis outlier),
        ``"pending"`` (exposed after the newest accelerometer stamp: fused when the
        accelerometer reaches it), ``"invalid"`` (``valid`` false: a dropout) or
        ``"rejected"``.
    reason : str or None
        Rejection reason (a key of :data:`REJECT_REASONS`) when ``status == "rejected"``.
    nis : float or None
        Squared normalized innovation, when evaluated.
    replayed_steps : int
        Accelerometer steps re-propagated to fuse a late sample.
    """

    status: str
    reason: str | None = None
    nis: float | None = None
    replayed_steps: int = 0


@dataclasses.dataclass(frozen=True)
class GateStatistics:
    """Mahalanobis-gate statistics over the vision samples currently decided.

    Attributes
    ----------
    fused, gated, forced : int
        Samples fused, rejected by the gate, fused past the gate.
    mean_nis_fused : float
        Mean squared normalized innovation of the fused samples (about 1 when consistent;
        NaN when none).
    max_nis : float
        Largest NIS seen (NaN when none).
    last_nis : float
        NIS of the most recently decided sample (NaN when none).
    """

    fused: int
    gated: int
    forced: int
    mean_nis_fused: float
    max_nis: float
    last_nis: float


class _Vision:
    __slots__ = ("t_ns", "z", "decision", "nis")

    def __init__(self, t_ns: int, z: float) -> None:
        self.t_ns = t_ns
        self.z = z
        self.decision: str | None = None  # None (pending), "fused", "gated", "forced"
        self.nis = math.nan


class FilterStep(NamedTuple):
    """One accelerometer step of the filter's history: the posterior at ``t_ns``.

    Attributes
    ----------
    t_ns : int
        Stamp [ns].
    held_accel : float
        Acceleration sample held over the step that starts here [m/s^2].
    y, v : float
        Posterior ``y`` [m], ``y_dot`` [m/s].
    p00, p01, p11 : float
        Posterior covariance entries [m^2, m^2/s, m^2/s^2].
    last_vision_ns : int or None
        Exposure of the last fused vision sample (None before any).
    consecutive_gated : int
        Vision samples gated in a row.
    vision_updated : bool
        A vision sample was fused in the step that ended here.
    """

    t_ns: int
    held_accel: float
    y: float
    v: float
    p00: float
    p01: float
    p11: float
    last_vision_ns: int | None
    consecutive_gated: int
    vision_updated: bool

    def state(self) -> tuple[FloatArray, FloatArray]:
        """``(x, P)``: ``[y, y_dot]`` and its 2x2 covariance."""
        return np.array([self.y, self.v]), np.array([[self.p00, self.p01], [self.p01, self.p11]])


class MultirateKalman:
    """The on-line multirate filter (Eqs. 22-28) with timestamped inputs.

    Call :meth:`accel_update` for every accelerometer sample (increasing stamps) and
    :meth:`vision_update` for every vision sample, in any order. A vision sample is fused at
    its exposure time ``t_e`` in the step ``(t_{k-1}, t_k]`` that contains it; if the
    estimate for ``t_k`` was already produced, the steps from ``t_k`` on are re-propagated
    from the stored history (up to ``max_latency_s`` back), so the current estimate is the
    one an in-order arrival would have given. Off-grid exposures split the step exactly
    (the held sample's error is shared by both parts).

    Parameters
    ----------
    config : KalmanConfig
        Validated with :func:`validate_kalman_config`.

    Attributes
    ----------
    rejected : dict of str to int
        Count of rejected inputs per reason (:data:`REJECT_REASONS`).
    events : dict of str to int
        Other counters (:data:`EVENT_NAMES`).
    """

    def __init__(self, config: KalmanConfig) -> None:
        self.config = validate_kalman_config(config)
        self._R_w = float(config.accel_noise_var)
        self._R_v = float(config.vision_noise_var)
        self._x0 = tuple(float(v) for v in config.initial_state)
        p0 = np.asarray(config.initial_covariance, dtype=float)
        self._p0 = (float(p0[0, 0]), float(p0[0, 1]), float(p0[1, 1]))
        self._max_latency_ns = int(round(config.max_latency_s * NS_PER_S))
        self._max_lead_ns = int(round(config.max_vision_lead_s * NS_PER_S))
        self._max_gap_ns = int(round(config.max_accel_gap_s * NS_PER_S))
        self._dropout_ns = int(round(config.dropout_after_s * NS_PER_S))
        self._history: deque[FilterStep] = deque(maxlen=int(config.history_length))
        self._p_rest: tuple[float, float, float] | None = None
        if config.initialise_at_rest:
            # Position: one vision sample's error (R_v). Velocity: at rest, known as well as the
            # converged filter knows it (its posterior variance); uncorrelated.
            post = periodic_steady_state(int(config.vision_every), float(config.period_s), self._R_w, self._R_v).P_post
            self._p_rest = (self._R_v, 0.0, float(post[1, 1]))
        self._history_is_complete = True  # history[0] is the filter's start (no truncation)
        self._start_ns: int | None = None
        self._start_seed: FilterStep | None = None  # the first record before any vision fusion
        self._visions: list[_Vision] = []  # sorted by t_ns; fused, gated or pending
        self._vision_times: list[int] = []
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.events: dict[str, int] = dict.fromkeys(EVENT_NAMES, 0)
        self._decided = {"fused": 0, "gated": 0, "forced": 0}
        self._nis_fused_sum = 0.0
        self._max_nis = math.nan
        self._last_nis = math.nan

    # -- public API ------------------------------------------------------------------

    @property
    def started(self) -> bool:
        """Whether an accelerometer sample has been accepted."""
        return bool(self._history)

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the newest accelerometer step, None before the first."""
        return self._history[-1].t_ns if self._history else None

    def estimate(self) -> Estimate:
        """The estimate at the newest accelerometer stamp.

        Raises
        ------
        RuntimeError
            Before the first accelerometer sample.
        """
        if not self._history:
            raise RuntimeError("no estimate yet: no accelerometer sample accepted")
        return self._make_estimate(self._history[-1])

    def gate_statistics(self) -> GateStatistics:
        """Statistics of the Mahalanobis gate (see :class:`GateStatistics`)."""
        fused = self._decided["fused"] + self._decided["forced"]
        return GateStatistics(
            fused=self._decided["fused"],
            gated=self._decided["gated"],
            forced=self._decided["forced"],
            mean_nis_fused=self._nis_fused_sum / fused if fused else math.nan,
            max_nis=self._max_nis,
            last_nis=self._last_nis,
        )

    def time_since_vision_s(self) -> float:
        """Time from the last fused vision exposure (or the start) to the newest stamp [s]."""
        if not self._history:
            return 0.0
        record = self._history[-1]
        return (record.t_ns - self._last_vision_or_start(record)) / NS_PER_S

    def accel_update(self, t_ns: int, acceleration: Any) -> Estimate:
        """Advance to the accelerometer stamp ``t_ns`` and take its sample (Eqs. 22, 24).

        The estimate at ``t_k`` uses the samples up to ``t_{k-1}`` (Eq. 22: ``u_k`` acts over
        ``[t_k, t_{k+1})``) and every vision sample exposed at or before ``t_k`` received so
        far.

        Parameters
        ----------
        t_ns : int
            Sample stamp [ns]; must increase strictly.
        acceleration : float
            Measured absolute tip acceleration [m/s^2] (a scalar or size-1 array).

        Returns
        -------
        Estimate
            At ``t_ns``; if the stamp is bad, repeated or backwards, the previous estimate
            with ``stepped=False`` (raises nothing). If only the value is bad (non-finite,
            out of range, wrong size), the filter still steps and holds the last good
            acceleration (``rejected`` names the reason).
        """
        if not _is_int_stamp(t_ns):
            return self._reject_accel("accel_bad_stamp")
        t_ns = int(t_ns)
        last = self.last_stamp_ns
        if last is not None and t_ns == last:
            return self._reject_accel("accel_repeated_stamp")
        if last is not None and t_ns < last:
            return self._reject_accel("accel_backwards_stamp")
        accel, bad_value = self._check_scalar(acceleration, self.config.accel_limit, "accel")
        if bad_value:
            self.rejected[bad_value] += 1
        self.events["accel_samples"] += 1

        record: FilterStep | None
        if last is None or t_ns - last > self._max_gap_ns:
            if last is not None:
                self.events["accel_gap_resets"] += 1
            record = self._restart(t_ns, 0.0 if accel is None else accel)
        else:
            prev = self._history[-1]
            held = prev.held_accel if accel is None else accel
            record = self._advance(prev, t_ns, held)
            if record is None:
                self.rejected["numerical"] += 1
                record = self._restart(t_ns, held)
        self._history.append(record)
        self._after_append()
        return self._make_estimate(record, rejected=bad_value)

    def vision_update(self, t_exposure_ns: int, position: Any, valid: bool = True) -> VisionResult:
        """Take one vision sample exposed at ``t_exposure_ns`` (Eqs. 23, 26-28).

        Parameters
        ----------
        t_exposure_ns : int
            Exposure instant [ns] (not the processing time).
        position : float
            Measured absolute tip position [m].
        valid : bool
            False when the landmark was not found (dropout): counted, not fused.

        Returns
        -------
        VisionResult
            Raises nothing for bad input: it is rejected and counted.
        """
        self.events["vision_samples"] += 1
        if not _is_int_stamp(t_exposure_ns):
            return self._reject_vision("vision_bad_stamp")
        t_e = int(t_exposure_ns)
        try:
            is_valid = bool(valid)
        except (TypeError, ValueError):  # e.g. an array
            return self._reject_vision("vision_wrong_size")
        if not is_valid:
            self.events["vision_invalid"] += 1
            return VisionResult(status="invalid")
        z, bad_value = self._check_scalar(position, self.config.position_limit, "vision")
        if bad_value:
            return self._reject_vision(bad_value)
        last = self.last_stamp_ns
        if last is not None:
            if t_e > last + self._max_lead_ns:
                return self._reject_vision("vision_too_early")
            if t_e < last - self._max_latency_ns:
                return self._reject_vision("vision_too_late")
            first = self._history[0].t_ns
            if t_e < first or (t_e == first and not self._history_is_complete):
                return self._reject_vision("vision_before_start" if self._history_is_complete else "vision_too_late")
        index = bisect.bisect_left(self._vision_times, t_e)
        if index < len(self._vision_times) and self._vision_times[index] == t_e:
            return self._reject_vision("vision_duplicate")
        vision = _Vision(t_e, cast(float, z))  # z is a float when bad_value is None
        self._vision_times.insert(index, t_e)
        self._visions.insert(index, vision)
        if last is None and len(self._visions) > self.config.history_length:
            # No accelerometer yet: keep a bounded backlog, dropping the oldest exposure.
            self._drop_visions_before(self._vision_times[1], "vision_before_start")
            if vision.t_ns < self._vision_times[0]:
                return VisionResult(status="rejected", reason="vision_before_start")
        if last is None or t_e > last:
            return VisionResult(status="pending")
        replayed = self._replay_from(t_e)
        return VisionResult(status=vision.decision or "pending", nis=vision.nis, replayed_steps=replayed)

    # -- internals -------------------------------------------------------------------

    def _reject_accel(self, reason: str) -> Estimate:
        self.rejected[reason] += 1
        if self._history:
            return self._make_estimate(self._history[-1], stepped=False, rejected=reason)
        p = np.array([[self._p0[0], self._p0[1]], [self._p0[1], self._p0[2]]])
        return Estimate(0, self._x0[0], self._x0[1], p, 0.0, False, False, stepped=False, rejected=reason)

    def _reject_vision(self, reason: str) -> VisionResult:
        self.rejected[reason] += 1
        return VisionResult(status="rejected", reason=reason)

    @staticmethod
    def _check_scalar(value: Any, limit: float, prefix: str) -> tuple[float | None, str | None]:
        if type(value) is float:
            number = value
        elif isinstance(value, (bool, np.bool_)):
            return None, f"{prefix}_wrong_size"
        elif isinstance(value, (int, float, np.integer, np.floating)):
            number = float(value)
        else:
            try:
                array = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                return None, f"{prefix}_wrong_size"
            if array.size != 1:
                return None, f"{prefix}_wrong_size"
            number = float(array.reshape(()))
        if not math.isfinite(number):
            return None, f"{prefix}_nonfinite"
        if abs(number) > limit:
            return None, f"{prefix}_out_of_range"
        return number, None

    def _last_vision_or_start(self, record: FilterStep) -> int:
        # _start_ns is set by the first accelerometer step, before any record exists.
        return record.last_vision_ns if record.last_vision_ns is not None else cast(int, self._start_ns)

    def _make_estimate(self, record: FilterStep, stepped: bool = True, rejected: str | None = None) -> Estimate:
        last_vision = record.last_vision_ns
        since_ns = record.t_ns - (cast(int, self._start_ns) if last_vision is None else last_vision)
        p01 = record.p01
        return Estimate(
            record.t_ns,
            record.y,
            record.v,
            np.array([[record.p00, p01], [p01, record.p11]]),
            since_ns / NS_PER_S,
            since_ns > self._dropout_ns,
            record.vision_updated,
            stepped,
            rejected,
        )

    def _restart(self, t_ns: int, accel: float) -> FilterStep:
        """A first step at ``t_ns``: from the initial state, or after a gap from the last one."""
        if self._history:
            prev = self._history[-1]
            y, v = prev.y, prev.v
            p00, p01, p11 = prev.p00 + self._p0[0], prev.p01 + self._p0[1], prev.p11 + self._p0[2]
            last_vision = prev.last_vision_ns
            consecutive = prev.consecutive_gated
        else:
            y, v = self._x0
            p00, p01, p11 = self._p0
            last_vision = None
            consecutive = 0
        self._history.clear()
        self._history_is_complete = True
        self._start_ns = t_ns
        self._drop_visions_before(t_ns, "vision_before_start")
        self._start_seed = FilterStep(t_ns, accel, y, v, p00, p01, p11, last_vision, consecutive, False)
        return self._fuse_at_start(self._start_seed)

    def _fuse_at_start(self, seed: FilterStep) -> FilterStep:
        """Fuse a vision sample exposed exactly at the start stamp, if any."""
        t_ns = seed.t_ns
        index = bisect.bisect_left(self._vision_times, t_ns)
        if index < len(self._vision_times) and self._vision_times[index] == t_ns:
            x, P = seed.state()
            x, P, consecutive, fused = self._gate_and_fuse(self._visions[index], x, P, seed.consecutive_gated,
                                                           seed.last_vision_ns is None)
            return FilterStep(t_ns, seed.held_accel, float(x[0]), float(x[1]), float(P[0, 0]), float(P[0, 1]),
                              float(P[1, 1]), t_ns if fused else seed.last_vision_ns, consecutive, fused)
        return seed

    def _drop_visions_before(self, t_ns: int, reason: str) -> None:
        index = bisect.bisect_left(self._vision_times, t_ns)
        for vision in self._visions[:index]:
            if vision.decision is None:
                self.rejected[reason] += 1
        del self._visions[:index]
        del self._vision_times[:index]

    def _after_append(self) -> None:
        # Once the deque has dropped its first record, the start can no longer be replayed.
        if self._history.maxlen is not None and len(self._history) == self._history.maxlen:
            self._history_is_complete = self._history[0].t_ns == self._start_ns
        oldest = self._history[0].t_ns
        if self._vision_times and self._vision_times[0] < oldest:
            index = bisect.bisect_left(self._vision_times, oldest)
            del self._visions[:index]
            del self._vision_times[:index]

    def _advance(self, prev: FilterStep, t_ns: int, held_next: float) -> FilterStep | None:
        """From the posterior ``prev`` to the posterior at ``t_ns`` (None if non-finite).

        ``prev.held_accel`` is held over ``(prev.t_ns, t_ns]``; ``held_next`` is stored for the
        next step.
        """
        lo = bisect.bisect_right(self._vision_times, prev.t_ns)
        hi = bisect.bisect_right(self._vision_times, t_ns)
        if lo == hi or (hi - lo == 1 and self._vision_times[lo] == t_ns):
            # Common path: the whole step (Eq. 24 in scalars), then at most one vision sample
            # exposed at t_ns.
            dt = (t_ns - prev.t_ns) / NS_PER_S
            u, R_w = prev.held_accel, self._R_w
            y = prev.y + dt * prev.v + 0.5 * dt * dt * u
            v = prev.v + dt * u
            p00 = prev.p00 + 2.0 * dt * prev.p01 + dt * dt * prev.p11 + 0.25 * dt**4 * R_w
            p01 = prev.p01 + dt * prev.p11 + 0.5 * dt**3 * R_w
            p11 = prev.p11 + dt * dt * R_w
            record = FilterStep(t_ns, held_next, y, v, p00, p01, p11, prev.last_vision_ns, prev.consecutive_gated,
                                False)
            if lo != hi:
                record = self._fuse_into(record, self._visions[lo])
        else:
            record = self._advance_split(prev, t_ns, held_next, lo, hi)
        # finite (an inf or nan fails every comparison below or makes the sum non-finite)
        if not math.isfinite(record.y + record.v + record.p00 + record.p01 + record.p11):
            return None
        if not (record.p00 > 0 and record.p11 > 0 and record.p00 * record.p11 >= record.p01 * record.p01):
            return None
        return record

    def _fuse_into(self, prior: FilterStep, vision: _Vision) -> FilterStep:
        """``prior`` (at the vision sample's exposure) after the sample's gate-and-fuse."""
        x, P = prior.state()
        x, P, consecutive, fused = self._gate_and_fuse(vision, x, P, prior.consecutive_gated,
                                                       prior.last_vision_ns is None)
        if not fused:
            return prior._replace(consecutive_gated=consecutive)
        return FilterStep(prior.t_ns, prior.held_accel, float(x[0]), float(x[1]), float(P[0, 0]),
                          float(0.5 * (P[0, 1] + P[1, 0])), float(P[1, 1]), vision.t_ns, consecutive, True)

    def _advance_split(self, prev: FilterStep, t_ns: int, held_next: float, lo: int, hi: int) -> FilterStep:
        """A step with vision exposures inside it: augmented state ``[y, y_dot, w]``.

        The held sample's error ``w`` is one random variable over the whole step, so it is
        carried as a third state (prior variance ``R_w``) across the exposures and
        marginalized at ``t_ns``; this equals Eq. 24 when nothing splits the step.
        """
        z = np.array([prev.y, prev.v, 0.0])
        P = np.zeros((3, 3))
        P[0, 0], P[0, 1], P[1, 0], P[1, 1] = prev.p00, prev.p01, prev.p01, prev.p11
        P[2, 2] = self._R_w
        u = prev.held_accel
        t = prev.t_ns
        consecutive = prev.consecutive_gated
        last_vision = prev.last_vision_ns
        updated = False

        def propagate(z: FloatArray, P: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
            A = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
            return A @ z + np.array([0.5 * dt * dt, dt, 0.0]) * u, A @ P @ A.T

        for vision in self._visions[lo:hi]:
            z, P = propagate(z, P, (vision.t_ns - t) / NS_PER_S)
            t = vision.t_ns
            z, P, consecutive, fused = self._gate_and_fuse(vision, z, P, consecutive, last_vision is None)
            if fused:
                last_vision = t
                updated = True
        if t < t_ns:
            z, P = propagate(z, P, (t_ns - t) / NS_PER_S)
        return FilterStep(t_ns, held_next, float(z[0]), float(z[1]), float(P[0, 0]),
                          float(0.5 * (P[0, 1] + P[1, 0])), float(P[1, 1]), last_vision, consecutive, updated)

    def _gate_and_fuse(self, vision: _Vision, x: FloatArray, P: FloatArray, consecutive: int,
                       first: bool) -> tuple[FloatArray, FloatArray, int, bool]:
        """The one gate-and-fuse of a vision sample (Eqs. 26-28 with ``H = e_0``).

        Parameters
        ----------
        vision : _Vision
            The sample; its decision and NIS are recorded.
        x : ndarray, shape (n,)
            Prior state, position first (``[y, y_dot]``, or ``[y, y_dot, w]`` inside a split step).
        P : ndarray, shape (n, n)
            Its covariance.
        consecutive : int
            Samples gated in a row before this one.
        first : bool
            No vision sample fused yet (never gated; the start at rest applies).

        Returns
        -------
        (x, P, consecutive, fused)
            The posterior (the prior when gated), the updated gate counter, whether it fused.
        """
        innovation = vision.z - x[0]
        S = P[0, 0] + self._R_v
        nis = innovation * innovation / S
        decision, consecutive = self._decide(nis, consecutive, first)
        self._record_decision(vision, decision, nis)
        if first and self._p_rest is not None:
            # Bumpless start: the tip is at rest; position from this sample (KalmanConfig).
            x = x.copy()
            x[0], x[1] = vision.z, 0.0
            P = P.copy()
            P[:2, :] = 0.0
            P[:, :2] = 0.0
            P[0, 0], P[0, 1], P[1, 0], P[1, 1] = self._p_rest[0], self._p_rest[1], self._p_rest[1], self._p_rest[2]
            return x, P, consecutive, True
        if decision == "gated":
            return x, P, consecutive, False
        if decision == "forced":
            P = P.copy()
            P[:2, :2] += np.array([[self._p0[0], self._p0[1]], [self._p0[1], self._p0[2]]])
            S = P[0, 0] + self._R_v
        gain = P[:, 0] / S
        x = x + gain * innovation
        A = np.eye(x.size)
        A[:, 0] -= gain
        # Joseph form (Eq. 28 made PSD-preserving), symmetrized.
        P = A @ P @ A.T + self._R_v * np.outer(gain, gain)
        return x, 0.5 * (P + P.T), consecutive, True

    def _decide(self, nis: float, consecutive: int, first: bool) -> tuple[str, int]:
        # The first vision sample is never gated: before it the prior is only the guess P_0.
        if first or nis <= self.config.gate_threshold:
            return "fused", 0
        limit = self.config.max_consecutive_gated
        if limit and consecutive >= limit:
            return "forced", 0
        return "gated", consecutive + 1

    def _record_decision(self, vision: _Vision, decision: str, nis: float) -> None:
        # A replay re-decides a sample: take its old decision out of the statistics first.
        if vision.decision is not None:
            self._decided[vision.decision] -= 1
            if vision.decision != "gated":
                self._nis_fused_sum -= vision.nis
        vision.decision = decision
        vision.nis = nis
        self._decided[decision] += 1
        if decision != "gated":
            self._nis_fused_sum += nis
        self._last_nis = nis
        if not nis <= self._max_nis:
            self._max_nis = nis

    def _replay_from(self, t_e: int) -> int:
        """Re-propagate every stored step whose interval contains or follows ``t_e``.

        Returns the number of steps recomputed.
        """
        times = [record.t_ns for record in self._history]
        j = bisect.bisect_left(times, t_e)  # first step with t_j >= t_e
        old = list(self._history)
        if j == 0:
            # Exposed exactly at the start stamp (vision_update checked the history is complete).
            new = [self._fuse_at_start(cast(FilterStep, self._start_seed))]  # set by _restart
            first_recomputed = 1
        else:
            new = old[:j]
            first_recomputed = j
        for record in old[first_recomputed:]:
            advanced = self._advance(new[-1], record.t_ns, record.held_accel)
            if advanced is None:
                self.rejected["numerical"] += 1
                return 0
            new.append(advanced)
        self._history.clear()
        self._history.extend(new)
        self.events["replays"] += 1
        self.events["replayed_steps"] += len(old) - j
        return len(old) - j


def _is_int_stamp(value: Any) -> bool:
    if type(value) is int:
        return True
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
