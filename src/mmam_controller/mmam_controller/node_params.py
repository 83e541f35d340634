"""The controller node's ROS parameters and the design they make (pure: no rclpy).

The node declares :data:`CONTROLLER_PARAMS`; offline code (the closed loop of
``mmam_experiments``, tests) validates the same tuple and calls :func:`design_from_values`,
so both run the same controller.
"""

from __future__ import annotations

from typing import Any

from mmam_common.rig.loop_params import input_depth_spec, max_ahead_periods_spec
from mmam_common.rig.params import RigParameters
from mmam_common.rig.validation import ParamSpec
from mmam_controller.controller import LqrController
from mmam_controller.design import WEIGHT_NAMES, WEIGHT_UNITS, LqrWeights
from mmam_controller.designs import DESIGN_NAMES, build_controller
from mmam_controller.observer import DEFAULT_MEASUREMENT_STD, ObserverNoise

__all__ = ["CONTROLLER_PARAMS", "DESIGN_PARAMS", "SYNC_CLOCKS", "design_from_values"]

SYNC_CLOCKS = ("lockstep", "wall_clock")
"""How the controller keeps time: the values of its ``sync_mode`` parameter."""

ENGAGE_POSITION_STD_M = 2.5e-4
"""Default engagement threshold on the estimate's position std [m]. With the paper's sensors
(0.05 m/s^2, 0.5 mm every 30 ms) the converged filter's std is 0.22-0.245 mm
(``kalman_design``), and a start from one vision sample has 0.5 mm: 0.25 mm is reached once
the estimate has (nearly) converged, after 0.12 s. Measured over 12 seeds with the paper's
weights (``mmam_experiments`` test_bumpless_start): before the strike the slide moves at most
0.04 mm (mmam) and 0.19 mm (base, median 0.04 mm: the loop's answer to estimator noise),
against 0.13-0.59 mm engaging at once. With noisier sensors raise it (the status says
STATE_WAITING and why until the controller engages)."""

_WEIGHT_MAX = 1e12
_R_MIN = 1e-12

CONTROLLER_PARAMS = (
    ParamSpec("mode", "mmam", description="base | base_integral | mmam | stroke_aware | lqr_pareto "
              "(docs/controller.md, docs/beyond_paper.md)", choices=DESIGN_NAMES),
    ParamSpec("q1", 1.0, 0.0, _WEIGHT_MAX, "1/weight_units^2", "Eq. 33 weight on y"),
    ParamSpec("q2", 1.0, 0.0, _WEIGHT_MAX, "1/weight_units^2", "Eq. 33 weight on Y - y (stroke)"),
    ParamSpec("q3", 1.0, 0.0, _WEIGHT_MAX, "1/weight_units^2", "Eq. 33 weight on y_dot"),
    ParamSpec("q4", 0.1, 0.0, _WEIGHT_MAX, "1/weight_units^2", "Eq. 34 weight on the integral of y"),
    ParamSpec("r1", 30.0, _R_MIN, _WEIGHT_MAX, "1/V^2", "Eq. 33 weight on V_m (coil)"),
    ParamSpec("r2", 0.01, _R_MIN, _WEIGHT_MAX, "1/V^2", "Eq. 33 weight on V_b (base); the paper's R in the base modes"),
    ParamSpec("weight_units", "paper", description="paper (in, in/s, in*s) | si (m, m/s, m*s)",
              choices=WEIGHT_UNITS),
    ParamSpec("anti_windup", True, description="conditional integration of the integral state"),
    ParamSpec("force_noise_std", 1.0, 0.0, 1e6, "N", "observer: tip-force process noise per sample"),
    ParamSpec("estimate_position_std", DEFAULT_MEASUREMENT_STD["y"], 1e-12, 1.0, "m", "observer: noise of the estimated y"),
    ParamSpec("estimate_velocity_std", DEFAULT_MEASUREMENT_STD["y_dot"], 1e-12, 100.0, "m/s",
              "observer: noise of the estimated y_dot"),
    ParamSpec("lvdt_std", DEFAULT_MEASUREMENT_STD["s"], 1e-12, 1.0, "m", "observer: LVDT noise"),
    ParamSpec("encoder_std", DEFAULT_MEASUREMENT_STD["X"], 1e-12, 1.0, "m", "observer: encoder noise at the slide"),
    ParamSpec("sync_mode", "lockstep", description="lockstep (sim time, per stamped step) | wall_clock (own timer)",
              choices=SYNC_CLOCKS),
    ParamSpec("period_s", 0.002, 1e-4, 0.1, "s", "control period T (design discretisation, wall-clock timer)"),
    ParamSpec("input_timeout_s", 0.25, 1e-3, 60.0, "s", "steady-clock watchdog timeout of the inputs"),
    max_ahead_periods_spec("a stamp"),
    input_depth_spec("estimate, LVDT and encoder"),
    ParamSpec("rig_file", "", description="rig parameter YAML (paper units); '' = config/rig.yaml"),
    ParamSpec("engage_position_std", ENGAGE_POSITION_STD_M, 0.0, 1.0, "m",
              "bumpless start: command zero until the estimate's position std first falls to this (0: at once)"),
)
"""ROS parameters of the controller node."""

DESIGN_PARAMS = frozenset(
    ("mode", "q1", "q2", "q3", "q4", "r1", "r2", "weight_units", "anti_windup", "force_noise_std",
     "estimate_position_std", "estimate_velocity_std", "lvdt_std", "encoder_std")
)
"""Parameters that may change at run time (they re-design the controller)."""

def design_from_values(rig: RigParameters, values: dict[str, Any]) -> LqrController:
    """Build the controller core from validated parameter values (raises ParameterError)."""
    weights = LqrWeights(**{k: values[k] for k in WEIGHT_NAMES}, units=values["weight_units"])
    noise = ObserverNoise(
        force_std_N=values["force_noise_std"],
        measurement_std={
            "y": values["estimate_position_std"],
            "y_dot": values["estimate_velocity_std"],
            "s": values["lvdt_std"],
            "X": values["encoder_std"],
        },
    )
    return build_controller(
        rig, values["mode"], weights, noise=noise,
        dt=values["period_s"], anti_windup=values["anti_windup"],
    )
