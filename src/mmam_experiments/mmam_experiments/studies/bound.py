"""The rejection bound: the best impulse rejection any controller could reach (the computation
of ``rejection_bound``; its plot: :mod:`.bound_plot`, its command line: :mod:`.rejection_bound`).

Pure module (numpy/scipy/clarabel, no rclpy). The controller knows the strike's time and size
in advance but acts only from the strike on (the rig is at rest before it): so the bound
measures rejection, not anticipation. On the linear 3-mode plant, exactly as the plant core
steps it (:func:`mmam_plant_sim.model.discretize` at the control period, the strike a
one-period force pulse of ``impulse / T``), it solves the finite-horizon optimal-control
problem over the experiment's own window (samples ``k = 0..N`` after the strike, ``N T`` =
the window, 5 s by default)::
    minimise   sum_{k=0..N} y_k^2                        (the experiment's rms, squared, times N+1)
    subject to x_0 = 0,  x_{k+1} = A x_k + B u_k + b_F w_k,  w_0 = impulse / T, w_k = 0 otherwise
               |s_k| <= 0.18 in            (k = 1..N, the stroke at the samples)
               |V_m,k|, |V_b,k| <= 10 V    (k = 0..N-1; u_N does not reach the window)

as one sparse QP over the whole horizon: inputs and states are all variables, the dynamics
equality constraints (block-banded KKT system). The condensed form (inputs only) has a dense
Hessian of size (2N)^2 and dense stroke rows; it is offered (``formulation="condensed"``) for
the measurement in docs/beyond_paper.md, which chose the sparse one.

The solver is Clarabel (interior point): it converges to tight tolerances (1e-9 here) in a few
dozen iterations whatever the active set, and reports the dual objective, a certified lower
bound on the optimum. A causal controller that keeps within the same limits on the same plant
cannot reach a lower cost (``no_controller_beats_the_bound`` in the tests): its inputs are
one feasible point of this QP. ``plant="clamped"`` is the same problem for the proof mass
locked to the tip (the base modes' plant, V_b only).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters, load_rig_parameters
from mmam_controller.controller import CONTROL_PERIOD_S
from mmam_controller.design import with_units
from mmam_experiments.analysis import compute_metrics
from mmam_experiments.errors import ExperimentError
from mmam_experiments.fast_loop import simulate_impulse_fast
from mmam_experiments.simulation import simulate_impulse
from mmam_experiments.studies.ensemble import parallel_map, sample_cases
from mmam_plant_sim.model import build_linear_model, discretize

__all__ = [
    "BOUND_PLANTS",
    "BOUND_TOLERANCE",
    "COST_TOLERANCE",
    "BoundProblem",
    "RejectionBound",
    "bound_problem",
    "solve_rejection_bound",
    "trajectory_cost",
    "simulate_inputs",
    "lqr_on_bound_plant",
    "ensemble_bounds",
]


BOUND_PLANTS = ("mmam", "clamped")
"""Plants of the bound: proof mass free (inputs V_m, V_b) or clamped to the tip (V_b only)."""


BOUND_TOLERANCE = 1e-9
"""Clarabel's absolute and relative gap and feasibility tolerances (of the scaled problem)."""


COST_TOLERANCE = 1e-6
"""Relative slack of the claim "no feasible controller costs less than the bound": 1000 x the
solver's relative gap tolerance, so the solver's last digits never decide it (docs/beyond_paper.md)."""


_SCALE_M = 1e-3
"""States are solved in mm (and mm/s): the positions of a 0.05 N s strike are O(1) there."""


@dataclasses.dataclass(frozen=True)
class BoundProblem:
    """The discrete plant and limits of the bound (everything :func:`solve_rejection_bound` needs).

    Attributes
    ----------
    A : ndarray, shape (n, n)
        ZOH state matrix at ``period_s`` (3 beam modes).
    B : ndarray, shape (n, m)
        Control inputs ``input_names`` [V].
    b_force : ndarray, shape (n,)
        Column of the tip force F_ext [N].
    c_y, c_stroke : ndarray, shape (n,)
        Rows of y [m] and of the stroke s [m] (zeros when clamped).
    period_s : float
    stroke_limit_m : float
    voltage_limits_v : tuple of float
        Per input.
    input_names : tuple of str
    plant : str
    """

    A: FloatArray
    B: FloatArray
    b_force: FloatArray
    c_y: FloatArray
    c_stroke: FloatArray
    period_s: float
    stroke_limit_m: float
    voltage_limits_v: tuple[float, ...]
    input_names: tuple[str, ...]
    plant: str


def bound_problem(rig: RigParameters, plant: str = "mmam", *, period_s: float = 0.002, n_modes: int = 3) -> BoundProblem:
    """The linear plant the plant core steps (``NonlinearOptions.linear()``), discretised.

    Raises
    ------
    ExperimentError
        For an unknown ``plant``.
    """

    if plant not in BOUND_PLANTS:
        raise ExperimentError(f"plant: {plant!r} is not one of {', '.join(BOUND_PLANTS)}")
    model = discretize(build_linear_model(rig, n_modes, clamp_proof_mass=plant == "clamped"), period_s)
    inputs = ("V_m", "V_b") if plant == "mmam" else ("V_b",)
    cols = [model.input_names.index(name) for name in inputs]
    limits = {"V_m": rig.coil_command_limit, "V_b": rig.base_command_limit}
    return BoundProblem(
        A=model.A, B=model.B[:, cols], b_force=model.B[:, model.input_names.index("F_ext")],
        c_y=model.C[model.output_names.index("y")], c_stroke=model.C[model.output_names.index("s")],
        period_s=float(period_s), stroke_limit_m=float(rig.stroke_limit),
        voltage_limits_v=tuple(float(limits[name]) for name in inputs), input_names=inputs, plant=plant,
    )


@dataclasses.dataclass(frozen=True)
class RejectionBound:
    """The optimal post-strike trajectory and its cost.

    Attributes
    ----------
    impulse_Ns, horizon_s : float
    plant : str
    cost_m2 : float
        ``sum_k y_k^2`` [m^2] of the optimal inputs re-simulated on the plant (:func:`simulate_inputs`).
    lower_bound_m2 : float
        Clarabel's dual objective (and not above ``cost_m2``): no feasible input sequence costs
        less, up to the solver's tolerance.
    rms_y_m : float
        ``sqrt(cost_m2 / (N + 1))``, the experiment's rms of the bound.
    series : dict
        ``t`` (from the strike) [s], ``y``, ``stroke`` [m], one key per input [V]; N+1 samples.
    metrics : dict
        :func:`compute_metrics` of ``series`` (peak, settling: of the optimal trajectory, not bounds).
    status : str
    iterations : int
    solve_time_s : float
        Clarabel's solve time (setup excluded).
    n_variables : int
    formulation : str
    """

    impulse_Ns: float
    horizon_s: float
    plant: str
    cost_m2: float
    lower_bound_m2: float
    rms_y_m: float
    series: dict[str, FloatArray]
    metrics: dict[str, Any]
    status: str
    iterations: int
    solve_time_s: float
    n_variables: int
    formulation: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no series)."""
        return {
            "impulse_Ns": self.impulse_Ns, "horizon_s": self.horizon_s, "plant": self.plant,
            "cost_m2": self.cost_m2, "lower_bound_m2": self.lower_bound_m2, "rms_y_m": self.rms_y_m,
            "lower_bound_rms_y_m": math.sqrt(max(self.lower_bound_m2, 0.0) / self.series["t"].size),
            "peak_y_m": self.metrics["peak_y_m"], "settling_s": self.metrics["settling_s"],
            "settled": self.metrics["settled"], "peak_stroke_m": self.metrics["peak_stroke_m"],
            "peak_vm_v": self.metrics["peak_vm_v"], "peak_vb_v": self.metrics["peak_vb_v"],
            "status": self.status, "iterations": self.iterations, "solve_time_s": self.solve_time_s,
            "n_variables": self.n_variables, "formulation": self.formulation,
        }


def simulate_inputs(problem: BoundProblem, inputs: FloatArray, impulse_Ns: float) -> tuple[FloatArray, FloatArray]:
    """y and stroke [m] at samples 0..N after the strike for inputs of shape (N, m) (rest before).

    The same recursion as the plant core's linear step (exact ZOH).
    """
    u = np.asarray(inputs, dtype=float)
    n_steps = u.shape[0]
    x = np.zeros(problem.A.shape[0])
    y = np.zeros(n_steps + 1)
    s = np.zeros(n_steps + 1)
    for k in range(n_steps):
        x = problem.A @ x + problem.B @ u[k] + (problem.b_force * (impulse_Ns / problem.period_s) if k == 0 else 0.0)
        y[k + 1] = problem.c_y @ x
        s[k + 1] = problem.c_stroke @ x
    return y, s


def trajectory_cost(y: FloatArray) -> float:
    """``sum y_k^2`` [m^2]: the cost of the bound (and of any run's post-strike samples)."""
    return float(np.sum(np.square(np.asarray(y, dtype=float))))


def _check(impulse_Ns: float, horizon_s: float, period_s: float) -> int:
    for name, value in (("impulse_Ns", impulse_Ns), ("horizon_s", horizon_s)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ExperimentError(f"{name}: must be a finite number > 0, got {value!r}")
    n_steps = int(round(horizon_s / period_s))
    if n_steps < 2:
        raise ExperimentError(f"horizon_s: must hold at least 2 periods of {period_s} s, got {horizon_s!r}")
    return n_steps


def voltage_rows(problem: BoundProblem, width: int, g_rows: list[FloatArray], h_blk: list[float]) -> None:
    """Append the rows ``+-u_j <= limit_j`` of one block (``width`` variables, the inputs first)."""
    for j in range(len(problem.voltage_limits_v)):
        for sign in (1.0, -1.0):
            row = np.zeros(width)
            row[j] = sign
            g_rows.append(row)
            h_blk.append(problem.voltage_limits_v[j])


def _sparse_qp(problem: BoundProblem, n_steps: int, impulse_Ns: float) -> tuple[Any, ...]:
    """Variables v = [u_0, z_1, u_1, z_2, ..., u_{N-1}, z_N] (z = x / 1 mm), block-banded."""
    n, m = problem.B.shape
    blk = m + n
    nv = n_steps * blk
    # Hessian: 2 c_y c_y^T on every z block (1/2 v'Pv = sum y^2 in mm^2); upper triangle.
    hblk = np.zeros((blk, blk))
    hblk[m:, m:] = 2.0 * np.outer(problem.c_y, problem.c_y)
    p = sp.kron(sp.identity(n_steps), sp.csc_matrix(np.triu(hblk)), format="csc")
    # Dynamics, block row k: z_{k+1} - A z_k - B u_k = b_F w_k / 1 mm.
    diag = np.hstack([-problem.B / _SCALE_M, np.eye(n)])
    sub = np.hstack([np.zeros((n, m)), -problem.A])
    eq = (sp.kron(sp.identity(n_steps), sp.csc_matrix(diag))
          + sp.kron(sp.eye(n_steps, k=-1), sp.csc_matrix(sub))).tocsc()
    rhs_eq = np.zeros(n_steps * n)
    rhs_eq[:n] = problem.b_force * (impulse_Ns / problem.period_s) / _SCALE_M
    # Inequalities G v <= h per block: +-stroke of z, +-every input.
    g_rows, h_blk = [], []
    if np.any(problem.c_stroke):
        for sign in (1.0, -1.0):
            g_rows.append(np.concatenate([np.zeros(m), sign * problem.c_stroke]))
            h_blk.append(problem.stroke_limit_m / _SCALE_M)
    voltage_rows(problem, blk, g_rows, h_blk)
    g = sp.kron(sp.identity(n_steps), sp.csc_matrix(np.vstack(g_rows)), format="csc")
    h = np.tile(np.asarray(h_blk), n_steps)
    return p, np.zeros(nv), eq, rhs_eq, g, h, blk


def _condensed_qp(problem: BoundProblem, n_steps: int, impulse_Ns: float) -> tuple[Any, ...]:
    """Variables u_0..u_{N-1} only: z = z_free + Phi u, dense."""
    n, m = problem.B.shape
    b = problem.B / _SCALE_M
    w = problem.b_force * (impulse_Ns / problem.period_s) / _SCALE_M
    # markov[j] = A^j B (response of z_{k+1+j} to u_k); free response z_{k} = A^{k-1} w.
    markov = np.zeros((n_steps, n, m))
    free = np.zeros((n_steps, n))
    mk, fk = b.copy(), w.copy()
    for j in range(n_steps):
        markov[j], free[j] = mk, fk
        mk, fk = problem.A @ mk, problem.A @ fk
    cy = problem.c_y @ markov  # (N, m): y response
    cs = problem.c_stroke @ markov
    toe_y = np.zeros((n_steps, n_steps * m))
    toe_s = np.zeros((n_steps, n_steps * m))
    for k in range(n_steps):  # row k: y_{k+1} = sum_{i<=k} cy[k-i] u_i
        for i in range(k + 1):
            toe_y[k, i * m:(i + 1) * m] = cy[k - i]
            toe_s[k, i * m:(i + 1) * m] = cs[k - i]
    y_free = free @ problem.c_y
    s_free = free @ problem.c_stroke
    p = sp.csc_matrix(np.triu(2.0 * toe_y.T @ toe_y))
    q = 2.0 * toe_y.T @ y_free
    lim = problem.stroke_limit_m / _SCALE_M
    nu = n_steps * m
    g_blocks, h_blocks = [], []
    if np.any(problem.c_stroke):
        g_blocks += [toe_s, -toe_s]
        h_blocks += [lim - s_free, lim + s_free]
    g_blocks += [np.eye(nu), -np.eye(nu)]
    vl = np.tile(problem.voltage_limits_v, n_steps)
    h_blocks += [vl, vl]
    const = float(y_free @ y_free)
    return p, q, sp.csc_matrix(np.vstack(g_blocks)), np.concatenate(h_blocks), const


def solve_rejection_bound(
    rig: RigParameters,
    impulse_Ns: float = 0.05,
    horizon_s: float = 5.0,
    *,
    plant: str = "mmam",
    period_s: float = 0.002,
    n_modes: int = 3,
    formulation: str = "sparse",
    tolerance: float = BOUND_TOLERANCE,
    problem: BoundProblem | None = None,
) -> RejectionBound:
    """Solve the bound's QP (module docstring) for one strike.

    Parameters
    ----------
    rig : RigParameters
    impulse_Ns : float
        Strike impulse [N s], > 0.
    horizon_s : float
        Window after the strike [s] (the experiment's ``duration - strike_time``).
    plant : {"mmam", "clamped"}
    formulation : {"sparse", "condensed"}
    tolerance : float
        Clarabel's gap and feasibility tolerances.
    problem : BoundProblem, optional
        Reuse a built plant (else :func:`bound_problem`).

    Raises
    ------
    ExperimentError
        Bad arguments, or the solver does not report an optimal solution.
    """

    problem = problem or bound_problem(rig, plant, period_s=period_s, n_modes=n_modes)
    n_steps = _check(impulse_Ns, horizon_s, problem.period_s)
    if formulation not in ("sparse", "condensed"):
        raise ExperimentError(f"formulation: {formulation!r} is not one of sparse, condensed")
    m = problem.B.shape[1]
    if formulation == "sparse":
        p, q, eq, rhs_eq, g, h, blk = _sparse_qp(problem, n_steps, impulse_Ns)
        a_all = sp.vstack([eq, g], format="csc")
        b_all = np.concatenate([rhs_eq, h])
        cones = [clarabel.ZeroConeT(eq.shape[0]), clarabel.NonnegativeConeT(g.shape[0])]
        const = 0.0
    else:
        p, q, a_all, b_all, const = _condensed_qp(problem, n_steps, impulse_Ns)
        cones = [clarabel.NonnegativeConeT(a_all.shape[0])]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = tolerance
    settings.tol_feas = tolerance
    settings.max_iter = 200
    solver = clarabel.DefaultSolver(p, q, a_all, b_all, cones, settings)
    sol = solver.solve()
    status = str(sol.status)
    if "Solved" not in status:
        raise ExperimentError(f"rejection bound: Clarabel ended with {status} after {sol.iterations} iterations")
    v = np.asarray(sol.x)
    if formulation == "sparse":
        u = v.reshape(n_steps, blk)[:, :m]
    else:
        u = v.reshape(n_steps, m)
    # Clip the last-digit excess of the interior-point solution (|u| <= limit exactly).
    u = np.clip(u, -np.asarray(problem.voltage_limits_v), np.asarray(problem.voltage_limits_v))
    y, s = simulate_inputs(problem, u, impulse_Ns)
    cost = trajectory_cost(y)
    lower = min(float(sol.obj_val_dual) + const, float(sol.obj_val) + const) * _SCALE_M**2
    t: FloatArray = np.arange(n_steps + 1, dtype=float) * problem.period_s
    u_full = np.vstack([u, np.zeros((1, m))])
    series: dict[str, FloatArray] = {"t": t, "y": y, "stroke": s}
    for j, name in enumerate(problem.input_names):
        series[name] = u_full[:, j]
    vm = series.get("V_m", np.zeros_like(t))
    metrics = compute_metrics(t, y, s, vm, series["V_b"], 0.0, stroke_limit_m=problem.stroke_limit_m * (1 + 1e-6))
    return RejectionBound(
        impulse_Ns=float(impulse_Ns), horizon_s=n_steps * problem.period_s, plant=problem.plant,
        cost_m2=cost, lower_bound_m2=min(lower, cost), rms_y_m=math.sqrt(cost / (n_steps + 1)),
        series=series, metrics=metrics, status=status, iterations=int(sol.iterations),
        solve_time_s=float(sol.solve_time), n_variables=int(p.shape[0]), formulation=formulation,
    )


def lqr_on_bound_plant(rig: RigParameters, mode: str, weights: Any, impulse_Ns: float, horizon_s: float,
                       strike_time_s: float = 0.5, weight_units: str | None = None,
                       reference_loop: bool = False) -> dict[str, FloatArray]:
    """The LQR's post-strike samples (``t`` from the strike, ``y``, ``stroke``, ``V_m``, ``V_b``) on
    the linear plant core with ideal sensors (:func:`mmam_experiments.simulation.simulate_impulse`;
    compiled, :func:`mmam_experiments.fast_loop.simulate_impulse_fast`, unless ``reference_loop``),
    the same window as the bound's. The weights carry their units (``weight_units`` is deprecated)."""
    weights = with_units(weights, weight_units, "lqr_on_bound_plant")
    simulate = simulate_impulse if reference_loop else simulate_impulse_fast
    run = simulate(rig, mode, weights, impulse_Ns=impulse_Ns,
                           strike_time_s=strike_time_s, duration_s=strike_time_s + horizon_s, plant="linear")
    s = run.series
    k0 = int(round(strike_time_s / CONTROL_PERIOD_S))
    y0 = s["y"][k0 - 1] if k0 else s["y"][0]  # the metrics' y_0: the last sample before the strike
    return {"t": s["t"][k0:] - s["t"][k0], "y": s["y"][k0:] - y0,
            "stroke": s["stroke"][k0:], "V_m": s["coil_voltage"][k0:], "V_b": s["base_voltage"][k0:]}


def _ensemble_task(task: tuple[int, float, float, str]) -> dict[str, Any]:
    index, impulse, horizon, plant = task
    rig = load_rig_parameters()
    result = solve_rejection_bound(rig, impulse, horizon, plant=plant)
    return {"index": index, **result.to_dict()}


def ensemble_bounds(n: int, *, seed: int = 0, duration_s: float = 5.0, plant: str = "mmam",
                    jobs: int | None = None, progress: bool = True) -> list[dict[str, Any]]:
    """The bound of every case of the ensemble's family (``ensemble.sample_cases``): its impulse,
    and its window ``duration_s - strike_time_s`` (what the experiment's rms covers)."""

    samples = sample_cases(n, seed)
    tasks = [(s.index, s.impulse_Ns, round(duration_s - s.strike_time_s, 9), plant) for s in samples]
    out: list[dict[str, Any]] = parallel_map(_ensemble_task, tasks, jobs=jobs, label="rejection_bound",
                                             progress=progress, start_method="spawn")
    for row, sample in zip(sorted(out, key=lambda r: r["index"]), samples):
        row["strike_time_s"] = sample.strike_time_s
    return sorted(out, key=lambda r: r["index"])
