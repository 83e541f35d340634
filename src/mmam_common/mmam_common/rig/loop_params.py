"""The ROS parameters every node of the 2 ms loop shares, declared once. Pure (no rclpy).

The estimator, the controller and the bridge each take their input queue depth
(``input_depth``, the history of :func:`mmam_common.ros.qos.loop_input_qos`), and the estimator and
the controller the bound of their time rule (``max_ahead_periods``,
:class:`mmam_common.rig.time_rule.StampRule`). Lockstep keeps the defaults; the wall clock sets
``qos.WALL_CLOCK_INPUT_DEPTH`` and ``time_rule.WALL_CLOCK_MAX_AHEAD_PERIODS`` (each says why).
"""

from __future__ import annotations

from mmam_common.rig.time_rule import MAX_AHEAD_PERIODS
from mmam_common.rig.validation import ParamSpec

__all__ = ["INPUT_DEPTH_MAX", "input_depth_spec", "max_ahead_periods_spec"]

INPUT_DEPTH_MAX = 200
"""``input_depth``'s top and default: the depth of ``qos.SENSOR_QOS`` (a test checks they agree)."""

MAX_AHEAD_PERIODS_MAX = 1000


def input_depth_spec(inputs: str) -> ParamSpec:
    """``input_depth`` of a node whose loop inputs are ``inputs`` (for the description)."""
    return ParamSpec("input_depth", INPUT_DEPTH_MAX, 1, INPUT_DEPTH_MAX, "",
                     f"KEEP_LAST depth of the {inputs} subscriptions: {INPUT_DEPTH_MAX} loses nothing (lockstep); "
                     "2 on the wall clock sheds a backlog instead of holding its lag (qos.WALL_CLOCK_INPUT_DEPTH)")


def max_ahead_periods_spec(stamps: str) -> ParamSpec:
    """``max_ahead_periods`` of a node whose checked stamps are ``stamps`` (for the description)."""
    return ParamSpec("max_ahead_periods", MAX_AHEAD_PERIODS, 1, MAX_AHEAD_PERIODS_MAX, "",
                     f"time rule: {stamps} may lead its stream by at most this many periods ({MAX_AHEAD_PERIODS} "
                     "lockstep; 50 on the wall clock, time_rule.WALL_CLOCK_MAX_AHEAD_PERIODS)")
