"""The ROS parameters of the plant, accelerometer and vision nodes (pure: no rclpy).

The nodes declare them (``mmam_common.ros.ros_params``); offline code (the closed loop of
``mmam_experiments``, tests) validates the same tuples with
``mmam_common.rig.validation.validate_values``, so both run with the same values.
"""

from __future__ import annotations

from mmam_common.rig.validation import ParamSpec
from mmam_plant_sim.lockstep import CLOCKS
from mmam_plant_sim.sensors import ACCEL_SAMPLINGS

__all__ = ["NONLINEARITIES", "PLANT_PARAMS", "ACCEL_PARAMS", "VISION_PARAMS", "BEAM_VIEW_PARAMS"]

NONLINEARITIES = ("saturation", "dead_zone", "friction", "backlash", "end_stops")
"""The boolean parameters switching each non-linearity of ``NonlinearOptions``."""

PLANT_PARAMS = (
    ParamSpec("mode", "lockstep", description="lockstep | free_run | wall_clock (docs/interfaces.md)", choices=CLOCKS),
    ParamSpec("period_s", 0.002, 1e-4, 0.1, "s", "control/integration period T"),
    ParamSpec("n_modes", 3, 1, 10, "", "beam modes retained (Eq. 3)"),
    ParamSpec("clamp_proof_mass", False, description="proof mass locked to the tip (passive-beam runs)"),
    ParamSpec("hold_base", False, description="slide clamped (one reading of the Fig. 8 identification rig)"),
    ParamSpec("hold_housing", False,
              description="actuator housing on a fixed mount (Eq. 20's bench: beam and slide held, only the stroke moves)"),
    *(ParamSpec(name, True, description=f"model the {name.replace('_', ' ')} non-linearity")
      for name in NONLINEARITIES),
    ParamSpec("rig_file", "", description="rig parameter YAML (paper units); '' = config/rig.yaml"),
    ParamSpec("lvdt_noise_std", 2e-6, 0.0, 1e-2, "m", "LVDT white-noise standard deviation"),
    ParamSpec("encoder_counts_per_rev", 2000, 1, 1 << 24, "counts/rev", "motor encoder resolution"),
    ParamSpec("seed", 1, 0, 2**31 - 1, "", "seed of the LVDT noise"),
    ParamSpec("stop_after_s", 0.0, 0.0, 1e6, "s", "stop stepping at this simulated time; 0 = never"),
    ParamSpec("exit_on_stop", False, description="shut the node down when stop_after_s is reached"),
    ParamSpec(
        "lockstep_timeout_s", 1.0, 0.01, 3600.0, "s",
        "steady time without a command after which the current step is re-published (and a WARN stall)",
    ),
    ParamSpec(
        "stall_error_s", 5.0, 0.01, 3600.0, "s",
        "lockstep: steady time without a step after which /diagnostics says ERROR (docs/reliability.md)",
    ),
    ParamSpec(
        "command_timeout_s", 0.1, 0.004, 10.0, "s",
        "wall_clock: steady time without a command after which zero is applied (docs/reliability.md)",
    ),
    ParamSpec(
        "wait_truth_subscribers", 0, 0, 100, "",
        "do not publish step 0 before mmam/truth has this many subscribers (multi-process runs)",
    ),
    ParamSpec(
        "wait_lvdt_subscribers", 0, 0, 100, "",
        "do not publish step 0 before mmam/lvdt has this many subscribers (multi-process runs)",
    ),
    ParamSpec(
        "wait_for_nodes", "",
        description="comma-separated nodes whose every endpoint must be matched before step 0 "
        "(the start-up handshake, docs/architecture.md); '' = do not wait",
    ),
    ParamSpec("strike_time_s", -1.0, None, 1e6, "s", "simulated time of a scheduled tip strike; < 0 = none"),
    ParamSpec("strike_impulse_Ns", 0.05, -10.0, 10.0, "N*s", "impulse of the scheduled strike"),
    ParamSpec("strike_duration_s", 0.002, 1e-6, 1.0, "s", "length of the scheduled strike's force pulse"),
)
"""ROS parameters of the plant node (defaults also in config/nodes.yaml)."""

ACCEL_PARAMS = (
    ParamSpec("period_s", 0.002, 1e-4, 0.1, "s", "plant period T (the bound of the time rule, mmam_common.rig.time_rule)"),
    ParamSpec("noise_std", 0.05, 0.0, 100.0, "m/s^2", "white-noise standard deviation"),
    ParamSpec("bias", 0.0, -100.0, 100.0, "m/s^2", "constant bias"),
    ParamSpec("seed", 2, 0, 2**31 - 1, "", "seed of the noise"),
    ParamSpec("decimation", 1, 1, 1000, "", "publish every n-th plant step (1: every 2 ms)"),
    ParamSpec("sampling", "instantaneous", description="instantaneous | period_mean (box-car over the sample period)",
              choices=ACCEL_SAMPLINGS),
)
"""ROS parameters of the accelerometer node (defaults also in config/nodes.yaml)."""


VISION_PARAMS = (
    ParamSpec("period_steps", 15, 1, 10000, "", "N: one exposure every N plant periods (T_v = N T)"),
    ParamSpec("period_s", 0.002, 1e-4, 0.1, "s", "plant period T"),
    ParamSpec("noise_std", 0.0005, 0.0, 1.0, "m", "position white-noise standard deviation"),
    ParamSpec("latency_s", 0.0, 0.0, 10.0, "s", "image processing delay, exposure to publication"),
    ParamSpec("dropout_probability", 0.0, 0.0, 1.0, "", "probability that the landmark is not found"),
    ParamSpec("seed", 3, 0, 2**31 - 1, "", "seed of the noise and dropouts"),
)
"""ROS parameters of the vision node (defaults also in config/nodes.yaml)."""

BEAM_VIEW_PARAMS = (
    ParamSpec("rate_hz", 30.0, 1.0, 100.0, "Hz", "drawings per second of header-stamp time, per source"),
    ParamSpec("stations", 25, 2, 500, "", "points along the beam, clamp to tip"),
    ParamSpec("lateral_scale", 10.0, 0.1, 1000.0, "", "factor on every lateral coordinate drawn"),
    ParamSpec("estimate_offset_m", 0.15, -10.0, 10.0, "m", "z of the estimate's drawing beside the truth (z = 0)"),
    ParamSpec("n_modes", 3, 1, 10, "", "beam modes of the view (at least the plant's n_modes)"),
    ParamSpec("rig_file", "", description="rig parameter YAML (paper units); '' = config/rig.yaml"),
)
"""ROS parameters of the beam_view node (:mod:`mmam_plant_sim.beam_view_node`; defaults also in
config/nodes.yaml)."""
