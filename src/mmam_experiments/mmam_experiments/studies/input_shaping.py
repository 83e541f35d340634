"""Input shapers for rest-to-rest moves: zero vibration (ZV), zero vibration and derivative
(ZVD) and extra-insensitive (EI), designed from a mode's frequency and damping. Pure (numpy).

A shaper is a train of impulses ``(t_i, A_i)`` with ``sum A_i = 1``; a reference convolved
with it moves the plant without exciting the mode it was designed for. For a mode of natural
frequency ``w`` and damping ``z`` (damped frequency ``wd = w sqrt(1 - z^2)``, half period
``Td/2 = pi / wd``, ``K = exp(-z pi / sqrt(1 - z^2))``):

* ZV:  ``A = [1, K] / (1 + K)`` at ``t = [0, Td/2]``;
* ZVD: ``A = [1, 2K, K^2] / (1 + K)^2`` at ``t = [0, Td/2, Td]``;
* EI (Singer and Seering, vibration tolerance ``V``): ``A = [(1 + V)/4, (1 - V)/2, (1 + V)/4]``
  at ``t = [0, Td/2, Td]`` (the undamped design; with the small damping of a beam the residual
  at the design frequency stays near ``V``).

The residual vibration of a shaper on a mode (the amplitude left after the last impulse, as a
fraction of an unshaped impulse's, Singer and Seering Eq. 3)::

    V(w, z) = exp(-z w t_n) sqrt(C^2 + S^2),  C = sum A_i exp(z w t_i) cos(wd t_i),
                                             S = sum A_i exp(z w t_i) sin(wd t_i)

is 0 for ZV and ZVD at the design point (ZVD also has a zero derivative in ``w`` there), and
:func:`residual_vibration` gives it for a frequency error. On the 2 ms grid an impulse time
that falls between samples is split between its two neighbours in proportion (linear
interpolation), which keeps ``sum A_i = 1`` and the first moment; :func:`shape` applies it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from mmam_experiments.errors import ExperimentError

__all__ = ["Shaper", "SHAPERS", "design_shaper", "residual_vibration", "shape", "EI_TOLERANCE"]

SHAPERS = ("zv", "zvd", "ei")

EI_TOLERANCE = 0.05
"""The EI shaper's vibration tolerance at the design frequency (5 %, Singer and Seering's)."""


@dataclasses.dataclass(frozen=True)
class Shaper:
    """A train of impulses: ``times_s`` [s] from 0, ``amplitudes`` summing to 1, and what it was
    designed for (``kind``, ``frequency_hz``, ``damping``)."""

    kind: str
    frequency_hz: float
    damping: float
    times_s: tuple[float, ...]
    amplitudes: tuple[float, ...]

    @property
    def duration_s(self) -> float:
        """The delay the shaper adds to a move [s]: its last impulse's time."""
        return self.times_s[-1]


def design_shaper(kind: str, frequency_hz: float, damping: float = 0.0, tolerance: float = EI_TOLERANCE) -> Shaper:
    """The ``kind`` shaper (``zv``, ``zvd`` or ``ei``) for a mode of ``frequency_hz`` [Hz]
    (natural frequency) and ``damping`` (ratio, 0 <= z < 1).

    Raises
    ------
    ExperimentError
        For an unknown kind, or a frequency, damping or tolerance out of range.
    """
    if kind not in SHAPERS:
        raise ExperimentError(f"kind: {kind!r} is not one of {', '.join(SHAPERS)}")
    if not (isinstance(frequency_hz, (int, float)) and math.isfinite(frequency_hz) and frequency_hz > 0):
        raise ExperimentError(f"frequency_hz: must be a finite number > 0, got {frequency_hz!r}")
    if not (isinstance(damping, (int, float)) and 0.0 <= damping < 1.0):
        raise ExperimentError(f"damping: must be in [0, 1), got {damping!r}")
    if not (0.0 < tolerance < 1.0):
        raise ExperimentError(f"tolerance: must be in (0, 1), got {tolerance!r}")
    wd = 2.0 * math.pi * frequency_hz * math.sqrt(1.0 - damping**2)
    half = math.pi / wd
    k = math.exp(-damping * math.pi / math.sqrt(1.0 - damping**2))
    times: tuple[float, ...]
    amps: tuple[float, ...]
    if kind == "zv":
        times, amps = (0.0, half), (1.0 / (1.0 + k), k / (1.0 + k))
    elif kind == "zvd":
        d = (1.0 + k) ** 2
        times, amps = (0.0, half, 2.0 * half), (1.0 / d, 2.0 * k / d, k * k / d)
    else:
        v = tolerance
        times, amps = (0.0, half, 2.0 * half), ((1.0 + v) / 4.0, (1.0 - v) / 2.0, (1.0 + v) / 4.0)
    return Shaper(kind, float(frequency_hz), float(damping), times, amps)


def residual_vibration(shaper: Shaper, frequency_hz: float, damping: float | None = None) -> float:
    """The residual vibration (module docstring) of ``shaper`` on a mode of ``frequency_hz``
    and ``damping`` (default the shaper's): 0 = none left, 1 = as much as an unshaped step."""
    z = shaper.damping if damping is None else float(damping)
    w = 2.0 * math.pi * float(frequency_hz)
    wd = w * math.sqrt(1.0 - z * z)
    t = np.asarray(shaper.times_s)
    a = np.asarray(shaper.amplitudes)
    growth = np.exp(z * w * t)
    c = float(np.sum(a * growth * np.cos(wd * t)))
    s = float(np.sum(a * growth * np.sin(wd * t)))
    return math.exp(-z * w * t[-1]) * math.hypot(c, s)


def shape(reference: NDArray[np.float64], period_s: float, shaper: Shaper) -> NDArray[np.float64]:
    """``reference`` (samples every ``period_s``, held at its last value) convolved with the
    shaper, on the same grid; the result is ``len(reference)`` long.

    An impulse between two samples is split between them (module docstring).
    """
    r = np.asarray(reference, dtype=float)
    if r.ndim != 1 or r.size == 0 or not np.all(np.isfinite(r)):
        raise ExperimentError("reference: expected a 1-D array of finite samples")
    if not (math.isfinite(period_s) and period_s > 0):
        raise ExperimentError(f"period_s: must be a finite number > 0, got {period_s!r}")
    kernel = np.zeros(int(math.floor(shaper.duration_s / period_s)) + 2)
    for t, a in zip(shaper.times_s, shaper.amplitudes):
        position = t / period_s
        i = int(math.floor(position))
        frac = position - i
        kernel[i] += a * (1.0 - frac)
        kernel[i + 1] += a * frac
    padded = np.concatenate([r, np.full(kernel.size, r[-1])])
    return np.convolve(padded, kernel)[: r.size]
