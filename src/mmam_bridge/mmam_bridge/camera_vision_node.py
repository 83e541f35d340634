"""``camera_vision`` node: ``sensor_msgs/Image`` (mono8) -> ``mmam/vision``.

Each image's landmark (:func:`mmam_bridge.landmark.find_landmark`: threshold, largest blob in
the area range, sub-pixel intensity centroid) is converted with the calibration's camera section
(``y = (u - u0_px) / px_per_m``) and published stamped with the **image's stamp** (the exposure,
as a camera driver stamps it). No landmark, or an image it cannot read: ``valid = false``,
position NaN (counted), never a guessed position.
"""

from __future__ import annotations

import math
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import Image

from mmam_bridge.camera_params import CAMERA_VISION_PARAMS, vision_settings
from mmam_bridge.errors import BridgeError
from mmam_bridge.landmark import find_landmark, image_to_array
from mmam_common.rig.plausibility import FRAMES
from mmam_common.ros import qos, topics
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read
from mmam_msgs.msg import VisionPosition


class CameraVisionNode(Node):
    """Landmark vision on camera images (module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("camera_vision", **kwargs)
        self.log_throttled = ThrottledLog(self.get_logger())
        self.values, self.calibration = vision_settings(declare_and_read(self, CAMERA_VISION_PARAMS))
        self.counts = {"images": 0, "found": 0, "not_found": 0, "bad_images": 0}
        self._pub = self.create_publisher(VisionPosition, topics.SENSOR_VISION, qos.SENSOR_QOS)
        self.create_subscription(Image, topics.CAMERA_IMAGE, self._on_image, qos.SENSOR_QOS)
        self.endpoint_reporter = EndpointReporter(self)

    def _on_image(self, image: Image) -> None:
        self.counts["images"] += 1
        msg = VisionPosition()
        msg.header.stamp = image.header.stamp
        msg.header.frame_id = FRAMES["vision"]  # the estimator takes the vision stream's frame
        msg.position, msg.valid = math.nan, False
        try:
            pixels = image_to_array(image.height, image.width, image.encoding, image.step, bytes(image.data))
        except BridgeError as exc:
            self.counts["bad_images"] += 1
            self.log_throttled("warning", f"image ignored: {exc}", 1.0)
            self._pub.publish(msg)
            return
        v = self.values
        found = find_landmark(pixels, min_area=v["min_area_px"], max_area=v["max_area_px"],
                              threshold=None if v["threshold"] < 0 else v["threshold"], min_contrast=v["min_contrast"])
        if found is None:
            self.counts["not_found"] += 1
        else:
            self.counts["found"] += 1
            msg.position, msg.valid = float(self.calibration.camera_position(found.u_px)), True
        self._pub.publish(msg)


main = node_script(CameraVisionNode, "camera_vision")


if __name__ == "__main__":
    raise SystemExit(main())
