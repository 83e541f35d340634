"""PRBS generator: period 2^n - 1 for every order, flat spectrum, two-level autocorrelation."""

import numpy as np
import pytest

from mmam_ident.prbs import PRIMITIVE_TAPS, PrbsSignal, mls, order_for_length


def _state_period(order: int) -> int:
    """Clocks until the LFSR register returns to its initial state (same update as mls)."""
    taps = [order - t for t in PRIMITIVE_TAPS[order]]
    state = start = 1
    for k in range(1, 2**order + 1):
        feedback = 0
        for t in taps:
            feedback ^= (state >> t) & 1
        state = (state >> 1) | (feedback << (order - 1))
        if state == start:
            return k
    return -1


@pytest.mark.parametrize("order", sorted(PRIMITIVE_TAPS))
def test_register_period_is_maximal(order):
    assert _state_period(order) == 2**order - 1


@pytest.mark.parametrize("order", [2, 5, 9, 12])
def test_sequence_balance_and_repetition(order):
    bits = mls(order)
    period = 2**order - 1
    assert bits.size == period
    assert int(bits.sum()) == 2 ** (order - 1)  # one more 1 than 0s
    # Another phase of the same m-sequence is a cyclic shift of it.
    other = mls(order, initial_state=3)
    assert any(np.array_equal(np.roll(bits, -s), other) for s in range(period))


@pytest.mark.parametrize("order", [4, 8, 11])
def test_flat_spectrum_and_two_level_autocorrelation(order):
    amplitude = 1.5
    period = 2**order - 1
    x = PrbsSignal(amplitude, period, order=order).samples()
    power = np.abs(np.fft.fft(x)) ** 2
    np.testing.assert_allclose(power[0], amplitude**2)
    np.testing.assert_allclose(power[1:], amplitude**2 * (period + 1), rtol=1e-9)
    autocorr = np.array([x @ np.roll(x, k) for k in range(period)]) / period
    np.testing.assert_allclose(autocorr[0], amplitude**2)
    np.testing.assert_allclose(autocorr[1:], -(amplitude**2) / period, atol=1e-12)


def test_signal_holds_bits_and_ends_with_zero():
    sig = PrbsSignal(1.0, 4000, bit_steps=5)
    assert sig.order == order_for_length(800) == 10
    x = sig.samples()
    assert x.shape == (4000,)
    assert set(np.unique(x)) == {-1.0, 1.0}
    blocks = x.reshape(-1, 5)
    assert np.all(blocks == blocks[:, :1])
    assert sig.value(0) == x[0] and sig.value(3999) == x[3999]
    assert sig.value(4000) == 0.0 and sig.value(-1) == 0.0


def test_seed_experiment_is_one_period_of_order_12():
    sig = PrbsSignal(1.0, 4000)  # 8 s / 2 ms
    assert sig.order == 12 and sig.period_bits == 4095


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"amplitude": 0.0, "n_samples": 10}, "amplitude"),
        ({"amplitude": float("nan"), "n_samples": 10}, "amplitude"),
        ({"amplitude": 1.0, "n_samples": 0}, "n_samples"),
        ({"amplitude": 1.0, "n_samples": 10, "bit_steps": 0}, "bit_steps"),
        ({"amplitude": 1.0, "n_samples": 10, "order": 21}, "order"),
        ({"amplitude": 1.0, "n_samples": 10, "order": 3, "initial_state": 8}, "initial_state"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PrbsSignal(**kwargs)


def test_bad_order_for_mls():
    with pytest.raises(ValueError, match="order"):
        mls(1)
    with pytest.raises(ValueError, match="initial_state"):
        mls(4, 0)


def _longest_run(bits):
    best = run = 1
    doubled = np.concatenate([bits, bits])  # circular
    for a, b in zip(doubled[:-1], doubled[1:]):
        run = run + 1 if a == b else 1
        best = max(best, run)
    return min(best, len(bits))


def test_landau_design_covers_the_rise_time_with_one_period_in_the_record():
    from mmam_ident.prbs import design_for_rise_time

    design = design_for_rise_time(0.5687, 4000, 2e-3)
    assert (design.order, design.bit_steps) == (6, 48)
    # The longest run of an order-n m-sequence is n bits: n p T >= rise time.
    assert _longest_run(mls(design.order)) == design.order
    assert design.order * design.bit_s(2e-3) >= 0.5687
    assert (2**design.order - 1) * design.bit_steps <= 4000
    # Minimal p: one step shorter, no order meets both conditions.
    for order in PRIMITIVE_TAPS:
        p = design.bit_steps - 1
        assert order * p * 2e-3 < 0.5687 or (2**order - 1) * p > 4000
    assert design.flat_band_hz(2e-3) == pytest.approx(0.4429 / 0.096)
    # sinc^2 is 3 dB down there: sin(x)/x = 1/sqrt(2) at x = 1.3916.
    assert np.pi * design.flat_band_hz(2e-3) * 0.096 == pytest.approx(1.3916, rel=1e-3)


def test_landau_design_refuses_a_record_too_short_and_bad_numbers():
    from mmam_ident.prbs import design_for_rise_time

    with pytest.raises(ValueError, match="needs a longer record"):
        design_for_rise_time(10.0, 4000, 2e-3)
    with pytest.raises(ValueError, match="rise_time_s: must be a finite number > 0"):
        design_for_rise_time(float("nan"), 4000, 2e-3)
    with pytest.raises(ValueError, match="record_samples: must be an integer >= 1"):
        design_for_rise_time(0.5, 0, 2e-3)
    # A fast plant: one bit per step suffices.
    assert design_for_rise_time(1e-3, 4000, 2e-3).bit_steps == 1
