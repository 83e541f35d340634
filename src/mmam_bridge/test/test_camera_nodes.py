"""The camera nodes in a graph: camera_emulator renders the emulator's camera frames as images
stamped at exposure; camera_vision turns them into mmam/vision (valid = false on a dropout)."""

import math

import pytest
from rclpy.node import Node

from mmam_bridge.camera_emulator_node import CameraEmulatorNode
from mmam_bridge.camera_vision_node import CameraVisionNode
from mmam_bridge.protocol import VisionFrame, encode
from mmam_bridge.transport import Datagram, QueueTransport
from mmam_common.rig.stamps import stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_msgs.msg import VisionPosition

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


def test_emulated_camera_images_become_vision_samples(graph):
    fake = QueueTransport()
    camera = graph.add(CameraEmulatorNode(transport=fake, **graph.node_kwargs))
    vision = graph.add(CameraVisionNode(**graph.node_kwargs))
    got = []
    sink = graph.add(Node("sink", **graph.node_kwargs))
    sink.create_subscription(VisionPosition, topics.SENSOR_VISION, got.append, qos.SENSOR_QOS)
    assert graph.wait_for_discovery(camera._pub) and graph.wait_for_discovery(vision._pub)
    positions = [0.0, 0.01, -0.02]  # m; the shipped calibration: u = 320 + 2000 y
    for j, y in enumerate(positions, start=1):
        fake.inbox.put(("camera", encode(VisionFrame(j, j * 30_000_000, 320.0 + 2000.0 * y, 0.0, True))))
    fake.inbox.put(("camera", encode(VisionFrame(4, 4 * 30_000_000, 0.0, 0.0, False))))  # a dropout
    fake.inbox.put(("camera", b"junk"))
    # A stranger's frame, well formed, claiming another position: dropped before it is decoded.
    fake.inbox.put(Datagram("camera", encode(VisionFrame(5, 5 * 30_000_000, 900.0, 0.0, True)), ("127.0.0.1", 40001)))
    assert graph.spin_until(lambda: len(got) == 4 and camera.counts["foreign_source"] == 1, wall_timeout_s=60)
    for msg, y in zip(got, positions):
        assert msg.valid and abs(msg.position - y) < 0.1e-3
    assert not got[3].valid and math.isnan(got[3].position)
    # Stamped at exposure, mapped to ROS time: exposure + the least arrival delay seen so far
    # (the minimum-delay filter, clock_map), so the offsets never grow and the last one is the estimate.
    offsets = [stamp_to_ns(m.header.stamp) - j * 30_000_000 for j, m in enumerate(got, start=1)]
    assert all(b <= a for a, b in zip(offsets, offsets[1:]))
    assert offsets[-1] == round(camera.clock.estimate().offset_ns)
    assert camera.counts["junk"] == 1 and vision.counts["not_found"] == 1
