"""Synthetic sensor data that follows the filter's model exactly (Eqs. 22-23), for tests and benchmarks.

Pure (numpy). The true tip acceleration is a vibration-like signal (a sinusoid plus a
random part) held over each accelerometer period, the true state is integrated exactly by
Eq. 22, and the sensors add white noise of known variance: ``u_k = a_k + w_k``,
``z = y + v``.
"""

from __future__ import annotations

import dataclasses
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.stamps import NS_PER_S

IntArray: TypeAlias = NDArray[np.int64]


@dataclasses.dataclass(frozen=True)
class SyntheticRun:
    """One simulated run.

    Attributes
    ----------
    t_ns : ndarray of int64, shape (K,)
        Accelerometer stamps ``t_k = k T`` [ns].
    truth : ndarray, shape (K, 2)
        True ``[y, y_dot]`` at ``t_k`` [m, m/s].
    true_acceleration : ndarray, shape (K,)
        True acceleration held over ``[t_k, t_{k+1})`` [m/s^2].
    acceleration : ndarray, shape (K,)
        Measured acceleration ``a_k + w_k`` [m/s^2].
    vision_steps : ndarray of int, shape (J,)
        Indices ``k`` of the steps with a vision sample (every ``N``-th, from 0).
    vision : ndarray, shape (J,)
        Measured positions ``y_k + v`` at those steps [m].
    period_s : float
    vision_every : int
    """

    t_ns: IntArray
    truth: FloatArray
    true_acceleration: FloatArray
    acceleration: FloatArray
    vision_steps: IntArray
    vision: FloatArray
    period_s: float
    vision_every: int


def simulate(
    rng: np.random.Generator,
    steps: int,
    *,
    accel_std: float,
    vision_std: float,
    period_s: float = 0.002,
    vision_every: int = 15,
    amplitude_m: float = 0.005,
    frequency_hz: float = 3.0,
    random_accel_std: float = 0.5,
    initial_state: ArrayLike | None = None,
) -> SyntheticRun:
    """Simulate ``steps`` accelerometer periods of a vibrating tip with noisy sensors.

    Parameters
    ----------
    rng : numpy.random.Generator
        Seeded by the caller.
    steps : int
        Number of accelerometer samples ``K``.
    accel_std, vision_std : float
        Sensor error std: per accelerometer sample [m/s^2] and per vision sample [m].
    period_s : float
        ``T`` [s].
    vision_every : int
        ``N``.
    amplitude_m, frequency_hz : float
        The sinusoidal part of the acceleration is ``-(2 pi f)^2 A sin(2 pi f t)``.
    random_accel_std : float
        Std of the white random part of the true acceleration [m/s^2].
    initial_state : ndarray, shape (2,), optional
        True ``[y, y_dot]`` at ``t_0``; default ``[0, 2 pi f A]`` (the sinusoid's).

    Returns
    -------
    SyntheticRun
    """
    omega = 2.0 * np.pi * frequency_hz
    t_s = np.arange(steps) * period_s
    true_acceleration = -(omega**2) * amplitude_m * np.sin(omega * t_s) + random_accel_std * rng.standard_normal(steps)
    truth = np.empty((steps, 2))
    x = np.array([0.0, omega * amplitude_m]) if initial_state is None else np.asarray(initial_state, dtype=float)
    T = period_s
    for k in range(steps):
        truth[k] = x
        a = true_acceleration[k]
        x = np.array([x[0] + T * x[1] + 0.5 * T * T * a, x[1] + T * a])
    acceleration = true_acceleration + accel_std * rng.standard_normal(steps)
    vision_steps = np.arange(0, steps, vision_every)
    vision = truth[vision_steps, 0] + vision_std * rng.standard_normal(vision_steps.size)
    t_ns = np.arange(steps, dtype=np.int64) * int(round(period_s * NS_PER_S))
    return SyntheticRun(t_ns, truth, true_acceleration, acceleration, vision_steps, vision, period_s, vision_every)
