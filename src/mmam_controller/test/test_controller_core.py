"""Observer, controller update, anti-windup, non-finite inputs (synthetic chain plant)."""

from __future__ import annotations

import numpy as np
import pytest

from mmam_controller.controller import LqrController, Measurement
from mmam_controller.design import DesignError, LqrWeights, design_controller_gain, paper_weights
from mmam_controller.observer import ObserverNoise, StateObserver, design_observer

DT = 0.002
"""The chain plant's design period [s] (conftest.chain_plant)."""


def make_controller(plant, mode="base_integral", weights=None, limit=10.0, anti_windup=True):
    gain = design_controller_gain(plant, mode, weights or paper_weights(mode))
    return LqrController(gain, design_observer(plant), coil_limit_v=limit, base_limit_v=limit,
                         anti_windup=anti_windup)


def measurement_of(plant, x):
    z = plant.C @ x
    return Measurement(y=z[0], y_dot=z[1], stroke=0.0, base_position=z[2])


def test_observer_converges_from_wrong_initial_state(chain_plant, rng):
    gain = design_observer(chain_plant)
    assert gain.error_spectral_radius < 1.0
    observer = StateObserver(chain_plant, gain)
    x = np.array([0.01, 0.0, 0.02, 0.0])
    for _ in range(3000):
        u = rng.normal(size=1)
        observer.correct(chain_plant.C @ x)
        observer.predict(u)
        x = chain_plant.A @ x + chain_plant.B @ u
    observer.correct(chain_plant.C @ x)
    initial_error = np.linalg.norm(np.array([0.01, 0.0, 0.02, 0.0]))
    assert np.linalg.norm(observer.estimate - x) < 1e-3 * initial_error


def test_observer_gain_is_kalman_filter_gain(chain_plant):
    noise = ObserverNoise(force_std_N=0.5, state_std=1e-4)
    gain = design_observer(chain_plant, noise)
    a, c = chain_plant.A, chain_plant.C
    w = 1e-8 * np.eye(4) + 0.25 * np.outer(chain_plant.disturbance, chain_plant.disturbance)
    v = np.diag([2e-4**2, 5e-3**2, 2e-5**2])
    p = w.copy()
    for _ in range(20000):  # plain iteration of the filter Riccati equation
        gain_k = a @ p @ c.T @ np.linalg.inv(c @ p @ c.T + v)
        p = a @ p @ a.T - gain_k @ c @ p @ a.T + w
    expected = p @ c.T @ np.linalg.inv(c @ p @ c.T + v)
    np.testing.assert_allclose(gain.L, expected, rtol=1e-5, atol=1e-9)


def test_observer_rejects_unknown_noise_and_bad_values(chain_plant):
    with pytest.raises(DesignError, match=r"force_std_N: must be a finite number >= 0"):
        ObserverNoise(force_std_N=-1.0)
    with pytest.raises(DesignError, match=r"measurement_std\[y\]: must be finite and > 0"):
        ObserverNoise(measurement_std={"y": 0.0})


def test_closed_loop_regulates_chain(chain_plant):
    gain = design_controller_gain(chain_plant, "base_integral", LqrWeights(q4=1.0, r2=1e-2, units="si"))
    controller = LqrController(gain, design_observer(chain_plant))
    x = np.array([0.005, 0.0, 0.0, 0.0])
    for _ in range(3000):
        step = controller.update(measurement_of(chain_plant, x), DT)
        x = chain_plant.A @ x + chain_plant.B @ np.array([step.base_voltage])
        assert abs(step.base_voltage) <= 10.0
        assert step.coil_voltage == 0.0
    assert abs((chain_plant.C @ x)[0]) < 0.01 * 0.005


def run_saturated_push(plant, anti_windup):
    """Push the tip with 1.5 N for 0.5 s while the base amplifier is limited to 0.5 V
    (at most 1 N on the cart): the loop stays saturated, then must recover."""
    weights = LqrWeights(q1=1.0, q2=0.0, q3=0.1, q4=1.0, r1=1.0, r2=1e-2, units="si")
    gain = design_controller_gain(plant, "base_integral", weights)
    controller = LqrController(gain, design_observer(plant), coil_limit_v=10.0, base_limit_v=0.5,
                               anti_windup=anti_windup)
    x = np.zeros(4)
    log = []
    for k in range(4000):
        step = controller.update(measurement_of(plant, x), DT)
        force = 1.5 if k < 250 else 0.0
        x = plant.A @ x + plant.B @ np.array([step.base_voltage]) + plant.disturbance * force
        log.append((float((plant.C @ x)[0]), step.integral_state, step.integral_held, step.base_saturated))
    return np.array(log)


def test_integral_holds_under_saturation_and_recovers(chain_plant):
    held = run_saturated_push(chain_plant, anti_windup=True)
    plain = run_saturated_push(chain_plant, anti_windup=False)
    y, integral, is_held, saturated = held.T
    # While saturated and pushed further, the integral is frozen (steps 100..600 all held).
    assert np.all(saturated[100:600]) and np.all(is_held[100:600])
    assert np.ptp(integral[100:600]) == 0.0
    # Without anti-windup it keeps growing through the saturation.
    assert plain[600, 1] > 20 * integral[600]
    # Recovery: integration resumes, the loop leaves saturation and regulates y back.
    assert not np.all(is_held[600:])
    assert not np.any(saturated[-500:])
    assert abs(y[-1]) < 0.05 * np.max(np.abs(y))
    # Windup costs an overshoot on the way back: the held integral's is much smaller.
    assert -np.min(y[700:]) < 0.5 * -np.min(plain[700:, 0])


def test_non_finite_inputs_never_give_non_finite_command(chain_plant, rng):
    controller = make_controller(chain_plant, "base_integral")
    for _ in range(200):
        values = rng.normal(scale=1e-3, size=4)
        values[rng.integers(0, 4)] = rng.choice([np.nan, np.inf, -np.inf])
        step = controller.update(Measurement(*values), DT)
        assert np.isfinite(step.coil_voltage) and np.isfinite(step.base_voltage)
        assert step.rejected_inputs >= 0
    all_bad = controller.update(Measurement(np.nan, np.nan, np.nan, np.nan), DT)
    assert np.isfinite(all_bad.base_voltage)
    assert all_bad.rejected_inputs == 3  # y, y_dot, X (stroke unused when clamped)


def test_coast_commands_zero_and_holds_integral(chain_plant):
    controller = make_controller(chain_plant, "base_integral")
    controller.update(Measurement(0.01, 0.0, 0.0, 0.0), DT)
    controller.update(Measurement(0.01, 0.0, 0.0, 0.0), DT)
    held = controller.integral_state
    step = controller.coast(DT)
    assert (step.coil_voltage, step.base_voltage) == (0.0, 0.0)
    assert controller.integral_state == held


def test_update_refuses_a_period_the_design_does_not_hold_for(chain_plant):
    controller = make_controller(chain_plant, "base_integral", anti_windup=False)
    with pytest.raises(DesignError, match=r"^period_s: 0.004 s is not the design period 0.002 s"):
        controller.update(Measurement(0.0, 0.0, 0.0, 0.0), 0.004)
    with pytest.raises(DesignError, match=r"^period_s: value nan is not finite"):
        controller.coast(float("nan"))
    # within the tolerance: the integral integrates the estimated y over the period given
    first = controller.update(Measurement(0.01, 0.0, 0.0, 0.0), 0.0025)
    second = controller.update(Measurement(0.01, 0.0, 0.0, 0.0), 0.0025)
    y_estimate = float(controller.observer.plant.output_row("y") @ first.state_estimate)
    assert second.integral_state - first.integral_state == pytest.approx(0.0025 * y_estimate, rel=1e-12)

