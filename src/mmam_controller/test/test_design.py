"""LQR design: gains against independent solvers, and the validation rejections."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from mmam_common.rig.units import INCH_M
from mmam_controller.design import (
    DesignError,
    LqrWeights,
    augment_with_integral,
    design_controller_gain,
    paper_weights,
    solve_lqr,
    validate_lqr_problem,
)


def random_problem(rng, n=5, m=2):
    a = rng.normal(size=(n, n))
    a *= 1.3 / np.max(np.abs(np.linalg.eigvals(a)))  # open loop unstable
    b = rng.normal(size=(n, m))
    g = rng.normal(size=(n, n))
    q = g @ g.T + 0.1 * np.eye(n)
    h = rng.normal(size=(m, m))
    r = h @ h.T + 0.5 * np.eye(m)
    return a, b, q, r


def riccati_iteration(a, b, q, r, iterations=20000):
    s = q.copy()
    for _ in range(iterations):
        gram = r + b.T @ s @ b
        s_next = a.T @ s @ a - a.T @ s @ b @ np.linalg.solve(gram, b.T @ s @ a) + q
        if np.allclose(s_next, s, rtol=1e-13, atol=1e-13):
            break
        s = s_next
    return s_next


def test_gain_matches_scipy_control_and_iteration(rng):
    a, b, q, r = random_problem(rng)
    design = solve_lqr(a, b, q, r)
    s_ref = scipy.linalg.solve_discrete_are(a, b, q, r)
    k_ref = np.linalg.inv(r + b.T @ s_ref @ b) @ b.T @ s_ref @ a
    np.testing.assert_allclose(design.K, k_ref, rtol=1e-8, atol=1e-10)
    k_ctrl, s_ctrl, _ = control.dlqr(a, b, q, r)
    np.testing.assert_allclose(design.K, k_ctrl, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(design.S, s_ctrl, rtol=1e-7, atol=1e-9)
    s_iter = riccati_iteration(a, b, q, r)
    np.testing.assert_allclose(design.S, s_iter, rtol=1e-6, atol=1e-8)


def test_solution_satisfies_corrected_riccati_equation(rng):
    a, b, q, r = random_problem(rng, n=4, m=1)
    design = solve_lqr(a, b, q, r)
    s = design.S
    # Corrected Eq. 32: 0 = A'SA - S - A'SB (R + B'SB)^-1 B'SA + Q
    residual = a.T @ s @ a - s - a.T @ s @ b @ np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a) + q
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(s))
    eig = np.linalg.eigvals(a - b @ design.K)
    assert design.spectral_radius == pytest.approx(np.max(np.abs(eig)))
    assert design.spectral_radius < 1.0


def test_chain_gain_matches_control_dlqr(chain_plant):
    weights = LqrWeights(q1=1.0, q2=0.0, q3=1.0, q4=0.0, r1=1.0, r2=1e-3, units="si")
    gain = design_controller_gain(chain_plant, "base", weights)
    cw = chain_plant.C[:2]
    q = cw.T @ cw
    k_ctrl, _, _ = control.dlqr(chain_plant.A, chain_plant.B, q, np.array([[1e-3]]))
    np.testing.assert_allclose(gain.K_state, k_ctrl, rtol=1e-7, atol=1e-9)
    assert gain.K_integral is None


def test_integral_mode_augments_with_forward_euler_integral(chain_plant):
    aug = augment_with_integral(chain_plant)
    assert aug.A.shape == (5, 5)
    np.testing.assert_allclose(aug.A[4, :4], chain_plant.dt * chain_plant.output_row("y"))
    assert aug.A[4, 4] == 1.0
    np.testing.assert_allclose(aug.B[4], 0.0)
    gain = design_controller_gain(chain_plant, "base_integral", paper_weights("base_integral"))
    assert gain.K_integral.shape == (1,)
    # The integral of y must push back on y: V_b > 0 moves the tip forward, so K_I > 0.
    assert gain.K_integral[0] > 0
    assert gain.lqr.spectral_radius < 1.0


def test_paper_units_equal_si_weights_scaled_by_inch(chain_plant):
    weights = paper_weights("base_integral")
    assert weights.units == "paper"
    paper = design_controller_gain(chain_plant, "base_integral", weights)
    scale = 1.0 / INCH_M**2
    si_weights = weights.replace(q1=weights.q1 * scale, q3=weights.q3 * scale, q4=weights.q4 * scale, units="si")
    si = design_controller_gain(chain_plant, "base_integral", si_weights)
    np.testing.assert_allclose(paper.lqr.K, si.lqr.K, rtol=1e-9)
    assert (paper.weight_units, si.weight_units) == ("paper", "si")
    other = design_controller_gain(chain_plant, "base_integral", weights.replace(units="si"))
    assert not np.allclose(paper.lqr.K, other.lqr.K, rtol=1e-3)
    assert weights.as_dict() == {"q1": weights.q1, "q2": weights.q2, "q3": weights.q3, "q4": weights.q4,
                                 "r1": weights.r1, "r2": weights.r2}  # the numbers only (output keys)
    with pytest.raises(DesignError, match="weight_units: 'mm' is not one of paper, si"):
        weights.replace(units="mm")


def test_the_old_weight_units_argument_still_works_with_a_warning(chain_plant):
    weights = paper_weights("base_integral")
    with pytest.warns(DeprecationWarning, match="design_controller_gain: the weight_units argument is deprecated"):
        old = design_controller_gain(chain_plant, "base_integral", weights, weight_units="si")
    new = design_controller_gain(chain_plant, "base_integral", weights.replace(units="si"))
    np.testing.assert_array_equal(old.lqr.K, new.lqr.K)
    assert old.weights == new.weights


def _double_integrator():
    a = np.array([[1.0, 0.002], [0.0, 1.0]])
    b = np.array([[0.0], [0.002]])
    return a, b


def test_python_control_accepts_what_we_reject():
    a, b = _double_integrator()
    indefinite_q = np.diag([1.0, -0.5])
    control.dlqr(a, b, indefinite_q, np.eye(1))  # no complaint from python-control
    control.dlqr(a, b, np.eye(2), np.zeros((1, 1)))
    with pytest.raises(DesignError, match=r"Q: must be positive semidefinite"):
        solve_lqr(a, b, indefinite_q, np.eye(1))
    with pytest.raises(DesignError, match=r"R: must be positive definite"):
        solve_lqr(a, b, np.eye(2), np.zeros((1, 1)))


@pytest.mark.parametrize(
    "r, match",
    [
        (np.array([[-1.0]]), r"R: must be positive definite"),
        (np.array([[0.0]]), r"R: must be positive definite"),
        (np.array([[np.nan]]), r"R: has non-finite entries"),
        (np.eye(2), r"R: must be 1x1"),
    ],
)
def test_rejects_bad_r(r, match):
    a, b = _double_integrator()
    with pytest.raises(DesignError, match=match):
        solve_lqr(a, b, np.eye(2), r)


@pytest.mark.parametrize(
    "q, match",
    [
        (np.diag([1.0, -1e-3]), r"Q: must be positive semidefinite"),
        (np.array([[1.0, 2.0], [0.0, 1.0]]), r"Q: must be symmetric"),
        (np.array([[1.0, np.inf], [np.inf, 1.0]]), r"Q: has non-finite entries"),
        (np.eye(3), r"Q: must be 2x2"),
    ],
)
def test_rejects_bad_q(q, match):
    a, b = _double_integrator()
    with pytest.raises(DesignError, match=match):
        solve_lqr(a, b, q, np.eye(1))


def test_rejects_bad_shapes_and_non_finite_model():
    a, b = _double_integrator()
    with pytest.raises(DesignError, match=r"A: must be square"):
        solve_lqr(np.ones((2, 3)), b, np.eye(2), np.eye(1))
    with pytest.raises(DesignError, match=r"B: must have 2 rows"):
        solve_lqr(a, np.ones((3, 1)), np.eye(2), np.eye(1))
    bad = a.copy()
    bad[0, 0] = np.nan
    with pytest.raises(DesignError, match=r"A: has non-finite entries"):
        solve_lqr(bad, b, np.eye(2), np.eye(1))


def test_rejects_unstabilizable():
    # An unstable mode (1.01) that no input reaches.
    a = np.diag([1.01, 0.5])
    b = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match=r"not stabilizable.*1\.01"):
        validate_lqr_problem(a, b, np.eye(2), np.eye(1))


def test_rejects_undetectable():
    # The marginal integrator is invisible to the cost: J is minimised by never moving it.
    a, b = _double_integrator()
    q = np.diag([0.0, 1.0])
    with pytest.raises(DesignError, match=r"not detectable"):
        solve_lqr(a, b, q, np.eye(1))


def test_uncontrollable_but_stable_mode_is_accepted():
    a = np.diag([0.9, 1.2])
    b = np.array([[0.0], [1.0]])
    design = solve_lqr(a, b, np.eye(2), np.eye(1))
    assert design.spectral_radius == pytest.approx(0.9)


def test_weights_reject_bad_values():
    with pytest.raises(DesignError, match=r"r1: input weight 0.0 must be > 0"):
        LqrWeights(r1=0.0)
    with pytest.raises(DesignError, match=r"q2: state weight -1.0 must be >= 0"):
        LqrWeights(q2=-1.0)
    with pytest.raises(DesignError, match=r"q1: value nan is not finite"):
        LqrWeights(q1=float("nan"))
    with pytest.raises(DesignError, match=r"mode: 'both' is not one of"):
        paper_weights("both")


@pytest.mark.parametrize(
    "mode, n_states, inputs, outputs",
    [
        ("mmam", 8, ("V_m", "V_b"), ("y", "y_dot", "s", "X")),
        ("base", 6, ("V_b",), ("y", "y_dot", "X")),
        ("base_integral", 6, ("V_b",), ("y", "y_dot", "X")),
    ],
)
def test_rig_design_model_of_eq_29_and_paper_gains(mode, n_states, inputs, outputs):
    from mmam_common.rig.params import load_rig_parameters
    from mmam_controller.controller import design_plant_for_mode

    plant = design_plant_for_mode(load_rig_parameters(), mode)
    # Eq. 29: two modes (q1, q1_dot, q2, q2_dot), the slide, and the stroke when the proof
    # mass is free; discretised at 2 ms.
    assert plant.n_states == n_states and plant.dt == 0.002
    assert plant.input_names == inputs and plant.output_names == outputs
    gain = design_controller_gain(plant, mode, paper_weights(mode))
    model = augment_with_integral(plant) if mode != "base" else plant
    assert gain.lqr.K.shape == (len(inputs), model.n_states)
    # Eq. 33/34 built here independently: Q = C_w' diag(q1, q3, q2, q4) C_w / inch^2 (paper
    # units), R = diag(r1, r2) (base modes: r2), then solved by python-control's dlqr.
    w = paper_weights(mode)
    n = model.n_states

    def row(name):
        full = np.zeros(n)
        full[:plant.n_states] = plant.output_row(name)
        return full

    rows, diag = [row("y"), row("y_dot")], [w.q1, w.q3]
    if mode == "mmam":
        rows.append(row("s"))
        diag.append(w.q2)
    if mode != "base":
        rows.append(np.eye(n)[-1])
        diag.append(w.q4)
    c_w = np.array(rows)
    q = c_w.T @ np.diag(diag) @ c_w / INCH_M**2
    r = np.diag([w.r1, w.r2]) if mode == "mmam" else np.array([[w.r2]])
    k_ctrl, _, _ = control.dlqr(model.A, model.B, q, r)
    np.testing.assert_allclose(gain.lqr.K, k_ctrl, rtol=1e-6, atol=1e-9 * np.max(np.abs(k_ctrl)))
    assert gain.lqr.spectral_radius < 1.0
