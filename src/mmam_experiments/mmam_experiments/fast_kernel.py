"""The compiled per-case closed loop of :mod:`mmam_experiments.fast_loop` (numba, no fastmath).

Pure module (numpy + numba; no rclpy). :func:`run_steps` is one case of
:func:`mmam_experiments.closed_loop.run_case`, step for step and in the same order of
operations as the reference's Python (plant outputs, LVDT, encoder, accelerometer, vision,
estimator, engage gate, controller, plant step), on arrays that :mod:`mmam_experiments.fast_loop`
prepares from the reference's own objects: the plant's constraint sets and their sub-step
transitions (``PlantSimulator``, ``ConstraintSet``), the controller's gains, the sensor noise
drawn with the sensors' numpy generators. Nothing here draws a random number or designs a
matrix; it only steps.

Every piece of state lives in caller-owned arrays, so a run can stop at a step and go on: the
``stroke_aware`` MPC's QP is solved by the reference's own Python (:mod:`mmam_controller.mpc`)
when the LQR's prediction breaks a constraint (:data:`NEED_SOLVE`), and a branch the kernel
does not implement (a numerical restart of the filter, a non-finite controller state) stops
the run with :data:`UNSUPPORTED` so that the caller runs the reference loop instead.

Speed (docs/benchmarks.md, "The sweeps"): every helper is inlined, and the per-step ones (the
plant outputs, the plant step, the constraint release, the total force) are written out in
:func:`run_steps`, because numba pays an atomic reference-count pair for each array argument of
each call, inlined or not, and those pairs cost more than the arithmetic. A run of sub-steps
computes the whole state once, at its end: the sub-step ends inside it are screened by
``_screen`` (exact on the state rows the event rules read; within :data:`SCREEN_MARGIN` on the
constraint forces, the whole state deciding inside that margin), which decides as the whole
state would (``test_the_sub_step_screen_decides_as_the_whole_state``).

Round-off: the kernel sums dot products in index order without FMA (no fastmath; checked by
``test_fast_loop``); numpy's BLAS sums in its own order (and with FMA on some CPUs), so the two
loops differ in the last bits, and only there (docs/benchmarks.md, "The sweeps").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["DONE", "NEED_SOLVE", "UNSUPPORTED", "REC_COLUMNS", "run_steps", "bare_bound"]

DONE = 0
"""The run reached its last step."""
NEED_SOLVE = 1
"""``stroke_aware``: the LQR's prediction breaks a constraint at this step; solve the QP and resume."""
UNSUPPORTED = 2
"""A branch the kernel does not implement was reached at this step: run the reference loop."""

REC_COLUMNS = ("y", "y_dot", "stroke", "base_position", "coil_voltage", "base_voltage", "stroke_at_stop",
               "base_stuck", "estimate_y", "estimate_y_dot", "coil_demand", "base_demand", "vision_y", "waiting")
"""Columns of the per-step record ``rec`` (vision_y: NaN without a valid vision sample; waiting: 1
when the controller only observed)."""

EVENT_TOLERANCE_M = 1e-12  # mmam_plant_sim.constraints.EVENT_TOLERANCE_M (checked by the test)
REST_VELOCITY_MPS = 1e-12  # mmam_plant_sim.constraints.REST_VELOCITY_MPS
COUNTS_LIMIT = 9223372036854775807.0  # mmam_plant_sim.sensors.COUNTS_LIMIT as a float
SLACK_MARGIN = 1e-9
"""``stroke_aware``: a constraint's slack within this fraction of its limit is left to the
reference's check in Python (the kernel's sum and numpy's differ in the last bits)."""


# Rows of the sub-step screen (fast_loop builds check_coef / check_kind from these): the stroke,
# the motor-side and slide coordinates, the slide velocity, and ROW_FORCE + r: constraint r's force.
ROW_STROKE, ROW_MOTOR, ROW_SLIDE, ROW_VELOCITY, ROW_FORCE = 0, 1, 2, 3, 4
SCREEN_MARGIN = 1e-12
"""The screened constraint force's margin, relative to sum |lam_state| |M| |x| (``_screen``).

The kernel's exact force sums 18 products into each state row, then 12 + 6 products; the screen
sums 18 products of a precomputed row (itself 12 products, numpy's sum). Each recursive sum of n
terms errs by at most gamma_n = n u / (1 - n u) times the sum of the terms' magnitudes (u = 2^-53;
any order, FMA or not), so the two differ by at most about (2 gamma_18 + 2 gamma_13) B = 62 u B
= 6.9e-15 B, B = sum |lam_state| |M| |x| + |lam_op| |f|. 1e-12 is 145 times that: inside it the
whole state decides, so the screen never decides other than the exact sum."""
SCREEN_FLOOR = 1e-300
"""An absolute floor of the margin [N] (subnormal products, B = 0)."""

# Constraint row kinds (ConstraintSet names): fixed at 0, stop, contact, stuck.
KIND_ZERO, KIND_STOP, KIND_CONTACT, KIND_STUCK = 0, 1, 2, 3

# Integer plant state pi: stop, contact, stuck. Float plant state pf: stuck_at, slip_direction,
# last input (vm, vb, force).
# Estimator state ef: y, v, p00, p01, p11, held; ei: started, has_last_vision, consecutive_gated.
# Controller: prior, post (n_x), cf: integral; ci: engaged.


@njit(cache=True, inline="always")
def _event_code(pi):
    """The constraint state as one number: (stop + 1) * 6 + (contact + 1) * 2 + stuck."""
    return (pi[0] + 1) * 6 + (pi[1] + 1) * 2 + (1 if pi[2] != 0 else 0)


@njit(cache=True, inline="always")
def _log_event(events, n_events, k, substep, code):
    i = n_events[0]
    if i < events.shape[0]:
        events[i, 0], events[i, 1], events[i, 2] = k, substep, code
    n_events[0] = i + 1


@njit(cache=True, inline="always")
def _set_index(pi):
    return (1 if pi[1] != 0 else 0) * 4 + (1 if pi[2] != 0 else 0) * 2 + (1 if pi[0] != 0 else 0)


@njit(cache=True, inline="always")
def _targets(ci, pi, pf, kinds, n_c, stroke_limit, backlash, out):
    for r in range(n_c[ci]):
        kind = kinds[ci, r]
        if kind == KIND_STOP:
            out[r] = pi[0] * stroke_limit
        elif kind == KIND_CONTACT:
            out[r] = pi[1] * 0.5 * backlash
        elif kind == KIND_STUCK:
            out[r] = pf[0]
        else:
            out[r] = 0.0


@njit(cache=True, inline="always")
def _sliding_direction(gd, i_x, pf):
    v = gd[i_x]
    if abs(v) > REST_VELOCITY_MPS:
        return math.copysign(1.0, v)
    return pf[1]


@njit(cache=True, inline="always")
def _applied_forces(b_in, pf, pi, gd, i_x, friction, coulomb, out):
    n_g = b_in.shape[0]
    for i in range(n_g):
        out[i] = b_in[i, 0] * pf[2] + b_in[i, 1] * pf[3] + b_in[i, 2] * pf[4]
    if friction and pi[2] == 0:
        out[i_x] -= coulomb * _sliding_direction(gd, i_x, pf)


@njit(cache=True, inline="always")
def _snap(ci, g, gd, targets, fixed, snap_info, i_m, i_x):
    # fixed[ci, f] = (coordinate, constraint row); snap_info[ci] = (number fixed, tied row or -1)
    for f in range(snap_info[ci, 0]):
        g[fixed[ci, f, 0]] = targets[fixed[ci, f, 1]]
        gd[fixed[ci, f, 0]] = 0.0
    t = snap_info[ci, 1]
    if t >= 0:
        g[i_m] = g[i_x] + targets[t]
        gd[i_m] = gd[i_x]


@njit(cache=True, inline="always")
def _project(ci, vec, targets, use_targets, a_mat, impulse_op, n_c, work):
    """vec - impulse_op (a vec - targets) in place (ConstraintSet.project_position / _velocity)."""
    nc = n_c[ci]
    if nc == 0:
        return
    n_g = vec.shape[0]
    for r in range(nc):
        s = 0.0
        for j in range(n_g):
            s += a_mat[ci, r, j] * vec[j]
        work[r] = s - targets[r] if use_targets else s
    for i in range(n_g):
        s = 0.0
        for r in range(nc):
            s += impulse_op[ci, i, r] * work[r]
        vec[i] = vec[i] - s



@njit(cache=True, inline="always")
def _zoh_block(ci, blk, z0, powers_t, drives_t, n_g, z):
    """z = Phi^(blk+1) z0[:2 n_g] + (sum Phi^j) Gamma z0[2 n_g:] (the forces): column by column
    (vectorizes; no FMA; every element summed in index order, as :func:`_screen`'s exact rows)."""
    n2 = 2 * n_g
    base_row = blk * n2
    for i in range(n2):
        z[i] = 0.0
    for j in range(n2):
        zj = z0[j]
        for i in range(n2):
            z[i] += powers_t[ci, j, base_row + i] * zj
    for j in range(n_g):
        fj = z0[n2 + j]
        for i in range(n2):
            z[i] += drives_t[ci, j, base_row + i] * fj


@njit(cache=True, inline="always")
def _constraint_change(ci, z, forces, n_g, pi, lam_state, lam_op, kinds, n_c, breakaway):
    """The constraint-force rules of ``_first_change`` on the sub-step state ``z`` (exact);
    ``forces[:n_g]`` the applied forces."""
    if not (pi[0] != 0 or pi[1] != 0 or pi[2] != 0):
        return False
    n2 = 2 * n_g
    change = False
    for r in range(n_c[ci]):
        lam = 0.0
        for j in range(n2):
            lam += lam_state[ci, r, j] * z[j]
        lf = 0.0
        for j in range(n_g):
            lf += lam_op[ci, r, j] * forces[j]
        lam = lam + lf
        kind = kinds[ci, r]
        if kind == KIND_STOP and lam * pi[0] > 0:
            change = True
        elif kind == KIND_CONTACT and lam * pi[1] > 0:
            change = True
        elif kind == KIND_STUCK and abs(lam) > breakaway:
            change = True
    return change


@njit(cache=True, inline="always")
def _screen_margins(ci, x, check_coef, check_kind, n_sub, margins):
    """The bound on |exact - screened| constraint force of each row of :func:`_screen` [N]:
    SCREEN_MARGIN times sum |lam_state| |M| |x| over the run's sub-steps (``check_coef[ci, n_sub]``
    holds those absolute values), plus SCREEN_FLOOR."""
    n_z = x.shape[0]
    q = 0
    while check_kind[ci, q] >= 0:
        if check_kind[ci, q] >= ROW_FORCE:
            b = 0.0
            for j in range(n_z):
                b += check_coef[ci, n_sub, j, q] * abs(x[j])
            margins[q] = SCREEN_MARGIN * b + SCREEN_FLOOR
        q += 1


@njit(cache=True, inline="always")
def _screen(ci, blk, x, check_coef, check_kind, margins, values, kinds, pi, pf, end_stops, backlash_on, has_sd, sd,
            stroke_limit, backlash, breakaway):
    """``_first_change``'s rules at the end of sub-step ``blk + 1`` without the whole state:
    (change, certain). The rows of the state the rules read (stroke, motor, slide, slide
    velocity) are summed exactly as :func:`_zoh_block` sums them, so those rules decide as on the
    whole state; a constraint force is screened by the precomputed row lam_state [Phi^i, sum
    Phi^j Gamma] + [0, lam_op] applied to x = (g, g', f), which differs from the exact sum by
    less than ``margins`` (:data:`SCREEN_MARGIN`). Within that margin of its threshold the
    screen is not certain, and the caller decides on the whole state."""
    n_z = x.shape[0]
    n_rows = 0
    while check_kind[ci, n_rows] >= 0:
        n_rows += 1
    for q0 in range(0, n_rows, 4):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for j in range(n_z):  # four independent sums at a time (each in index order)
            xj = x[j]
            a0 += check_coef[ci, blk, j, q0] * xj
            a1 += check_coef[ci, blk, j, q0 + 1] * xj
            a2 += check_coef[ci, blk, j, q0 + 2] * xj
            a3 += check_coef[ci, blk, j, q0 + 3] * xj
        values[q0], values[q0 + 1], values[q0 + 2], values[q0 + 3] = a0, a1, a2, a3
    change = False
    certain = True
    motor = 0.0
    slide = 0.0
    has_gap = False
    for q in range(n_rows):
        row = check_kind[ci, q]
        v = values[q]
        if row == ROW_STROKE:
            if end_stops and abs(v) > stroke_limit + EVENT_TOLERANCE_M:
                change = True
        elif row == ROW_MOTOR:
            motor = v
            has_gap = True
        elif row == ROW_SLIDE:
            slide = v
        elif row == ROW_VELOCITY:
            if has_sd:
                if v * sd <= 0.0:
                    change = True
                if abs(v) <= REST_VELOCITY_MPS and pf[1] != sd:
                    change = True
        else:
            kind = kinds[ci, row - ROW_FORCE]
            margin = margins[q]
            if kind == KIND_STOP or kind == KIND_CONTACT:
                signed = v * (pi[0] if kind == KIND_STOP else pi[1])
                if signed > margin:
                    change = True
                elif not signed < -margin:
                    certain = False
            elif kind == KIND_STUCK:
                if abs(v) > breakaway + margin:
                    change = True
                elif not abs(v) < breakaway - margin:
                    certain = False
    if has_gap and backlash_on and abs(motor - slide) > 0.5 * backlash + EVENT_TOLERANCE_M:
        change = True
    return change, change or certain


@njit(cache=True, inline="always")
def _output_row(lin_c, lin_d, row, x, pf):
    s = 0.0
    for j in range(x.shape[0]):
        s += lin_c[row, j] * x[j]
    return s + (lin_d[row, 0] * pf[2] + lin_d[row, 1] * pf[3] + lin_d[row, 2] * pf[4])


@njit(cache=True, inline="always")
def _linear_outputs(x, pf, lin_c, lin_d, lin_index, meters_per_rad, out):
    """PlantSimulator.outputs (linear path): C x + D u, the stroke and the slide from the state."""
    out[0] = _output_row(lin_c, lin_d, 0, x, pf)
    out[1] = _output_row(lin_c, lin_d, 1, x, pf)
    out[2] = _output_row(lin_c, lin_d, 4, x, pf)
    out[3] = x[lin_index[0]] if lin_index[0] >= 0 else 0.0
    xb = x[lin_index[1]] if lin_index[1] >= 0 else 0.0
    out[4] = xb
    out[5] = xb / meters_per_rad
    out[6] = 0.0
    out[7] = 0.0


@njit(cache=True, inline="always")
def _linear_step(vm, vb, force, x, pf, lin_a, lin_b, scratch):
    pf[2], pf[3], pf[4] = vm, vb, force
    n_x = x.shape[0]
    for i in range(n_x):
        s = 0.0
        for j in range(n_x):
            s += lin_a[i, j] * x[j]
        bu = lin_b[i, 0] * vm + lin_b[i, 1] * vb + lin_b[i, 2] * force
        scratch[i] = s + bu
    for i in range(n_x):
        x[i] = scratch[i]


@njit(cache=True, inline="always")
def _fuse(ef, ei, z, est_f, t_is_start):
    """MultirateKalman._gate_and_fuse on the 2-state posterior ``ef`` (a vision sample ``z`` at
    this stamp); returns whether it fused. est_f: R_v, gate, p0 (3), p_rest (3), has_p_rest, limit."""
    r_v, gate = est_f[0], est_f[1]
    first = ei[1] == 0
    innovation = z - ef[0]
    s_var = ef[2] + r_v
    nis = innovation * innovation / s_var
    consecutive = ei[2]
    if first or nis <= gate:
        decision = 0  # fused
        consecutive = 0
    else:
        limit = int(est_f[9])
        if limit != 0 and consecutive >= limit:
            decision = 2  # forced
            consecutive = 0
        else:
            decision = 1  # gated
            consecutive = consecutive + 1
    ei[2] = consecutive
    if first and est_f[8] != 0.0:
        ef[0] = z
        ef[1] = 0.0
        ef[2], ef[3], ef[4] = est_f[5], est_f[6], est_f[7]
        ei[1] = 1
        return True
    if decision == 1:
        return False
    p00, p01, p10, p11 = ef[2], ef[3], ef[3], ef[4]
    if decision == 2:
        p00 = p00 + est_f[2]
        p01 = p01 + est_f[3]
        p10 = p10 + est_f[3]
        p11 = p11 + est_f[4]
        s_var = p00 + r_v
    g0 = p00 / s_var
    g1 = p10 / s_var
    ef[0] = ef[0] + g0 * innovation
    ef[1] = ef[1] + g1 * innovation
    # A = [[1 - g0, 0], [-g1, 1]]; P = A P A' + R_v g g' (Joseph form), symmetrized.
    a00 = 1.0 - g0
    a10 = -g1
    m00 = a00 * p00 + 0.0 * p10
    m01 = a00 * p01 + 0.0 * p11
    m10 = a10 * p00 + 1.0 * p10
    m11 = a10 * p01 + 1.0 * p11
    n00 = m00 * a00 + m01 * 0.0
    n01 = m00 * a10 + m01 * 1.0
    n10 = m10 * a00 + m11 * 0.0
    n11 = m10 * a10 + m11 * 1.0
    n00 = n00 + r_v * (g0 * g0)
    n01 = n01 + r_v * (g0 * g1)
    n10 = n10 + r_v * (g1 * g0)
    n11 = n11 + r_v * (g1 * g1)
    s01 = 0.5 * (n01 + n10)
    s10 = 0.5 * (n10 + n01)
    ef[2] = 0.5 * (n00 + n00)
    ef[3] = 0.5 * (s01 + s10)
    ef[4] = 0.5 * (n11 + n11)
    ei[1] = 1
    return True


@njit(cache=True)
def run_steps(k0, resume, v_in, n_steps, linear, ideal, mode_flags,
              # plant (non-linear)
              g, gd, pi, pf, options, rig_f, b_in, damping, stiffness, kinds, n_c, a_mat, lam_op, lam_state,
              impulse_op, acc_op, powers_t, drives_t, fixed, snap_info, check_coef, check_kind, index, n_sub,
              n_modes, phi_l,
              # plant (linear)
              lin_x, lin_a, lin_b, lin_c, lin_d, lin_index,
              # sensors and inputs, per step
              meters_per_rad, rad_per_count, sens_f, lvdt_noise, accel_noise, vis_flag, vis_noise, force,
              # estimator
              ef, ei, est_f,
              # controller
              prior, post, cf, ci_state, ctl_a, ctl_b, ctl_c, ctl_l, k_state, k_int, limits, tip_row, meas_map,
              inputs_map, ctl_f, ref_on, ref_pos, x_ref, u_ff,
              # stroke_aware
              mpc_n_stroke, mpc_f, mpc_h0, mpc_x, res_u,
              # output
              rec, work, events, n_events):
    """Run steps ``k0 .. n_steps - 1`` of one case (module docstring); returns (status, step).

    ``resume``: step ``k0`` was interrupted by :data:`NEED_SOLVE`; ``v_in`` is the MPC's
    correction ``v_0`` [V] (controller inputs order) to add to the saved LQR command ``res_u``.
    ``mode_flags``: [integral, anti_windup, stroke_aware]. ``ideal``: the controller reads the
    plant's own outputs (``simulation.simulate_impulse``): no sensors, no estimator, no gate.
    """
    n_x = prior.shape[0]
    n_u = limits.shape[0]
    out = work[6]
    u = work[7]
    dx = work[8]
    zm = work[9]
    scratch = work[10]
    # The plant's rows, made once (a view made in the loop costs a reference-count pair a step).
    forces = work[0]
    total = work[1]
    targets = work[2]
    p_scratch = work[3]
    gdd = work[3]
    margins = work[4]
    values = work[5]
    z0 = np.empty(3 * g.shape[0])  # fresh arrays: LLVM knows they alias nothing, and vectorizes the products
    z = np.empty(2 * g.shape[0])
    integral_on, anti_windup, stroke_aware = mode_flags[0], mode_flags[1], mode_flags[2]
    period = ctl_f[0]
    for k in range(k0, n_steps):
        skip_to_command = resume and k == k0
        engaged = False
        coil = 0.0
        base = 0.0
        if not skip_to_command:
            # ---- plant outputs at t_k
            if linear:
                _linear_outputs(lin_x, pf, lin_c, lin_d, lin_index, meters_per_rad, out)
            else:
                # PlantSimulator.outputs (non-linear path): y, y_dot, y_ddot, s, X, motor angle, at stop,
                # stuck (written out, as the plant step below).
                i_m, i_x, i_s = index[0], index[1], index[2]
                ci = _set_index(pi)
                n_g = g.shape[0]
                # the total force f - D g' - K g, as PlantSimulator: (f - D g') - K g
                for i in range(n_g):
                    total[i] = b_in[i, 0] * pf[2] + b_in[i, 1] * pf[3] + b_in[i, 2] * pf[4]
                if options[2] and pi[2] == 0:
                    total[i_x] -= rig_f[3] * _sliding_direction(gd, i_x, pf)
                for i in range(n_g):
                    dg = 0.0
                    kg = 0.0
                    for j in range(n_g):
                        dg += damping[i, j] * gd[j]
                    for j in range(n_g):
                        kg += stiffness[i, j] * g[j]
                    total[i] = (total[i] - dg) - kg
                for i in range(n_g):
                    s = 0.0
                    for j in range(n_g):
                        s += acc_op[ci, i, j] * total[j]
                    gdd[i] = s
                deflection = 0.0
                velocity = 0.0
                acceleration = 0.0
                for i in range(n_modes):
                    deflection += phi_l[i] * g[i]
                for i in range(n_modes):
                    velocity += phi_l[i] * gd[i]
                for i in range(n_modes):
                    acceleration += phi_l[i] * gdd[i]
                out[0] = g[i_x] + deflection
                out[1] = gd[i_x] + velocity
                out[2] = gdd[i_x] + acceleration
                out[3] = g[i_s]
                out[4] = g[i_x]
                out[5] = g[i_m] / meters_per_rad
                out[6] = 1.0 if pi[0] != 0 else 0.0
                out[7] = 1.0 if pi[2] != 0 else 0.0
            tip_y, tip_v, tip_a, stroke, xb, motor = out[0], out[1], out[2], out[3], out[4], out[5]
            rec[k, 0], rec[k, 1], rec[k, 2], rec[k, 3] = tip_y, tip_v, stroke, xb
            rec[k, 6], rec[k, 7] = out[6], out[7]
            rec[k, 12] = np.nan
            if ideal:
                zm[0], zm[1], zm[2], zm[3] = tip_y, tip_v, stroke, xb
                engaged = True
            else:
                # ---- sensors
                stroke_reading = stroke + lvdt_noise[k]
                counts = np.floor(motor / rad_per_count + 1e-9)
                counts = min(max(counts, -COUNTS_LIMIT), COUNTS_LIMIT)
                slide_reading = (counts * rad_per_count) * meters_per_rad
                accel = (tip_a + sens_f[1]) + accel_noise[k]
                # ---- estimator: vision (exposed at t_k) first, then the accelerometer sample
                vision_z = np.nan
                has_vision = False
                if vis_flag[k] == 1:
                    vision_z = tip_y + vis_noise[k]
                    rec[k, 12] = vision_z
                    has_vision = abs(vision_z) <= est_f[11]
                good_accel = math.isfinite(accel) and abs(accel) <= est_f[10]
                if ei[0] == 0:
                    ef[0], ef[1], ef[2], ef[3], ef[4] = est_f[12], est_f[13], est_f[2], est_f[3], est_f[4]
                    ef[5] = accel if good_accel else 0.0
                    ei[0] = 1
                    if has_vision:
                        _fuse(ef, ei, vision_z, est_f, True)
                else:
                    u_held = ef[5]
                    y0, v0, p00, p01, p11 = ef[0], ef[1], ef[2], ef[3], ef[4]
                    dt = est_f[14]
                    ef[0] = y0 + dt * v0 + 0.5 * dt * dt * u_held
                    ef[1] = v0 + dt * u_held
                    ef[2] = p00 + 2.0 * dt * p01 + dt * dt * p11 + est_f[15]
                    ef[3] = p01 + dt * p11 + est_f[16]
                    ef[4] = p11 + est_f[17]
                    if good_accel:
                        ef[5] = accel
                    if has_vision:
                        _fuse(ef, ei, vision_z, est_f, False)
                    if not math.isfinite(ef[0] + ef[1] + ef[2] + ef[3] + ef[4]):
                        return UNSUPPORTED, k
                    if not (ef[2] > 0 and ef[4] > 0 and ef[2] * ef[4] >= ef[3] * ef[3]):
                        return UNSUPPORTED, k
                rec[k, 8], rec[k, 9] = ef[0], ef[1]
                zm[0], zm[1], zm[2], zm[3] = ef[0], ef[1], stroke_reading, slide_reading
                # ---- engage gate
                if ci_state[0] == 0:
                    p = ef[2]
                    if math.isfinite(p) and p >= 0:
                        if math.sqrt(p) <= ctl_f[1]:
                            ci_state[0] = 1
                engaged = ci_state[0] != 0
            # ---- observer correction
            p_out = ctl_c.shape[0]
            for r in range(p_out):
                predicted = 0.0
                for j in range(n_x):
                    predicted += ctl_c[r, j] * prior[j]
                scratch[r] = zm[meas_map[r]] - predicted
            for i in range(n_x):
                corr = 0.0
                for r in range(p_out):
                    corr += ctl_l[i, r] * scratch[r]
                post[i] = prior[i] + corr
            if not engaged:
                rec[k, 13] = 1.0
                for i in range(n_u):
                    u[i] = 0.0
                rec[k, 4], rec[k, 5], rec[k, 10], rec[k, 11] = 0.0, 0.0, 0.0, 0.0
                for i in range(n_x):
                    if not math.isfinite(post[i]):
                        return UNSUPPORTED, k
            else:
                rec[k, 13] = 0.0
                # ---- command: u_ff - K (x - x_ref) - K_I x_I
                for i in range(n_x):
                    dx[i] = post[i] - x_ref[k, i] if ref_on[k] else post[i]
                for c in range(n_u):
                    s = 0.0
                    for j in range(n_x):
                        s += (-k_state[c, j]) * dx[j]
                    if integral_on:
                        s = s - k_int[c] * cf[0]
                    if ref_on[k]:
                        s = s + u_ff[k, c]
                    u[c] = s
                if stroke_aware:
                    # slack = h0 - F x_aug (- the feed-forward rows); all >= 0: v = 0 (the LQR).
                    for i in range(n_x):
                        mpc_x[i] = dx[i]
                    mpc_x[n_x] = cf[0]
                    n_rows = mpc_h0.shape[0]
                    n_stroke = mpc_n_stroke
                    feasible = True
                    for r in range(n_rows):
                        s = 0.0
                        for j in range(n_x + 1):
                            s += mpc_f[r, j] * mpc_x[j]
                        slack = mpc_h0[r] - s
                        if ref_on[k] and r >= 2 * n_stroke:
                            q = r - 2 * n_stroke
                            half = (n_rows - 2 * n_stroke) // 2
                            if q < half:
                                slack = slack - u_ff[k, q % n_u]
                            else:
                                slack = slack + u_ff[k, (q - half) % n_u]
                        # Within round-off of a constraint, the reference's own numpy check decides
                        # (NEED_SOLVE: StrokeAwareMpc.correction computes it again and may return v = 0).
                        if not slack > SLACK_MARGIN * abs(mpc_h0[r]):
                            feasible = False
                            break
                    if not feasible:
                        for c in range(n_u):
                            res_u[c] = u[c]
                        return NEED_SOLVE, k
        if skip_to_command:
            engaged = True
            for c in range(n_u):
                u[c] = res_u[c] + v_in[c]
            for i in range(n_x):
                dx[i] = post[i] - x_ref[k, i] if ref_on[k] else post[i]
        if engaged:
            finite = True
            for c in range(n_u):
                if not math.isfinite(u[c]):
                    finite = False
            for i in range(n_x):
                if not math.isfinite(post[i]):
                    finite = False
            if not finite:
                return UNSUPPORTED, k
            any_saturated = False
            for c in range(n_u):
                if abs(u[c]) > limits[c]:
                    any_saturated = True
            if integral_on:
                error = 0.0
                for j in range(n_x):
                    error += tip_row[j] * post[j]
                if ref_on[k]:
                    error = error - ref_pos[k]
                increment = period * error
                held = False
                if anti_windup and any_saturated:
                    for c in range(n_u):
                        push = -k_int[c] * increment
                        if abs(u[c]) > limits[c] and np.sign(push) == np.sign(u[c]) and push != 0:
                            held = True
                if not held:
                    cf[0] = cf[0] + increment
            coil = 0.0
            base = 0.0
            coil_demand = 0.0
            base_demand = 0.0
            for c in range(n_u):
                clipped = min(max(u[c], -limits[c]), limits[c])
                if inputs_map[c] == 0:
                    coil, coil_demand = clipped, u[c]
                else:
                    base, base_demand = clipped, u[c]
                scratch[c] = clipped
            rec[k, 4], rec[k, 5], rec[k, 10], rec[k, 11] = coil, base, coil_demand, base_demand
        else:
            for c in range(n_u):
                scratch[c] = 0.0
            coil = 0.0
            base = 0.0
        # ---- observer prediction with the applied (clipped) command
        for i in range(n_x):
            s = 0.0
            for j in range(n_x):
                s += ctl_a[i, j] * post[j]
            bu = 0.0
            for c in range(n_u):
                bu += ctl_b[i, c] * scratch[c]
            prior[i] = s + bu
        for i in range(n_x):
            post[i] = prior[i]
        # ---- plant step [t_k, t_k+1) (none after the last record, as the stepper stops there)
        if k < n_steps - 1:
            if abs(coil) > 1e3 or abs(base) > 1e3:
                return UNSUPPORTED, k  # the stepper would reject the command (MAX_COMMAND_V)
            if linear:
                _linear_step(coil, base, force[k], lin_x, pf, lin_a, lin_b, work[11])
            else:
                # PlantSimulator.step on the non-linear path (saturation, dead zone, sub-steps with
                # events), written out here rather than called: each array argument of a call, inlined
                # or not, costs numba an atomic reference-count pair per step (15 % of the kernel).
                # The sub-step ends inside a run are screened with _screen (the rows of the state
                # that the event rules read, exact; the constraint forces to within a stated bound);
                # the whole state is computed only at the end of the run, and where the screen cannot
                # decide. Every change of the constraint state is logged in ``events`` as (step k,
                # sub-steps done in the step when it happened, _event_code after it): a release at
                # the start of a run of sub-steps, an impact or a stick at its end.
                force_k = force[k]
                saturation, dead_zone, friction, backlash_on, end_stops = (
                    options[0], options[1], options[2], options[3], options[4])
                coil_limit, base_limit, dz, coulomb, breakaway, stroke_limit, backlash = (
                    rig_f[0], rig_f[1], rig_f[2], rig_f[3], rig_f[4], rig_f[5], rig_f[6])
                i_m, i_x, i_s = index[0], index[1], index[2]
                vm, vb = coil, base
                if saturation:
                    vm = min(max(vm, -coil_limit), coil_limit)
                    vb = min(max(vb, -base_limit), base_limit)
                if dead_zone:
                    vb = 0.0 if abs(vb) <= dz else vb - math.copysign(dz, vb)
                pf[2], pf[3], pf[4] = vm, vb, force_k
                n_g = g.shape[0]
                n2 = 2 * n_g
                done = 0
                while done < n_sub:
                    m = n_sub - done
                    code_before = _event_code(pi)
                    if pi[0] != 0 or pi[1] != 0 or pi[2] != 0:
                        # PlantSimulator._release_constraints; the total force as in the outputs above
                        # (twice on purpose: one helper for both, with its 8 array arguments, cost 12-15 %
                        # of the kernel, measured)
                        for _ in range(4):
                            rci = _set_index(pi)
                            for i in range(n_g):
                                total[i] = b_in[i, 0] * pf[2] + b_in[i, 1] * pf[3] + b_in[i, 2] * pf[4]
                            if friction and pi[2] == 0:
                                total[i_x] -= coulomb * _sliding_direction(gd, i_x, pf)
                            for i in range(n_g):
                                dg = 0.0
                                kg = 0.0
                                for j in range(n_g):
                                    dg += damping[i, j] * gd[j]
                                for j in range(n_g):
                                    kg += stiffness[i, j] * g[j]
                                total[i] = (total[i] - dg) - kg
                            changed = False
                            stop_lam = 0.0
                            contact_lam = 0.0
                            stuck_lam = 0.0
                            has_stop = False
                            has_contact = False
                            has_stuck = False
                            for r in range(n_c[rci]):
                                lam = 0.0
                                for j in range(n_g):
                                    lam += lam_op[rci, r, j] * total[j]
                                kind = kinds[rci, r]
                                if kind == KIND_STOP:
                                    stop_lam, has_stop = lam, True
                                elif kind == KIND_CONTACT:
                                    contact_lam, has_contact = lam, True
                                elif kind == KIND_STUCK:
                                    stuck_lam, has_stuck = lam, True
                            if has_stop and stop_lam * pi[0] > 0:
                                pi[0] = 0
                                changed = True
                            if has_contact and contact_lam * pi[1] > 0:
                                pi[1] = 0
                                changed = True
                            if has_stuck and abs(stuck_lam) > breakaway:
                                pi[2] = 0
                                pf[1] = -math.copysign(1.0, stuck_lam)
                                changed = True
                            if not changed:
                                break
                    code_released = _event_code(pi)
                    if code_released != code_before:
                        _log_event(events, n_events, k, done, code_released)
                    ci = _set_index(pi)
                    _targets(ci, pi, pf, kinds, n_c, stroke_limit, backlash, targets)
                    _applied_forces(b_in, pf, pi, gd, i_x, friction, coulomb, forces)
                    has_sd = friction and pi[2] == 0
                    sd = _sliding_direction(gd, i_x, pf) if has_sd else 0.0
                    for j in range(n_g):
                        z0[j] = g[j]
                        z0[n_g + j] = gd[j]
                        z0[n2 + j] = forces[j]
                    taken = m
                    z_blk = -1  # the sub-step whose state z holds
                    if m > 1:
                        _screen_margins(ci, z0, check_coef, check_kind, n_sub, margins)
                    for blk in range(m - 1):
                        # _first_change at this sub-step end
                        change, certain = _screen(ci, blk, z0, check_coef, check_kind, margins, values, kinds, pi, pf, end_stops,
                                                  backlash_on, has_sd, sd, stroke_limit, backlash, breakaway)
                        if not certain:
                            _zoh_block(ci, blk, z0, powers_t, drives_t, n_g, z)
                            z_blk = blk
                            change = _constraint_change(ci, z, forces, n_g, pi, lam_state, lam_op, kinds, n_c, breakaway)
                        if change:
                            taken = blk + 1
                            break
                    if z_blk != taken - 1:
                        _zoh_block(ci, taken - 1, z0, powers_t, drives_t, n_g, z)
                    for j in range(n_g):
                        g[j] = z[j]
                        gd[j] = z[n_g + j]
                    _snap(ci, g, gd, targets, fixed, snap_info, i_m, i_x)
                    # _handle_events
                    impact = False
                    if end_stops and pi[0] == 0:
                        s = g[i_s]
                        if abs(s) > stroke_limit + EVENT_TOLERANCE_M:
                            pi[0] = 1 if s > 0 else -1
                            impact = True
                    if backlash_on and pi[1] == 0:
                        gap = g[i_m] - g[i_x]
                        if abs(gap) > 0.5 * backlash + EVENT_TOLERANCE_M:
                            pi[1] = 1 if gap > 0 else -1
                            impact = True
                            pi[2] = 0
                    stick = False
                    if has_sd and pi[2] == 0:
                        if gd[i_x] * sd <= 0.0:
                            stick = True
                    if stick:
                        pi[2] = 1
                        pf[0] = g[i_x]
                    if impact or stick:
                        if pi[2] != 0:
                            pf[0] = g[i_x]
                        ci = _set_index(pi)
                        _targets(ci, pi, pf, kinds, n_c, stroke_limit, backlash, targets)
                        _project(ci, g, targets, True, a_mat, impulse_op, n_c, p_scratch)
                        _project(ci, gd, targets, False, a_mat, impulse_op, n_c, p_scratch)
                        if pi[2] != 0:
                            pf[0] = g[i_x]
                            _targets(ci, pi, pf, kinds, n_c, stroke_limit, backlash, targets)
                        _snap(ci, g, gd, targets, fixed, snap_info, i_m, i_x)
                    code_after = _event_code(pi)
                    if code_after != code_released:
                        _log_event(events, n_events, k, done + taken, code_after)
                    done += taken
    return DONE, n_steps


@njit(cache=True)
def bare_bound(n_steps, n_sub, phi_t, gamma_t, forces, kalman, gain, z0):
    """The bare arithmetic bound: a closed loop with ``n_sub`` exact ZOH sub-steps per step, a
    two-state Kalman update and a gain row, and no events (docs/benchmarks.md, "The sweeps").

    phi_t, gamma_t : (2 n_g, 2 n_g), (n_g, 2 n_g): one sub-step's transition, transposed.
    Returns a checksum (so the work cannot be optimized away).
    """
    n2 = phi_t.shape[0]
    n_g = gamma_t.shape[0]
    z = z0.copy()
    nz = np.zeros(n2)
    f = forces.copy()
    y, v, p00, p01, p11 = 0.0, 0.0, 1e-6, 0.0, 1e-4
    checksum = 0.0
    for _k in range(n_steps):
        # estimator: propagate and fuse one position
        dt = kalman[0]
        y = y + dt * v
        p00 = p00 + 2.0 * dt * p01 + dt * dt * p11 + kalman[1]
        p01 = p01 + dt * p11
        p11 = p11 + kalman[2]
        innovation = z[0] - y
        s = p00 + kalman[3]
        g0 = p00 / s
        g1 = p01 / s
        y = y + g0 * innovation
        v = v + g1 * innovation
        p00 = (1.0 - g0) * p00
        p01 = (1.0 - g0) * p01
        p11 = p11 - g1 * p01
        # controller: a gain row on the state and the estimate
        u = -gain[0] * y - gain[1] * v
        for j in range(n2):
            u -= gain[2 + j] * z[j]
        f[0] = u
        for _ in range(n_sub):
            for i in range(n2):
                nz[i] = 0.0
            for j in range(n2):
                zj = z[j]
                for i in range(n2):
                    nz[i] += phi_t[j, i] * zj
            for j in range(n_g):
                fj = f[j]
                for i in range(n2):
                    nz[i] += gamma_t[j, i] * fj
            for i in range(n2):
                z[i] = nz[i]
        checksum += z[0]
    return checksum
