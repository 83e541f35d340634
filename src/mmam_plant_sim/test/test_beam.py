"""Beam modes (Eqs. 4-6) against closed forms and an independent finite-element beam."""

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim.beam import MAX_MODES, frequency_equation, solve_modes

RIG = load_rig_parameters()


def finite_element_frequencies(rig, n_elements=40):
    """Natural frequencies [rad/s] of a Hermite-cubic FE cantilever with tip mass M."""
    h = rig.L / n_elements
    k_e = rig.EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                                   [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    m_e = rig.m * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                     [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    n_dof = 2 * (n_elements + 1)
    k = np.zeros((n_dof, n_dof))
    m = np.zeros((n_dof, n_dof))
    for e in range(n_elements):
        sl = slice(2 * e, 2 * e + 4)
        k[sl, sl] += k_e
        m[sl, sl] += m_e
    m[-2, -2] += rig.M
    free = slice(2, None)  # clamp: w(0) = w'(0) = 0
    return np.sqrt(eigh(k[free, free], m[free, free], eigvals_only=True))


def test_clamped_free_roots_when_tip_mass_vanishes():
    modes = solve_modes(RIG.replace(M=0.0), 4)
    np.testing.assert_allclose(modes.beta_L, [1.875104069, 4.694091133, 7.854757438, 10.99554073], atol=1e-8)
    # rounded values quoted in the issue
    np.testing.assert_allclose(modes.beta_L[:3], [1.8751, 4.6941, 7.8548], atol=5e-5)
    # M = 0: Eq. 6 gives phi_i(L)^2 = 4/(mL) for every clamped-free mode
    np.testing.assert_allclose(modes.phi_L**2 * RIG.m * RIG.L, 4.0, rtol=1e-9)


def test_roots_satisfy_unscaled_frequency_equation():
    modes = solve_modes(RIG, 6)
    z = modes.beta_L
    mu_beta = RIG.M / RIG.m * modes.beta
    residual = mu_beta * (np.cos(z) * np.sinh(z) - np.sin(z) * np.cosh(z)) + 1 + np.cos(z) * np.cosh(z)
    scale = np.cosh(z) * (1 + mu_beta)
    assert np.all(np.abs(residual / scale) < 1e-12)
    assert np.all(np.diff(z) > 2.5)  # one root per interval of ~pi, none skipped
    assert frequency_equation(0.0, 0.5) == pytest.approx(2.0)


def test_frequencies_match_finite_element_beam():
    for rig in (RIG, RIG.replace(M=0.0), RIG.replace(M=3.0)):
        modes = solve_modes(rig, 3)
        fe = finite_element_frequencies(rig)[:3]
        np.testing.assert_allclose(modes.omega, fe, rtol=2e-6)
        np.testing.assert_allclose(modes.omega, modes.beta**2 * math.sqrt(rig.EI / rig.m), rtol=1e-14)


def test_orthonormality_eq6_and_boundary_conditions():
    modes = solve_modes(RIG, 5)
    x = np.linspace(0.0, RIG.L, 20001)
    phi = modes.shape(x)
    gram = RIG.m * np.trapezoid(phi[:, None, :] * phi[None, :, :], x, axis=2) + RIG.M * np.outer(modes.phi_L, modes.phi_L)
    np.testing.assert_allclose(gram, np.eye(5), atol=1e-6)
    np.testing.assert_allclose(RIG.m * np.trapezoid(phi, x, axis=1), modes.integral_m_phi, rtol=1e-6)
    end = np.array([0.0, RIG.L])
    np.testing.assert_allclose(modes.shape(end)[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(modes.shape(end, 1)[:, 0], 0.0, atol=1e-12)
    scale2 = np.abs(modes.dphi2_0)
    np.testing.assert_allclose(modes.shape(end, 2)[:, 1] / scale2, 0.0, atol=1e-9)
    # Eq. 2 shear condition at the tip: M w''(L) = EI w'''(L)  ->  -M w^2 phi(L) = EI phi'''(L)
    np.testing.assert_allclose(RIG.EI * modes.shape(end, 3)[:, 1], -RIG.M * modes.omega**2 * modes.phi_L, rtol=1e-7)
    # Eq. 1 for a mode: EI phi'''' = m w^2 phi
    np.testing.assert_allclose(RIG.EI * modes.shape(x[::1000], 4), RIG.m * modes.omega[:, None] ** 2 * phi[:, ::1000],
                               rtol=1e-6, atol=1e-6 * RIG.m * modes.omega[-1] ** 2)
    assert np.all(modes.phi_L > 0)
    np.testing.assert_allclose(modes.participation, modes.integral_m_phi + RIG.M * modes.phi_L)


def test_clamp_shear_balances_modal_inertia():
    """Integrating Eq. 1 over the beam: -EI phi'''(0) = w^2 (m int phi + M phi(L)) (Eq. 10's F_b)."""
    modes = solve_modes(RIG, 4)
    np.testing.assert_allclose(-RIG.EI * modes.dphi3_0, modes.omega**2 * modes.participation, rtol=1e-8)
    np.testing.assert_allclose(modes.dphi2_0, 2 * modes.coefficients * modes.gamma * modes.beta**2, rtol=1e-9)


def test_static_tip_flexibility_converges_to_cantilever_formula():
    """sum phi_i(L)^2 / w_i^2 is the static tip deflection per unit force: -> L^3/(3 EI) for any M."""
    exact = RIG.L**3 / (3 * RIG.EI)
    for rig in (RIG, RIG.replace(M=0.0)):
        modes = solve_modes(rig, 12)
        partial = np.cumsum(modes.phi_L**2 / modes.omega**2) / exact
        assert np.all(np.diff(partial) > 0) and partial[-1] < 1.0
        assert partial[0] > 0.95 and 1.0 - partial[2] < 2e-3 and 1.0 - partial[-1] < 5e-5


@pytest.mark.parametrize("bad", [0, -1, MAX_MODES + 1, 2.5, True, "3"])
def test_bad_number_of_modes(bad):
    with pytest.raises(ValueError, match="n_modes"):
        solve_modes(RIG, bad)


def test_shape_rejects_positions_off_the_beam():
    modes = solve_modes(RIG, 2)
    with pytest.raises(ValueError, match="x: positions"):
        modes.shape(np.array([0.1, RIG.L * 1.1]))
    with pytest.raises(ValueError, match="x: positions"):
        modes.shape(np.array([np.nan]))
    with pytest.raises(ValueError, match="derivative"):
        modes.shape(np.array([0.1]), 5)


def test_high_modes_are_accurate():
    modes = solve_modes(RIG.replace(M=0.0), MAX_MODES)
    # asymptotically beta_i L -> (2i - 1) pi / 2, phi(L)^2 m L -> 4
    assert modes.beta_L[-1] == pytest.approx((2 * MAX_MODES - 1) * math.pi / 2, abs=1e-9)
    np.testing.assert_allclose(modes.phi_L**2 * RIG.m * RIG.L, 4.0, rtol=1e-8)
