"""Linear model: closed forms of Eqs. 9, 11, 20 (corrected), Newton-Euler check, ZOH."""

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim.beam import solve_modes
from mmam_plant_sim.model import (
    actuator_natural_frequency,
    build_linear_model,
    build_reaction_ignored_model,
    discretize,
    frequency_response,
    transfer_function,
)

RIG = load_rig_parameters()
FREQS = np.array([0.3, 1.1, 2.7, 4.4, 9.0, 23.0, 61.0, 150.0])
S = 2j * np.pi * FREQS


def beam_tip_accelerance(rig, n):
    """q(s)/p(s) of Eq. 9 (with modal damping): tip acceleration per tip force, base fixed."""
    modes = solve_modes(rig, n)
    return sum(modes.phi_L[i] ** 2 * S**2 / (S**2 + 2 * rig.modal_damping * modes.omega[i] * S + modes.omega[i] ** 2)
               for i in range(n))


def test_state_input_output_names():
    model = build_linear_model(RIG, 2)
    assert model.state_names == ("q1", "q1_dot", "q2", "q2_dot", "X", "X_dot", "s", "s_dot")
    assert model.input_names == ("V_m", "V_b", "F_ext")
    assert model.output_names == ("y", "y_dot", "s", "X", "y_ddot")
    assert model.dt is None
    held = build_linear_model(RIG, 2, hold_base=True, clamp_proof_mass=True)
    assert held.state_names == ("q1", "q1_dot", "q2", "q2_dot")
    assert np.all(held.B[:, 1] == 0) and np.all(held.C[2] == 0) and np.all(held.C[3] == 0)


@pytest.mark.parametrize("zeta", [0.0, 0.02])
def test_coil_to_tip_acceleration_is_eq9_corrected(zeta):
    """Eq. 9 with Kt1 where the paper prints Ke1: -Kt1/R1 q s^2 / (p (s^2 + Z/m_c) + q Z)."""
    rig = RIG.replace(modal_damping=zeta)
    h = beam_tip_accelerance(rig, 3)  # q/p
    z = (rig.Kt1 * rig.Ke1 / rig.R1 + rig.B1) * S + rig.K1
    closed = -(rig.Kt1 / rig.R1) * h * S**2 / (S**2 + z / rig.m_c + z * h)
    model = build_linear_model(rig, 3, hold_base=True)
    np.testing.assert_allclose(frequency_response(model, "V_m", "y_ddot", FREQS), closed, rtol=1e-9)


def test_full_model_matches_newton_euler_equations():
    """Independent derivation: Eq. 7 (with the tip mass in the bracket), the proof mass,
    and Eq. 10 with the clamp shear written as the rate of momentum of beam + actuator."""
    rig = RIG
    n = 3
    modes = solve_modes(rig, n)
    n_over_r = rig.N / rig.r
    c_x = (rig.B2 + rig.Kt2 * rig.Ke2 / rig.R2) * n_over_r**2
    c_s = rig.B1 + rig.Kt1 * rig.Ke1 / rig.R1
    model = build_linear_model(rig, n)
    for j_in, u_gain in ((0, np.array([rig.Kt1 / rig.R1, 0.0])), (1, np.array([0.0, n_over_r * rig.Kt2 / rig.R2]))):
        for k, s in enumerate(S):
            # unknowns [q_1..q_n, X, s_stroke]; forcing u_m (coil force), u_b (motor force)
            a = np.zeros((n + 2, n + 2), dtype=complex)
            rhs = np.zeros(n + 2, dtype=complex)
            spring = c_s * s + rig.K1  # force of flexure + back-EMF pulling tip and proof mass
            for i in range(n):  # Eq. 7: q'' + 2 z w q' + w^2 q = phi_L f - Gamma X''
                a[i, i] = s**2 + 2 * rig.modal_damping * modes.omega[i] * s + modes.omega[i] ** 2
                a[i, n] = modes.participation[i] * s**2
                a[i, n + 1] = -modes.phi_L[i] * spring  # f = spring*stroke - u_m on the tip
                rhs[i] = -modes.phi_L[i] * u_gain[0]
            # proof mass: m_c (X + w_L + s)'' = u_m - spring*stroke
            a[n + 1, :n] = rig.m_c * s**2 * modes.phi_L
            a[n + 1, n] = rig.m_c * s**2
            a[n + 1, n + 1] = rig.m_c * s**2 + spring
            rhs[n + 1] = u_gain[0]
            # slide: m_s X'' + c_x X' = u_b - (d/dt momentum of beam, tip mass, proof mass)
            a[n, n] = rig.slide_equivalent_mass * s**2 + c_x * s + (rig.m * rig.L + rig.M + rig.m_c) * s**2
            a[n, :n] = s**2 * (modes.participation + rig.m_c * modes.phi_L)
            a[n, n + 1] = rig.m_c * s**2
            rhs[n] = u_gain[1]
            sol = np.linalg.solve(a, rhs)
            tip_accel = s**2 * (sol[n] + modes.phi_L @ sol[:n])
            name = ("V_m", "V_b")[j_in]
            np.testing.assert_allclose(frequency_response(model, name, "X", FREQS[k : k + 1])[0], sol[n], rtol=1e-8)
            np.testing.assert_allclose(frequency_response(model, name, "y_ddot", FREQS[k : k + 1])[0], tip_accel, rtol=1e-8)
            np.testing.assert_allclose(frequency_response(model, name, "s", FREQS[k : k + 1])[0], sol[n + 1], rtol=1e-8)


def test_reaction_ignored_slide_is_eq11_without_the_beam_term():
    """Eq. 11 with q_1 = 0: X/V_b = (N/r) Kt2/R2 / (s (m s + c_x)), m the rigid total mass."""
    n_over_r = RIG.N / RIG.r
    total = RIG.slide_equivalent_mass + RIG.m * RIG.L + RIG.M + RIG.m_c
    c_x = (RIG.B2 + RIG.Kt2 * RIG.Ke2 / RIG.R2) * n_over_r**2
    closed = n_over_r * RIG.Kt2 / RIG.R2 / (S * (total * S + c_x))
    model = build_reaction_ignored_model(RIG, 3)
    np.testing.assert_allclose(frequency_response(model, "V_b", "X", FREQS), closed, rtol=1e-10)
    # the tip then follows Eq. 7 with a prescribed X'': tip accel -> X'' at low frequency
    low = frequency_response(model, "V_b", "y_ddot", [0.01])[0] / (-(2 * np.pi * 0.01) ** 2 * closed[0] * 0 + 1)
    x_ddot = (2j * np.pi * 0.01) ** 2 * frequency_response(model, "V_b", "X", [0.01])[0]
    assert low == pytest.approx(x_ddot, rel=1e-3)
    # and the coupled model tends to the rigid one at low frequency (the beam is stiff there)
    full = build_linear_model(RIG, 3)
    assert frequency_response(full, "V_b", "X", [0.01])[0] == pytest.approx(
        frequency_response(model, "V_b", "X", [0.01])[0], rel=1e-3)


def test_transfer_function_matches_state_space():
    model = build_linear_model(RIG, 2)
    tf = transfer_function(model, "V_b", "X")
    np.testing.assert_allclose(tf(S), frequency_response(model, "V_b", "X", FREQS), rtol=1e-6)
    # Eq. 11's structure: one free integrator (X has no stiffness), relative degree 2
    den = np.trim_zeros(tf.den[0][0] / tf.den[0][0][0], "f")
    assert abs(den[-1]) < 1e-9 * abs(den[-2])
    high = frequency_response(model, "V_b", "X", [1e5, 2e5])
    assert abs(high[1] / high[0]) == pytest.approx(0.25, rel=1e-3)


def test_actuator_on_a_rigid_fixed_tip_is_eq20_corrected():
    """Eq. 20 with C1 K1 / m_c in the denominator (the paper prints C1 Kt1 / m_c)."""
    stiff = RIG.replace(E=RIG.E * 1e8)  # beam ~rigid: the tip stays put
    model = build_linear_model(stiff, 1, hold_base=True)
    omega_hand = math.sqrt(RIG.K1 / RIG.m_c)
    zeta_hand = (RIG.B1 + RIG.Kt1 * RIG.Ke1 / RIG.R1) / (2 * math.sqrt(RIG.K1 * RIG.m_c))
    f_hz, zeta = actuator_natural_frequency(RIG)
    assert f_hz == pytest.approx(omega_hand / (2 * math.pi), rel=1e-12)
    assert zeta == pytest.approx(zeta_hand, rel=1e-12)
    poles = np.linalg.eigvals(model.A)
    slow = poles[np.abs(poles) < 10 * omega_hand]
    assert np.abs(slow).max() == pytest.approx(omega_hand, rel=1e-4)
    assert -slow.real.max() / np.abs(slow).max() == pytest.approx(zeta_hand, rel=1e-4)
    dc_stroke = frequency_response(model, "V_m", "s", [0.0])[0]
    assert dc_stroke.real == pytest.approx(RIG.Kt1 / (RIG.R1 * RIG.K1), rel=1e-6)


def test_static_tip_deflection_under_tip_force():
    """y/F at DC with the slide and proof mass held -> L^3 / (3 EI) as modes are added."""
    exact = RIG.L**3 / (3 * RIG.EI)
    errors = []
    for n in (1, 2, 4, 8):
        model = build_linear_model(RIG, n, hold_base=True, clamp_proof_mass=True)
        static = frequency_response(model, "F_ext", "y", [0.0])[0].real
        errors.append(1 - static / exact)
    assert all(e > 0 for e in errors) and np.all(np.diff(errors) < 0) and errors[-1] < 2e-4
    # same static value without the tip mass: M only changes the dynamics
    no_tip = build_linear_model(RIG.replace(M=0.0), 8, hold_base=True, clamp_proof_mass=True)
    assert frequency_response(no_tip, "F_ext", "y", [0.0])[0].real == pytest.approx(exact, rel=2e-4)


def test_discretize_is_exact_zoh():
    model = build_linear_model(RIG, 3)
    d = discretize(model, 2e-3)
    ref = cont2discrete((model.A, model.B, model.C, model.D), 2e-3, method="zoh")
    np.testing.assert_allclose(d.A, ref[0], atol=1e-12)
    np.testing.assert_allclose(d.B, ref[1], atol=1e-12 * np.abs(ref[1]).max())
    assert d.dt == 2e-3 and d.state_names == model.state_names
    with pytest.raises(ValueError, match="already discrete"):
        discretize(d, 2e-3)
    for bad in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt"):
            discretize(model, bad)


def test_bad_names_and_frequencies():
    model = build_linear_model(RIG, 2)
    with pytest.raises(ValueError, match="input_name"):
        transfer_function(model, "V_x", "X")
    with pytest.raises(ValueError, match="output_name"):
        frequency_response(model, "V_b", "Z", [1.0])
    with pytest.raises(ValueError, match="freqs_hz"):
        frequency_response(model, "V_b", "X", [np.nan])


def test_base_transfer_functions_are_eqs11_12_corrected():
    """With a negligible proof mass, the corrected closed forms of Eqs. 11 and 12:
    X/V_b = (N/r) Kt2/R2 / (s (m_s s + c_x) + s^2 M_dyn),  M_dyn = mL + M - sum Gamma_i^2 s^2 / D_i,
    y''/V_b = s^2 X/V_b (1 - sum phi_i(L) Gamma_i s^2 / D_i),  D_i = s^2 + 2 zeta w_i s + w_i^2."""
    rig = RIG.replace(m_c=1e-12)
    modes = solve_modes(rig, 3)
    d = [S**2 + 2 * rig.modal_damping * w * S + w**2 for w in modes.omega]
    m_dyn = rig.m * rig.L + rig.M - sum(g**2 * S**2 / di for g, di in zip(modes.participation, d))
    n_over_r = rig.N / rig.r
    c_x = (rig.B2 + rig.Kt2 * rig.Ke2 / rig.R2) * n_over_r**2
    x_closed = n_over_r * rig.Kt2 / rig.R2 / (S * (rig.slide_equivalent_mass * S + c_x) + S**2 * m_dyn)
    transmissibility = 1 - sum(p * g * S**2 / di for p, g, di in zip(modes.phi_L, modes.participation, d))
    model = build_linear_model(rig, 3)
    np.testing.assert_allclose(frequency_response(model, "V_b", "X", FREQS), x_closed, rtol=1e-7)
    np.testing.assert_allclose(frequency_response(model, "V_b", "y_ddot", FREQS), S**2 * x_closed * transmissibility,
                               rtol=1e-7)
