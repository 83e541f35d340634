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
