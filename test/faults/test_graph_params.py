"""Fault suite, parameters: bad values at start and at run time, for every node of the graph.

At start a bad value stops the node with a ParameterError naming it. At run time a node
either applies a change (and the change shows in what it does) or refuses it with a reason;
never "successful" and ignored (docs/reliability.md "Parameters").
"""

from __future__ import annotations

import math

import pytest
from rclpy.parameter import Parameter

from mmam_common.rig.validation import ParameterError
from mmam_controller.controller_node import ControllerNode
from mmam_estimator.estimator_node import EstimatorNode
from mmam_plant_sim.accelerometer_node import AccelerometerNode
from mmam_plant_sim.plant_node import PlantNode
from mmam_plant_sim.vision_node import VisionNode

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

NODES = {"plant": PlantNode, "accelerometer": AccelerometerNode, "vision": VisionNode,
         "estimator": EstimatorNode, "controller": ControllerNode}

START_FAULTS = [
    ("plant", "period_s", -1.0), ("plant", "command_timeout_s", 0.0), ("plant", "stall_error_s", math.nan),
    ("plant", "mode", "fast"), ("accelerometer", "noise_std", -1.0), ("accelerometer", "period_s", 1e300),
    ("vision", "period_steps", 0), ("vision", "dropout_probability", 2.0), ("estimator", "accel_noise_std", 0.0),
    ("estimator", "input_order", "random"), ("controller", "q1", math.inf), ("controller", "input_timeout_s", -1.0),
]

# node -> (a run-time parameter it applies, new value, how the change shows)
APPLIED = {
    "plant": ("lvdt_noise_std", 1e-3, lambda n: n.lvdt.noise_std == 1e-3),
    "accelerometer": ("noise_std", 1.0, lambda n: n.sensor.noise_std == 1.0),
    "vision": ("noise_std", 0.01, lambda n: n.camera.noise_std == 0.01),
    "controller": ("r1", 3.0, lambda n: n.redesigns == 1),
}

# node -> a parameter it cannot change while running, and an in-range new value
REFUSED = {
    "plant": ("period_s", 0.001), "accelerometer": ("seed", 7), "vision": ("period_steps", 10),
    "estimator": ("accel_noise_std", 1.0), "controller": ("sync_mode", "wall_clock"),
}


@pytest.mark.parametrize("name, parameter, value", START_FAULTS)
def test_bad_parameter_at_start_is_refused_by_name(graph, name, parameter, value):
    with pytest.raises(ParameterError, match=parameter):
        NODES[name](**graph.node_kwargs, parameter_overrides=[Parameter(parameter, value=value)])


@pytest.mark.parametrize("name", sorted(APPLIED))
def test_run_time_change_is_applied(graph, name):
    node = graph.add(NODES[name](**graph.node_kwargs))
    parameter, value, shows = APPLIED[name]
    result = node.set_parameters([Parameter(parameter, value=value)])[0]
    assert result.successful, result.reason
    assert shows(node) and node.get_parameter(parameter).value == value


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_run_time_change_that_cannot_apply_is_refused_with_a_reason(graph, name):
    node = graph.add(NODES[name](**graph.node_kwargs))
    parameter, value = REFUSED[name]
    old = node.get_parameter(parameter).value
    result = node.set_parameters([Parameter(parameter, value=value)])[0]
    assert not result.successful
    assert result.reason.startswith(f"{parameter}: cannot be changed at run time")
    assert node.get_parameter(parameter).value == old


@pytest.mark.parametrize("name", sorted(NODES))
def test_run_time_out_of_range_value_is_refused(graph, name):
    node = graph.add(NODES[name](**graph.node_kwargs))
    parameter = {"plant": "lvdt_noise_std", "accelerometer": "noise_std", "vision": "noise_std",
                 "estimator": "accel_noise_std", "controller": "r1"}[name]
    result = node.set_parameters([Parameter(parameter, value=-1.0)])[0]
    assert not result.successful and parameter in result.reason


def test_accelerometer_noise_change_shows_in_the_samples(graph):
    """The issue's case: noise_std 0.05 -> 1.0 was "successful" and the noise stayed 0.050."""
    node = graph.add(AccelerometerNode(**graph.node_kwargs))
    quiet = [node.sensor.sample(0.0) for _ in range(2000)]
    assert node.set_parameters([Parameter("noise_std", value=1.0)])[0].successful
    loud = [node.sensor.sample(0.0) for _ in range(2000)]
    std = lambda xs: math.sqrt(sum(x * x for x in xs) / len(xs))  # noqa: E731
    # 2000 samples: the std estimate is within +-10 % of the truth at > 5 sigma.
    assert std(quiet) == pytest.approx(0.05, rel=0.1) and std(loud) == pytest.approx(1.0, rel=0.1)
