"""ARX / ARMAX / OE on simulated PRBS data with known discrete coefficients (Eq. 21)."""

import numpy as np
import pytest
from scipy import signal

from mmam_ident.models import (
    IdentificationError,
    fit_armax,
    fit_arx,
    fit_iv,
    fit_model,
    fit_oe,
    fit_percent,
)

N_ESTIMATION = 1000  # the paper's first 2 s at 2 ms


def _white(rng, y, ratio):
    return rng.normal(0.0, ratio * y.std(), y.size)


def _coloured(rng, y, ratio, pole=0.9):
    e = signal.lfilter([1.0], [1.0, -pole], rng.normal(0.0, 1.0, y.size))
    return e * (ratio * y.std() / e.std())


def test_arx_is_exact_for_equation_error_data(actuator_experiment):
    u, _, num, den = actuator_experiment
    rng = np.random.default_rng(0)
    e = rng.normal(0.0, 1e-7, u.size)
    y = signal.lfilter(num, den, u) + signal.lfilter([1.0], den, e)  # A y = B u + e
    model = fit_arx(u[:N_ESTIMATION], y[:N_ESTIMATION])
    truth = np.concatenate([den[1:], num[1:]])
    z = (model.parameters - truth) / model.standard_errors
    assert np.all(np.abs(z) < 4.0), z  # consistent, and the covariance is right
    np.testing.assert_allclose(model.a, den, atol=1e-3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_oe_recovers_coefficients_under_white_output_noise(actuator_experiment, seed):
    u, y0, num, den = actuator_experiment
    rng = np.random.default_rng(seed)
    y = y0 + _white(rng, y0, 0.02)
    model = fit_oe(u[:N_ESTIMATION], y[:N_ESTIMATION])
    truth = np.concatenate([num[1:], den[1:]])
    z = (model.parameters - truth) / model.standard_errors
    assert np.all(np.abs(z) < 4.0), z
    np.testing.assert_allclose(model.f, den, atol=2e-4)
    assert fit_percent(y0[N_ESTIMATION:], model.simulate(u)[N_ESTIMATION:]) > 99.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_arx_is_biased_by_coloured_noise_but_oe_is_not(actuator_experiment, seed):
    """10 % AR(1) output noise (pole 0.9): ARX's denominator is far off, OE's is not."""
    u, y0, num, den = actuator_experiment
    y = y0 + _coloured(np.random.default_rng(seed), y0, 0.10)
    arx = fit_arx(u[:N_ESTIMATION], y[:N_ESTIMATION])
    oe = fit_oe(u[:N_ESTIMATION], y[:N_ESTIMATION])
    arx_error = np.abs(arx.a - den).max()
    oe_error = np.abs(oe.f - den).max()
    assert arx_error > 0.1
    assert oe_error < 5e-3
    val = slice(N_ESTIMATION, None)
    assert fit_percent(y0[val], arx.simulate(u)[val]) < 50.0
    assert fit_percent(y0[val], oe.simulate(u)[val]) > 95.0


def test_armax_models_coloured_noise(actuator_experiment):
    u, y0, num, den = actuator_experiment
    rng = np.random.default_rng(5)
    c_true = np.array([1.0, -0.5, 0.2])
    noise = signal.lfilter(c_true, den, rng.normal(0.0, 1.0, u.size))  # A y = B u + C e
    y = y0 + noise * (0.05 * y0.std() / noise.std())
    model = fit_armax(u[:N_ESTIMATION], y[:N_ESTIMATION], nc=2)
    np.testing.assert_allclose(model.c, c_true, atol=0.1)
    assert fit_percent(y0[N_ESTIMATION:], model.simulate(u)[N_ESTIMATION:]) > 95.0
    # The one-step predictor of the true ARMAX structure whitens the residual.
    residual = (y - model.predict(u, y))[N_ESTIMATION:]
    lag1 = residual[1:] @ residual[:-1] / (residual @ residual)
    assert abs(lag1) < 0.1


def test_iv_is_consistent_under_coloured_noise(actuator_experiment):
    u, y0, num, den = actuator_experiment
    y = y0 + _coloured(np.random.default_rng(3), y0, 0.05)
    iv = fit_iv(u[:N_ESTIMATION], y[:N_ESTIMATION])
    arx = fit_arx(u[:N_ESTIMATION], y[:N_ESTIMATION])
    assert np.abs(iv.a - den).max() < 0.05 * np.abs(arx.a - den).max()
    # Consistent but not efficient (the reason OE refines it): a fair, not a perfect, fit.
    assert fit_percent(y0[N_ESTIMATION:], iv.simulate(u)[N_ESTIMATION:]) > 70.0


def test_oe_handles_an_integrating_plant(base_experiment):
    """Poles at z = 1 and 0.992 (the slide base): OE still converges from its starts."""
    u, y0, num, den = base_experiment
    y = y0 + _white(np.random.default_rng(4), y0, 0.02)
    model = fit_oe(u[:N_ESTIMATION], y[:N_ESTIMATION])
    np.testing.assert_allclose(model.f, den, atol=1e-4)
    assert fit_percent(y0[N_ESTIMATION:], model.simulate(u)[N_ESTIMATION:]) > 95.0


def test_denominators_come_out_stable(actuator_experiment):
    u, y0, _, _ = actuator_experiment
    y = y0 + _white(np.random.default_rng(6), y0, 0.3)
    for kind in ("armax", "oe"):
        model = fit_model(kind, u[:N_ESTIMATION], y[:N_ESTIMATION])
        poly = model.c if kind == "armax" else model.f
        assert np.all(np.abs(np.roots(poly)) <= 1.0 + 1e-12)


def test_predict_and_simulate_agree_for_oe(actuator_experiment):
    u, y0, _, _ = actuator_experiment
    model = fit_oe(u[:N_ESTIMATION], y0[:N_ESTIMATION] + 1e-7)
    np.testing.assert_allclose(model.predict(u, y0), model.simulate(u))


def test_fit_percent_closed_form():
    y = np.array([1.0, -1.0, 1.0, -1.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.zeros(4)) == 0.0
    assert fit_percent(y, 0.5 * y) == pytest.approx(50.0)
    with pytest.raises(IdentificationError, match="constant"):
        fit_percent(np.ones(4), y)


@pytest.mark.parametrize("kind", ["arx", "armax", "oe"])
def test_bad_data_is_refused(kind, actuator_experiment):
    u, y0, _, _ = actuator_experiment
    u, y = u[:N_ESTIMATION].copy(), y0[:N_ESTIMATION].copy()
    with pytest.raises(IdentificationError, match="too few"):
        fit_model(kind, u[:20], y[:20])
    bad = y.copy()
    bad[10] = np.nan
    with pytest.raises(IdentificationError, match="non-finite"):
        fit_model(kind, u, bad)
    with pytest.raises(IdentificationError, match="input is constant"):
        fit_model(kind, np.ones_like(u), y)
    with pytest.raises(IdentificationError, match="output is constant"):
        fit_model(kind, u, np.zeros_like(y))
    with pytest.raises(IdentificationError, match="samples but output"):
        fit_model(kind, u, y[:-1])


def test_bad_orders_and_kind(actuator_experiment):
    u, y0, _, _ = actuator_experiment
    with pytest.raises(IdentificationError, match="nb"):
        fit_arx(u, y0, na=2, nb=0)
    with pytest.raises(IdentificationError, match="na"):
        fit_arx(u, y0, na=-1)
    with pytest.raises(IdentificationError, match="unknown kind"):
        fit_model("bj", u, y0)
