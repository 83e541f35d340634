"""``vision`` node: the landmark-tracking camera, one exposure every N plant steps.

On each ``mmam/truth`` message it calls :meth:`mmam_plant_sim.sensors.VisionCamera.observe`
with the truth stamp and the true absolute tip position, and publishes every sample that is
due on ``mmam/vision``, stamped with its exposure time (the sample itself appears
``latency_s`` later). T_v = N T (Section 5, Fig. 17).

Truth stamps go through the time rule (:mod:`mmam_common.rig.time_rule`); ``noise_std`` and
``dropout_probability`` can be changed at run time, every other parameter is refused at run time.
"""

from __future__ import annotations

from typing import Any

from mmam_common.rig.stamps import s_to_ns, set_stamp
from mmam_common.ros import topics
from mmam_common.ros.node_main import node_script
from mmam_msgs.msg import PlantState, VisionPosition
from mmam_plant_sim.node_params import VISION_PARAMS  # noqa: F401 (re-exported)
from mmam_plant_sim.sensors import VisionCamera
from mmam_plant_sim.truth_sensor_node import TruthSensorNode


class VisionNode(TruthSensorNode):
    """Landmark vision on the truth stream; see the module docstring. Keyword arguments and
    counters as :class:`TruthSensorNode`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("vision", VISION_PARAMS, VisionPosition, topics.SENSOR_VISION, "tip_position", **kwargs)
        v = self.values
        self.camera = VisionCamera(
            period_ns=v["period_steps"] * self.period_ns,
            noise_std=v["noise_std"],
            latency_ns=s_to_ns(v["latency_s"]),
            dropout_probability=v["dropout_probability"],
            seed=v["seed"],
        )
        self._changeable({
            "noise_std": lambda x: setattr(self.camera, "noise_std", float(x)),
            "dropout_probability": lambda x: setattr(self.camera, "dropout_probability", float(x)),
        })

    # A re-published plant step (a duplicate stamp): this step's samples were already sent.

    def _sample(self, truth: PlantState, t_ns: int) -> None:
        for exposure_ns, position, valid in self.camera.observe(t_ns, truth.tip_position):
            msg = VisionPosition()
            set_stamp(msg.header.stamp, exposure_ns)
            msg.header.frame_id = "camera"
            msg.position = float(position)
            msg.valid = bool(valid)
            self._publish(msg)


main = node_script(VisionNode, "vision")


if __name__ == "__main__":
    raise SystemExit(main())
