"""Constraint bookkeeping of the non-linear simulator: which constraints hold, and their algebra.

Pure module (numpy/scipy). :class:`ConstraintState` is the event state (end stop, chain
contact, stiction) and names the active constraints; :class:`ConstraintSet` holds, per
combination of active constraints, the matrices the simulator steps and projects with
(null-space basis, multiplier and impulse operators, the cached sub-step ZOH). The dynamics
that decide *when* a constraint engages or releases stay in :mod:`mmam_plant_sim.simulator`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import cast

import numpy as np
from scipy.linalg import null_space

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_plant_sim.model import GeneralizedModel, zoh_matrices

__all__ = ["EVENT_TOLERANCE_M", "REST_VELOCITY_MPS", "ConstraintSet", "ConstraintState"]

EVENT_TOLERANCE_M = 1e-12
"""How far past an end stop or the end of the chain play a coordinate must be for an impact [m].

A unilateral constraint is released *at* its boundary (when its force changes sign), and the
coordinate then sits on the boundary up to round-off (``X_m = X + b/2`` is a sum: its last bit
depends on the CPU's floating-point path). An exact ``>`` test there decided, by that last bit,
whether the chain re-engaged at once, and the stick-slip run that followed differed by 11 mm
between OpenBLAS kernels (measured: ``OPENBLAS_CORETYPE=Sandybridge`` against the default on
one machine). 1 pm is far above round-off at these sizes (1e-19 m) and far below what a
coordinate moves in one 0.2 ms sub-step (1e-7 m or more when it moves at all), so a real
impact is never missed or delayed by more than a sub-step."""

REST_VELOCITY_MPS = 1e-12
"""A slide velocity at or below this is rest, up to round-off [m/s]: Coulomb friction then acts
against the breakaway direction, not against the sign of the round-off. (Measured: a slide
stuck at +2e-18 m/s on one CPU path and -5e-19 m/s on another took the friction in opposite
directions; the runs then ended 11 mm apart.) The slide moves at 1e-5 m/s or more one
sub-step after any breakaway, so no real motion is this slow."""


class ConstraintSet:
    """One combination of active constraints and the matrices it needs (built once).

    Each constraint is a row a of A with a g = target: ``hold_X``/``stuck`` (X), ``hold_Xm``
    (X_m), ``clamp``/``stop`` (s), ``merge``/``contact`` (X_m - X).
    """

    def __init__(
        self,
        names: tuple[str, ...],
        a: FloatArray,
        t: FloatArray,
        lam_op: FloatArray,
        impulse_op: FloatArray,
        acceleration_op: FloatArray,
        reduced: tuple[FloatArray, FloatArray],
        fixed: list[tuple[int, int]],
        tied: int | None,
        tie: tuple[int, int] = (0, 0),
        lam_state: FloatArray | None = None,
    ) -> None:
        self.names = names
        self.a = a
        self.t = t
        self.lam_op = lam_op
        # lam = lam_op (f - D g' - K g) = lam_op f + lam_state [g; g']
        self.lam_state = np.zeros((len(names), 2 * a.shape[1])) if lam_state is None else lam_state
        self.impulse_op = impulse_op
        self.acceleration_op = acceleration_op
        self._reduced = reduced
        self.fixed = fixed
        self.tied = tied
        self._tie = tie  # (index of X_m, index of X): the coordinates a tie constraint couples
        self._zoh: dict[float, tuple[FloatArray, FloatArray]] = {}
        self._runs: dict[tuple[float, int], tuple[FloatArray, FloatArray]] = {}

    @classmethod
    def build(
        cls, names: tuple[str, ...], gen: GeneralizedModel, mass_inv: FloatArray, i_m: int, i_x: int, i_s: int
    ) -> ConstraintSet:
        n_g = gen.mass.shape[0]
        coordinate = {"hold_X": i_x, "stuck": i_x, "hold_Xm": i_m, "clamp": i_s, "stop": i_s}
        coordinate.update({f"hold_{c}": i for i, c in enumerate(gen.coordinate_names) if c.startswith("q")})
        a = np.zeros((len(names), n_g))
        fixed: list[tuple[int, int]] = []
        tied: int | None = None
        for k, name in enumerate(names):
            if name in ("merge", "contact"):
                a[k, i_m], a[k, i_x] = 1.0, -1.0
                tied = k
            else:
                a[k, coordinate[name]] = 1.0
                fixed.append((coordinate[name], k))
        if names:
            t = null_space(a)
            ma = mass_inv @ a.T
            gram_inv = np.linalg.inv(a @ ma)
            lam_op = -gram_inv @ (a @ mass_inv)
            impulse_op = ma @ gram_inv
        else:
            t = np.eye(n_g)
            lam_op = np.zeros((0, n_g))
            impulse_op = np.zeros((n_g, 0))
        mr_inv = np.linalg.inv(t.T @ gen.mass @ t)
        k = t.shape[1]
        a_red = np.zeros((2 * k, 2 * k))
        a_red[:k, k:] = np.eye(k)
        a_red[k:, :k] = -mr_inv @ (t.T @ gen.stiffness @ t)
        a_red[k:, k:] = -mr_inv @ (t.T @ gen.damping @ t)
        b_red = np.zeros((2 * k, n_g))
        b_red[k:] = mr_inv @ t.T
        lam_state = -lam_op @ np.hstack((gen.stiffness, gen.damping))
        return cls(names, a, t, lam_op, impulse_op, t @ mr_inv @ t.T, (a_red, b_red), fixed, tied, (i_m, i_x),
                   lam_state)

    def zoh(self, h: float, stiffness: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Sub-step transition in full coordinates: [g; g'] <- Phi [g; g'] + Gamma f (cached).

        Built from the exact ZOH of the reduced dynamics: with g0 = (I - T T^T) g the fixed
        constrained part, xi = T^T g, the reduced input is T^T (f - K g0), so
        g+ = g0 + T xi+, g'+ = T xi'+ is linear in (g, g', f).
        """
        hit = self._zoh.get(h)
        if hit is None:
            if len(self._zoh) > 32:
                self._zoh.clear()
            ad, bd = zoh_matrices(*self._reduced, h)
            t = self.t
            n_g, k = t.shape
            p0 = np.eye(n_g) - t @ t.T
            lift = np.zeros((2 * n_g, 2 * k))
            lift[:n_g, :k] = t
            lift[n_g:, k:] = t
            restrict = lift.T
            phi = lift @ ad @ restrict
            phi[:n_g, :n_g] += p0
            phi[:, :n_g] -= lift @ bd @ stiffness @ p0
            hit = self._zoh[h] = (phi, lift @ bd)
        return hit

    def zoh_run(self, h: float, m: int, stiffness: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``m`` sub-steps at once: z_i = Phi^i z_0 + (sum_{j<i} Phi^j) Gamma f for i = 1..m (cached).

        Returns
        -------
        powers : ndarray, shape (m * 2 n_g, 2 n_g)
            Phi^1 .. Phi^m stacked by rows.
        drives : ndarray, shape (m * 2 n_g, n_g)
            The matching input matrices, stacked the same way.
        """
        key = (h, m)
        hit = self._runs.get(key)
        if hit is None:
            if len(self._runs) > 64:
                self._runs.clear()
            phi, gamma = self.zoh(h, stiffness)
            powers, drives = [phi], [gamma]
            for _ in range(m - 1):
                powers.append(phi @ powers[-1])
                drives.append(phi @ drives[-1] + gamma)
            hit = self._runs[key] = (np.vstack(powers), np.vstack(drives))
        return hit

    def project_velocity(self, gd: FloatArray) -> FloatArray:
        """Remove the velocity along the constraints by the impulse M^-1 A^T mu."""
        if not self.names:
            return gd
        return gd - self.impulse_op @ (self.a @ gd)

    def project_position(self, g: FloatArray, targets: Sequence[float]) -> FloatArray:
        """Mass-weighted projection of the positions onto the constraints."""
        if not self.names:
            return g
        return cast(FloatArray, g - self.impulse_op @ (self.a @ g - np.asarray(targets)))

    def snap(self, g: FloatArray, gd: FloatArray, targets: Sequence[float]) -> None:
        """Set the constrained coordinates exactly (in place): no round-off drift.

        Every constraint ties one coordinate to a value, or X_m to X: set them exactly, so a
        stuck slide or a held stroke stays bit-exact where it is.
        """
        for index, position in self.fixed:
            g[index] = targets[position]
            gd[index] = 0.0
        if self.tied is not None:
            i_m, i_x = self._tie
            g[i_m] = g[i_x] + targets[self.tied]
            gd[i_m] = gd[i_x]


@dataclasses.dataclass
class ConstraintState:
    """Which unilateral constraints hold now (the simulator's event state).

    Attributes
    ----------
    stop : int
        Proof mass on its end stop: +1 / -1 (the side), 0 free.
    contact : int
        Chain drive at the end of its play: +1 / -1 (the side), 0 inside the play.
    stuck : bool
        Slide held by stiction.
    stuck_at : float
        Where the slide is held [m].
    slip_direction : float
        Direction of the last breakaway (+1 / -1, 0 none): the friction's direction while
        the slide's velocity is still round-off.
    """

    stop: int = 0
    contact: int = 0
    stuck: bool = False
    stuck_at: float = 0.0
    slip_direction: float = 0.0

    def active(self, *, hold_base: bool, backlash: bool, clamp_proof_mass: bool,
               rig: RigParameters, held_modes: int = 0) -> tuple[tuple[str, ...], list[float]]:
        """The names of the active constraints (a :class:`ConstraintSet` key) and their targets.

        ``held_modes``: with the actuator housing on a fixed mount, the beam's modal
        coordinates q1..q<held_modes> are held at 0 too (``hold_base`` then holds the slide).
        """
        names: list[str] = [f"hold_q{i + 1}" for i in range(held_modes)]
        targets: list[float] = [0.0] * held_modes
        if hold_base:
            names += ["hold_X", "hold_Xm"]
            targets += [0.0, 0.0]
        else:
            if not backlash:
                names.append("merge")
                targets.append(0.0)
            elif self.contact:
                names.append("contact")
                targets.append(self.contact * 0.5 * rig.backlash)
            if self.stuck:
                names.append("stuck")
                targets.append(self.stuck_at)
        if clamp_proof_mass:
            names.append("clamp")
            targets.append(0.0)
        elif self.stop:
            names.append("stop")
            targets.append(self.stop * rig.stroke_limit)
        return tuple(names), targets
