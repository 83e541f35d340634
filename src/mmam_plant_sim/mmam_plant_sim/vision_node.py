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

from rclpy.node import Node

from mmam_common.rig.stamps import s_to_ns, set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import spin_node
from mmam_common.ros.ros_params import apply_or_refuse, declare_and_read
from mmam_msgs.msg import PlantState, VisionPosition
from mmam_plant_sim.lockstep import StampFilter, StampVerdict, check_period
from mmam_plant_sim.node_params import VISION_PARAMS  # noqa: F401 (re-exported)
from mmam_plant_sim.sensors import VisionCamera


class VisionNode(Node):
    """Landmark vision on the truth stream; see the module docstring.

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (tests pass ``context=``).

    Attributes
    ----------
    published : int
        Vision samples published.
    ignored : int
        Truth messages ignored (older stamp, or non-finite position).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("vision", **kwargs)
        self.log_throttled = ThrottledLog(self.get_logger())
        self.values = declare_and_read(self, VISION_PARAMS)
        v = self.values
        period_ns = check_period(v["period_s"])
        self.camera = VisionCamera(
            period_ns=v["period_steps"] * period_ns,
            noise_std=v["noise_std"],
            latency_ns=s_to_ns(v["latency_s"]),
            dropout_probability=v["dropout_probability"],
            seed=v["seed"],
        )
        self.filter = StampFilter(period_ns)
        self.clock_guard = guard_clock(self)
        self.published = 0
        self.ignored = 0
        self._pub = self.create_publisher(VisionPosition, topics.SENSOR_VISION, qos.SENSOR_QOS)
        self.create_subscription(PlantState, topics.TRUTH, self._on_truth, qos.SENSOR_QOS)
        self.endpoint_reporter = EndpointReporter(self)
        apply_or_refuse(self, VISION_PARAMS, self.values, {
            "noise_std": lambda x: setattr(self.camera, "noise_std", float(x)),
            "dropout_probability": lambda x: setattr(self.camera, "dropout_probability", float(x)),
        })

    def _on_truth(self, truth: PlantState) -> None:
        t_ns = stamp_to_ns(truth.header.stamp)
        verdict = self.filter.check(t_ns, truth.tip_position)
        if verdict is StampVerdict.DUPLICATE:
            return  # a re-published plant step: this step's samples were already sent
        if verdict is not StampVerdict.NEW:
            self.ignored += 1
            self.log_throttled("warning", f"truth stamped {t_ns} ns ignored ({verdict.value})", 1.0)
            return
        for exposure_ns, position, valid in self.camera.observe(t_ns, truth.tip_position):
            msg = VisionPosition()
            set_stamp(msg.header.stamp, exposure_ns)
            msg.header.frame_id = "camera"
            msg.position = float(position)
            msg.valid = bool(valid)
            self._pub.publish(msg)
            self.published += 1


def main(args: list[str] | None = None) -> int:
    """Console script ``vision``."""
    return spin_node(lambda: VisionNode(), args)


if __name__ == "__main__":
    raise SystemExit(main())
