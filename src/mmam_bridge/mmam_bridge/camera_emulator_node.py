"""``camera_emulator`` node: the rig emulator's camera as a camera driver would publish it.

It takes the emulator's camera frames (landmark column at the true tip position, exposure on
the device clock; UDP on ``camera_port``, loopback), maps the exposure to ROS time
(:class:`~mmam_bridge.clock_map.ClockMapper` on those frames), renders a mono8
``sensor_msgs/Image`` of the landmark there (:func:`~mmam_bridge.landmark.render_landmark`: blur,
noise, and a dropout when the emulator's camera lost it or with ``dropout_probability``) and
publishes it on ``mmam/camera/image`` stamped at the exposure, at the camera's rate. Frames
from any sender but the pinned camera (``127.0.0.1:camera_source_port``) are dropped and
counted (``foreign_source``), as the bridge does.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Image

from mmam_bridge.camera_params import CAMERA_EMULATOR_PARAMS, camera_model
from mmam_bridge.clock_map import ClockMapper
from mmam_bridge.landmark import render_landmark
from mmam_bridge.protocol import Drop, Kind, VisionFrame, decode
from mmam_bridge.transport import Transport, UdpTransport
from mmam_common.rig.stamps import set_stamp
from mmam_common.ros import qos, topics
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read


class CameraEmulatorNode(Node):
    """Rendered camera images of the emulated landmark (module docstring)."""

    def __init__(self, transport: Transport | None = None, **kwargs: Any) -> None:
        super().__init__("camera", **kwargs)
        self.values, self.camera = camera_model(declare_and_read(self, CAMERA_EMULATOR_PARAMS))
        self._rng = np.random.default_rng(self.values["seed"])
        self.clock = ClockMapper(block=50, blocks=20)
        self.counts = {"frames": 0, "dropped": 0, "published": 0, "junk": 0, "foreign_source": 0}
        self.peer = ("127.0.0.1", int(self.values["camera_source_port"]))
        self.transport = transport or UdpTransport("127.0.0.1", self.values["camera_port"], 0, "127.0.0.1", 1)
        self._pub = self.create_publisher(Image, topics.CAMERA_IMAGE, qos.SENSOR_QOS)
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="camera-rx", daemon=True)
        self._thread.start()
        self.endpoint_reporter = EndpointReporter(self)

    def _loop(self) -> None:
        while self._running:
            try:
                datagrams = self.transport.receive(0.05)
            except (OSError, ValueError):
                if not self._running:
                    return
                continue
            for _channel, data, source in datagrams:
                if source != self.peer:  # only the pinned camera (docs/hardware_protocol.md, "Peers")
                    self.counts["foreign_source"] += 1
                    continue
                frame = decode(data, Kind.VISION)
                if isinstance(frame, Drop):
                    self.counts["junk"] += 1
                    continue
                assert isinstance(frame, VisionFrame)
                self._publish(frame)

    def _publish(self, frame: VisionFrame) -> None:
        self.counts["frames"] += 1
        self.clock.observe(frame.exposure_ns, int(self.get_clock().now().nanoseconds))
        visible = frame.valid and float(self._rng.random()) >= self.values["dropout_probability"]
        if not visible:
            self.counts["dropped"] += 1
        pixels = render_landmark(self.camera, frame.u_px if visible else None, self._rng)
        msg = Image()
        set_stamp(msg.header.stamp, max(0, self.clock.map_only(frame.exposure_ns)))
        msg.header.frame_id = "landmark_camera"
        msg.height, msg.width = pixels.shape
        msg.encoding, msg.is_bigendian, msg.step = "mono8", 0, pixels.shape[1]
        msg.data = pixels.tobytes()
        self._pub.publish(msg)
        self.counts["published"] += 1

    def destroy_node(self) -> None:
        self._running = False
        self._thread.join(timeout=0.5)
        print(f"camera: counts {self.counts}", flush=True)
        self.transport.close()
        super().destroy_node()


main = node_script(CameraEmulatorNode, "camera_emulator")


if __name__ == "__main__":
    raise SystemExit(main())
