"""Sensor models: seeded noise statistics, vision timing/latency/dropout, quantisation."""

import math

import numpy as np
import pytest

from mmam_common.rig.validation import ParameterError
from mmam_plant_sim.sensors import (
    Accelerometer,
    Encoder,
    Lvdt,
    PeriodMeanAcceleration,
    VisionCamera,
)


def test_accelerometer_bias_and_noise_statistics_and_reproducibility():
    acc = Accelerometer(noise_std=0.05, bias=0.2, seed=11)
    readings = np.array([acc.sample(1.0) for _ in range(20000)])
    assert readings.mean() == pytest.approx(1.2, abs=4 * 0.05 / math.sqrt(20000))
    assert readings.std() == pytest.approx(0.05, rel=0.03)
    again = Accelerometer(noise_std=0.05, bias=0.2, seed=11)
    assert [again.sample(1.0) for _ in range(5)] == list(readings[:5])
    assert Accelerometer(0.0, -0.1, 0).sample(3.0) == pytest.approx(2.9)


def test_vision_exposure_instants_latency_and_publication_steps():
    period, latency, step = 20_000_000, 7_000_000, 2_000_000  # 20 ms camera, 7 ms late, 2 ms plant
    cam = VisionCamera(period_ns=period, noise_std=0.0, latency_ns=latency, dropout_probability=0.0, seed=1)
    published = []
    for k in range(60):
        t = k * step
        for stamp, y, valid in cam.observe(t, true_position=1e-3 * t / step):
            published.append((t, stamp, y, valid))
    assert [p[1] for p in published] == [0, 20_000_000, 40_000_000, 60_000_000, 80_000_000, 100_000_000]
    for t, stamp, y, valid in published:
        assert t == stamp + 8_000_000  # first 2 ms step at or after stamp + 7 ms
        assert valid and y == pytest.approx(1e-3 * stamp / step)  # position at the exposure step


def test_vision_zero_latency_publishes_on_the_exposure_step_and_starts_on_a_multiple():
    cam = VisionCamera(period_ns=10_000_000, noise_std=0.0, latency_ns=0, dropout_probability=0.0, seed=1)
    assert cam.observe(3_000_000, 0.5) == []  # first exposure at 10 ms, not at the first call
    assert cam.observe(10_000_000, 0.25) == [(10_000_000, 0.25, True)]
    assert cam.observe(12_000_000, 0.25) == []


def test_vision_dropouts_and_noise():
    cam = VisionCamera(period_ns=2_000_000, noise_std=1e-3, latency_ns=0, dropout_probability=0.3, seed=5)
    samples = [s for k in range(5000) for s in cam.observe(k * 2_000_000, 0.1)]
    assert len(samples) == 5000
    valid = np.array([s[2] for s in samples])
    assert valid.mean() == pytest.approx(0.7, abs=4 * math.sqrt(0.21 / 5000))
    assert all(math.isnan(s[1]) for s in samples if not s[2])
    y = np.array([s[1] for s in samples if s[2]])
    assert y.mean() == pytest.approx(0.1, abs=1e-4) and y.std() == pytest.approx(1e-3, rel=0.05)


def test_vision_rejects_bad_arguments():
    with pytest.raises(ValueError, match="period_ns"):
        VisionCamera(0, 0.0, 0, 0.0, 1)
    with pytest.raises(ValueError, match="dropout_probability"):
        VisionCamera(10, 0.0, 0, 1.5, 1)
    with pytest.raises(ValueError, match="latency_ns"):
        VisionCamera(10, 0.0, -1, 0.0, 1)
    cam = VisionCamera(10, 0.0, 0, 0.0, 1)
    cam.observe(100, 0.0)
    with pytest.raises(ValueError, match="backwards"):
        cam.observe(50, 0.0)
    with pytest.raises(ValueError, match="true_position"):
        cam.observe(200, float("nan"))


def test_encoder_quantisation():
    enc = Encoder(2000)
    step = 2 * math.pi / 2000
    assert enc.read(0.0) == (0, 0.0)
    assert enc.read(2 * math.pi)[0] == 2000
    counts, angle = enc.read(10.5 * step)
    assert counts == 10 and angle == pytest.approx(10 * step)
    assert enc.read(-0.5 * step)[0] == -1
    for a in np.random.default_rng(2).uniform(-50, 50, 100):
        counts, angle = enc.read(a)
        assert 0 <= a - angle < step * (1 + 1e-6)
    with pytest.raises(ValueError, match="counts_per_rev"):
        Encoder(0)
    with pytest.raises(ValueError, match="motor_angle"):
        enc.read(float("inf"))


def test_lvdt_noise_and_errors():
    lvdt = Lvdt(noise_std=1e-5, seed=3)
    r = np.array([lvdt.read(0.002) for _ in range(10000)])
    assert r.mean() == pytest.approx(0.002, abs=4e-5 / 100) and r.std() == pytest.approx(1e-5, rel=0.05)
    with pytest.raises(ValueError, match="noise_std"):
        Lvdt(-1.0, 0)
    with pytest.raises(ValueError, match="stroke"):
        lvdt.read(float("nan"))
    with pytest.raises(ValueError, match="seed"):
        Lvdt(0.0, -3)


def test_period_mean_acceleration_keeps_every_velocity_change():
    # A velocity history with a jump (a strike) between two samples: the period means add
    # up to the exact velocity change, the point samples of the smooth part do not see it.
    T_ns = 2_000_000
    rng = np.random.default_rng(7)
    velocity = np.cumsum(rng.normal(0.0, 0.01, 200))
    velocity[100:] += 0.085  # impulsive change inside period 99 -> 100
    sampler = PeriodMeanAcceleration()
    samples = [sampler.update(k * T_ns, v, 123.0) for k, v in enumerate(velocity)]
    assert samples[0] == 123.0  # no previous sample: the instantaneous value
    assert sum(a * T_ns * 1e-9 for a in samples[1:]) == pytest.approx(velocity[-1] - velocity[0], abs=1e-12)
    assert samples[100] == pytest.approx((velocity[100] - velocity[99]) / 2e-3)


def test_period_mean_acceleration_of_constant_acceleration_is_exact():
    sampler = PeriodMeanAcceleration()
    for k in range(10):
        t = k * 0.004  # decimated samples: the mean spans the actual interval
        a = sampler.update(k * 4_000_000, 1.0 + 2.5 * t, 0.0)
    assert a == pytest.approx(2.5, rel=1e-12)


def test_period_mean_acceleration_rejects_bad_input():
    sampler = PeriodMeanAcceleration()
    sampler.update(2_000_000, 0.0, 0.0)
    with pytest.raises(ValueError, match="t_ns: 2000000 ns does not increase"):
        sampler.update(2_000_000, 0.1, 0.0)
    with pytest.raises(ValueError, match="velocity"):
        sampler.update(4_000_000, math.nan, 0.0)
    from mmam_common.rig.validation import validate_values
    from mmam_plant_sim.node_params import ACCEL_PARAMS

    assert validate_values(ACCEL_PARAMS, {"sampling": "period_mean"})["sampling"] == "period_mean"
    with pytest.raises(ParameterError, match="sampling: 'mean' is not one of instantaneous, period_mean"):
        validate_values(ACCEL_PARAMS, {"sampling": "mean"})


def test_every_bad_value_is_a_plant_error_naming_it():
    from mmam_common.rig.validation import ParameterError
    from mmam_plant_sim.errors import PlantError
    from mmam_plant_sim.sensors import Accelerometer, Encoder, Lvdt

    with pytest.raises(PlantError, match=r"^noise_std: value -1.0 is below the minimum 0.0"):
        Lvdt(noise_std=-1.0, seed=1)
    with pytest.raises(PlantError, match=r"^bias: value nan is not finite"):
        Accelerometer(noise_std=0.0, bias=float("nan"), seed=1)
    with pytest.raises(PlantError, match=r"^counts_per_rev: expected an integer, got 2.5"):
        Encoder(counts_per_rev=2.5)
    with pytest.raises(PlantError, match=r"^seed: expected an integer, got True"):
        Lvdt(noise_std=0.0, seed=True)
    assert issubclass(PlantError, ValueError) and not issubclass(PlantError, ParameterError)
