"""Simulator of the flexible beam, MMAM proof-mass actuator and slide base (Section 3), with
accelerometer and landmark-vision sensor nodes. Re-exported here: the pure cores (the nodes import rclpy)."""

from __future__ import annotations

from mmam_plant_sim.beam import (
    MAX_MODES,
    BeamModes,
    frequency_equation,
    solve_modes,
)
from mmam_plant_sim.constraints import (
    REST_VELOCITY_MPS,
    ConstraintSet,
    ConstraintState,
)
from mmam_plant_sim.errors import (
    PlantError,
)
from mmam_plant_sim.lockstep import (
    CLOCKS,
    DIAGNOSTICS_PERIOD_NS,
    MAX_COMMAND_V,
    MAX_EXTERNAL_FORCE_N,
    MAX_FORCE_DURATION_S,
    MAX_PENDING_PULSES,
    ForcePulse,
    ForceSchedule,
    PlantStepper,
    Simulator,
    StampFilter,
    StampVerdict,
    StepperCounts,
    Verdict,
    check_period,
    make_pulse,
)
from mmam_plant_sim.model import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    GeneralizedModel,
    LinearModel,
    actuator_natural_frequency,
    build_generalized_model,
    build_linear_model,
    build_reaction_ignored_model,
    discretize,
    transfer_function,
)
from mmam_plant_sim.node_params import (
    ACCEL_PARAMS,
    NONLINEARITIES,
    PLANT_PARAMS,
    VISION_PARAMS,
)
from mmam_plant_sim.sensors import (
    Accelerometer,
    Encoder,
    Lvdt,
    VisionCamera,
)
from mmam_plant_sim.simulator import (
    EVENT_TOLERANCE_M,
    BatchPlantSimulator,
    NonlinearOptions,
    PlantOutputs,
    PlantSimulator,
)

__all__ = [
    "ACCEL_PARAMS",
    "Accelerometer",
    "BatchPlantSimulator",
    "BeamModes",
    "CLOCKS",
    "ConstraintSet",
    "ConstraintState",
    "DIAGNOSTICS_PERIOD_NS",
    "EVENT_TOLERANCE_M",
    "Encoder",
    "ForcePulse",
    "ForceSchedule",
    "GeneralizedModel",
    "INPUT_NAMES",
    "LinearModel",
    "Lvdt",
    "MAX_COMMAND_V",
    "MAX_EXTERNAL_FORCE_N",
    "MAX_FORCE_DURATION_S",
    "MAX_MODES",
    "MAX_PENDING_PULSES",
    "NONLINEARITIES",
    "NonlinearOptions",
    "OUTPUT_NAMES",
    "PLANT_PARAMS",
    "PlantError",
    "PlantOutputs",
    "PlantSimulator",
    "PlantStepper",
    "REST_VELOCITY_MPS",
    "Simulator",
    "StampFilter",
    "StampVerdict",
    "StepperCounts",
    "VISION_PARAMS",
    "Verdict",
    "VisionCamera",
    "actuator_natural_frequency",
    "build_generalized_model",
    "build_linear_model",
    "build_reaction_ignored_model",
    "check_period",
    "discretize",
    "frequency_equation",
    "make_pulse",
    "solve_modes",
    "transfer_function",
]
