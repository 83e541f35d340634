"""The same numbers as the node graph: one recorded frame sequence (a bridge frame log of a closed
loop) replayed through the loop host's :class:`LoopCore` and through the separate ``bridge``,
``estimator`` and ``controller`` nodes (one executor, every queue 200 deep, frames fed one at a
time and each waited for: nothing shed) gives the same commands, stamp for stamp.

The tolerance: bit for bit. Both paths run the same core code on the same float64 inputs in the
same order (the bridge's float32 readings, the estimator's stamps from the same arrival times),
so any difference is a difference of wiring, not of round-off. ``stroke_aware`` has a
wall-clock solve budget: both controllers get the same injected clock (1 us per reading), so
the budget decides the same way."""


import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from replay import PARTS, fake_clock, inject_clock, inputs, record, settings

from mmam_bridge.bridge_node import BridgeNode
from mmam_bridge.transport import (
    DEFAULT_SOURCES,
    QueueTransport,
)
from mmam_common.rig.stamps import stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_controller.controller_node import ControllerNode
from mmam_estimator.estimator_node import EstimatorNode
from mmam_loop_host.loop_core import LoopCore
from mmam_msgs.msg import ActuatorCommand

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

DESIGNS = ("base", "base_integral", "mmam", "lqr_pareto", "stroke_aware")
FRAMES = 320
"""0.64 s: the estimate converges (the controller engages after ~0.12 s) and the strike at 0.3 s
is answered for 0.34 s, saturations included."""


class Commands(Node):
    def __init__(self, **kwargs):
        super().__init__("commands", **kwargs)
        self.got = []
        self.create_subscription(ActuatorCommand, topics.COMMAND, self.got.append, qos.COMMAND_QOS)


def _core_replay(mode, records):
    core = LoopCore(settings(mode))
    inject_clock(core.controller, fake_clock())
    out, marks = [], []
    for channel, t_ns, data in records:
        result = core.on_datagram(channel, data, t_ns, t_ns, DEFAULT_SOURCES[channel])
        out += [(c.stamp_ns, c.step.coil_voltage, c.step.base_voltage) for c in result.commands]
        rules = core._estimator.rules
        marks.append((len(out), sum(rules["accel"].counts.values()), sum(rules["vision"].counts.values())))
    return out, marks


def _params(part, **more):
    return [Parameter(k, value=v) for k, v in {**PARTS[part], **more, "use_sim_time": False}.items()]


@pytest.mark.slow
@pytest.mark.parametrize("mode", DESIGNS)
def test_the_loop_host_gives_the_nodes_commands(graph, tmp_path, mode):
    records = inputs(record(tmp_path / "frames.log", mode, frames=FRAMES))
    expected, marks = _core_replay(mode, records)
    assert len(expected) > FRAMES * 0.9 and any(abs(b) > 0.1 for _s, _c, b in expected)

    transport = QueueTransport()
    bridge = graph.add(BridgeNode(transport=transport, **graph.node_kwargs, parameter_overrides=_params("bridge")))
    estimator = graph.add(EstimatorNode(**graph.node_kwargs, parameter_overrides=_params("estimator")))
    controller = graph.add(ControllerNode(**graph.node_kwargs, parameter_overrides=_params("controller", mode=mode)))
    sink = graph.add(Commands(**graph.node_kwargs))
    inject_clock(controller.core, fake_clock())
    assert graph.wait_for_discovery(bridge._lvdt) and graph.wait_for_discovery(controller._command_pub)
    arrival = {"t": 0}
    bridge._now = lambda: arrival["t"]  # the logged arrival times: the same clock map, the same stamps

    def taken(kind):
        return sum(estimator.stamp_rules[kind].counts.values())

    for (channel, t_ns, data), (n_commands, n_accel, n_vision) in zip(records, marks):
        arrival["t"] = t_ns
        transport.inbox.put((channel, data))
        def done(c=n_commands, a=n_accel, v=n_vision):
            return len(sink.got) >= c and taken("accel") >= a and taken("vision") >= v

        assert graph.spin_until(done, wall_timeout_s=30), (channel, t_ns)
    got = [(stamp_to_ns(m.header.stamp), m.coil_voltage, m.base_voltage) for m in sink.got]
    assert len(got) == len(expected)
    assert got == expected  # bit for bit
