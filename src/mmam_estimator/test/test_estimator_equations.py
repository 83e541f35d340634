"""The paper's equations (22-28) as plain functions, and the periodic steady state."""

import numpy as np
import pytest

from mmam_estimator.config import KalmanConfig
from mmam_estimator.equations import (
    lifted_system,
    measurement_update,
    n_step_covariance,
    n_step_noise_coefficients,
    periodic_steady_state,
    time_update,
)
from mmam_estimator.kalman import MultirateKalman


def _random_spd(rng, scale=(1e-6, 1e-3)):
    a = rng.standard_normal((2, 2)) * np.array(scale)
    return a @ a.T + np.diag(np.array(scale) ** 2)


@pytest.mark.parametrize("N", [1, 2, 7, 15, 40])
@pytest.mark.parametrize("T", [0.002, 0.01])
def test_eq25_closed_form_equals_n_single_steps(N, T):
    rng = np.random.default_rng(N * 1000 + int(T * 1e4))
    R_w = 0.05**2
    P0 = _random_spd(rng)
    P = P0.copy()
    x = np.zeros(2)
    for _ in range(N):
        x, P = time_update(x, P, 0.0, T, R_w)
    closed = n_step_covariance(P0, N, T, R_w)
    np.testing.assert_allclose(closed, P, rtol=1e-12, atol=0)


def test_eq25_coefficients_are_the_sum_over_the_interval():
    # a1 = T^4 sum_{j<N} (j + 1/2)^2, a2 = T^3 sum (j + 1/2), a3 = N T^2 (F^j G = [T^2 (j + 1/2), T]).
    T = 0.002
    for N in (1, 3, 15):
        j = np.arange(N) + 0.5
        a1, a2, a3 = n_step_noise_coefficients(N, T)
        assert a1 == pytest.approx(T**4 * np.sum(j**2), rel=1e-13)
        assert a1 == pytest.approx(N**3 * T**4 / 3 - N * T**4 / 12, rel=1e-13)  # the paper's form
        assert a2 == pytest.approx(T**3 * np.sum(j), rel=1e-13)
        assert a3 == pytest.approx(N * T**2, rel=1e-13)


def test_time_update_moves_a_constant_acceleration_exactly():
    x, P = time_update(np.array([0.1, -0.2]), np.zeros((2, 2)), 3.0, 0.01, 0.0)
    np.testing.assert_allclose(x, [0.1 - 0.2 * 0.01 + 0.5 * 3.0 * 0.01**2, -0.2 + 3.0 * 0.01], rtol=1e-14)
    np.testing.assert_array_equal(P, np.zeros((2, 2)))


def test_joseph_and_standard_forms_agree_for_the_optimal_gain():
    rng = np.random.default_rng(3)
    for _ in range(50):
        P = _random_spd(rng)
        x = rng.standard_normal(2) * 1e-3
        R_v = 10 ** rng.uniform(-9, -5)
        z = rng.standard_normal() * 1e-3
        xj, Pj, Lj, nisj = measurement_update(x, P, z, R_v, joseph=True)
        xs, Ps, Ls, niss = measurement_update(x, P, z, R_v, joseph=False)
        np.testing.assert_allclose(xj, xs, rtol=1e-14)
        np.testing.assert_allclose(Pj, Ps, rtol=1e-9, atol=1e-12 * np.abs(P).max())
        assert nisj == niss
        # Eq. 27 by hand: L = P H^T / (P_yy + R_v)
        np.testing.assert_allclose(Lj, P[:, 0] / (P[0, 0] + R_v), rtol=1e-14)
        assert np.allclose(Pj, Pj.T, rtol=0, atol=0)


def test_lifted_system_is_eq25():
    F_N, Q_N = lifted_system(15, 0.002, 0.0025)
    np.testing.assert_array_equal(F_N, [[1.0, 0.03], [0.0, 1.0]])
    P0 = np.diag([1e-8, 1e-6])
    np.testing.assert_allclose(F_N @ P0 @ F_N.T + Q_N, n_step_covariance(P0, 15, 0.002, 0.0025), rtol=1e-13)


@pytest.mark.parametrize(("N", "accel_std", "vision_std"), [(15, 0.05, 0.0005), (5, 0.5, 0.002), (40, 0.01, 1e-4)])
def test_periodic_steady_state_matches_the_running_filter(N, accel_std, vision_std):
    steady = periodic_steady_state(N, 0.002, accel_std**2, vision_std**2)
    config = KalmanConfig.from_std(accel_std, vision_std, vision_every=N, gate_threshold=1e12,
                                   initial_covariance=((1e-2, 0.0), (0.0, 1.0)))
    kalman = MultirateKalman(config)
    post = None
    for k in range(N * 400 + 1):
        t_ns = k * 2_000_000
        if k % N == 0:
            kalman.vision_update(t_ns, 0.0)
        estimate = kalman.accel_update(t_ns, 0.0)
        if k % N == 0:
            assert estimate.vision_updated
            post = estimate.covariance
    for k in range(N * 400 + 1, N * 401):
        kalman.accel_update(k * 2_000_000, 0.0)
    # one step more: the prior just before the next vision update, by the filter itself
    kalman_prior = kalman.accel_update(N * 401 * 2_000_000, 0.0).covariance
    np.testing.assert_allclose(kalman_prior, steady.P_prior, rtol=1e-8)
    np.testing.assert_allclose(post, steady.P_post, rtol=1e-8)
    gain = kalman_prior[:, 0] / (kalman_prior[0, 0] + vision_std**2)
    np.testing.assert_allclose(gain, steady.gain, rtol=1e-8)
    figures = steady.as_dict()
    assert figures["std_y_post_m"] < figures["std_y_prior_m"]
    assert figures["std_ydot_post_mps"] < figures["std_ydot_prior_mps"]
    assert 0 < figures["gain"][0] < 1


def test_periodic_steady_state_rejects_bad_arguments():
    with pytest.raises(ValueError, match="N: expected an integer >= 1"):
        periodic_steady_state(0, 0.002, 1.0, 1.0)
    with pytest.raises(ValueError, match="R_v: expected a finite number > 0"):
        periodic_steady_state(15, 0.002, 1.0, float("nan"))
    with pytest.raises(ValueError, match="T: expected a finite number > 0"):
        periodic_steady_state(15, -1.0, 1.0, 1.0)


@pytest.mark.parametrize("N", [15, 10_000, 100_000, 100_000_000, 10**12])
def test_posterior_is_the_information_form_even_when_the_prior_dwarfs_r_v(N):
    # Issue 13: vision every 10^8 steps gave a posterior position std of 0.0 (P-00 - L0 P-00
    # with P-00 / R_v > 1/eps). Closed form of Eq. 28 for H = [1, 0]: (P+)^-1 = (P-)^-1 + H^T H / R_v,
    # so P+00 = P-00 R_v / (P-00 + R_v) -> R_v, and P+ is positive definite.
    R_v = 0.0005**2
    steady = periodic_steady_state(N, 0.002, 0.05**2, R_v)
    information = np.linalg.inv(np.linalg.inv(steady.P_prior) + np.diag([1.0 / R_v, 0.0]))
    np.testing.assert_allclose(steady.P_post, information, rtol=1e-6)
    assert steady.P_post[0, 0] == pytest.approx(steady.P_prior[0, 0] * R_v / (steady.P_prior[0, 0] + R_v), rel=1e-12)
    assert 0 < steady.P_post[0, 0] <= R_v
    assert np.all(np.linalg.eigvalsh(steady.P_post) > 0)
    # the prior is the propagated posterior (the periodic fixed point, Eq. 25)
    F_N, Q_N = lifted_system(N, 0.002, 0.05**2)
    np.testing.assert_allclose(F_N @ steady.P_post @ F_N.T + Q_N, steady.P_prior, rtol=1e-6)


def test_periodic_steady_state_says_when_double_precision_cannot_solve_it():
    with pytest.raises(ArithmeticError, match=r"N = 10{29}, T = 0.002 s .* cannot be solved in double precision"):
        periodic_steady_state(10**29, 0.002, 0.05**2, 0.0005**2)
