"""Sensor models: accelerometer, landmark-vision camera, motor encoder, LVDT.

Pure module (numpy). Every random sensor owns a seeded ``numpy.random.Generator`` so runs
are reproducible. Noise is white Gaussian, as the paper's estimator assumes (Section 5).
"""

from __future__ import annotations

import collections
import math

import numpy as np

from mmam_common.rig.validation import check_number
from mmam_plant_sim.errors import PlantError

__all__ = ["Accelerometer", "VisionCamera", "Encoder", "Lvdt"]


def _nonneg(name: str, value: object) -> float:
    return check_number(name, value, minimum=0.0, error=PlantError)


def _finite(name: str, value: object) -> float:
    return check_number(name, value, error=PlantError)


def _integer(name: str, value: object, low: int) -> int:
    return int(check_number(name, value, minimum=low, integer=True, error=PlantError))


class Accelerometer:
    """Tip accelerometer: true acceleration + bias + white noise.

    Parameters
    ----------
    noise_std : float
        Standard deviation of the noise [m/s^2], >= 0.
    bias : float
        Constant offset [m/s^2].
    seed : int
        Seed of the noise generator.
    """

    def __init__(self, noise_std: float, bias: float, seed: int) -> None:
        self.noise_std = _nonneg("noise_std", noise_std)
        self.bias = _finite("bias", bias)
        self._rng = np.random.default_rng(_integer("seed", seed, 0))

    def sample(self, true_acceleration: float) -> float:
        """One reading [m/s^2] of the true absolute tip acceleration [m/s^2]."""
        a = _finite("true_acceleration", true_acceleration)
        return a + self.bias + self.noise_std * float(self._rng.standard_normal())


ACCEL_SAMPLINGS = ("instantaneous", "period_mean")
"""How the accelerometer turns the continuous acceleration into one 2 ms sample."""


class PeriodMeanAcceleration:
    """Mean tip acceleration over the period that ended at each sample.

    ``a_k = (v_k - v_{k-1}) / (t_k - t_{k-1})``: what an accelerometer with an integrating
    (box-car) anti-alias filter over its sample period reads. Unlike a point sample it keeps
    every velocity change, impulsive ones included (a strike, a proof-mass end-stop impact),
    so that the sum of ``a_k (t_k - t_{k-1})`` is exactly ``v_N - v_0``. The price is half a
    period of delay. The first sample has no previous one and is the instantaneous value.
    """

    def __init__(self) -> None:
        self._last: tuple[int, float] | None = None

    def update(self, t_ns: int, velocity: float, instantaneous_acceleration: float) -> float:
        """The sample at ``t_ns`` [m/s^2] from the true tip velocity [m/s] at ``t_ns``.

        Raises
        ------
        ValueError
            If ``t_ns`` does not increase or a value is non-finite.
        """
        v = _finite("velocity", velocity)
        a = _finite("instantaneous_acceleration", instantaneous_acceleration)
        t_ns = int(t_ns)
        if self._last is not None and t_ns <= self._last[0]:
            raise PlantError(f"t_ns: {t_ns} ns does not increase (last {self._last[0]} ns)")
        previous, self._last = self._last, (t_ns, v)
        if previous is None:
            return a
        return (v - previous[1]) / ((t_ns - previous[0]) * 1e-9)


class VisionCamera:
    """Landmark vision: samples the tip position every ``period_ns``, late by ``latency_ns``.

    Parameters
    ----------
    period_ns : int
        Time between exposures [ns], >= 1; exposures are at the multiples of it.
    noise_std : float
        Position noise standard deviation [m].
    latency_ns : int
        Processing delay from exposure to publication [ns], >= 0.
    dropout_probability : float
        Probability that a sample is lost (landmark not found), in [0, 1].
    seed : int
        Seed of the noise / dropout generator.
    """

    def __init__(self, period_ns: int, noise_std: float, latency_ns: int, dropout_probability: float, seed: int) -> None:
        self.period_ns = _integer("period_ns", period_ns, 1)
        self.noise_std = _nonneg("noise_std", noise_std)
        self.latency_ns = _integer("latency_ns", latency_ns, 0)
        p = _nonneg("dropout_probability", dropout_probability)
        if p > 1:
            raise PlantError(f"dropout_probability: must be in [0, 1], got {dropout_probability!r}")
        self.dropout_probability = p
        self._rng = np.random.default_rng(_integer("seed", seed, 0))
        self._next_exposure_ns: int | None = None
        self._pending: collections.deque[tuple[int, float, bool]] = collections.deque()
        self._last_t_ns: int | None = None

    def observe(self, t_ns: int, true_position: float) -> list[tuple[int, float, bool]]:
        """Feed the true tip position at plant time ``t_ns``; get the samples to publish now.

        Call once per plant step with increasing ``t_ns``. An exposure instant t_e (a
        multiple of ``period_ns``) is taken at the first call with ``t_ns >= t_e`` (with
        that call's position) and published at the first call with
        ``t_ns >= t_e + latency_ns``.

        Returns
        -------
        list of (int, float, bool)
            (exposure stamp [ns], measured position [m], valid); a dropout gives
            valid = False and position NaN.

        Raises
        ------
        ValueError
            If ``t_ns`` is negative, not an integer, or goes backwards; or the position is
            not finite.
        """
        t = _integer("t_ns", t_ns, 0)
        y = _finite("true_position", true_position)
        if self._last_t_ns is not None and t < self._last_t_ns:
            raise PlantError(f"t_ns: time went backwards ({t} < {self._last_t_ns})")
        self._last_t_ns = t
        if self._next_exposure_ns is None:
            self._next_exposure_ns = -(-t // self.period_ns) * self.period_ns
        while t >= self._next_exposure_ns:
            if self._rng.random() < self.dropout_probability:
                sample = (self._next_exposure_ns, math.nan, False)
            else:
                sample = (self._next_exposure_ns, y + self.noise_std * float(self._rng.standard_normal()), True)
            self._pending.append(sample)
            self._next_exposure_ns += self.period_ns
        out = []
        while self._pending and t >= self._pending[0][0] + self.latency_ns:
            out.append(self._pending.popleft())
        return out


COUNTS_LIMIT = 2**63 - 1
"""The int64 range of ``BaseEncoder.counts``: :meth:`Encoder.read` saturates there."""


class Encoder:
    """Incremental optical encoder on the motor shaft.

    Parameters
    ----------
    counts_per_rev : int
        Counts per motor revolution (after quadrature decoding), >= 1.
    """

    def __init__(self, counts_per_rev: int = 2000) -> None:
        self.counts_per_rev = _integer("counts_per_rev", counts_per_rev, 1)
        self.rad_per_count = 2.0 * math.pi / self.counts_per_rev

    def read(self, motor_angle: float) -> tuple[int, float]:
        """(counts, quantized angle [rad]) for the true motor angle [rad]; counts = floor.

        The counts saturate at the int64 range of ``BaseEncoder.counts`` (a counter that
        cannot go further, instead of an overflow in the message); the angle is then the
        saturated count's.
        """
        angle = _finite("motor_angle", motor_angle)
        counts = min(max(math.floor(angle / self.rad_per_count + 1e-9), -COUNTS_LIMIT), COUNTS_LIMIT)
        return counts, counts * self.rad_per_count


class Lvdt:
    """LVDT between tip and proof mass: stroke + white noise.

    Parameters
    ----------
    noise_std : float
        Noise standard deviation [m].
    seed : int
    """

    def __init__(self, noise_std: float, seed: int) -> None:
        self.noise_std = _nonneg("noise_std", noise_std)
        self._rng = np.random.default_rng(_integer("seed", seed, 0))

    def read(self, stroke: float) -> float:
        """One reading [m] of the true stroke s = Y - y [m]."""
        s = _finite("stroke", stroke)
        return s + self.noise_std * float(self._rng.standard_normal())
