"""Modes of the clamped Euler-Bernoulli beam with a concentrated tip mass (Eqs. 1-8).

Pure module (numpy/scipy only). The beam of length L, mass per length m and flexural
rigidity EI is clamped at x = 0 (on the slide base) and carries the concentrated mass M at
x = L (coil, housing and accelerometer; the proof mass is modelled separately, see
``model.py``). :func:`solve_modes` returns the first n roots of the frequency equation
(Eq. 5), the mode shapes of Eq. 4 normalised by Eq. 6 and the modal quantities the model
needs.
"""

from __future__ import annotations

import dataclasses
import math
from typing import cast

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_plant_sim.errors import PlantError

__all__ = ["BeamModes", "solve_modes", "frequency_equation", "MAX_MODES"]

MAX_MODES = 20
"""Largest number of modes :func:`solve_modes` accepts (beta*L ~ 60: cosh stays finite)."""

_QUADRATURE_POINTS_PER_MODE = 48


def frequency_equation(beta_l: ArrayLike, mass_ratio: float) -> FloatArray:
    """Left side of Eq. 5 divided by cosh(beta L) (same roots, bounded values).

    Parameters
    ----------
    beta_l : array_like
        Dimensionless wavenumber beta*L [-].
    mass_ratio : float
        M / (m L), tip mass over beam mass [-].

    Returns
    -------
    ndarray
        mu z (cos z tanh z - sin z) + 1/cosh z + cos z with z = beta L, mu = M/(mL).
        Eq. 5 multiplied by L/L: (M/m) beta = mu z.
    """
    z = np.asarray(beta_l, dtype=float)
    return cast(FloatArray, mass_ratio * z * (np.cos(z) * np.tanh(z) - np.sin(z)) + 1.0 / np.cosh(z) + np.cos(z))


@dataclasses.dataclass(frozen=True)
class BeamModes:
    """The first n modes of the clamped beam with tip mass M (Eqs. 4-6).

    Every array has shape (n,). Modes are normalised by Eq. 6 (unit modal mass) and signed
    so that phi_i(L) > 0.

    Attributes
    ----------
    beta : ndarray
        Wavenumbers beta_i [1/m], roots of Eq. 5.
    omega : ndarray
        Natural frequencies omega_i = beta_i^2 sqrt(EI/m) [rad/s].
    freq_hz : ndarray
        omega_i / (2 pi) [Hz].
    phi_L : ndarray
        phi_i(L), tip displacement per unit modal coordinate [1/sqrt(kg)] (Eq. 8).
    dphi2_0 : ndarray
        phi_i''(0) [1/(m^2 sqrt(kg))] (clamp moment, Eq. 10).
    dphi3_0 : ndarray
        phi_i'''(0) [1/(m^3 sqrt(kg))] (clamp shear, Eq. 10).
    participation : ndarray
        Gamma_i = m int_0^L phi_i dx + M phi_i(L) [sqrt(kg)] (the bracket of Eq. 7).
    integral_m_phi : ndarray
        m int_0^L phi_i dx [sqrt(kg)].
    coefficients : ndarray
        c_i of Eq. 4 [1/sqrt(kg)].
    gamma : ndarray
        gamma_i of Eq. 4 [-].
    length : float
        Beam length L [m].
    """

    beta: FloatArray
    omega: FloatArray
    freq_hz: FloatArray
    phi_L: FloatArray
    dphi2_0: FloatArray
    dphi3_0: FloatArray
    participation: FloatArray
    integral_m_phi: FloatArray
    coefficients: FloatArray
    gamma: FloatArray
    length: float
    _gamma_minus_one: FloatArray | None = dataclasses.field(repr=False, default=None)

    @property
    def n_modes(self) -> int:
        """Number of modes n."""
        return int(self.beta.size)

    @property
    def beta_L(self) -> FloatArray:
        """Dimensionless roots beta_i L of Eq. 5 [-]."""
        return self.beta * self.length

    def shape(self, x: ArrayLike, derivative: int = 0) -> FloatArray:
        """Mode shapes phi_i(x) of Eq. 4 (or their x-derivatives).

        Parameters
        ----------
        x : array_like, shape (k,)
            Positions along the beam, 0 <= x <= L [m].
        derivative : int
            Order of the x-derivative, 0..4.

        Returns
        -------
        ndarray, shape (n, k)
            phi_i^(derivative)(x_j) [1/(m^derivative sqrt(kg))].

        Raises
        ------
        ValueError
            If x is outside [0, L] or non-finite, or derivative is not 0..4.
        """
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        if not np.all(np.isfinite(xs)) or np.any(xs < 0) or np.any(xs > self.length * (1 + 1e-12)):
            raise PlantError(f"x: positions must be finite and within [0, L = {self.length} m]")
        if derivative not in (0, 1, 2, 3, 4):
            raise PlantError(f"derivative: must be 0..4, got {derivative!r}")
        # _gamma_minus_one is None only for a BeamModes not built by solve_modes (none is).
        gamma_minus_one = cast(FloatArray, self._gamma_minus_one)
        return self.coefficients[:, None] * _shape(self.beta, self.gamma, gamma_minus_one, xs, derivative)


def _shape(beta: FloatArray, gamma: FloatArray, gamma_minus_one: FloatArray, x: FloatArray, derivative: int) -> FloatArray:
    """Eq. 4 without c_i (and its x-derivatives), shape (n, len(x)), without cancellation.

    sin - sinh - gamma (cos - cosh) = sin - gamma cos + (gamma - 1) cosh + e^{-beta x}:
    sinh and gamma cosh both grow like e^{beta x}/2 and cancel (gamma -> 1 for high modes),
    so (gamma - 1) is passed in closed form.
    """
    b = beta[:, None]
    g = gamma[:, None]
    gm1 = gamma_minus_one[:, None]
    bx = b * x[None, :]
    d = derivative % 4
    sin, cos = np.sin(bx), np.cos(bx)
    trig = (sin - g * cos, cos + g * sin, -sin + g * cos, -cos - g * sin)[d]
    hyper = (np.cosh(bx) if derivative % 2 == 0 else np.sinh(bx)) * gm1 + (-1.0) ** derivative * np.exp(-bx)
    return b**derivative * (trig + hyper)


def solve_modes(rig: RigParameters, n_modes: int = 3) -> BeamModes:
    """Solve Eq. 5 for the first ``n_modes`` roots and build the normalised modes.

    Parameters
    ----------
    rig : RigParameters
        Uses L [m], m [kg/m], M [kg], E [Pa], I [m^4].
    n_modes : int
        Number of modes, 1..MAX_MODES.

    Returns
    -------
    BeamModes

    Raises
    ------
    ValueError
        If ``n_modes`` is not an integer in 1..MAX_MODES.

    Notes
    -----
    Eq. 5 is divided by cosh(beta L) (:func:`frequency_equation`); its roots are bracketed
    on a grid of step 0.05 in beta L (roots are ~pi apart) and refined with Brent's method.
    With M = 0 the roots are the clamped-free ones, 1.8751, 4.6941, 7.8548, ...
    """
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or not 1 <= n_modes <= MAX_MODES:
        raise PlantError(f"n_modes: must be an integer in 1..{MAX_MODES}, got {n_modes!r}")
    n = int(n_modes)
    length, m, tip_mass = rig.L, rig.m, rig.M
    mass_ratio = tip_mass / (m * length)
    grid = np.arange(1e-3, (n + 1) * math.pi, 0.05)
    values = frequency_equation(grid, mass_ratio)
    roots: list[float] = []
    for k in np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0]:
        roots.append(brentq(frequency_equation, grid[k], grid[k + 1], args=(mass_ratio,), xtol=1e-14, rtol=1e-15))
        if len(roots) == n:
            break
    if len(roots) < n:  # cannot happen for finite M: one root per interval of pi
        raise PlantError(f"n_modes: found only {len(roots)} roots of Eq. 5")
    beta_l = np.array(roots)
    beta = beta_l / length
    cos_bl, cosh_bl, sin_bl = np.cos(beta_l), np.cosh(beta_l), np.sin(beta_l)
    gamma = (sin_bl + np.sinh(beta_l)) / (cos_bl + cosh_bl)
    gamma_minus_one = (sin_bl - cos_bl - np.exp(-beta_l)) / (cos_bl + cosh_bl)

    # Gauss-Legendre quadrature of the unscaled shapes for Eq. 6 and m int phi dx.
    nodes, weights = np.polynomial.legendre.leggauss(_QUADRATURE_POINTS_PER_MODE * n)
    x = 0.5 * length * (nodes + 1.0)
    w = 0.5 * length * weights
    raw = _shape(beta, gamma, gamma_minus_one, x, 0)
    raw_tip = _shape(beta, gamma, gamma_minus_one, np.array([length]), 0)[:, 0]
    modal_mass = m * (raw**2 @ w) + tip_mass * raw_tip**2
    coefficients = np.sign(raw_tip) / np.sqrt(modal_mass)
    phi_l = coefficients * raw_tip
    integral_m_phi = m * coefficients * (raw @ w)
    at_zero = np.array([0.0])
    dphi2_0 = coefficients * _shape(beta, gamma, gamma_minus_one, at_zero, 2)[:, 0]
    dphi3_0 = coefficients * _shape(beta, gamma, gamma_minus_one, at_zero, 3)[:, 0]
    omega = beta**2 * math.sqrt(rig.EI / m)
    return BeamModes(
        beta=beta,
        omega=omega,
        freq_hz=omega / (2 * math.pi),
        phi_L=phi_l,
        dphi2_0=dphi2_0,
        dphi3_0=dphi3_0,
        participation=integral_m_phi + tip_mass * phi_l,
        integral_m_phi=integral_m_phi,
        coefficients=coefficients,
        gamma=gamma,
        length=length,
        _gamma_minus_one=gamma_minus_one,
    )
