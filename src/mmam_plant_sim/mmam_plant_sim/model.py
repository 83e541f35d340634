"""Linear model of beam + MMAM actuator + slide base, by Lagrange (assumed modes).

Pure module (numpy/scipy/control). Generalized coordinates: the modal coordinates
q_1..q_n of the deflection relative to the base, w(x, t) = sum phi_i(x) q_i (Eqs. 3-6), the
slide position X, and the proof-mass stroke s = Y - y (LVDT). With the kinetic energy

    T = 1/2 m_s X'^2 + 1/2 int m (X' + w')^2 dx + 1/2 M (X' + w'(L))^2
        + 1/2 m_c (X' + w'(L) + s')^2,

(m_s = J (N/r)^2) and Eq. 6 the mass matrix is

    M = [[I_n, Gamma, 0], [Gamma^T, m_s + m L + M, 0], [0, 0, 0]] + m_c v v^T,
    v = [phi(L), 1, 1],

with Gamma_i = m int phi_i + M phi_i(L) (Eq. 7's bracket). Stiffness diag(omega_i^2, 0, K1),
damping diag(2 zeta omega_i, (B2 + Kt2 Ke2 / R2)(N/r)^2, B1 + Kt1 Ke1 / R1), generalized
forces: coil Kt1 V_m / R1 on s (internal force between tip and proof mass, Eq. 20
corrected), motor (N/r) Kt2 V_b / R2 on X (Eq. 10), external tip force F on X and
phi_i(L) F on q_i. See docs/model.md for the derivation and the paper's typos.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_plant_sim.beam import BeamModes, solve_modes
from mmam_plant_sim.errors import PlantError

if TYPE_CHECKING:
    import control

__all__ = [
    "GeneralizedModel",
    "LinearModel",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "build_generalized_model",
    "build_linear_model",
    "build_reaction_ignored_model",
    "discretize",
    "transfer_function",
    "frequency_response",
    "actuator_natural_frequency",
    "rigid_slide",
]

INPUT_NAMES = ("V_m", "V_b", "F_ext")
"""Inputs: coil voltage [V], base motor voltage [V], external tip force [N]."""

OUTPUT_NAMES = ("y", "y_dot", "s", "X", "y_ddot")
"""Outputs: absolute tip position [m], velocity [m/s], stroke [m], slide [m], tip accel [m/s^2]."""


@dataclasses.dataclass(frozen=True)
class GeneralizedModel:
    """Second-order form M g'' + D g' + K g = B_u u (+ other generalized forces).

    Attributes
    ----------
    mass, damping, stiffness : ndarray, shape (n_g, n_g)
        Mass [kg], damping [N s/m], stiffness [N/m] matrices (modal rows in modal units).
    input_matrix : ndarray, shape (n_g, 3)
        Generalized force per input [V_m, V_b, F_ext].
    coordinate_names : tuple of str
        ``q1..qn``, optionally ``X_m`` (motor side of the chain, split_motor), ``X``, ``s``.
    modes : BeamModes
    """

    mass: FloatArray
    damping: FloatArray
    stiffness: FloatArray
    input_matrix: FloatArray
    coordinate_names: tuple[str, ...]
    modes: BeamModes

    def index(self, name: str) -> int:
        """Position of a coordinate."""
        return self.coordinate_names.index(name)


def _force_constants(rig: RigParameters) -> dict[str, float]:
    """Forces per command volt and dampings of the two drives (the one place the amplifier acts).

    Voltage amplifiers (Fig. 3, Eqs. 9-12): force Kt V / R and back-EMF damping Kt Ke / R.
    Current amplifiers (``rig.amplifier == "current"``, Section 2): force Kt G u, no back-EMF
    damping (the current loop supplies whatever voltage the back EMF takes).
    """
    n_over_r = 1.0 / rig.meters_per_motor_rad
    electrical = not rig.current_amplifier
    return {
        "coil_force_per_volt": rig.Kt1 * rig.coil_gain,  # [N/V], Eq. 20 corrected
        "stroke_damping": rig.B1 + (rig.Kt1 * rig.Ke1 / rig.R1 if electrical else 0.0),  # [N s/m], Eq. 20
        "motor_force_per_volt": n_over_r * rig.Kt2 * rig.base_gain,  # [N/V] at the slide, Eq. 10
        "slide_damping": (rig.B2 + (rig.Kt2 * rig.Ke2 / rig.R2 if electrical else 0.0)) * n_over_r**2,  # [N s/m]
    }


def rigid_slide(rig: RigParameters) -> tuple[float, float]:
    """The slide carrying the beam and actuator as a rigid load (m_s + m L + M + m_c):
    ``X'' = accel_per_volt V_b - X' / time_constant``; returns (accel_per_volt [m/s^2/V],
    time_constant [s]) (Eq. 10 without the beam's reaction, as :func:`build_reaction_ignored_model`)."""
    k = _force_constants(rig)
    total_mass = rig.slide_equivalent_mass + rig.m * rig.L + rig.M + rig.m_c
    if not k["slide_damping"] > 0:
        return k["motor_force_per_volt"] / total_mass, math.inf
    return k["motor_force_per_volt"] / total_mass, total_mass / k["slide_damping"]


def coil_current(rig: RigParameters, command_v: float, stroke_velocity: float) -> float:
    """Coil current [A] for an applied command [V] at stroke velocity s' [m/s]:
    ``(V - Ke1 s') / R1`` (voltage amplifier) or ``G1 u`` (current amplifier)."""
    if rig.current_amplifier:
        return rig.coil_gain * command_v
    return (command_v - rig.Ke1 * stroke_velocity) / rig.R1


def build_generalized_model(rig: RigParameters, n_modes: int = 3, split_motor: bool = False) -> GeneralizedModel:
    """Assemble the Lagrangian mass, damping, stiffness and input matrices.

    Parameters
    ----------
    rig : RigParameters
    n_modes : int
        Beam modes kept (Eq. 8: 2 or 3 suffice).
    split_motor : bool
        If True, add the motor side of the chain drive X_m (carrying m_s, the motor damping
        and the motor force) separately from the slide X (carrying the beam and actuator,
        the external force); used by the backlash model. Otherwise m_s sits on X.

    Returns
    -------
    GeneralizedModel
    """
    modes = solve_modes(rig, n_modes)
    n = modes.n_modes
    k = _force_constants(rig)
    names = tuple(f"q{i + 1}" for i in range(n)) + (("X_m",) if split_motor else ()) + ("X", "s")
    n_g = len(names)
    ix = names.index("X")
    im = names.index("X_m") if split_motor else ix
    i_s = names.index("s")
    mass = np.zeros((n_g, n_g))
    mass[:n, :n] = np.eye(n)
    mass[:n, ix] = mass[ix, :n] = modes.participation
    mass[ix, ix] = rig.m * rig.L + rig.M
    mass[im, im] += rig.slide_equivalent_mass
    v = np.zeros(n_g)
    v[:n] = modes.phi_L
    v[ix] = 1.0
    v[i_s] = 1.0
    mass += rig.m_c * np.outer(v, v)
    stiffness = np.zeros((n_g, n_g))
    stiffness[:n, :n] = np.diag(modes.omega**2)
    stiffness[i_s, i_s] = rig.K1
    damping = np.zeros((n_g, n_g))
    damping[:n, :n] = np.diag(2.0 * rig.modal_damping * modes.omega)
    damping[im, im] = k["slide_damping"]
    damping[i_s, i_s] = k["stroke_damping"]
    inputs = np.zeros((n_g, 3))
    inputs[i_s, 0] = k["coil_force_per_volt"]
    inputs[im, 1] = k["motor_force_per_volt"]
    inputs[:n, 2] = modes.phi_L
    inputs[ix, 2] = 1.0
    return GeneralizedModel(mass, damping, stiffness, inputs, names, modes)


@dataclasses.dataclass(frozen=True)
class LinearModel:
    """State-space model x' = A x + B u, y = C x + D u (or its ZOH discretisation).

    Attributes
    ----------
    A, B, C, D : ndarray
    state_names, input_names, output_names : tuple of str
    dt : float or None
        Sampling period [s]; None for the continuous model.
    modes : BeamModes or None
        The beam modes the model was built from.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    dt: float | None = None
    modes: BeamModes | None = dataclasses.field(default=None, repr=False, compare=False)


def _state_space_from_second_order(
    mass: FloatArray, damping: FloatArray, stiffness: FloatArray, forces: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Interleaved [g1, g1', g2, g2', ...] first-order form of M g'' + D g' + K g = F u."""
    n_g = mass.shape[0]
    minv = np.linalg.inv(mass)
    a = np.zeros((2 * n_g, 2 * n_g))
    b = np.zeros((2 * n_g, forces.shape[1]))
    pos = np.arange(n_g) * 2
    a[pos, pos + 1] = 1.0
    a[np.ix_(pos + 1, pos)] = -minv @ stiffness
    a[np.ix_(pos + 1, pos + 1)] = -minv @ damping
    b[pos + 1] = minv @ forces
    return a, b


def _outputs(
    state_names: tuple[str, ...], a: FloatArray, b: FloatArray, phi_l: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """C, D for [y, y_dot, s, X, y_ddot] from the interleaved state of named coordinates."""
    c = np.zeros((5, len(state_names)))
    n = phi_l.size
    for i in range(n):
        if f"q{i + 1}" in state_names:  # (not with the housing held)
            c[0, state_names.index(f"q{i + 1}")] = phi_l[i]
            c[1, state_names.index(f"q{i + 1}_dot")] = phi_l[i]
    if "X" in state_names:
        c[0, state_names.index("X")] = 1.0
        c[1, state_names.index("X_dot")] = 1.0
        c[3, state_names.index("X")] = 1.0
    if "s" in state_names:
        c[2, state_names.index("s")] = 1.0
    # y'' = d/dt (y_dot) = C_ydot (A x + B u)
    c[4] = c[1] @ a
    d = np.zeros((5, b.shape[1]))
    d[4] = c[1] @ b
    return c, d


def build_linear_model(
    rig: RigParameters, n_modes: int = 3, clamp_proof_mass: bool = False, hold_base: bool = False,
    hold_housing: bool = False,
) -> LinearModel:
    """The continuous linear model of the whole plant.

    Parameters
    ----------
    rig : RigParameters
    n_modes : int
        Beam modes kept.
    clamp_proof_mass : bool
        Proof mass locked to the tip (s = 0): states s, s_dot dropped; output s stays, = 0.
    hold_base : bool
        Slide clamped (X = 0, one reading of the Fig. 8 identification rig): states X, X_dot
        dropped; the motor input V_b then has no effect (its B column is 0).
    hold_housing : bool
        The actuator housing on a fixed mount (the other reading of Fig. 8, and the model of
        Eq. 20 exactly): the beam and the slide do not move, only the stroke s remains
        (``m_c s'' + (B1 + Kt1 Ke1 / R1) s' + K1 s = (Kt1 / R1) V_m``); implies ``hold_base``.

    Returns
    -------
    LinearModel
        States [q1, q1_dot, ..., qn, qn_dot, X, X_dot, s, s_dot] (minus the dropped ones),
        inputs [V_m, V_b, F_ext] [V, V, N], outputs [y, y_dot, s, X, y_ddot]
        [m, m/s, m, m, m/s^2], ``dt = None``.
    """
    gen = build_generalized_model(rig, n_modes)
    if hold_housing and clamp_proof_mass:
        raise PlantError("hold_housing: with the proof mass clamped too, nothing is left to move")
    keep = [i for i, name in enumerate(gen.coordinate_names)
            if not ((hold_base or hold_housing) and name == "X") and not (clamp_proof_mass and name == "s")
            and not (hold_housing and name.startswith("q"))]
    names = [gen.coordinate_names[i] for i in keep]
    sub = np.ix_(keep, keep)
    a, b = _state_space_from_second_order(gen.mass[sub], gen.damping[sub], gen.stiffness[sub], gen.input_matrix[keep])
    state_names = tuple(x for name in names for x in (name, f"{name}_dot"))
    c, d = _outputs(state_names, a, b, gen.modes.phi_L)
    return LinearModel(a, b, c, d, state_names, INPUT_NAMES, OUTPUT_NAMES, None, gen.modes)


def build_reaction_ignored_model(rig: RigParameters, n_modes: int = 3) -> LinearModel:
    """The plant with the beam's reaction on the slide ignored (dashed curves, Figs. 6-7).

    The slide, with the beam and actuator as a rigid load (m_s + m L + M + m_c), obeys
    Eq. 10 without M_b and F_b; its acceleration then drives the beam and actuator as a
    prescribed base motion (Eq. 7, the X'' term). Same states, inputs and outputs as
    :func:`build_linear_model`.
    """
    gen = build_generalized_model(rig, n_modes)
    k = _force_constants(rig)
    ix = gen.index("X")
    rest = [i for i in range(len(gen.coordinate_names)) if i != ix]
    total_mass = rig.slide_equivalent_mass + rig.m * rig.L + rig.M + rig.m_c
    # Rows of M for the beam/actuator coordinates r: M_rr r'' + M_rX X'' + D r' + K r = Q_r.
    # X'' = (Q_X - c_X X') / m_total is independent of r: X'' = a_x X' + b_x u.
    a_x = -k["slide_damping"] / total_mass
    b_x = np.zeros(3)
    b_x[1] = k["motor_force_per_volt"] / total_mass
    m_rr = gen.mass[np.ix_(rest, rest)]
    m_rx = gen.mass[rest, ix]
    minv = np.linalg.inv(m_rr)
    names = gen.coordinate_names
    state_names = tuple(x for name in names for x in (name, f"{name}_dot"))
    n_x = len(state_names)
    a = np.zeros((n_x, n_x))
    b = np.zeros((n_x, 3))
    pos = {name: 2 * i for i, name in enumerate(names)}
    px = pos["X"]
    a[px, px + 1] = 1.0
    a[px + 1, px + 1] = a_x
    b[px + 1] = b_x
    rp = np.array([pos[names[i]] for i in rest])
    a[rp, rp + 1] = 1.0
    a[np.ix_(rp + 1, rp)] = -minv @ gen.stiffness[np.ix_(rest, rest)]
    a[np.ix_(rp + 1, rp + 1)] = -minv @ gen.damping[np.ix_(rest, rest)]
    coupling = -minv @ m_rx
    a[rp + 1, px + 1] += coupling * a_x
    b[rp + 1] = minv @ gen.input_matrix[rest] + np.outer(coupling, b_x)
    c, d = _outputs(state_names, a, b, gen.modes.phi_L)
    return LinearModel(a, b, c, d, state_names, INPUT_NAMES, OUTPUT_NAMES, None, gen.modes)


def discretize(model: LinearModel, dt: float) -> LinearModel:
    """Exact zero-order-hold discretisation.

    Parameters
    ----------
    model : LinearModel
        A continuous model (``dt is None``).
    dt : float
        Sampling period [s], finite and > 0.

    Returns
    -------
    LinearModel
        A_d = e^{A dt}, B_d = int_0^dt e^{A t} dt B, same C, D (the output at the sample
        instant; y_ddot uses the input held over the following period), ``dt`` set.

    Raises
    ------
    ValueError
        If ``dt`` is not finite and positive, or the model is already discrete.
    """
    if model.dt is not None:
        raise PlantError(f"model: already discrete (dt = {model.dt} s)")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise PlantError(f"dt: must be a finite positive period in seconds, got {dt!r}")
    ad, bd = zoh_matrices(model.A, model.B, float(dt))
    return dataclasses.replace(model, A=ad, B=bd, dt=float(dt))


def zoh_matrices(a: FloatArray, b: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """(e^{A dt}, int_0^dt e^{A t} dt B) from the exponential of the augmented matrix."""
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a * dt
    aug[:n, n:] = b * dt
    e = expm(aug)
    return e[:n, :n], e[:n, n:]


def _siso(model: LinearModel, input_name: str, output_name: str) -> tuple[FloatArray, ...]:
    if input_name not in model.input_names:
        raise PlantError(f"input_name: {input_name!r} is not one of {', '.join(model.input_names)}")
    if output_name not in model.output_names:
        raise PlantError(f"output_name: {output_name!r} is not one of {', '.join(model.output_names)}")
    j = model.input_names.index(input_name)
    i = model.output_names.index(output_name)
    return model.A, model.B[:, [j]], model.C[[i]], model.D[[i]][:, [j]]


def transfer_function(model: LinearModel, input_name: str, output_name: str) -> control.TransferFunction:
    """SISO transfer function from one input to one output (Eqs. 9, 11, 12 equivalents).

    Raises
    ------
    ValueError
        If a name is not an input/output of the model.
    """
    a, b, c, d = _siso(model, input_name, output_name)
    import control  # here, not at the top: importing python-control costs 1-2 s of every node's start-up

    sys = control.ss(a, b, c, d) if model.dt is None else control.ss(a, b, c, d, model.dt)
    return control.ss2tf(sys)


def frequency_response(
    model: LinearModel, input_name: str, output_name: str, freqs_hz: ArrayLike
) -> NDArray[np.complex128]:
    """Complex response C (j w I - A)^-1 B + D at the given frequencies (continuous model).

    Parameters
    ----------
    freqs_hz : array_like, shape (k,)
        Frequencies [Hz], finite and >= 0.

    Returns
    -------
    ndarray, complex, shape (k,)
        In output units per input unit.
    """
    if model.dt is not None:
        raise PlantError("model: frequency_response needs the continuous model")
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise PlantError("freqs_hz: frequencies must be finite and >= 0 Hz")
    a, b, c, d = _siso(model, input_name, output_name)
    eye = np.eye(a.shape[0])
    out = np.empty(f.size, dtype=complex)
    for k, fk in enumerate(f):
        out[k] = (c @ np.linalg.solve(2j * math.pi * fk * eye - a, b) + d)[0, 0]
    return out


def actuator_natural_frequency(rig: RigParameters) -> tuple[float, float]:
    """Natural frequency [Hz] and damping ratio of the proof mass on a fixed tip (Eq. 20).

    Eq. 20 corrected: Y/V_m = (Kt1/(R1 m_c)) / (s^2 + (Kt1 Ke1/R1 + B1)/m_c s + K1/m_c).
    """
    omega = math.sqrt(rig.K1 / rig.m_c)
    zeta = _force_constants(rig)["stroke_damping"] / (2.0 * math.sqrt(rig.K1 * rig.m_c))
    return omega / (2 * math.pi), zeta
