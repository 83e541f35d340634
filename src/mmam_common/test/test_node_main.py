"""spin_node: bad ROS arguments and bad parameters end as one error line and exit code 2."""

import pytest
import rclpy
from rclpy.node import Node

from mmam_common.rig.validation import ParameterError
from mmam_common.ros.node_main import spin_node


@pytest.mark.graph
def test_unparsable_ros_arguments_are_one_error_line(capsys):
    built = []
    code = spin_node(lambda: built.append(1), ["exe", "--ros-args", "-p"])
    assert code == 2 and built == []
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: bad ROS arguments: failed to initialize rcl: Couldn't parse trailing -p flag")
    assert not rclpy.ok()


@pytest.mark.graph
def test_parameter_error_while_building_is_one_line_and_shuts_down(capsys):
    def factory():
        raise ParameterError("noise_std: must be >= 0, got -1.0")

    assert spin_node(factory, ["exe"]) == 2
    assert capsys.readouterr().err == "error: noise_std: must be >= 0, got -1.0\n"
    assert not rclpy.ok()


@pytest.mark.graph
def test_a_node_that_asks_for_shutdown_exits_cleanly():
    class Quitter(Node):
        def __init__(self):
            super().__init__("quitter")
            self.closed = False
            self.create_timer(0.0, lambda: rclpy.try_shutdown())

        def close(self):
            self.closed = True

    made = []
    assert spin_node(lambda: made.append(Quitter()) or made[-1], ["exe"]) == 0
    assert made[0].closed is True
    assert not rclpy.ok()


@pytest.mark.graph
def test_rcl_error_after_shutdown_is_a_normal_exit_but_not_before():
    # The SIGINT race: the context is shut down while rclpy.spin builds its wait set, and
    # spin raises RCLError (a RuntimeError) instead of ExternalShutdownException.
    class Raced(Node):
        def __init__(self, shut_down_first):
            super().__init__("raced")

            def tick():
                if shut_down_first:
                    rclpy.try_shutdown()
                raise RuntimeError("failed to initialize wait set: the given context is not valid")

            self.create_timer(0.0, tick)

    assert spin_node(lambda: Raced(True), ["exe"]) == 0
    assert not rclpy.ok()
    with pytest.raises(RuntimeError, match=r"context is not valid"):
        spin_node(lambda: Raced(False), ["exe"])
    assert not rclpy.ok()


def test_the_cpu_report_line_parses_back():
    from mmam_common.ros.node_main import parse_cpu_report

    assert parse_cpu_report("mmam-cpu: 1.500 s in 6.000 s (25.0 %)") == {"cpu_s": 1.5, "wall_s": 6.0, "share": 0.25}
    assert parse_cpu_report("[INFO] [controller]: controller: mode mmam") is None
