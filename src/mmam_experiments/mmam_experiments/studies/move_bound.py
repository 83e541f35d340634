"""The time-optimal bound of a rest-to-rest move: the shortest move of the end point that any
controller could make on the linear plant within the amplifier and stroke limits.

Pure module (numpy/scipy/clarabel, no rclpy). On the linear 3-mode plant exactly as the plant
core steps it (:func:`mmam_experiments.studies.bound.bound_problem`: ZOH at the control
period, inputs V_m and V_b), starting at rest at y = 0, the move of distance ``D`` *arrives* at
sample ``K`` when the tip is inside the tolerance band from ``K`` to the end of the run::

    |y_k - D| <= tol        k = K .. N     (tol = max(2 % D, 0.5 mm), as move_experiment measures)
    |s_k| <= 0.18 in        k = 1 .. N
    |V_m,k|, |V_b,k| <= 10 V

Feasibility in ``K`` is monotone (inputs that arrive at ``K`` also arrive at ``K + 1``), so the
bound is found by bisection on ``K`` over feasibility problems: one sparse LP each (inputs and
states are all variables, the dynamics equality constraints), solved by Clarabel. The result is
*certified* as the rejection bound is: at ``K*`` a feasible input sequence, re-simulated on the
plant and checked against every limit; at ``K* - 1`` Clarabel's infeasibility certificate, a
Farkas vector ``z`` (``G' z = 0``, ``h' z < 0``, ``z`` in the dual cone) that is checked here
independently of the solver. No controller within the limits on this plant arrives before
``K* T``: its inputs would be a feasible point of the problem at ``K* - 1``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mmam_common.rig.arrays import FloatArray
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.bound import BoundProblem, voltage_rows

__all__ = ["MoveBound", "move_tolerance_m", "move_feasibility", "earliest_arrival", "solve_move_bound", "CERTIFICATE_TOLERANCE",
           "INCH_M", "TOLERANCE_FRACTION", "TOLERANCE_FLOOR_M"]

INCH_M = 0.0254
TOLERANCE_FRACTION = 0.02
"""The arrival band's half-width as a fraction of the distance (2 %)."""
TOLERANCE_FLOOR_M = 0.0005
"""The band's smallest half-width [m]: 0.5 mm, above the friction's steady-state error of the
non-linear plant for the short move (docs/beyond_paper.md)."""

CERTIFICATE_TOLERANCE = 1e-7
"""Slack of the independent checks, relative to the scale of each constraint: the feasible
trajectory must meet every limit within it, and the Farkas vector must give ``h' z < 0`` with
``|G' z|`` below it. Clarabel solves to 1e-9 (``bound.BOUND_TOLERANCE``)."""

_SCALE_M = 1e-3
"""States in mm: positions of an inch-size move are O(10) there."""


def move_tolerance_m(distance_m: float) -> float:
    """The arrival band's half-width [m] for a move of ``distance_m``: max(2 % D, 0.5 mm)."""
    return max(TOLERANCE_FRACTION * abs(distance_m), TOLERANCE_FLOOR_M)


@dataclasses.dataclass(frozen=True)
class MoveBound:
    """The bound of one move.

    Attributes
    ----------
    distance_m, tolerance_m, horizon_s : float
    move_time_s : float
        ``K* T``: the earliest arrival any controller within the limits can make.
    arrive_index : int
        ``K*``.
    inputs : ndarray, shape (N, m)
        A feasible input sequence arriving at ``K*`` [V].
    y_m, stroke_m : ndarray, shape (N + 1,)
        Its re-simulated tip position and stroke.
    certificate_residual, certificate_gap : float
        At ``K* - 1``: ``|G' z|_inf / |z|_inf`` and ``h' z / |z|_inf`` of the Farkas vector
        (the first near 0, the second < 0).
    solves : int
    """

    distance_m: float
    tolerance_m: float
    horizon_s: float
    move_time_s: float
    arrive_index: int
    inputs: FloatArray
    y_m: FloatArray
    stroke_m: FloatArray
    certificate_residual: float
    certificate_gap: float
    solves: int

    def to_dict(self) -> dict[str, Any]:
        return {"distance_m": self.distance_m, "tolerance_m": self.tolerance_m, "horizon_s": self.horizon_s,
                "move_time_s": self.move_time_s, "arrive_index": self.arrive_index,
                "peak_stroke_m": float(np.max(np.abs(self.stroke_m))),
                "peak_inputs_v": [float(v) for v in np.max(np.abs(self.inputs), axis=0)],
                "certificate_residual": self.certificate_residual, "certificate_gap": self.certificate_gap,
                "solves": self.solves}


def _problem_matrices(problem: BoundProblem, n_steps: int, arrive: int, distance_m: float,
                      tolerance_m: float, terminal: FloatArray | None = None, slew_v: FloatArray | None = None
                      ) -> tuple[sp.csc_matrix, FloatArray, list[Any], int]:
    """Clarabel's ``A x + s = b`` of the feasibility LP: v = [u_0, z_1, ..., u_{N-1}, z_N];
    ``terminal`` [state units]: also ``x_N = terminal`` (equality rows); ``slew_v`` [V per
    step, per input]: also ``|u_k - u_{k-1}| <= slew_v`` from ``u_{-1} = 0`` to ``u_N = 0``."""
    import clarabel

    n, m = problem.B.shape
    blk = m + n
    diag = np.hstack([-problem.B / _SCALE_M, np.eye(n)])
    sub = np.hstack([np.zeros((n, m)), -problem.A])
    eq = (sp.kron(sp.identity(n_steps), sp.csc_matrix(diag))
          + sp.kron(sp.eye(n_steps, k=-1), sp.csc_matrix(sub))).tocsc()
    rows: list[sp.spmatrix] = [eq]
    rhs: list[FloatArray] = [np.zeros(n_steps * n)]
    n_eq = n_steps * n
    if terminal is not None:
        rows.append(sp.hstack([sp.csc_matrix((n, n_steps * blk - n)), sp.identity(n)], format="csc"))
        rhs.append(np.asarray(terminal, dtype=float) / _SCALE_M)
        n_eq += n
    # Per block: +-inputs, +-stroke; from block `arrive` on (z_{k+1}, k + 1 >= arrive): the band.
    g_rows: list[NDArray[np.float64]] = []
    h_blk: list[float] = []
    voltage_rows(problem, blk, g_rows, h_blk)
    if np.any(problem.c_stroke):
        for sign in (1.0, -1.0):
            g_rows.append(np.concatenate([np.zeros(m), sign * problem.c_stroke]))
            h_blk.append(problem.stroke_limit_m / _SCALE_M)
    rows.append(sp.kron(sp.identity(n_steps), sp.csc_matrix(np.vstack(g_rows)), format="csc"))
    rhs.append(np.tile(np.asarray(h_blk), n_steps))
    first = max(arrive, 1)  # y_0 = 0 is fixed: an arrival at 0 is only possible for |D| <= tol
    band_blocks = n_steps - first + 1
    band = np.vstack([np.concatenate([np.zeros(m), problem.c_y]), np.concatenate([np.zeros(m), -problem.c_y])])
    selector = sp.csc_matrix((np.ones(band_blocks), (np.arange(band_blocks), np.arange(first - 1, n_steps))),
                             shape=(band_blocks, n_steps))
    rows.append(sp.kron(selector, sp.csc_matrix(band), format="csc"))
    rhs.append(np.tile([(distance_m + tolerance_m) / _SCALE_M, -(distance_m - tolerance_m) / _SCALE_M],
                       band_blocks))
    if slew_v is not None:
        pick = sp.kron(sp.identity(n_steps), sp.csc_matrix(np.hstack([np.eye(m), np.zeros((m, n))])))
        steps = sp.vstack([sp.identity(n_steps) - sp.eye(n_steps, k=-1),  # u_k - u_{k-1}, u_{-1} = 0
                           sp.csc_matrix(([-1.0], ([0], [n_steps - 1])), shape=(1, n_steps))])  # 0 - u_{N-1}
        change = (sp.kron(steps, sp.identity(m)) @ pick).tocsc()
        limit = np.tile(np.asarray(slew_v, dtype=float), n_steps + 1)
        rows += [change, -change]
        rhs += [limit, limit]
    a = sp.vstack(rows, format="csc")
    b = np.concatenate(rhs)
    cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(a.shape[0] - n_eq)]
    return a, b, cones, n_eq


def move_feasibility(problem: BoundProblem, distance_m: float, arrive: int, n_steps: int,
                     tolerance_m: float | None = None, terminal: FloatArray | None = None,
                     slew_v: FloatArray | None = None) -> tuple[bool, Any, tuple[sp.csc_matrix, FloatArray, int]]:
    """Solve the feasibility LP for arrival at sample ``arrive`` of ``n_steps`` (``terminal``:
    the state required at sample ``n_steps``; ``slew_v``: the inputs' largest change per step
    [V]); (feasible, the Clarabel solution, the problem's (A, b, equality rows))."""
    import clarabel

    tol = move_tolerance_m(distance_m) if tolerance_m is None else tolerance_m
    if arrive == 0 and abs(distance_m) > tol:
        return False, None, (sp.csc_matrix((0, 0)), np.zeros(0), 0)
    a, b, cones, n_eq = _problem_matrices(problem, n_steps, arrive, distance_m, tol, terminal, slew_v)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-9
    settings.tol_infeas_abs = settings.tol_infeas_rel = 1e-10
    n_var = a.shape[1]
    solver = clarabel.DefaultSolver(sp.csc_matrix((n_var, n_var)), np.zeros(n_var), a, b, cones, settings)
    solution = solver.solve()
    status = str(solution.status)
    if "Solved" in status and "Infeasible" not in status:
        return True, solution, (a, b, n_eq)
    if "PrimalInfeasible" in status:
        return False, solution, (a, b, n_eq)
    raise ExperimentError(f"move bound: Clarabel returned {status} at arrival sample {arrive}")


def _simulate(problem: BoundProblem, inputs: FloatArray) -> tuple[FloatArray, FloatArray]:
    x = np.zeros(problem.A.shape[0])
    y = np.zeros(inputs.shape[0] + 1)
    s = np.zeros(inputs.shape[0] + 1)
    for k in range(inputs.shape[0]):
        x = problem.A @ x + problem.B @ inputs[k]
        y[k + 1], s[k + 1] = problem.c_y @ x, problem.c_stroke @ x
    return y, s


def _certificate(a: sp.csc_matrix, b: FloatArray, n_eq: int, z: FloatArray) -> tuple[float, float]:
    """(|A' z|_inf / |z|_inf, b' z / |z|_inf), with z's cone checked (the inequality part >= 0)."""
    z = np.asarray(z, dtype=float)
    scale = float(np.max(np.abs(z)))
    if not scale > 0:
        raise ExperimentError("move bound: an empty infeasibility certificate")
    z = z / scale
    if np.min(z[n_eq:], initial=0.0) < -CERTIFICATE_TOLERANCE:
        raise ExperimentError("move bound: the certificate leaves the dual cone")
    return float(np.max(np.abs(a.T @ z))), float(b @ z)


def earliest_arrival(problem: BoundProblem, distance_m: float, n_steps: int, tolerance_m: float,
                     terminal: FloatArray | None = None, slew_v: FloatArray | None = None
                     ) -> tuple[int, FloatArray, tuple[Any, Any] | None, int]:
    """The bisection of :func:`solve_move_bound` (module docstring) over ``n_steps`` (``terminal``,
    ``slew_v`` as for :func:`move_feasibility`):
    (``K*``, a feasible input sequence of shape (n_steps, m) arriving there [V], the Clarabel
    solution and matrices at ``K* - 1`` (None if ``K*`` is the first sample), the LPs solved).

    Raises
    ------
    ExperimentError
        If the move cannot arrive within ``n_steps`` (or the solver fails).
    """
    feasible, solution, _ = move_feasibility(problem, distance_m, n_steps, n_steps, tolerance_m, terminal, slew_v)
    solves = 1
    if not feasible:
        raise ExperimentError(f"move bound: a move of {distance_m} m cannot arrive within "
                              f"{n_steps * problem.period_s:g} s")
    lo, hi, best = 0, n_steps, solution  # infeasible at lo, feasible at hi
    infeasible_at_lo = None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        feasible, solution, matrices = move_feasibility(problem, distance_m, mid, n_steps, tolerance_m, terminal,
                                                        slew_v)
        solves += 1
        if feasible:
            hi, best = mid, solution
        else:
            lo, infeasible_at_lo = mid, (solution, matrices)
    m = problem.B.shape[1]
    v = np.asarray(best.x, dtype=float).reshape(n_steps, m + problem.A.shape[0])
    return hi, v[:, :m].copy(), infeasible_at_lo, solves


def solve_move_bound(problem: BoundProblem, distance_m: float, horizon_s: float = 10.0,
                     tolerance_m: float | None = None) -> MoveBound:
    """The time-optimal bound of a move of ``distance_m`` over a run of ``horizon_s`` (module docstring).

    Raises
    ------
    ExperimentError
        For a distance or horizon out of range, a move that cannot arrive within the horizon,
        a solver failure, or a certificate that does not check.
    """
    for name, value in (("distance_m", distance_m), ("horizon_s", horizon_s)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ExperimentError(f"{name}: must be a finite number > 0, got {value!r}")
    n_steps = int(round(horizon_s / problem.period_s))
    if n_steps < 2:
        raise ExperimentError(f"horizon_s: must hold at least 2 periods of {problem.period_s} s, got {horizon_s!r}")
    tol = move_tolerance_m(distance_m) if tolerance_m is None else float(tolerance_m)
    hi, inputs, infeasible_at_lo, solves = earliest_arrival(problem, distance_m, n_steps, tol)
    y, s = _simulate(problem, inputs)
    slack = CERTIFICATE_TOLERANCE
    limits = np.asarray(problem.voltage_limits_v)
    if np.any(np.abs(inputs) > limits * (1 + slack)) or \
            (np.any(problem.c_stroke) and np.max(np.abs(s)) > problem.stroke_limit_m * (1 + slack)) or \
            np.max(np.abs(y[max(hi, 1):] - distance_m)) > tol + slack * max(distance_m, _SCALE_M):
        raise ExperimentError("move bound: the feasible inputs fail a limit when re-simulated")
    residual, gap = (0.0, -math.inf)
    if infeasible_at_lo is not None and infeasible_at_lo[0] is not None:
        sol, (a, b, n_eq) = infeasible_at_lo
        residual, gap = _certificate(a, b, n_eq, np.asarray(sol.z))
        if not (residual < slack and gap < -slack):
            raise ExperimentError(f"move bound: the infeasibility certificate at sample {hi - 1} does not check "
                                  f"(|G'z| {residual:.2e}, h'z {gap:.2e})")
    return MoveBound(float(distance_m), tol, float(horizon_s), hi * problem.period_s, hi, inputs, y, s,
                     residual, gap, solves)
