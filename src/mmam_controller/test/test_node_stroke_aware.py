"""The controller node in mode stroke_aware (issue 15): it runs the MPC, and when its solver fails
the node commands the LQR's value and says so in its status."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.plausibility import FRAMES
from mmam_common.ros import qos, topics
from mmam_controller.controller import Measurement
from mmam_controller.controller_node import ControllerNode
from mmam_controller.designs import build_controller
from mmam_controller.mpc import STROKE_AWARE_WEIGHTS
from mmam_msgs.msg import ActuatorCommand, BaseEncoder, ControllerStatus, EndPointEstimate, LvdtStroke

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


def _weights():
    return [Parameter(name, value=float(getattr(STROKE_AWARE_WEIGHTS, name)))
            for name in ("q1", "q2", "q3", "q4", "r1", "r2")]


def test_the_node_falls_back_to_the_lqr_and_says_so_when_the_solver_fails(graph):
    node = graph.add(ControllerNode(**graph.node_kwargs, parameter_overrides=[
        Parameter("mode", value="stroke_aware"), Parameter("engage_position_std", value=0.0), *_weights()]))
    assert node.core.mode == "stroke_aware"

    def broken(*_args):
        raise RuntimeError("made to fail")

    node.core.mpc.solver = broken
    feeder = graph.add(Node("feeder", **graph.node_kwargs))
    pubs = [feeder.create_publisher(t, name, qos.SENSOR_QOS) for t, name in
            ((EndPointEstimate, topics.ESTIMATE), (LvdtStroke, topics.SENSOR_LVDT), (BaseEncoder, topics.SENSOR_ENCODER))]
    statuses, commands = [], []
    feeder.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, statuses.append, qos.STATUS_QOS)
    feeder.create_subscription(ActuatorCommand, topics.COMMAND, commands.append, qos.COMMAND_QOS)
    for pub in pubs:
        assert graph.wait_for_discovery(pub)
    e = EndPointEstimate(position=4e-3, velocity=0.05)
    e.header.stamp.nanosec = 2_000_000
    lv, en = LvdtStroke(stroke=3e-3), BaseEncoder(position=0.0)
    lv.header.stamp = en.header.stamp = e.header.stamp
    e.header.frame_id, lv.header.frame_id, en.header.frame_id = FRAMES["estimate"], FRAMES["lvdt"], FRAMES["encoder"]
    pubs[1].publish(lv)
    pubs[2].publish(en)
    pubs[0].publish(e)
    assert graph.spin_until(lambda: statuses and commands)
    status = statuses[0]
    assert status.mode == "stroke_aware" and status.state == ControllerStatus.STATE_OK
    assert status.reason.startswith("fallback to LQR: solver failed: RuntimeError: made to fail")
    lqr = build_controller(load_rig_parameters(), "mmam", STROKE_AWARE_WEIGHTS)
    twin = lqr.update(Measurement(4e-3, 0.05, 3e-3, 0.0), 0.002)
    np.testing.assert_array_equal([commands[0].coil_voltage, commands[0].base_voltage],
                                  [twin.coil_voltage, twin.base_voltage])
