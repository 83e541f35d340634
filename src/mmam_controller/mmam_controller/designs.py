"""The registry of control designs: every value of the controller's ``mode`` parameter, the LQR
design model it starts from, its default weights and how it is built. Pure: numpy/scipy.

The node (:mod:`mmam_controller.node_params`), the closed loop and the experiments look a
design up here, so a new design is one :class:`ControlDesign` in :data:`DESIGNS` and nothing
else (docs/architecture.md, "Where things go"). The registry sits above the modules it
composes (``design``: the LQR; ``controller``: the loop; ``mpc``: the stroke-aware
correction), so none of them imports another upward.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from mmam_common.rig.params import RigParameters
from mmam_controller.controller import CONTROL_PERIOD_S, LqrController, design_plant_for_mode
from mmam_controller.design import (
    LQR_DESIGNS,
    ControllerGain,
    DesignError,
    DesignPlant,
    LqrWeights,
    design_controller_gain,
    paper_weights,
    pareto_weights,
    with_units,
)
from mmam_controller.mpc import STROKE_AWARE_WEIGHTS, StrokeAwareController
from mmam_controller.observer import ObserverGain, ObserverNoise, design_observer

__all__ = [
    "ControlDesign",
    "DESIGNS",
    "MOVE_WEIGHTS",
    "DESIGN_NAMES",
    "FREE_PROOF_MASS_DESIGNS",
    "build_controller",
    "default_weights",
    "design_of",
]

Builder = Callable[[ControllerGain, ObserverGain, RigParameters, bool, str], LqrController]


def _lqr(gain: ControllerGain, observer_gain: ObserverGain, rig: RigParameters, anti_windup: bool,
         label: str) -> LqrController:
    return LqrController(gain, observer_gain, coil_limit_v=rig.coil_command_limit,
                         base_limit_v=rig.base_command_limit, anti_windup=anti_windup,
                         mode_label=label if label not in LQR_DESIGNS else None)


def _stroke_aware(gain: ControllerGain, observer_gain: ObserverGain, rig: RigParameters, anti_windup: bool,
                  _label: str) -> LqrController:
    return StrokeAwareController(gain, observer_gain, stroke_limit_m=rig.stroke_limit,
                                 coil_limit_v=rig.coil_command_limit, base_limit_v=rig.base_command_limit,
                                 anti_windup=anti_windup)


MOVE_WEIGHTS = LqrWeights(q1=1.0, q2=0.0412, q3=0.105, q4=0.343, r1=7.74, r2=6.05e-6)
"""``lqr_move``'s weights (paper units): the mmam design tuned for rest-to-rest moves on the planned
reference, the pick g1c006 of ``move_experiment --tune --candidates 24 --cases 3 --generations 1``
(median move time 1.33 s, residual 0.87 mm over 3 cases of the 2 in move; docs/beyond_paper.md
"Moving the end point")."""


@dataclasses.dataclass(frozen=True)
class ControlDesign:
    """One control design: what the ``mode`` parameter names."""

    name: str
    """The value of the controller's ``mode`` parameter (and of ``--mode``, ``results.json``'s ``mode``)."""
    lqr_design: str
    """The paper's LQR design it is built on (one of :data:`~mmam_controller.design.LQR_DESIGNS`):
    its design model, its gain's structure."""
    description: str
    default_weights: Callable[[], LqrWeights]
    build: Builder

    @property
    def free_proof_mass(self) -> bool:
        """The design drives the proof mass (``mmam``-based); the others clamp it, in the plant too."""
        return self.lqr_design == "mmam"


DESIGNS: dict[str, ControlDesign] = {
    d.name: d for d in (
        ControlDesign("base", "base", "base motor only (Section 6)", lambda: paper_weights("base"), _lqr),
        ControlDesign("base_integral", "base_integral", "base motor with integral action (Section 6)",
                      lambda: paper_weights("base_integral"), _lqr),
        ControlDesign("mmam", "mmam", "both actuators with integral action: the paper's MMAM (Section 6)",
                      lambda: paper_weights("mmam"), _lqr),
        ControlDesign("stroke_aware", "mmam", "the mmam design with a constrained MPC correction that keeps "
                      "the stroke off the stops (mmam_controller.mpc, docs/beyond_paper.md)",
                      lambda: STROKE_AWARE_WEIGHTS, _stroke_aware),
        ControlDesign("lqr_pareto", "mmam", "the mmam design with the Pareto tuner's weights "
                      "(config/lqr_pareto.yaml, docs/beyond_paper.md)", pareto_weights, _lqr),
        ControlDesign("lqr_move", "mmam", "the mmam design with weights tuned for rest-to-rest moves on a "
                      "planned reference (MOVE_WEIGHTS, docs/beyond_paper.md \"Moving the end point\")",
                      lambda: MOVE_WEIGHTS, _lqr),
    )
}
"""Every control design, by name."""

DESIGN_NAMES = tuple(DESIGNS)
"""The values of the ``mode`` parameter: the paper's three LQR designs, then ``stroke_aware``, ``lqr_pareto``, ``lqr_move``."""

FREE_PROOF_MASS_DESIGNS = tuple(name for name, d in DESIGNS.items() if d.free_proof_mass)
"""Designs that use the proof mass (the others clamp it, in the plant too)."""


def design_of(name: str) -> ControlDesign:
    """The design called ``name``.

    Raises
    ------
    DesignError
        ``mode: 'x' is not one of base, base_integral, ...``.
    """
    try:
        return DESIGNS[name]
    except KeyError:
        raise DesignError(f"mode: {name!r} is not one of {', '.join(DESIGN_NAMES)}") from None


def default_weights(name: str) -> LqrWeights:
    """The default weights of a design: the paper's for its three LQR designs, ``stroke_aware``'s
    own (``mpc.STROKE_AWARE_WEIGHTS``), ``lqr_pareto``'s committed pick, ``lqr_move``'s :data:`MOVE_WEIGHTS`."""
    return design_of(name).default_weights()


def build_controller(
    rig: RigParameters,
    mode: str,
    weights: LqrWeights,
    *,
    weight_units: str | None = None,
    noise: ObserverNoise | None = None,
    dt: float = CONTROL_PERIOD_S,
    anti_windup: bool = True,
    plant: DesignPlant | None = None,
) -> LqrController:
    """Design model + LQR gain + observer for the design ``mode``, limits from the rig.
    ``weight_units`` is deprecated (the weights carry their units)."""
    weights = with_units(weights, weight_units, "build_controller")
    design = design_of(mode)
    plant = plant if plant is not None else design_plant_for_mode(rig, design.lqr_design, dt=dt)
    gain = design_controller_gain(plant, design.lqr_design, weights)
    return design.build(gain, design_observer(plant, noise), rig, anti_windup, mode)
