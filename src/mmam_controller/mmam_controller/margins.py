"""Stability margins of an LQR design, the loop broken at one actuator (pure: numpy/scipy).

The state feedback ``u = -K x`` on the discrete design model ``x(k+1) = A x(k) + B u(k)``
(with the integral state when the mode has one: the gain acts on it too). Breaking the loop at
input ``i`` and keeping the others closed gives the open loop seen by that actuator,

    A_i = A - B_(-i) K_(-i),      L_i(z) = K_i (z I - A_i)^-1 B_i,

and the closed loop ``A_i - g B_i K_i`` for a gain factor ``g`` on that actuator (``g = 1``:
the design). Two margins, each the classical one of the loop ``L_i``:

* **gain margin**: the interval ``[g_low, g_up]`` around 1 in which the closed loop's spectral
  radius stays below 1 (bisection in log g, capped at ``max_factor``: a margin of
  ``20 log10(max_factor)`` dB means "at least"); reported as ``20 log10 g_up`` (upward),
  ``-20 log10 g_low`` (downward) and their minimum (the margin the Pareto search requires,
  :func:`input_gain_margins`);
* **phase margin**: at each gain crossover ``|L_i(e^{j w T})| = 1`` (0 < w < pi / T), the phase
  lag ``phi`` that would make ``1 + e^{-j phi} L_i = 0``, ``|wrap(arg L_i + pi)|``; the smallest
  over the crossovers, and its frequency. No crossover: no phase margin (None).

A discrete LQR has no guaranteed margins (the continuous-time 60 deg / [-6 dB, inf) hold only
for ``T -> 0``); these are measured, not assumed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from mmam_common.rig.arrays import FloatArray
from mmam_controller.design import ControllerGain, augment_with_integral

__all__ = ["InputMargins", "design_margins", "input_gain_margins", "loop_margins"]

MAX_FACTOR = 100.0
"""Largest gain factor searched (40 dB): a margin there means "at least 40 dB"."""

_GRID_POINTS = 20_000
"""Log-spaced frequencies of the crossover search, 1e-4 Hz to Nyquist: the beam modes' peaks
(damping 1 %, half-power width 2 % of the frequency) span about 40 grid points each."""


@dataclasses.dataclass(frozen=True)
class InputMargins:
    """The margins of the loop broken at one input (module docstring).

    Attributes
    ----------
    input_name : str
    gain_up_db, gain_down_db : float
        ``20 log10 g_up`` and ``-20 log10 g_low`` [dB]; ``-inf`` both if the design is unstable.
    phase_margin_deg : float or None
        Smallest phase margin over the gain crossovers [deg]; None without a crossover.
    crossover_hz : float or None
        Frequency of that crossover [Hz].
    """

    input_name: str
    gain_up_db: float
    gain_down_db: float
    phase_margin_deg: float | None
    crossover_hz: float | None

    @property
    def gain_margin_db(self) -> float:
        """``min(gain_up_db, gain_down_db)`` [dB]."""
        return min(self.gain_up_db, self.gain_down_db)


def _split(a: FloatArray, b: FloatArray, k: FloatArray, i: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(A_i, B_i, K_i): the open loop at input ``i``, the others closed."""
    others = a - np.delete(b, i, axis=1) @ np.delete(k, i, axis=0)
    return others, b[:, [i]], k[[i]]


def _gain_interval(others: FloatArray, bi: FloatArray, ki: FloatArray, max_factor: float) -> tuple[float, float] | None:
    """(g_low, g_up) of the stable interval around 1 (bisection, 40 halvings in log g); None if
    ``g = 1`` is unstable."""

    def stable(g: float) -> bool:
        return bool(np.max(np.abs(np.linalg.eigvals(others - g * bi @ ki))) < 1.0)

    if not stable(1.0):
        return None
    edges = []
    for far in (max_factor, 1.0 / max_factor):
        near = 1.0
        if stable(far):
            edges.append(far)
            continue
        for _ in range(40):
            mid = math.sqrt(near * far)
            near, far = (mid, far) if stable(mid) else (near, mid)
        edges.append(near)
    return edges[1], edges[0]


def input_gain_margins(a: FloatArray, b: FloatArray, k: FloatArray, *, max_factor: float = MAX_FACTOR) -> list[float]:
    """Gain margin [dB] at each input of ``u = -K x`` on ``x+ = A x + B u``, the loop broken there.

    ``20 log10(min(g_up, 1 / g_low))`` (module docstring); ``-inf`` for an unstable design.
    """
    out = []
    for i in range(b.shape[1]):
        interval = _gain_interval(*_split(a, b, k, i), max_factor)
        out.append(-math.inf if interval is None else 20.0 * math.log10(min(interval[1], 1.0 / interval[0])))
    return out


def _phase_margin(others: FloatArray, bi: FloatArray, ki: FloatArray, dt: float) -> tuple[float | None, float | None]:
    """(phase margin [deg], crossover [Hz]) of ``L(z) = K_i (zI - A_i)^-1 B_i``."""
    # A direct solve per frequency: A_i may be defective (the slide's rigid-body pole and the
    # integral both at z = 1), so no eigen-decomposition.
    n = others.shape[0]

    def loop(f_hz: float | FloatArray) -> NDArray[np.complex128]:
        z = np.exp(2j * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float)) * dt)
        resolvent = z[:, None, None] * np.eye(n) - others
        rhs = np.broadcast_to(bi.astype(complex), (z.size, n, 1))
        return np.asarray((ki @ np.linalg.solve(resolvent, rhs))[:, 0, 0], dtype=np.complex128)

    nyquist = 0.5 / dt
    # The open loop's own resonances are on the grid, so a narrow peak is never stepped over.
    poles = np.abs(np.angle(np.linalg.eigvals(others))) / (2 * math.pi * dt)
    freqs = np.union1d(np.geomspace(1e-4, nyquist * (1 - 1e-9), _GRID_POINTS), poles[(poles > 1e-4) & (poles < nyquist)])
    excess = np.log(np.abs(loop(freqs)))
    best: tuple[float, float] | None = None
    for j in np.nonzero(np.sign(excess[:-1]) != np.sign(excess[1:]))[0]:
        f_c = brentq(lambda f: float(np.log(abs(loop(f)[0]))), freqs[j], freqs[j + 1], xtol=1e-12 * freqs[j])
        lag = abs(math.remainder(float(np.angle(loop(f_c)[0])) + math.pi, 2 * math.pi))
        if best is None or lag < best[0]:
            best = (lag, float(f_c))
    if best is None:
        return None, None
    return math.degrees(best[0]), best[1]


def loop_margins(a: FloatArray, b: FloatArray, k: FloatArray, dt: float, input_names: Sequence[str], *,
                 max_factor: float = MAX_FACTOR) -> list[InputMargins]:
    """Gain and phase margins at each input (module docstring).

    Parameters
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n, m)
    k : ndarray, shape (m, n)
        The design model and its gain (``u = -K x``).
    dt : float
        Sample period [s].
    input_names : sequence of str, length m
    max_factor : float
        Gain factors searched up to this (and down to its inverse).

    Returns
    -------
    list of InputMargins
    """
    out = []
    for i, name in enumerate(input_names):
        others, bi, ki = _split(a, b, k, i)
        interval = _gain_interval(others, bi, ki, max_factor)
        if interval is None:
            out.append(InputMargins(name, -math.inf, -math.inf, None, None))
            continue
        phase, crossover = _phase_margin(others, bi, ki, dt)
        out.append(InputMargins(name, 20.0 * math.log10(interval[1]), -20.0 * math.log10(interval[0]), phase, crossover))
    return out


def design_margins(gain: ControllerGain, *, max_factor: float = MAX_FACTOR) -> list[InputMargins]:
    """:func:`loop_margins` of an LQR design on its design model (with the integral state when
    the mode has one), one entry per input it drives."""
    model = augment_with_integral(gain.plant, "y") if gain.integral else gain.plant
    return loop_margins(model.A, model.B, gain.lqr.K, model.dt, model.input_names, max_factor=max_factor)
