"""``accelerometer`` node: the tip accelerometer, sampled on every plant step.

On each ``mmam/truth`` message it publishes ``mmam/accel`` stamped with the truth stamp,
the value being :meth:`mmam_plant_sim.sensors.Accelerometer.sample` (bias and white noise,
Section 5) of the true absolute tip acceleration: the instantaneous value at the stamp
(``sampling: instantaneous``, the default), or its mean over the sample period
(``sampling: period_mean``, :class:`mmam_plant_sim.sensors.PeriodMeanAcceleration`), which
keeps the impulsive velocity changes of strikes and end-stop impacts.

Truth stamps go through the time rule (:mod:`mmam_common.rig.time_rule`); ``noise_std`` and
``bias`` can be changed at run time, every other parameter is refused at run time.
"""

from __future__ import annotations

from typing import Any

from mmam_common.ros import topics
from mmam_common.ros.node_main import node_script
from mmam_msgs.msg import PlantState, TipAcceleration
from mmam_plant_sim.node_params import ACCEL_PARAMS  # noqa: F401 (re-exported)
from mmam_plant_sim.sensors import Accelerometer, PeriodMeanAcceleration
from mmam_plant_sim.truth_sensor_node import TruthSensorNode


class AccelerometerNode(TruthSensorNode):
    """Tip accelerometer on the truth stream; see the module docstring. Keyword arguments and
    counters as :class:`TruthSensorNode` (``published`` counts the re-sends of a duplicate truth
    stamp too)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("accelerometer", ACCEL_PARAMS, TipAcceleration, topics.SENSOR_ACCEL, "tip_acceleration",
                         **kwargs)
        v = self.values
        self.sensor = Accelerometer(noise_std=v["noise_std"], bias=v["bias"], seed=v["seed"])
        self.decimation = v["decimation"]
        self.sampling: str = v["sampling"]
        self._period_mean = PeriodMeanAcceleration()
        self._last: TipAcceleration | None = None
        self._last_ns: int | None = None
        self._changeable({
            "noise_std": lambda x: setattr(self.sensor, "noise_std", float(x)),
            "bias": lambda x: setattr(self.sensor, "bias", float(x)),
        })

    def _on_duplicate(self, t_ns: int) -> None:
        # The plant re-sent a step after a lockstep timeout: re-send the same sample.
        if self._last is not None and self._last_ns == t_ns:
            self._publish(self._last)

    def _sample(self, truth: PlantState, t_ns: int) -> None:
        if (self.filter.accepted - 1) % self.decimation:
            return
        msg = TipAcceleration()
        msg.header.stamp = truth.header.stamp
        msg.header.frame_id = "tip_accelerometer"
        true_acceleration = truth.tip_acceleration
        if self.sampling == "period_mean":
            true_acceleration = self._period_mean.update(t_ns, truth.tip_velocity, true_acceleration)
        msg.acceleration = float(self.sensor.sample(true_acceleration))
        self._last, self._last_ns = msg, t_ns
        self._publish(msg)


main = node_script(AccelerometerNode, "accelerometer")


if __name__ == "__main__":
    raise SystemExit(main())
