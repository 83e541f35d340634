"""Time-stepping simulator of the plant, with switchable non-linearities.

Pure module (numpy/scipy). The linear part is the Lagrangian model of ``model.py``; each
step holds the inputs over the period (ZOH, like the rig's D/A converters).

* All non-linearities off (:meth:`NonlinearOptions.linear`): one exact ZOH step of the
  linear model per period (two small matrix-vector products).
* Otherwise: sub-steps of at most ``max_substep_s``, each an exact ZOH step of the linear
  dynamics *under the active constraints* (slide stuck, proof mass at an end stop, chain
  drive in contact), with the Coulomb friction force held over the sub-step. Events
  (velocity reversal, reaching a stop, closing the chain play) are detected at sub-step
  ends and resolved by an inelastic, momentum-conserving impulse computed from the mass
  matrix; constraints are released when their force changes sign (stops, chain contact) or
  exceeds the breakaway force (stiction). See docs/model.md.

Amplifier saturation (+/- amp_limit) and the base dead zone act on the commanded voltages.
"""

from __future__ import annotations

import dataclasses
import math
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_common.rig.validation import check_number, renamed_keywords
from mmam_plant_sim.beam import BeamModes
from mmam_plant_sim.constraints import (  # noqa: F401 (EVENT_TOLERANCE_M, REST_VELOCITY_MPS re-exported)
    EVENT_TOLERANCE_M,
    REST_VELOCITY_MPS,
    ConstraintSet,
    ConstraintState,
)
from mmam_plant_sim.errors import PlantError
from mmam_plant_sim.model import (
    build_generalized_model,
    build_linear_model,
    coil_current,
    discretize,
)

__all__ = ["EVENT_TOLERANCE_M", "NonlinearOptions", "PlantOutputs", "PlantSimulator", "BatchPlantSimulator"]

@dataclasses.dataclass(frozen=True)
class NonlinearOptions:
    """Which non-linearities the simulator applies (each switchable).

    Attributes
    ----------
    saturation : bool
        +/- amp_limit_coil, amp_limit_base on the two amplifiers [V] (Section 3.2).
    dead_zone : bool
        +/- dead_zone on the base motor voltage [V] (Section 6.1).
    friction : bool
        Slide stiction (breakaway) and Coulomb (sliding) friction [N] (Section 6.1).
    backlash : bool
        Total chain-drive play ``backlash`` [m] between motor side and slide (Section 3.2).
    end_stops : bool
        Proof-mass stroke limited to +/- stroke_limit [m] (Section 6.2), inelastic stops.
    """

    saturation: bool = True
    dead_zone: bool = True
    friction: bool = True
    backlash: bool = True
    end_stops: bool = True

    @classmethod
    def linear(cls) -> NonlinearOptions:
        """Every non-linearity off: the simulator is the exact ZOH discretisation."""
        return cls(False, False, False, False, False)

    @property
    def any(self) -> bool:
        """True if at least one non-linearity is on."""
        return any(dataclasses.astuple(self))


@dataclasses.dataclass(frozen=True)
class PlantOutputs:
    """The plant's physical quantities at one instant (SI).

    Attributes
    ----------
    tip_position : float
        Absolute tip position y = X + w(L) [m].
    tip_velocity : float
        y' [m/s].
    tip_acceleration : float
        y'' [m/s^2] (with the inputs of the period that starts, or just ended, here).
    tip_deflection : float
        w(L) = sum phi_i(L) q_i, relative to the base [m] (Eq. 8).
    stroke, stroke_velocity : float
        Proof-mass stroke s = Y - y [m] (LVDT) and s' [m/s].
    base_position, base_velocity : float
        Slide position X [m] and X' [m/s].
    motor_angle : float
        Motor shaft angle X_m N / r [rad] (X_m: motor side of the chain play, = X without
        backlash) (encoder).
    modal_coordinates, modal_velocities : ndarray, shape (n,)
        q_i [sqrt(kg) m], q_i'.
    coil_voltage_applied, base_voltage_applied : float
        Commands after saturation / dead zone [V] (with current amplifiers: the command the
        current G u follows).
    coil_current : float
        (V_m - Ke1 s') / R1 [A], or G1 V_m with a current amplifier (``model.coil_current``).
    external_force : float
        External tip force [N].
    stroke_at_stop, base_stuck, in_backlash : bool
        Proof mass held at an end stop; slide stuck by stiction; chain drive inside its play.
    """

    tip_position: float
    tip_velocity: float
    tip_acceleration: float
    tip_deflection: float
    stroke: float
    stroke_velocity: float
    base_position: float
    base_velocity: float
    motor_angle: float
    modal_coordinates: FloatArray
    modal_velocities: FloatArray
    coil_voltage_applied: float
    base_voltage_applied: float
    coil_current: float
    external_force: float
    stroke_at_stop: bool
    base_stuck: bool
    in_backlash: bool


def _check_input(name: str, value: float) -> float:
    if type(value) is float and math.isfinite(value):
        return value  # the 2 ms path: a finite Python float needs no more
    return check_number(name, value, error=PlantError)


class PlantSimulator:
    """The rig: beam + MMAM actuator + slide base, stepped with ZOH inputs.

    Parameters
    ----------
    rig : RigParameters
    n_modes : int
        Beam modes kept.
    options : NonlinearOptions
        Non-linearities to apply.
    clamp_proof_mass : bool
        Proof mass locked to the tip (s = 0).
    max_substep_s : float
        Longest sub-step of the non-linear path [s].
    hold_housing : bool
        The actuator housing on a fixed mount: Eq. 20's experiment (the beam and the slide
        held, only the stroke moves); implies ``hold_base``.
    hold_base : bool
        Slide clamped (X = 0; V_b has no effect), as in the Fig. 8 identification rig.
    """

    def __init__(
        self,
        rig: RigParameters,
        n_modes: int = 3,
        options: NonlinearOptions = NonlinearOptions(),
        clamp_proof_mass: bool = False,
        max_substep_s: float = 2e-4,
        hold_base: bool = False,
        hold_housing: bool = False,
    ) -> None:
        if not isinstance(rig, RigParameters):
            raise PlantError(f"rig: expected RigParameters, got {type(rig).__name__}")
        if not isinstance(options, NonlinearOptions):
            raise PlantError(f"options: expected NonlinearOptions, got {type(options).__name__}")
        if isinstance(max_substep_s, bool) or not isinstance(max_substep_s, (int, float)) \
                or not math.isfinite(max_substep_s) or max_substep_s <= 0:
            raise PlantError(f"max_substep_s: must be a finite positive time in s, got {max_substep_s!r}")
        self.rig = rig
        self.options = options
        self.clamp_proof_mass = bool(clamp_proof_mass)
        self.hold_housing = bool(hold_housing)
        self.hold_base = bool(hold_base) or self.hold_housing
        self.max_substep_s = float(max_substep_s)
        self.linear_model = build_linear_model(rig, n_modes, clamp_proof_mass, self.hold_base, self.hold_housing)
        # build_linear_model always sets modes (None only on a LinearModel built by hand).
        self.modes = cast(BeamModes, self.linear_model.modes)
        self._n = self.modes.n_modes
        self._phi_l = self.modes.phi_L
        self._meters_per_rad = rig.meters_per_motor_rad
        self._linear = not options.any
        self._zoh_cache: dict[tuple[str, float], tuple[FloatArray, FloatArray]] = {}
        # Generalized model with the motor side of the chain split off (backlash-ready).
        gen = build_generalized_model(rig, n_modes, split_motor=True)
        self._gen = gen
        self._mass_inv = cast(FloatArray, np.linalg.inv(gen.mass))
        self._i_m, self._i_x, self._i_s = gen.index("X_m"), gen.index("X"), gen.index("s")
        self._friction = options.friction and not self.hold_base and (rig.stiction > 0 or rig.coulomb_friction > 0)
        # stiction = 0 disables the breakaway peak (RigParameters): break away at Coulomb.
        self._breakaway = max(rig.stiction, rig.coulomb_friction)
        self._backlash = options.backlash and not self.hold_base and rig.backlash > 0
        self._end_stops = options.end_stops and not self.clamp_proof_mass
        self._sets: dict[tuple[str, ...], ConstraintSet] = {}
        self._state_index = {name: i for i, name in enumerate(self.linear_model.state_names)}
        self.reset()

    # ----------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Everything at rest at zero; slide stuck if friction is on, chain play centred."""
        n_g = len(self._gen.coordinate_names)
        self._x = np.zeros(len(self.linear_model.state_names))
        self._g = np.zeros(n_g)
        self._gd = np.zeros(n_g)
        self._c = ConstraintState(stuck=self._friction)
        self._last_input = (0.0, 0.0, 0.0)

    @property
    def state(self) -> FloatArray:
        """Copy of the state in the order of ``linear_model.state_names``."""
        if self._linear:
            return self._x.copy()
        x = np.zeros(len(self.linear_model.state_names))
        for k, name in enumerate(self._gen.coordinate_names):
            if name in self._state_index:
                x[self._state_index[name]] = self._g[k]
                x[self._state_index[name + "_dot"]] = self._gd[k]
        return x

    def set_state(self, x: ArrayLike) -> None:
        """Set the state (order of ``linear_model.state_names``).

        The motor side of the chain is put at the slide (play centred); the constraint
        flags are re-derived from the new state (stuck if the slide is at rest).

        Raises
        ------
        ValueError
            If ``x`` has the wrong shape, non-finite entries, a non-zero clamped coordinate,
            or a stroke beyond the end stops.
        """
        arr = np.asarray(x, dtype=float)
        expected = (len(self.linear_model.state_names),)
        if arr.shape != expected:
            raise PlantError(f"state: expected shape {expected}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise PlantError("state: has non-finite entries")
        g = np.zeros_like(self._g)
        gd = np.zeros_like(self._gd)
        for k, name in enumerate(self._gen.coordinate_names):
            if name in self._state_index:
                g[k] = arr[self._state_index[name]]
                gd[k] = arr[self._state_index[name + "_dot"]]
        g[self._i_m], gd[self._i_m] = g[self._i_x], gd[self._i_x]
        limit = self.rig.stroke_limit
        if self._end_stops and abs(g[self._i_s]) > limit:
            raise PlantError(f"state: stroke {g[self._i_s]} m is beyond the end stops +/-{limit} m")
        self._x = arr.copy()
        self._g, self._gd = g, gd
        self._c.contact = 0
        self._c.stop = 0
        if self._end_stops and abs(g[self._i_s]) == limit:
            self._c.stop = int(np.sign(g[self._i_s]))
        self._c.stuck = self._friction and gd[self._i_x] == 0.0
        self._c.stuck_at = g[self._i_x]

    # ----------------------------------------------------------------------------- inputs
    def applied_voltages(self, coil_voltage: float, base_voltage: float) -> tuple[float, float]:
        """(coil, base) voltages after amplifier saturation and base dead zone [V]."""
        vm, vb = coil_voltage, base_voltage
        if self.options.saturation:
            coil_limit, base_limit = self.rig.coil_command_limit, self.rig.base_command_limit
            vm = min(max(vm, -coil_limit), coil_limit)
            vb = min(max(vb, -base_limit), base_limit)
        if self.options.dead_zone:
            dz = self.rig.dead_zone
            vb = 0.0 if abs(vb) <= dz else vb - math.copysign(dz, vb)
        return vm, vb

    # ----------------------------------------------------------------------------- stepping
    def step(self, period_s: float, coil_voltage: float, base_voltage: float, external_force: float = 0.0) -> PlantOutputs:
        """Advance by ``period_s`` with the inputs held (ZOH).

        Parameters
        ----------
        period_s : float
            Step length [s], finite and > 0.
        coil_voltage, base_voltage : float
            Commanded amplifier voltages V_m, V_b [V].
        external_force : float
            External tip force [N].

        Returns
        -------
        PlantOutputs
            At the end of the period; tip_acceleration with this period's inputs.

        Raises
        ------
        ValueError
            Naming the argument, if the period is not finite and positive or an input is not
            finite; the state is left untouched.
        """
        period = _check_input("period_s", period_s)
        if period <= 0:
            raise PlantError(f"period_s: must be > 0, got {period_s!r}")
        vm_cmd = _check_input("coil_voltage", coil_voltage)
        vb_cmd = _check_input("base_voltage", base_voltage)
        force = _check_input("external_force", external_force)
        vm, vb = self.applied_voltages(vm_cmd, vb_cmd)
        self._last_input = (vm, vb, force)
        if self._linear:
            ad, bd = self._linear_zoh(period)
            self._x = ad @ self._x + bd @ np.array(self._last_input)
        else:
            n_sub = max(1, math.ceil(period / self.max_substep_s - 1e-9))
            h = period / n_sub
            done = 0
            while done < n_sub:
                done += self._substeps(h, n_sub - done)
        return self.outputs()

    @renamed_keywords(impulse="impulse_Ns")
    def apply_tip_impulse(self, impulse_Ns: float) -> PlantOutputs:
        """An instantaneous external force impulse at the tip (the steel-ball strike).

        Parameters
        ----------
        impulse_Ns : float
            int F_ext dt over the (vanishing) contact time [N s].

        Changes the velocities by M^-1 B_F * impulse (respecting the active constraints);
        positions are unchanged.
        """
        j = _check_input("impulse", impulse_Ns)
        if self._linear:
            self._x = self._x + self.linear_model.B[:, 2] * j
        else:
            # Unilateral constraints are let go: they re-engage, inelastically, at the next
            # sub-step end if the impulse drives into them (stiction cannot hold an impulse).
            self._c.stuck, self._c.stop, self._c.contact = False, 0, 0
            cset, _targets = self._active()
            self._gd = self._gd + cset.project_velocity(self._mass_inv @ self._gen.input_matrix[:, 2] * j)
            v = self._gd[self._i_x]
            if self._friction and v == 0.0:
                self._c.stuck, self._c.stuck_at = True, self._g[self._i_x]
            self._c.slip_direction = math.copysign(1.0, v) if v else 0.0
        return self.outputs()

    def _linear_zoh(self, period: float) -> tuple[FloatArray, FloatArray]:
        key = ("linear", period)
        hit = self._zoh_cache.get(key)
        if hit is None:
            d = discretize(self.linear_model, period)
            if len(self._zoh_cache) > 64:
                self._zoh_cache.clear()
            hit = self._zoh_cache[key] = (d.A, d.B)
        return hit

    # ----------------------------------------------------------------------------- constraints
    def _active(self) -> tuple[ConstraintSet, list[float]]:
        """The active constraint set (cached per combination) and its target values."""
        names, targets = self._c.active(hold_base=self.hold_base, backlash=self._backlash,
                                        clamp_proof_mass=self.clamp_proof_mass, rig=self.rig,
                                        held_modes=self._n if self.hold_housing else 0)
        cset = self._sets.get(names)
        if cset is None:
            cset = self._sets[names] = ConstraintSet.build(names, self._gen, self._mass_inv, self._i_m, self._i_x,
                                                           self._i_s)
        return cset, targets

    def _applied_forces(self) -> FloatArray:
        """Generalized forces of the inputs and (sliding) friction, without constraints."""
        f: FloatArray = self._gen.input_matrix @ np.array(self._last_input)
        if self._friction and not self._c.stuck:
            f[self._i_x] -= self.rig.coulomb_friction * self._sliding_direction()
        return f

    def _sliding_direction(self) -> float:
        """Sign of the slide's velocity; at rest (within round-off) the breakaway direction."""
        v = self._gd[self._i_x]
        return math.copysign(1.0, v) if abs(v) > REST_VELOCITY_MPS else self._c.slip_direction

    def _release_constraints(self) -> None:
        """Drop unilateral constraints whose force has the wrong sign; break stiction."""
        if not (self._c.stop or self._c.contact or self._c.stuck):
            return
        for _ in range(4):
            cset, _targets = self._active()
            total = self._applied_forces() - self._gen.damping @ self._gd - self._gen.stiffness @ self._g
            lam = dict(zip(cset.names, cset.lam_op @ total))
            changed = False
            if "stop" in lam and lam["stop"] * self._c.stop > 0:
                self._c.stop = 0
                changed = True
            if "contact" in lam and lam["contact"] * self._c.contact > 0:
                self._c.contact = 0
                changed = True
            if "stuck" in lam and abs(lam["stuck"]) > self._breakaway:
                self._c.stuck = False
                self._c.slip_direction = -math.copysign(1.0, lam["stuck"])
                changed = True
            if not changed:
                return

    def _substeps(self, h: float, m: int) -> int:
        """Up to ``m`` sub-steps of length ``h`` under one constraint set; returns how many were taken.

        The same sub-steps as one at a time (release, ZOH under the active constraints, snap,
        events), computed as one stacked product: the run stops at the first sub-step end
        where something would change (an impact, a stick, a released constraint or a new
        friction direction), which is handled there exactly as a single sub-step would be.
        Only round-off differs from stepping one by one (Phi^i applied at once).
        """
        self._release_constraints()
        cset, targets = self._active()
        forces = self._applied_forces()
        sliding_direction = None
        if self._friction and not self._c.stuck:
            sliding_direction = self._sliding_direction()
        n_g = self._g.size
        powers, drives = cset.zoh_run(h, m, self._gen.stiffness)
        z = (powers @ np.concatenate((self._g, self._gd)) + drives @ forces).reshape(m, 2 * n_g)
        taken = self._first_change(z, n_g, cset, forces, sliding_direction) + 1 if m > 1 else 1
        end = z[taken - 1]
        self._g, self._gd = end[:n_g].copy(), end[n_g:].copy()
        cset.snap(self._g, self._gd, targets)
        self._handle_events(sliding_direction)
        return taken

    def _first_change(self, z: FloatArray, n_g: int, cset: ConstraintSet, forces: FloatArray,
                      sliding_direction: float | None) -> int:
        """Index of the first sub-step end of ``z`` (shape (m, 2 n_g)) after which stepping on
        under the same constraints and forces would be wrong; m - 1 if none.

        The tests are those of :meth:`_handle_events` (impacts, stick) and
        :meth:`_release_constraints` (constraint forces), vectorised over the sub-steps.
        """
        # The last sub-step end is handled by the caller whatever happens there.
        z = z[:-1]
        change = np.zeros(z.shape[0], dtype=bool)
        if self._end_stops and not self._c.stop:
            change |= np.abs(z[:, self._i_s]) > self.rig.stroke_limit + EVENT_TOLERANCE_M
        if self._backlash and not self._c.contact:
            change |= np.abs(z[:, self._i_m] - z[:, self._i_x]) > 0.5 * self.rig.backlash + EVENT_TOLERANCE_M
        if sliding_direction is not None:
            v = z[:, n_g + self._i_x]
            change |= v * sliding_direction <= 0.0
            change |= (np.abs(v) <= REST_VELOCITY_MPS) & (self._c.slip_direction != sliding_direction)
        if self._c.stop or self._c.contact or self._c.stuck:
            lam = z @ cset.lam_state.T + cset.lam_op @ forces
            for k, name in enumerate(cset.names):
                if name == "stop":
                    change |= lam[:, k] * self._c.stop > 0
                elif name == "contact":
                    change |= lam[:, k] * self._c.contact > 0
                elif name == "stuck":
                    change |= np.abs(lam[:, k]) > self._breakaway
        hits = np.flatnonzero(change)
        return int(hits[0]) if hits.size else z.shape[0]

    def _handle_events(self, sliding_direction: float | None) -> None:
        impact = False
        if self._end_stops and not self._c.stop:
            s = self._g[self._i_s]
            if abs(s) > self.rig.stroke_limit + EVENT_TOLERANCE_M:
                self._c.stop = int(math.copysign(1, s))
                impact = True
        if self._backlash and not self._c.contact:
            gap = self._g[self._i_m] - self._g[self._i_x]
            if abs(gap) > 0.5 * self.rig.backlash + EVENT_TOLERANCE_M:
                self._c.contact = int(math.copysign(1, gap))
                impact = True
                self._c.stuck = False  # the chain's impulse breaks the slide free
        stick = False
        if sliding_direction is not None and not self._c.stuck:
            if self._gd[self._i_x] * sliding_direction <= 0.0:
                stick = True
        if stick:
            self._c.stuck = True
            self._c.stuck_at = self._g[self._i_x]
        if impact or stick:
            if self._c.stuck:
                self._c.stuck_at = self._g[self._i_x]
            cset, targets = self._active()
            self._g = cset.project_position(self._g, targets)
            self._gd = cset.project_velocity(self._gd)
            if self._c.stuck:
                self._c.stuck_at = self._g[self._i_x]
                targets = self._active()[1]
            # Exact values on the constraints (the projection leaves round-off, e.g. a stuck
            # slide at 1e-18 m/s, whose sign then decided the Coulomb friction's direction).
            cset.snap(self._g, self._gd, targets)

    # ----------------------------------------------------------------------------- outputs
    def outputs(self) -> PlantOutputs:
        """The plant quantities now (acceleration with the last period's inputs)."""
        vm, vb, force = self._last_input
        n = self._n
        if self._linear:
            x = self._x
            lm = self.linear_model
            y_out = lm.C @ x + lm.D @ np.array(self._last_input)
            if self.hold_housing:  # the beam is held: no modal states
                q, qd = np.zeros(n), np.zeros(n)
            else:
                q = x[0:2 * n:2].copy()
                qd = x[1:2 * n:2].copy()
            idx = self._state_index
            s = x[idx["s"]] if "s" in idx else 0.0
            sd = x[idx["s_dot"]] if "s_dot" in idx else 0.0
            xb = x[idx["X"]] if "X" in idx else 0.0
            xbd = x[idx["X_dot"]] if "X_dot" in idx else 0.0
            return PlantOutputs(
                float(y_out[0]), float(y_out[1]), float(y_out[4]), float(self._phi_l @ q),
                float(s), float(sd), float(xb), float(xbd), float(xb / self._meters_per_rad),
                q, qd, vm, vb, coil_current(self.rig, vm, float(sd)), force, False, False, False,
            )
        g, gd = self._g, self._gd
        cset, _targets = self._active()
        total = self._applied_forces() - self._gen.damping @ gd - self._gen.stiffness @ g
        gdd = cset.acceleration_op @ total
        q, qd = g[:n].copy(), gd[:n].copy()
        i_x, i_s = self._i_x, self._i_s
        deflection = float(self._phi_l @ q)
        return PlantOutputs(
            float(g[i_x] + deflection),
            float(gd[i_x] + self._phi_l @ qd),
            float(gdd[i_x] + self._phi_l @ gdd[:n]),
            deflection,
            float(g[i_s]), float(gd[i_s]), float(g[i_x]), float(gd[i_x]),
            float(g[self._i_m] / self._meters_per_rad),
            q, qd, vm, vb, coil_current(self.rig, vm, float(gd[i_s])), force,
            bool(self._c.stop != 0), bool(self._c.stuck), bool(self._backlash and self._c.contact == 0),
        )

    def energy(self) -> float:
        """Mechanical energy 1/2 g'^T M g' + 1/2 g^T K g [J] (kinetic + elastic)."""
        if self._linear:
            g, gd = self._general_from_linear(self._x)
        else:
            g, gd = self._g, self._gd
        return float(0.5 * gd @ self._gen.mass @ gd + 0.5 * g @ self._gen.stiffness @ g)

    def _general_from_linear(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        g = np.zeros(self._g.size)
        gd = np.zeros(self._g.size)
        for k, name in enumerate(self._gen.coordinate_names):
            if name in self._state_index:
                g[k] = x[self._state_index[name]]
                gd[k] = x[self._state_index[name + "_dot"]]
        g[self._i_m], gd[self._i_m] = g[self._i_x], gd[self._i_x]
        return g, gd


class BatchPlantSimulator:
    """Many independent linear plants stepped together with numpy (benchmark, Monte Carlo).

    Parameters
    ----------
    rig : RigParameters
    n_plants : int
        Number of plants P >= 1.
    n_modes : int
    period_s : float
        Fixed step [s] (ZOH).

    Notes
    -----
    The state is an (n_x, P) array; one step is X <- A_d X + B_d U, U of shape (3, P).
    """

    def __init__(self, rig: RigParameters, n_plants: int, n_modes: int = 3, period_s: float = 2e-3) -> None:
        if isinstance(n_plants, bool) or not isinstance(n_plants, (int, np.integer)) or n_plants < 1:
            raise PlantError(f"n_plants: must be an integer >= 1, got {n_plants!r}")
        model = discretize(build_linear_model(rig, n_modes), period_s)
        self.model = model
        self.n_plants = int(n_plants)
        self.period_s = float(period_s)
        self._ad = np.ascontiguousarray(model.A)
        self._bd = np.ascontiguousarray(model.B)
        self.states = np.zeros((model.A.shape[0], self.n_plants))

    def step(self, inputs: ArrayLike) -> FloatArray:
        """Advance every plant by one period.

        Parameters
        ----------
        inputs : ndarray, shape (3, P)
            [V_m, V_b, F_ext] per plant [V, V, N], held over the period.

        Returns
        -------
        ndarray, shape (5, P)
            Outputs [y, y_dot, s, X, y_ddot] at the end of the period.
        """
        u = np.asarray(inputs, dtype=float)
        if u.shape != (3, self.n_plants):
            raise PlantError(f"inputs: expected shape (3, {self.n_plants}), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise PlantError("inputs: has non-finite entries")
        self.states = self._ad @ self.states + self._bd @ u
        return cast(FloatArray, self.model.C @ self.states + self.model.D @ u)
