"""The fast closed loop of the sweeps: :func:`mmam_experiments.closed_loop.run_case` compiled.

Pure module (numpy, numba; no rclpy). :func:`run_case_fast` takes what ``run_case`` takes and
returns the same :class:`~mmam_experiments.closed_loop.CaseRun` (series and metrics), tens of times
faster (docs/benchmarks.md, "The sweeps"). It is built from the reference's own objects,
so that there is one definition of the physics:

* the plant: a ``PlantSimulator`` of the case gives its constraint sets
  (``ConstraintSet``: multiplier, impulse and acceleration operators) and their sub-step
  transitions ``Phi^i``, ``sum Phi^j Gamma`` (``ConstraintSet.zoh_run``); the compiled
  :func:`mmam_experiments.fast_kernel.run_steps` only steps them, with every non-linearity
  (saturation, dead zone, stiction and Coulomb friction, backlash, end stops) and the event
  rules of ``PlantSimulator`` (release, first change, impacts, sticks, snap), the first change
  screened on rows built here from the same transitions (:func:`_screen_rows`);
* the sensors: each case's noise is drawn with the sensors' own numpy generators, seeded and in
  the order the reference draws (LVDT and accelerometer once per step; the camera a uniform for
  the dropout then a normal, per exposure), and passed in as arrays;
* the estimator: the stamp-order multirate Kalman filter (the common path of
  ``MultirateKalman``: one exposure per camera period on the step grid, gating, forced fusion,
  the start at rest), with the constants of the case's ``EstimatorCore``;
* the controller: the gains of ``design_from_values`` (observer, LQR, integral, anti-windup,
  engage gate, setpoints). ``stroke_aware``: the kernel checks the MPC's constraints on the LQR's
  prediction at every step, as ``StrokeAwareMpc`` does; when one is broken it stops, the QP is
  solved by the reference's own ``StrokeAwareMpc.correction`` in Python, and the kernel resumes.

What it does not compile it does not fake: a case outside the common path (a camera latency,
off-grid exposures, a hold_base plant, a numerical restart of the filter, a non-finite controller
state) is run by the reference loop instead, counted in :data:`FALLBACKS` by reason.

Design and plant matrices are cached per process (the ensemble's 50 cases of one design share
one controller design; the rig variants differ only in friction, which is not in a matrix), and
so is each sample's sensor noise (the designs of a sweep share its seeds).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mmam_common.rig.params import RigParameters, cached_rig_parameters, load_rig_parameters
from mmam_common.rig.stamps import NS_PER_S, s_to_ns
from mmam_controller.controller import CONTROL_PERIOD_S, LqrController
from mmam_controller.design import LqrWeights
from mmam_controller.designs import FREE_PROOF_MASS_DESIGNS
from mmam_controller.mpc import StrokeAwareController
from mmam_controller.node_params import design_from_values
from mmam_controller.reference import Reference, SetpointSchedule
from mmam_estimator.core import EstimatorCore
from mmam_experiments.analysis import compute_metrics
from mmam_experiments.case import ImpulseCase
from mmam_experiments.closed_loop import CaseRun, case_values, run_case
from mmam_experiments.errors import ExperimentError
from mmam_experiments.simulation import ImpulseRun, plant_options, simulate_impulse
from mmam_plant_sim.lockstep import ForceSchedule, check_period, make_pulse
from mmam_plant_sim.node_params import NONLINEARITIES
from mmam_plant_sim.sensors import Encoder
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

__all__ = ["FALLBACKS", "FastLoopUnsupported", "SWEEP_MPC_ITERATIONS", "available", "run_case_fast",
           "run_sweep_case", "compiled_ideal_loop", "simulate_impulse_fast", "single_threaded_blas", "warm_up"]

SWEEP_MPC_ITERATIONS = 200
"""The ``stroke_aware`` QP's budget in sweeps [NNLS iterations], in both loops: the solver's own
cap (``MpcSettings.max_iterations``). A wall-clock budget moves the results with the machine's
load; an iteration budget does not (``MpcSettings.budget_iterations``)."""

EVENT_CAPACITY = 100_000
"""Constraint-state changes logged per run at most (``fast_kernel`` events: (step, sub-step, code))."""

FALLBACKS: collections.Counter[str] = collections.Counter()
"""Cases of this process that the fast loop handed to the reference loop, by reason."""


class FastLoopUnsupported(ExperimentError):
    """The case is outside what the compiled loop implements (the message says what)."""


def available() -> str | None:
    """None if the fast loop can run here, else why not (numba missing)."""
    try:
        import numba  # noqa: F401
    except ImportError as exc:
        return (f"the fast loop needs numba ({exc}); install the project's requirements "
                "(scripts/setup.sh) or pass --reference-loop")
    return None


def _kernel() -> Any:
    reason = available()
    if reason is not None:
        raise ExperimentError(reason)
    import mmam_experiments.fast_kernel as fast_kernel  # deferred: numba loads only when a case runs
    return fast_kernel


# --------------------------------------------------------------------------- cached pieces
def _rig(path: str) -> RigParameters:
    return cached_rig_parameters(path or None)


@functools.lru_cache(maxsize=1)
def _metrics_stroke_limit() -> float:
    return load_rig_parameters().stroke_limit  # analysis.rig_stroke_limit_m, read once


@dataclasses.dataclass(frozen=True)
class _PlantBundle:
    """The constraint sets of one plant, as arrays (index: contact * 4 + stuck * 2 + stop)."""
    n_g: int
    n_modes: int
    index: np.ndarray
    b_in: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    kinds: np.ndarray
    n_c: np.ndarray
    a_mat: np.ndarray
    lam_op: np.ndarray
    lam_state: np.ndarray
    impulse_op: np.ndarray
    acc_op: np.ndarray
    powers_t: np.ndarray
    drives_t: np.ndarray
    fixed: np.ndarray
    snap_info: np.ndarray
    check_coef: np.ndarray
    check_kind: np.ndarray
    phi_l: np.ndarray
    n_sub: int
    lin_a: np.ndarray
    lin_b: np.ndarray
    lin_c: np.ndarray
    lin_d: np.ndarray
    lin_index: np.ndarray
    n_x: int


_KIND = {"stop": 1, "contact": 2, "stuck": 3}


def _plant_bundle(rig: RigParameters, n_modes: int, options: NonlinearOptions, clamp: bool,
                  period_s: float) -> _PlantBundle:
    """The bundle of a plant stepped by ``period_s`` (the float the reference passes to ``step``)."""
    # Friction is not in any matrix: one bundle serves every friction variant of a rig.
    key = repr((dataclasses.replace(rig, stiction=0.0, coulomb_friction=0.0), n_modes, options, clamp,
                float(period_s).hex()))
    return _cached(_BUNDLES, key, lambda: _build_bundle(rig, n_modes, options, clamp, period_s), size=32)


_BUNDLES: dict[str, _PlantBundle] = {}


def _build_bundle(rig: RigParameters, n_modes: int, options: NonlinearOptions, clamp: bool,
                  period: float) -> _PlantBundle:
    sim = PlantSimulator(rig, n_modes=n_modes, options=options, clamp_proof_mass=clamp)
    gen = sim._gen  # the simulator's own model and constraint sets: one definition of the physics
    n_g = len(gen.coordinate_names)
    n_sub = max(1, math.ceil(period / sim.max_substep_s - 1e-9))
    h = period / n_sub
    sets = []
    for ci in range(8):
        sim._c.contact = 1 if ci & 4 else 0
        sim._c.stuck = bool(ci & 2)
        sim._c.stop = 1 if ci & 1 else 0
        sets.append(sim._active()[0])
    sim.reset()
    max_c = max(1, max(len(c.names) for c in sets))
    n2 = 2 * n_g
    kinds = np.zeros((8, max_c), np.int64)
    n_c = np.zeros(8, np.int64)
    a_mat = np.zeros((8, max_c, n_g))
    lam_op = np.zeros((8, max_c, n_g))
    lam_state = np.zeros((8, max_c, n2))
    impulse_op = np.zeros((8, n_g, max_c))
    acc_op = np.zeros((8, n_g, n_g))
    powers_t = np.zeros((8, n2, n_sub * n2))
    drives_t = np.zeros((8, n_g, n_sub * n2))
    fixed = np.zeros((8, max_c, 2), np.int64)
    snap_info = np.zeros((8, 2), np.int64)
    screens = []
    for ci, cset in enumerate(sets):
        nc = len(cset.names)
        n_c[ci] = nc
        kinds[ci, :nc] = [_KIND.get(name, 0) for name in cset.names]
        if nc:
            a_mat[ci, :nc] = cset.a
            lam_op[ci, :nc] = cset.lam_op
            lam_state[ci, :nc] = cset.lam_state
            impulse_op[ci, :, :nc] = cset.impulse_op
        acc_op[ci] = cset.acceleration_op
        powers, drives = cset.zoh_run(h, n_sub, gen.stiffness)
        powers_t[ci] = powers.T
        drives_t[ci] = drives.T
        for f, (coord, row) in enumerate(cset.fixed):
            fixed[ci, f] = coord, row
        snap_info[ci] = len(cset.fixed), -1 if cset.tied is None else cset.tied
        screens.append(_screen_rows(ci, cset, powers, drives, n_sub, n_g, (sim._i_m, sim._i_x, sim._i_s)))
    check_coef, check_kind = _pack_screens(screens, n_sub, 3 * n_g)
    lm = sim.linear_model
    if not options.any:
        lin_a, lin_b = sim._linear_zoh(period)
    else:
        lin_a, lin_b = np.zeros((len(lm.state_names),) * 2), np.zeros((len(lm.state_names), 3))
    idx = {name: i for i, name in enumerate(lm.state_names)}
    return _PlantBundle(
        n_g=n_g, n_modes=sim.modes.n_modes, index=np.array([sim._i_m, sim._i_x, sim._i_s], np.int64),
        b_in=np.ascontiguousarray(gen.input_matrix, float), damping=np.ascontiguousarray(gen.damping, float),
        stiffness=np.ascontiguousarray(gen.stiffness, float), kinds=kinds, n_c=n_c, a_mat=a_mat, lam_op=lam_op,
        lam_state=lam_state, impulse_op=impulse_op, acc_op=acc_op, powers_t=powers_t, drives_t=drives_t,
        fixed=fixed, snap_info=snap_info, check_coef=check_coef, check_kind=check_kind,
        phi_l=np.ascontiguousarray(sim._phi_l, float), n_sub=n_sub,
        lin_a=np.ascontiguousarray(lin_a, float), lin_b=np.ascontiguousarray(lin_b, float),
        lin_c=np.ascontiguousarray(lm.C, float), lin_d=np.ascontiguousarray(lm.D, float),
        lin_index=np.array([idx.get("s", -1), idx.get("X", -1)], np.int64), n_x=len(lm.state_names),
    )


def _screen_rows(ci: int, cset: Any, powers: np.ndarray, drives: np.ndarray, n_sub: int, n_g: int,
                 index: tuple[int, int, int]) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The rows of ``fast_kernel._screen`` for constraint set ``ci`` (contact * 4 + stuck * 2 + stop):
    (row kinds, coefficients (n_sub, rows, 3 n_g) on x = (g, g', f), the absolute bound (rows, 3 n_g)).

    The state rows that ``_first_change`` reads under this set (the stroke without a stop, the
    motor-side and slide coordinates without chain contact, the slide velocity while sliding)
    are copies of the sub-step transitions' own rows; constraint r's force is lam_state [Phi^i,
    sum Phi^j Gamma] + [0, lam_op], screened within ``fast_kernel.SCREEN_MARGIN`` of the bound
    max_i |lam_state| [|Phi^i|, |sum Phi^j Gamma|] + [0, |lam_op|]."""
    rows = _kernel()  # the kernel's row kinds
    i_m, i_x, i_s = index
    n2 = 2 * n_g
    state = []
    if not ci & 1:
        state.append((rows.ROW_STROKE, i_s))
    if not ci & 4:
        state += [(rows.ROW_MOTOR, i_m), (rows.ROW_SLIDE, i_x)]
    if not ci & 2:
        state.append((rows.ROW_VELOCITY, n_g + i_x))
    n_forces = len(cset.names) if ci else 0
    kinds = [kind for kind, _ in state] + [rows.ROW_FORCE + r for r in range(n_forces)]
    coef = np.zeros((n_sub, len(kinds), 3 * n_g))
    bound = np.zeros((len(kinds), 3 * n_g))
    for blk in range(n_sub):
        phi, gamma = powers[blk * n2:(blk + 1) * n2], drives[blk * n2:(blk + 1) * n2]
        for q, (_, row) in enumerate(state):
            coef[blk, q, :n2], coef[blk, q, n2:] = phi[row], gamma[row]
        for r in range(n_forces):
            q = len(state) + r
            ls, lop = cset.lam_state[r], cset.lam_op[r]
            coef[blk, q, :n2], coef[blk, q, n2:] = ls @ phi, ls @ gamma + lop
            bound[q, :n2] = np.maximum(bound[q, :n2], np.abs(ls) @ np.abs(phi))
            bound[q, n2:] = np.maximum(bound[q, n2:], np.abs(ls) @ np.abs(gamma) + np.abs(lop))
    return kinds, coef, bound


def _pack_screens(screens: list[tuple[list[int], np.ndarray, np.ndarray]], n_sub: int, n_z: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``check_coef`` (8, n_sub + 1, n_z, rows): the coefficients of sub-step 1..n_sub, then the
    bound; rows padded with zeros to a multiple of 4 (the kernel sums four at a time).
    ``check_kind`` (8, rows + 1): the row kinds, ended by -1."""
    width = 4 * max(1, -(-max(len(kinds) for kinds, _, _ in screens) // 4))
    check_coef = np.zeros((8, n_sub + 1, n_z, width))
    check_kind = np.full((8, width + 1), -1, np.int64)
    for ci, (kinds, coef, bound) in enumerate(screens):
        check_kind[ci, :len(kinds)] = kinds
        check_coef[ci, :n_sub, :, :len(kinds)] = coef.transpose(0, 2, 1)
        check_coef[ci, n_sub, :, :len(kinds)] = bound.T
    return check_coef, check_kind


_CONTROLLERS: dict[str, LqrController] = {}


def _cached(store: dict[str, Any], key: str, build: Callable[[], Any], size: int = 64) -> Any:
    """``store[key]``, built once per process (the store is emptied when it holds ``size``)."""
    hit = store.get(key)
    if hit is None:
        if len(store) >= size:
            store.clear()
        hit = store[key] = build()
    return hit


def _controller(rig: RigParameters, values: dict[str, Any]) -> LqrController:
    return _cached(_CONTROLLERS, repr((rig, sorted(values.items()))), lambda: design_from_values(rig, values))


@functools.lru_cache(maxsize=16)
def _stamps(period_ns: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(t as run_case's rows round it, t as the estimate rows) [s] for steps 0..n-1."""
    exact = [int(sec) + int(nanosec) * 1e-9 for sec, nanosec in (divmod(k * period_ns, NS_PER_S) for k in range(n))]
    return np.array([round(t, 9) for t in exact]), np.array(exact)


# --------------------------------------------------------------------------- the kernel's arrays
@dataclasses.dataclass
class _Case:
    """Everything one kernel run takes (prepared in Python)."""
    n: int
    linear: bool
    ideal: bool
    bundle: _PlantBundle
    options: np.ndarray
    rig_f: np.ndarray
    friction: bool
    meters_per_rad: float
    rad_per_count: float
    bias: float
    lvdt_noise: np.ndarray
    accel_noise: np.ndarray
    vis_flag: np.ndarray
    vis_noise: np.ndarray
    force: np.ndarray
    est_f: np.ndarray
    controller: LqrController
    ctl_f: np.ndarray
    ref_on: np.ndarray
    ref_pos: np.ndarray
    x_ref: np.ndarray
    u_ff: np.ndarray
    exposure_ns: np.ndarray
    events: np.ndarray | None = None


def _controller_arrays(controller: LqrController) -> dict[str, Any]:
    plant = controller.plant
    meas = {"y": 0, "y_dot": 1, "s": 2, "X": 3}
    k_int = controller.gain.K_integral
    n_u = len(plant.input_names)
    return dict(
        ctl_a=np.ascontiguousarray(plant.A, float), ctl_b=np.ascontiguousarray(plant.B, float),
        ctl_c=np.ascontiguousarray(plant.C, float), ctl_l=np.ascontiguousarray(controller.observer.gain.L, float),
        k_state=np.ascontiguousarray(controller.gain.K_state, float),
        k_int=np.zeros(n_u) if k_int is None else np.ascontiguousarray(k_int, float).reshape(n_u),
        limits=np.ascontiguousarray(controller._limits, float),
        tip_row=np.ascontiguousarray(controller._tip_row, float).reshape(-1),
        meas_map=np.array([meas[name] for name in plant.output_names], np.int64),
        inputs_map=np.array([0 if name == "V_m" else 1 for name in plant.input_names], np.int64),
        mode_flags=np.array([k_int is not None, controller.anti_windup, isinstance(controller, StrokeAwareController)],
                            np.bool_),
    )


def _references(controller: LqrController, schedule: SetpointSchedule | None, t_ns: Sequence[int]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = len(t_ns)
    n_x = controller.plant.n_states
    n_u = len(controller.plant.input_names)
    ref_on = np.zeros(n, np.bool_)
    ref_pos = np.zeros(n)
    x_ref = np.zeros((n, n_x))
    u_ff = np.zeros((n, n_u))
    if schedule is None:
        return ref_on, ref_pos, x_ref, u_ff
    for k, t in enumerate(t_ns):
        reference = schedule.at(t)
        if not reference.is_zero:
            model = controller.reference_model
            ref_on[k] = True
            ref_pos[k] = reference.position_m
            x_ref[k] = model.state(reference)
            u_ff[k] = model.feed_forward(reference)
    return ref_on, ref_pos, x_ref, u_ff


def _one_pulse(pulse: Any) -> ForceSchedule:
    schedule = ForceSchedule()
    schedule.add(pulse)
    return schedule


_ESTIMATORS: dict[str, np.ndarray] = {}


def _estimator_constants(ev: dict[str, Any], period_ns: int) -> np.ndarray:
    return _cached(_ESTIMATORS, repr((sorted(ev.items()), period_ns)), lambda: _build_estimator_constants(ev, period_ns))


def _build_estimator_constants(ev: dict[str, Any], period_ns: int) -> np.ndarray:
    kalman = EstimatorCore(ev).kalman
    config = kalman.config
    if period_ns > kalman._max_gap_ns:
        raise FastLoopUnsupported("estimator: the plant period exceeds max_accel_gap (a restart every step)")
    dt = period_ns / NS_PER_S  # as MultirateKalman._advance: (t - t_prev) / NS_PER_S
    r_w = kalman._R_w
    p_rest = kalman._p_rest or (0.0, 0.0, 0.0)
    return np.array([
        kalman._R_v, float(config.gate_threshold), *kalman._p0, *p_rest, 1.0 if kalman._p_rest else 0.0,
        float(config.max_consecutive_gated), float(config.accel_limit), float(config.position_limit),
        *kalman._x0, dt, 0.25 * dt**4 * r_w, 0.5 * dt**3 * r_w, dt * dt * r_w,
    ])


@functools.lru_cache(maxsize=256)
def _sensor_noise(n: int, lvdt_seed: int, lvdt_std: float, accel_seed: int, accel_std: float, vision_seed: int,
                  vision_std: float, dropout: float, steps_per_exposure: int, period_ns: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A case's sensor noise over ``n`` steps: the sensors' generators, seeded and drawn in the
    reference's order (LVDT [m] and accelerometer [m/s^2] once per step; the camera a uniform for
    the dropout, then a normal [m], per exposure); (lvdt, accel, vision flag (1 sample, 2 dropped),
    vision noise, exposure stamps [ns]). Cached per process: a sweep's designs share each
    sample's seeds (callers copy the arrays)."""
    lvdt_noise = lvdt_std * np.random.default_rng(lvdt_seed).standard_normal(n)
    accel_noise = accel_std * np.random.default_rng(accel_seed).standard_normal(n)
    camera_rng = np.random.default_rng(vision_seed)
    vis_flag = np.zeros(n, np.int64)
    vis_noise = np.zeros(n)
    exposure_ns = []
    for k in range(0, n, steps_per_exposure):
        if camera_rng.random() < dropout:
            vis_flag[k] = 2
        else:
            vis_flag[k] = 1
            vis_noise[k] = vision_std * float(camera_rng.standard_normal())
            exposure_ns.append(k * period_ns)
    return lvdt_noise, accel_noise, vis_flag, vis_noise, np.array(exposure_ns, np.int64)


def _prepare(case: ImpulseCase, controller_rig: RigParameters | None,
             setpoints: Sequence[tuple[int, Reference]], mpc_budget_iterations: int | None) -> _Case:
    pv, av, vv, ev, cv = case_values(case)
    if pv["hold_base"] or pv["hold_housing"]:
        raise FastLoopUnsupported("plant: hold_base / hold_housing")
    if av["sampling"] != "instantaneous":
        raise FastLoopUnsupported("accelerometer: period_mean sampling")
    rig = _rig(pv["rig_file"])
    period_ns = check_period(pv["period_s"])
    camera_period_ns = vv["period_steps"] * check_period(vv["period_s"])
    order_period_ns = int(round(ev["period_s"] * NS_PER_S)) * ev["vision_every"]
    if s_to_ns(vv["latency_s"]) != 0 or int(round(ev["vision_latency_s"] * NS_PER_S)) != 0:
        raise FastLoopUnsupported("vision: a camera latency")
    if camera_period_ns % period_ns or camera_period_ns != order_period_ns:
        raise FastLoopUnsupported("vision: exposures off the step grid or not the estimator's period")
    options = NonlinearOptions(**{name: pv[name] for name in NONLINEARITIES})
    clamp = bool(pv["clamp_proof_mass"])
    bundle = _plant_bundle(rig, pv["n_modes"], options, clamp, period_ns * 1e-9)  # as PlantStepper.advance
    stop_ns = s_to_ns(pv["stop_after_s"])
    if stop_ns <= 0:
        raise FastLoopUnsupported("plant: stop_after_s 0 (a run without end)")
    n = -(-stop_ns // period_ns) + 1  # rows t_0 .. the first t_k >= stop_after
    schedule = ForceSchedule()
    if pv["strike_time_s"] >= 0:
        try:
            pulse = make_pulse(s_to_ns(pv["strike_time_s"]), pv["strike_duration_s"],
                               pv["strike_impulse_Ns"] / pv["strike_duration_s"], period_ns)
        except ValueError:
            pulse = None  # PlantStepper.add_force rejects (and counts) it: no strike
        if pulse is not None and pulse.end_ns > 0:
            schedule.add(pulse)
    force = np.zeros(n)  # ForceSchedule.mean_force of each step: 0.0 outside the pulse
    for pulse in schedule.pending:
        for k in range(max(0, pulse.start_ns // period_ns), min(n, -(-pulse.end_ns // period_ns))):
            force[k] = _one_pulse(pulse).mean_force(k * period_ns, (k + 1) * period_ns)
    lvdt_noise, accel_noise, vis_flag, vis_noise, exposure_ns = (
        x.copy() for x in _sensor_noise(n, int(pv["seed"]), float(pv["lvdt_noise_std"]), int(av["seed"]),
                                        float(av["noise_std"]), int(vv["seed"]), float(vv["noise_std"]),
                                        float(vv["dropout_probability"]), camera_period_ns // period_ns, period_ns))
    controller = _controller(controller_rig or _rig(cv["rig_file"]), cv)
    if isinstance(controller, StrokeAwareController):
        controller.mpc.settings = dataclasses.replace(controller.mpc.settings, budget_iterations=mpc_budget_iterations)
    setpoint_schedule = None
    if setpoints:
        setpoint_schedule = SetpointSchedule()
        for stamp_ns, reference in setpoints:
            setpoint_schedule.add(stamp_ns, reference)
    ref_on, ref_pos, x_ref, u_ff = _references(controller, setpoint_schedule, range(0, n * period_ns, period_ns))
    encoder = Encoder(counts_per_rev=pv["encoder_counts_per_rev"])
    return _Case(
        n=n, linear=not options.any, ideal=False, bundle=bundle, options=_options_array(options, rig, clamp),
        rig_f=_rig_array(rig), friction=_friction(options, rig), meters_per_rad=rig.meters_per_motor_rad,
        rad_per_count=encoder.rad_per_count, bias=float(av["bias"]), lvdt_noise=lvdt_noise, accel_noise=accel_noise,
        vis_flag=vis_flag, vis_noise=vis_noise, force=force, est_f=_estimator_constants(ev, period_ns),
        controller=controller, ctl_f=np.array([float(cv["period_s"]), float(cv["engage_position_std"])]),
        ref_on=ref_on, ref_pos=ref_pos, x_ref=x_ref, u_ff=u_ff, exposure_ns=exposure_ns,
    )


def _friction(options: NonlinearOptions, rig: RigParameters) -> bool:
    # PlantSimulator._friction (hold_base is refused above)
    return bool(options.friction and (rig.stiction > 0 or rig.coulomb_friction > 0))


def _options_array(options: NonlinearOptions, rig: RigParameters, clamp: bool) -> np.ndarray:
    # The simulator's effective switches (PlantSimulator.__init__).
    return np.array([options.saturation, options.dead_zone, _friction(options, rig),
                     options.backlash and rig.backlash > 0, options.end_stops and not clamp], np.bool_)


def _rig_array(rig: RigParameters) -> np.ndarray:
    return np.array([rig.coil_command_limit, rig.base_command_limit, rig.dead_zone, rig.coulomb_friction,
                     max(rig.stiction, rig.coulomb_friction), rig.stroke_limit, rig.backlash])


# --------------------------------------------------------------------------- running
def _execute(c: _Case) -> tuple[int, np.ndarray]:
    """Run the kernel over the case; (status, rec). status DONE or UNSUPPORTED (then rec is partial)."""
    kernel = _kernel()
    b = c.bundle
    ctl = _controller_arrays(c.controller)
    n_x = ctl["ctl_a"].shape[0]
    n_u = ctl["limits"].shape[0]
    width = max(2 * b.n_g, n_x + 1, b.n_x, 8, int(b.n_c.max()), ctl["ctl_c"].shape[0], n_u, b.check_coef.shape[3])
    work = np.zeros((12, width))
    rec = np.zeros((c.n, len(kernel.REC_COLUMNS)))
    g = np.zeros(b.n_g)
    gd = np.zeros(b.n_g)
    pi = np.array([0, 0, 1 if c.friction else 0], np.int64)
    pf = np.zeros(5)
    lin_x = np.zeros(b.n_x)
    ef = np.zeros(6)
    ei = np.zeros(3, np.int64)
    prior = np.zeros(n_x)
    post = np.zeros(n_x)
    cf = np.zeros(1)
    ci_state = np.array([1 if c.ctl_f[1] == 0.0 or c.ideal else 0], np.int64)
    mpc = c.controller.mpc if isinstance(c.controller, StrokeAwareController) else None
    if mpc is not None:
        mpc_f = np.ascontiguousarray(mpc._f, float)
        mpc_h0 = np.ascontiguousarray(mpc._h0, float)
        n_stroke = int(mpc._stroke_rows)
    else:
        mpc_f, mpc_h0, n_stroke = np.zeros((1, n_x + 1)), np.zeros(1), 0
    mpc_x = np.zeros(n_x + 1)
    res_u = np.zeros(n_u)
    v_in = np.zeros(n_u)
    events = np.empty((EVENT_CAPACITY, 3), np.int64)  # the kernel writes rows 0..n_events-1 before any read
    n_events = np.zeros(1, np.int64)
    k0, resume = 0, False
    while True:
        status, k = kernel.run_steps(
            k0, resume, v_in, c.n, c.linear, c.ideal, ctl["mode_flags"],
            g, gd, pi, pf, c.options, c.rig_f, b.b_in, b.damping, b.stiffness, b.kinds, b.n_c, b.a_mat, b.lam_op,
            b.lam_state, b.impulse_op, b.acc_op, b.powers_t, b.drives_t, b.fixed, b.snap_info, b.check_coef,
            b.check_kind, b.index, b.n_sub, b.n_modes, b.phi_l,
            lin_x, b.lin_a, b.lin_b, b.lin_c, b.lin_d, b.lin_index,
            c.meters_per_rad, c.rad_per_count, np.array([0.0, c.bias]), c.lvdt_noise, c.accel_noise, c.vis_flag,
            c.vis_noise, c.force,
            ef, ei, c.est_f,
            prior, post, cf, ci_state, ctl["ctl_a"], ctl["ctl_b"], ctl["ctl_c"], ctl["ctl_l"], ctl["k_state"],
            ctl["k_int"], ctl["limits"], ctl["tip_row"], ctl["meas_map"], ctl["inputs_map"], c.ctl_f, c.ref_on,
            c.ref_pos, c.x_ref, c.u_ff,
            n_stroke, mpc_f, mpc_h0, mpc_x, res_u,
            rec, work, events, n_events)
        if status != kernel.NEED_SOLVE:
            c.events = events[:min(int(n_events[0]), EVENT_CAPACITY)].copy()
            return int(status), rec
        assert mpc is not None
        u_offset = c.u_ff[k].copy() if c.ref_on[k] else None
        v, _reason = mpc.correction(mpc_x.copy(), u_offset)
        v_in = np.ascontiguousarray(v[:n_u], float)
        k0, resume = int(k), True


def run_case_fast(case: ImpulseCase, *, controller_rig: RigParameters | None = None,
                  setpoints: Sequence[tuple[int, Reference]] = (),
                  mpc_budget_iterations: int | None = SWEEP_MPC_ITERATIONS) -> CaseRun:
    """:func:`mmam_experiments.closed_loop.run_case` on the compiled loop (module docstring).

    Parameters
    ----------
    case, controller_rig, setpoints
        As for ``run_case``.
    mpc_budget_iterations : int or None
        ``stroke_aware``: the QP's budget in NNLS iterations (None: the controller's wall-clock
        budget, as on the rig). Pass the same to ``run_case`` to compare.

    A case outside the compiled path runs on the reference loop (counted in :data:`FALLBACKS`).
    """
    try:
        prepared = _prepare(case, controller_rig, setpoints, mpc_budget_iterations)
    except FastLoopUnsupported as exc:
        FALLBACKS[str(exc)] += 1
        return run_case(case, controller_rig=controller_rig, setpoints=setpoints,
                        mpc_budget_iterations=mpc_budget_iterations)
    status, rec = _execute(prepared)
    if status != 0:
        FALLBACKS["a branch the kernel does not implement (filter restart, non-finite state)"] += 1
        return run_case(case, controller_rig=controller_rig, setpoints=setpoints,
                        mpc_budget_iterations=mpc_budget_iterations)
    return _case_run(case, prepared, rec)


def _case_run(case: ImpulseCase, c: _Case, rec: np.ndarray) -> CaseRun:
    t_rows, t_exact = _stamps(int(round(c.est_f[14] * NS_PER_S)), c.n)
    series: dict[str, Any] = {
        "t": t_rows.copy(), "y": rec[:, 0].copy(), "y_dot": rec[:, 1].copy(), "stroke": rec[:, 2].copy(),
        "base_position": rec[:, 3].copy(), "coil_voltage": rec[:, 4].copy(), "base_voltage": rec[:, 5].copy(),
        "stroke_at_stop": rec[:, 6].astype(bool), "base_stuck": rec[:, 7].astype(bool),
    }
    valid = c.vis_flag == 1
    sec, nanosec = np.divmod(c.exposure_ns, NS_PER_S)
    vision_t = sec.astype(float) + nanosec.astype(float) * 1e-9  # as int(sec) + int(nanosec) * 1e-9, element-wise
    series.update(vision_t=vision_t, vision_y=rec[valid, 12].copy(), estimate_t=t_exact.copy(),
                  estimate_y=rec[:, 8].copy(), estimate_y_dot=rec[:, 9].copy(), watchdog_steps=np.array(0))
    metrics: dict[str, Any] = compute_metrics(series["t"], series["y"], series["stroke"], series["coil_voltage"],
                                              series["base_voltage"], case.strike_time_s,
                                              stroke_limit_m=_metrics_stroke_limit())
    metrics["end_stop_steps"] = int(np.count_nonzero(series["stroke_at_stop"]))
    metrics["waiting_steps"] = int(np.count_nonzero(rec[:, 13]))
    return CaseRun(series=series, metrics=metrics)


def run_sweep_case(case: ImpulseCase, *, reference_loop: bool = False, controller_rig: RigParameters | None = None,
                   setpoints: Sequence[tuple[int, Reference]] = ()) -> CaseRun:
    """One case of a sweep: the fast loop, or ``run_case`` with ``reference_loop`` (``--reference-loop``);
    both with the sweeps' iteration budget of ``stroke_aware`` (:data:`SWEEP_MPC_ITERATIONS`)."""
    if reference_loop:
        return run_case(case, controller_rig=controller_rig, setpoints=setpoints,
                        mpc_budget_iterations=SWEEP_MPC_ITERATIONS)
    return run_case_fast(case, controller_rig=controller_rig, setpoints=setpoints)


_BLAS_LIMITED: list[bool] = []


def single_threaded_blas() -> bool:
    """Limit this process's BLAS thread pools (numpy's and scipy's OpenBLAS) to one thread, for
    good; True if done, False without ``threadpoolctl`` (then nothing changes but the speed).

    A sweep's parallelism is its processes (one per core, ``parallel_map``), and its linear
    algebra is of matrices of a few dozen rows at most, which a pool of BLAS threads only slows:
    on this 2-core machine, shared, a Pareto candidate's design and voltage checks took 133 ms of
    wall time (65 ms of CPU) with the default pool and 16 ms (7 ms) with one thread, with
    bit-identical results (docs/benchmarks.md, "The sweeps"). Forked workers inherit the limit.
    """
    if _BLAS_LIMITED:
        return _BLAS_LIMITED[0]
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        _BLAS_LIMITED.append(False)
        return False
    threadpool_limits(limits=1, user_api="blas")
    _BLAS_LIMITED.append(True)
    return True


def warm_up(cases: Sequence[ImpulseCase] = ()) -> None:
    """Compile (or load from numba's cache) the kernel, and design the controllers and plant
    matrices of ``cases``, once in this process (e.g. before forking workers, which inherit
    both). Nothing if numba is missing (the first case then says so)."""
    if available() is not None:
        return
    run_case_fast(ImpulseCase(mode="mmam", weights=LqrWeights(), duration_s=0.02, strike_time_s=0.01))
    for case in cases:
        try:
            _prepare(case, None, (), SWEEP_MPC_ITERATIONS)
        except FastLoopUnsupported:
            pass


# --------------------------------------------------------------------------- ideal sensing (tuning)
def compiled_ideal_loop(rig: RigParameters, controller: LqrController, mode: str, plant: str, plant_modes: int,
                        n_steps: int, strike_step: int, impulse_Ns: float) -> dict[str, np.ndarray] | None:
    """The :data:`~mmam_experiments.simulation.IdealLoop` on the compiled kernel: ideal sensors, no
    estimator; None (counted in :data:`FALLBACKS`) where the case takes a branch the kernel does
    not implement."""
    period = CONTROL_PERIOD_S
    options = plant_options(plant)
    clamp = mode not in FREE_PROOF_MASS_DESIGNS
    bundle = _plant_bundle(rig, plant_modes, options, clamp, period)
    force = np.zeros(n_steps)
    if strike_step < n_steps:
        force[strike_step] = impulse_Ns / period
    zeros = np.zeros(n_steps)
    ref_on, ref_pos, x_ref, u_ff = _references(controller, None, [0] * n_steps)
    prepared = _Case(
        n=n_steps, linear=not options.any, ideal=True, bundle=bundle, options=_options_array(options, rig, clamp),
        rig_f=_rig_array(rig), friction=_friction(options, rig), meters_per_rad=rig.meters_per_motor_rad,
        rad_per_count=1.0, bias=0.0, lvdt_noise=zeros, accel_noise=zeros, vis_flag=np.zeros(n_steps, np.int64),
        vis_noise=zeros, force=force, est_f=np.zeros(18), controller=controller,
        ctl_f=np.array([period, 0.0]), ref_on=ref_on, ref_pos=ref_pos, x_ref=x_ref, u_ff=u_ff,
        exposure_ns=np.zeros(0, np.int64),
    )
    status, rec = _execute(prepared)
    if status != 0:
        FALLBACKS["simulate_impulse: a branch the kernel does not implement"] += 1
        return None
    columns = {"y": 0, "y_dot": 1, "stroke": 2, "base_position": 3, "coil_voltage": 4, "base_voltage": 5,
               "coil_demand": 10, "base_demand": 11}
    return {"t": np.arange(n_steps) * period, **{key: rec[:, column].copy() for key, column in columns.items()}}


def simulate_impulse_fast(rig: RigParameters, mode: str, weights: LqrWeights, *,
                          mpc_budget_iterations: int | None = SWEEP_MPC_ITERATIONS, **options: Any) -> ImpulseRun:
    """:func:`mmam_experiments.simulation.simulate_impulse` (the same arguments, ``options``, and
    the same :class:`~mmam_experiments.simulation.ImpulseRun`) on the compiled loop
    (:func:`compiled_ideal_loop`); ideal sensors, no estimator.

    ``mpc_budget_iterations`` as for :func:`run_case_fast` (pass the same to
    ``simulate_impulse`` to compare)."""
    return simulate_impulse(rig, mode, weights, mpc_budget_iterations=mpc_budget_iterations,
                            loop=compiled_ideal_loop, **options)
