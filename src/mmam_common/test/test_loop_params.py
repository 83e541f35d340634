"""The loop's shared parameters: their bounds are the QoS and time-rule figures they stand for."""

import pytest

from mmam_common.rig.loop_params import INPUT_DEPTH_MAX, input_depth_spec, max_ahead_periods_spec
from mmam_common.rig.time_rule import MAX_AHEAD_PERIODS, WALL_CLOCK_MAX_AHEAD_PERIODS
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import qos


def test_the_depth_bound_is_the_sensor_queue_and_the_wall_clock_values_are_inside():
    assert INPUT_DEPTH_MAX == qos.SENSOR_QOS.depth == qos.LOOP_INPUT_DEPTH_MAX
    specs = (input_depth_spec("x"), max_ahead_periods_spec("a stamp"))
    assert validate_values(specs, {}) == {"input_depth": INPUT_DEPTH_MAX, "max_ahead_periods": MAX_AHEAD_PERIODS}
    wall = {"input_depth": qos.WALL_CLOCK_INPUT_DEPTH, "max_ahead_periods": WALL_CLOCK_MAX_AHEAD_PERIODS}
    assert validate_values(specs, wall) == wall
    with pytest.raises(ParameterError, match="input_depth"):
        validate_values(specs, {"input_depth": INPUT_DEPTH_MAX + 1})
    assert qos.loop_input_qos(qos.SENSOR_QOS, 2).depth == 2
    with pytest.raises(ValueError, match="input_depth: expected an integer in"):
        qos.loop_input_qos(qos.SENSOR_QOS, 0)
