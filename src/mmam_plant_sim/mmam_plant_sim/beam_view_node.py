"""``beam_view`` node: the rig drawn on ``mmam/beam`` (``visualization_msgs/MarkerArray``).

It listens to ``mmam/truth`` (simulation), ``mmam/controller/status`` (the controller's state
estimate, simulation and rig) and ``mmam/vision``, and for the first message of each
``1 / rate_hz`` bin of header-stamp time of each source publishes one ``MarkerArray`` with that
source's markers (:class:`mmam_plant_sim.beam_view.BeamView`): namespace ``truth`` (green) or
``estimate`` (orange, ``estimate_offset_m`` beside it): the deflected beam, the slide base, the
proof mass; namespace ``vision`` (blue): the landmark. Markers carry the source's stamp.

It is not in the 2 ms loop: nothing waits for it (its subscriptions only add readers to topics
whose writers never block on a slow reader: KEEP_LAST), and it draws at ~30 Hz. Truth and status
come in raw: the stamp is read from the CDR bytes and only a message that is drawn is
deserialized. A message it cannot draw (non-finite, an unknown estimate layout, bytes that do
not decode) is ignored and counted (``ignored``).
Every parameter is refused at run time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import Point
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.log_throttle import ThrottledLog
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import apply_or_refuse, declare_and_read
from mmam_msgs.msg import ControllerStatus, PlantState, VisionPosition
from mmam_plant_sim.beam_view import BeamView, MarkerSpec, StampDecimator, cdr_header_stamp_ns
from mmam_plant_sim.errors import PlantError
from mmam_plant_sim.node_params import BEAM_VIEW_PARAMS

FRAME_ID = "world"
"""Frame of every marker (the setpoint's frame too)."""

_KINDS = {"line_strip": Marker.LINE_STRIP, "cube": Marker.CUBE, "sphere": Marker.SPHERE,
          "text": Marker.TEXT_VIEW_FACING}


def to_marker_array(specs: Sequence[MarkerSpec], frame_id: str = FRAME_ID) -> MarkerArray:
    """``visualization_msgs/MarkerArray`` of ``specs`` (identity orientation, no lifetime)."""
    out = MarkerArray()
    for spec in specs:
        marker = Marker()
        set_stamp(marker.header.stamp, spec.stamp_ns)
        marker.header.frame_id = frame_id
        marker.ns = spec.ns
        marker.id = spec.id
        if spec.kind == "delete":
            marker.action = Marker.DELETE
        else:
            marker.type = _KINDS[spec.kind]
            marker.action = Marker.ADD
            marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = spec.position
            marker.pose.orientation.w = 1.0
            marker.scale.x, marker.scale.y, marker.scale.z = spec.scale
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = spec.colour
            marker.points = [Point(x=x, y=y, z=z) for x, y, z in spec.points]
            marker.text = spec.text
        out.markers.append(marker)
    return out


class BeamViewNode(Node):
    """The rig's picture at ~30 Hz; see the module docstring.

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (tests pass ``context=``).

    Attributes
    ----------
    published : dict of str to int
        Marker arrays published per source (``truth``, ``estimate``, ``vision``).
    ignored : int
        Messages that could not be drawn.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("beam_view", **kwargs)
        self.log_throttled = ThrottledLog(self.get_logger())
        self.values = v = declare_and_read(self, BEAM_VIEW_PARAMS)
        rig = load_rig_parameters(v["rig_file"] or None)
        self.view = BeamView(rig, stations=v["stations"], lateral_scale=v["lateral_scale"],
                             estimate_offset_m=v["estimate_offset_m"], n_modes=v["n_modes"])
        period_ns = round(1e9 / v["rate_hz"])
        self.decimators = {name: StampDecimator(period_ns) for name in ("truth", "estimate", "vision")}
        self.published = dict.fromkeys(self.decimators, 0)
        self.ignored = 0
        self.clock_guard = guard_clock(self)
        self._pub = self.create_publisher(MarkerArray, topics.BEAM, qos.STATUS_QOS)
        self.create_subscription(PlantState, topics.TRUTH, self._on_truth, qos.SENSOR_QOS, raw=True)
        self.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, self._on_status, qos.STATUS_QOS, raw=True)
        self.create_subscription(VisionPosition, topics.SENSOR_VISION, self._on_vision, qos.SENSOR_QOS)
        self.endpoint_reporter = EndpointReporter(self)
        apply_or_refuse(self, BEAM_VIEW_PARAMS, self.values, {})

    def _publish(self, source: str, specs: Sequence[MarkerSpec]) -> None:
        self._pub.publish(to_marker_array(specs))
        self.published[source] += 1

    def _ignore(self, what: str, exc: PlantError) -> None:
        self.ignored += 1
        self.log_throttled("warning", f"{what} not drawn: {exc}", 5.0)

    def _due(self, source: str, data: bytes, message_type: type) -> tuple[int, Any] | None:
        """(stamp, message) of a raw message to draw; None if not due or undecodable (counted)."""
        try:
            t_ns = cdr_header_stamp_ns(data)
            if not self.decimators[source].due(t_ns):
                return None
            return t_ns, deserialize_message(data, message_type)
        except PlantError as exc:
            self._ignore(source, exc)
        except Exception as exc:  # noqa: BLE001 - rclpy raises several types for bytes that do not decode
            self._ignore(source, PlantError(f"cannot deserialize: {exc}"))
        return None

    def _on_truth(self, data: bytes) -> None:
        due = self._due("truth", data, PlantState)
        if due is None:
            return
        t_ns, truth = due
        try:
            pose = self.view.from_truth(t_ns, truth.modal_coordinates, truth.base_position, truth.stroke)
        except PlantError as exc:
            self._ignore("truth", exc)
            return
        self._publish("truth", self.view.markers(pose))

    def _on_status(self, data: bytes) -> None:
        due = self._due("estimate", data, ControllerStatus)
        if due is None:
            return
        t_ns, status = due
        if len(status.state_estimate) == 0:
            return  # no estimate in this status
        try:
            pose = self.view.from_estimate(t_ns, status.state_estimate)
        except PlantError as exc:
            self._ignore("estimate", exc)
            return
        self._publish("estimate", self.view.markers(pose))

    def _on_vision(self, sample: VisionPosition) -> None:
        t_ns = stamp_to_ns(sample.header.stamp)
        if self.decimators["vision"].due(t_ns):
            self._publish("vision", self.view.vision_markers(t_ns, sample.position, sample.valid))


main = node_script(BeamViewNode, "beam_view")


if __name__ == "__main__":
    raise SystemExit(main())
