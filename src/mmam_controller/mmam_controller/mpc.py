"""``stroke_aware``: the LQR with a constrained MPC correction that keeps the stroke off the stops.

Pure: numpy/scipy only (no rclpy). docs/beyond_paper.md, "stroke_aware".

Prestabilised MPC. The prediction model is the design model with its integral state (the
LQR's own augmented model, 9 states), closed by the LQR gain: ``u_j = -K x_j + v_j``. For
this parametrisation the LQR cost of the whole future is, exactly (completion of squares),

    J = x_0' S x_0 + sum_j v_j' (R + B' S B) v_j                 (S: the DARE solution)

so the QP minimises ``sum v_j' (R + B'SB) v_j`` subject to, along the prediction,

    |s_j| <= stroke_margin * 0.18 in   (every ``stroke_every``-th step of the horizon)
    |u_j| <= 10 V                      (at the start of every block)

with ``v`` held over blocks (move blocking: few variables, a long horizon). Unconstrained, the
optimum is ``v = 0``: exactly the LQR. When the LQR's own prediction already meets every
constraint that is the answer without a solve (the common case, before and long after a
strike). Otherwise the QP is a least-distance problem (with ``H = L L'``, ``w = L' v``:
minimise ``|w|`` subject to ``E w >= f``), solved exactly and in a bounded number of steps by
Lawson and Hanson's reduction to non-negative least squares (*Solving Least Squares
Problems*, 1974, Ch. 23; ``scipy.optimize.nnls``). No QP library is needed on the 2 ms path.

Falls back to the LQR command (and says why, :attr:`MpcStats.last_fallback`) when the QP is
infeasible (the stroke can no longer be kept within the margin: the prediction is then the
LQR's), when the solver fails, or when a solve ran past its budget (measured with the
injectable clock: Python cannot pre-empt a call, so the late answer is discarded and the LQR
command used).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np
import scipy.linalg
import scipy.optimize

from mmam_common.rig.arrays import FloatArray
from mmam_controller.controller import LqrController
from mmam_controller.design import ControllerGain, DesignError, LqrWeights, augment_with_integral, weight_matrices
from mmam_controller.observer import ObserverGain

__all__ = [
    "STROKE_AWARE_WEIGHTS",
    "MpcSettings",
    "MpcStats",
    "StrokeAwareMpc",
    "StrokeAwareController",
]

TIMING_EVERY = 500
"""Steps between two solve-time lines in the controller's status (1 s at 2 ms)."""

TIMES_KEPT = 100_000
"""Solve times kept for the percentiles (the most recent; 200 s of steps that all solve)."""

STROKE_AWARE_WEIGHTS = LqrWeights(q1=1.0, q2=0.01, q3=0.001, q4=0.5, r1=0.01, r2=3e-5)
"""Default weights of ``stroke_aware`` (paper units; docs/beyond_paper.md says how they were
chosen): the tuned ``mmam`` weights with the stroke weight q2 and the coil weight r1 cut, since
the MPC, not the weights, now keeps the proof mass off the stops."""


@dataclasses.dataclass(frozen=True)
class MpcSettings:
    """The MPC's horizon, blocking, constraints and budget.

    Attributes
    ----------
    blocks : tuple of int
        Lengths of the blocks over which ``v`` is held [periods]; the horizon is their sum.
    stroke_every : int
        Stroke constrained at every ``stroke_every``-th step of the horizon (and its last).
    stroke_margin : float
        Fraction of the stroke limit the prediction may use, in (0, 1].
    budget_s : float
        Solve time above which the answer is discarded and the LQR command used [s].
    max_iterations : int
        NNLS iteration cap (a failure beyond it).
    budget_iterations : int or None
        The budget in NNLS iterations instead of ``budget_s`` (the sweeps, issue 23): the
        iteration cap is this, and the solve time is not checked, so that the results do not
        move with the machine's load. None (default): ``budget_s`` and ``max_iterations``, as on
        the rig.
    """

    blocks: tuple[int, ...] = (1, 1, 2, 4, 8, 16, 32, 36)
    stroke_every: int = 4
    stroke_margin: float = 0.9
    budget_s: float = 0.5e-3
    max_iterations: int = 200
    budget_iterations: int | None = None

    def __post_init__(self) -> None:
        if not self.blocks or any(isinstance(b, bool) or not isinstance(b, int) or b < 1 for b in self.blocks):
            raise DesignError(f"blocks: must be positive integers, got {self.blocks!r}")
        if isinstance(self.stroke_every, bool) or not isinstance(self.stroke_every, int) or self.stroke_every < 1:
            raise DesignError(f"stroke_every: must be an integer >= 1, got {self.stroke_every!r}")
        if not (isinstance(self.stroke_margin, (int, float)) and 0 < self.stroke_margin <= 1):
            raise DesignError(f"stroke_margin: must be in (0, 1], got {self.stroke_margin!r}")
        if not (isinstance(self.budget_s, (int, float)) and math.isfinite(self.budget_s) and self.budget_s > 0):
            raise DesignError(f"budget_s: must be a finite time > 0 s, got {self.budget_s!r}")
        if self.budget_iterations is not None and (isinstance(self.budget_iterations, bool) or not isinstance(
                self.budget_iterations, int) or self.budget_iterations < 1):
            raise DesignError(f"budget_iterations: must be None or an integer >= 1, got {self.budget_iterations!r}")

    @property
    def horizon(self) -> int:
        return sum(self.blocks)


@dataclasses.dataclass
class MpcStats:
    """Per-step bookkeeping: solve times (only steps that needed a QP), fallbacks and why."""

    steps: int = 0
    solves: int = 0
    fallbacks: int = 0
    last_fallback: str = ""
    solve_times_s: collections.deque[float] = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=TIMES_KEPT))
    step_times_s: collections.deque[float] = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=TIMES_KEPT))

    def summary(self) -> dict[str, float]:
        """Counts, and p50/p99/max [us] of every step's correction (``step_*``, the constraint
        check included) and of the QP solves alone (``p50_us``, ``p99_us``, ``max_us``)."""
        out: dict[str, float] = {"steps": self.steps, "solves": self.solves, "fallbacks": self.fallbacks}
        for prefix, times in (("", self.solve_times_s), ("step_", self.step_times_s)):
            t = np.asarray(times) * 1e6
            p50, p99 = np.percentile(t, [50, 99]) if t.size else (math.nan, math.nan)
            out.update({f"{prefix}p50_us": float(p50), f"{prefix}p99_us": float(p99),
                        f"{prefix}max_us": float(t.max()) if t.size else math.nan})
        return out


class StrokeAwareMpc:
    """The precomputed QP of one design (module docstring) and its solve.

    Parameters
    ----------
    gain : ControllerGain
        An integral ``mmam`` design (inputs V_m, V_b; outputs include the stroke ``s``).
    stroke_limit_m, voltage_limits_v : float, sequence of float
    settings : MpcSettings
    clock : callable, optional
        Monotonic seconds (``time.perf_counter`` by default; tests inject one).
    """

    def __init__(self, gain: ControllerGain, stroke_limit_m: float, voltage_limits_v: tuple[float, ...],
                 settings: MpcSettings | None = None, clock: Callable[[], float] | None = None) -> None:
        self.settings = settings or MpcSettings()
        self.clock = clock or time.perf_counter
        self.solver: Callable[[FloatArray, FloatArray, int], tuple[FloatArray, float]] = _nnls
        if not gain.integral or "s" not in gain.plant.output_names:
            raise DesignError("stroke_aware: needs an integral design with the proof mass free (mode mmam)")
        plant = gain.plant
        aug = augment_with_integral(plant, "y")
        a, b = aug.A, aug.B
        k = gain.lqr.K
        _, r = weight_matrices(aug, gain.weights, integral=True,
                               tip_position=plant.output_row("y"), tip_velocity=plant.output_row("y_dot"),
                               stroke=plant.output_row("s"))
        n, m = b.shape
        phi = a - b @ k
        c_s = np.append(plant.output_row("s"), 0.0)
        horizon = self.settings.horizon
        starts = np.cumsum((0,) + self.settings.blocks[:-1])
        n_v = m * len(self.settings.blocks)
        block_of = np.repeat(np.arange(len(self.settings.blocks)), self.settings.blocks)
        # State prediction x_j = Px[j] x0 + Gx[j] v, j = 0..horizon.
        px = np.zeros((horizon + 1, n, n))
        gx = np.zeros((horizon + 1, n, n_v))
        px[0] = np.eye(n)
        for j in range(horizon):
            px[j + 1] = phi @ px[j]
            gx[j + 1] = phi @ gx[j]
            col = block_of[j] * m
            gx[j + 1][:, col:col + m] += b
        stroke_steps = sorted(set(range(self.settings.stroke_every, horizon + 1, self.settings.stroke_every))
                              | {horizon})
        fs = np.array([c_s @ px[j] for j in stroke_steps])
        gs = np.array([c_s @ gx[j] for j in stroke_steps])
        fu_rows, gu_rows, lim_u = [], [], []
        for i, j in enumerate(starts):
            for ch in range(m):
                e = np.zeros(n_v)
                e[i * m + ch] = 1.0
                fu_rows.append(-k[ch] @ px[j])
                gu_rows.append(-k[ch] @ gx[j] + e)
                lim_u.append(voltage_limits_v[ch])
        fu, gu = np.array(fu_rows), np.array(gu_rows)
        lim_s = self.settings.stroke_margin * stroke_limit_m
        g = np.vstack([gs, -gs, gu, -gu])
        self._f = np.vstack([fs, -fs, fu, -fu])
        self._h0 = np.concatenate([np.full(2 * len(stroke_steps), lim_s), lim_u, lim_u])
        h_blk = r + b.T @ gain.lqr.S @ b
        hess = scipy.linalg.block_diag(*[h_blk * ln for ln in self.settings.blocks])
        chol = np.linalg.cholesky(hess)  # H = L L'
        self._minv = scipy.linalg.solve_triangular(chol.T, np.eye(n_v), lower=False)  # L'^{-1}
        e = -g @ self._minv  # E w >= f with f = -(h0 - F x0)
        self._row_scale = 1.0 / np.maximum(np.linalg.norm(e, axis=1), 1e-300)
        self._e_t = (e * self._row_scale[:, None]).T  # (n_v, n_c)
        self.n_variables, self.n_constraints = n_v, g.shape[0]
        self.n_inputs = m
        self.stroke_steps = tuple(stroke_steps)
        self.stroke_limit_m = lim_s
        self.stats = MpcStats()
        self._stroke_rows = len(stroke_steps)
        self._n_blocks = len(self.settings.blocks)
        self._gs = gs

    def predicted_stroke(self, x_aug: FloatArray, v: FloatArray | None = None) -> FloatArray:
        """The predicted stroke [m] at ``stroke_steps`` for the augmented state and correction ``v``."""
        s = self._f[:self._stroke_rows] @ x_aug
        if v is not None:
            s = s + self._gs @ v
        return np.asarray(s, dtype=float)

    def plan(self, x_aug: FloatArray, u_offset: FloatArray | None = None) -> tuple[FloatArray, str]:
        """The whole correction ``v`` (all blocks) and "" or the fallback reason (see :meth:`correction`)."""
        return self._solve(x_aug, u_offset)

    def correction(self, x_aug: FloatArray, u_offset: FloatArray | None = None) -> tuple[FloatArray, str]:
        """``v_0`` [V] to add to the LQR command, and "" or the reason it is zero (a fallback).

        ``x_aug`` is the augmented state's deviation from the reference (``x - x_ref``,
        ``x_I``); ``u_offset`` the reference's feed-forward ``u_ff`` [V] (None: 0), which the
        voltage constraints include (the stroke of ``x_ref`` is 0: the proof mass centred).
        The statistics (:attr:`stats`) count the step, the solve and its time.
        """
        started = self.clock()
        v, reason = self._solve(x_aug, u_offset)
        self.stats.step_times_s.append(self.clock() - started)
        return v[:self.n_inputs], reason

    def _solve(self, x_aug: FloatArray, u_offset: FloatArray | None = None) -> tuple[FloatArray, str]:
        self.stats.steps += 1
        slack = self._h0 - self._f @ x_aug  # G v <= slack
        if u_offset is not None:  # |u_ff - K x_j + v_j| <= limit: the rows of +u, then of -u
            tiled = np.tile(np.asarray(u_offset, dtype=float), self._n_blocks)
            slack = slack - np.concatenate([np.zeros(2 * self._stroke_rows), tiled, -tiled])
        zero = np.zeros(self.n_variables)
        if not np.all(np.isfinite(slack)):
            return self._fallback("non-finite state")
        if np.all(slack >= 0.0):
            return zero, ""  # the LQR's prediction meets every constraint: v = 0 is optimal
        started = self.clock()
        try:
            w, residual = self.solver(self._e_t, -slack * self._row_scale,
                                      self.settings.budget_iterations or self.settings.max_iterations)
        except Exception as exc:  # noqa: BLE001 - any solver failure falls back to the LQR
            self._record(started)
            return self._fallback(f"solver failed: {type(exc).__name__}: {exc}")
        elapsed = self._record(started)
        if self.settings.budget_iterations is None and elapsed > self.settings.budget_s:
            return self._fallback(f"solve took {elapsed * 1e6:.0f} us > budget {self.settings.budget_s * 1e6:.0f} us")
        if not math.isfinite(residual) or residual <= 1e-12 or not np.all(np.isfinite(w)):
            return self._fallback("infeasible: the stroke cannot be kept within the margin")
        return self._minv @ w, ""

    def _record(self, started: float) -> float:
        elapsed = self.clock() - started
        self.stats.solves += 1
        self.stats.solve_times_s.append(elapsed)
        return elapsed

    def _fallback(self, reason: str) -> tuple[FloatArray, str]:
        self.stats.fallbacks += 1
        self.stats.last_fallback = reason
        return np.zeros(self.n_variables), reason


def _nnls(e_t: FloatArray, f: FloatArray, max_iterations: int) -> tuple[FloatArray, float]:
    """Least-distance programming ``min |w| s.t. E w >= f`` by NNLS (Lawson-Hanson, Ch. 23).

    ``e_t`` is ``E'`` (n_v, n_c). Returns ``w`` and the residual norm of the NNLS (0: infeasible).
    """
    n_v = e_t.shape[0]
    big = np.vstack([e_t, f[None, :]])
    d = np.zeros(n_v + 1)
    d[-1] = 1.0
    u, _ = scipy.optimize.nnls(big, d, maxiter=max_iterations)
    r = big @ u - d
    norm = float(np.linalg.norm(r))
    if norm <= 1e-12 or abs(r[-1]) <= 1e-12:
        return np.full(n_v, math.nan), 0.0
    return -r[:n_v] / r[-1], norm


class StrokeAwareController(LqrController):
    """:class:`LqrController` whose command adds the MPC correction (mode ``stroke_aware``).

    Same observer, saturation and anti-windup; the command before the clip is
    ``-K x - K_I x_I + v_0``. :attr:`note` says when the step fell back to the LQR.
    """

    def __init__(self, gain: ControllerGain, observer_gain: ObserverGain, *, stroke_limit_m: float,
                 coil_limit_v: float = 10.0, base_limit_v: float = 10.0, anti_windup: bool = True,
                 mpc_settings: MpcSettings | None = None) -> None:
        super().__init__(gain, observer_gain, coil_limit_v=coil_limit_v, base_limit_v=base_limit_v,
                         anti_windup=anti_windup)
        self.mpc = StrokeAwareMpc(self.gain, stroke_limit_m, tuple(float(v) for v in self._limits), mpc_settings)
        self.note = ""

    @property
    def mode(self) -> str:
        return "stroke_aware"

    def _command(self, x: FloatArray) -> FloatArray:
        u = super()._command(x)
        dx, u_ff = self._deviation(x)
        v, self.note = self.mpc.correction(np.append(dx, self._integral), u_ff)
        return np.asarray(u + v, dtype=float)

    def _note(self) -> str:
        """The fallback of this step, if any, and every ``TIMING_EVERY`` steps the solve times."""
        stats = self.mpc.stats
        parts = [f"fallback to LQR: {self.note}"] if self.note else []
        if stats.steps % TIMING_EVERY == 0:
            parts.append(self.timing_line())
        return "; ".join(parts)

    def timing_line(self) -> str:
        """The solve times so far: per step (p50, p99, max), per QP solve, and the fallbacks."""
        s = self.mpc.stats.summary()
        return (f"stroke_aware: per step p50 {s['step_p50_us']:.0f} us, p99 {s['step_p99_us']:.0f} us, "
                f"max {s['step_max_us']:.0f} us; {s['solves']} QP solves in {s['steps']} steps, p50 "
                f"{s['p50_us']:.0f} us, p99 {s['p99_us']:.0f} us, max {s['max_us']:.0f} us; {s['fallbacks']} fallbacks")
