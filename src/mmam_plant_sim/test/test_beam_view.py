"""The rig's picture (``mmam_plant_sim.beam_view``, pure) and the ``beam_view`` node (graph).

Expectations are closed forms of Eq. 3: ``X + w(x) = X + sum phi_i(x) q_i`` with phi_i(0) = 0
(clamped) and phi_i(L) the modes' tip values; tolerances are rounding (1e-15 m on millimetre
values, a few ulps of the sums).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker, MarkerArray

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_msgs.msg import ControllerStatus, PlantState, VisionPosition
from mmam_plant_sim.beam import solve_modes
from mmam_plant_sim.beam_view import (
    ESTIMATE,
    TRUTH,
    VISION,
    BeamView,
    StampDecimator,
    cdr_header_stamp_ns,
    estimate_layout,
)
from mmam_plant_sim.errors import PlantError

RIG = load_rig_parameters()
T_NS = 2_000_000
ROUND = 1e-15  # [m]: rounding of sums of millimetre terms


@pytest.fixture(scope="module")
def view():
    return BeamView(RIG, stations=11, lateral_scale=10.0, estimate_offset_m=0.15)


def test_the_truth_pose_is_eq3_clamped_at_the_slide_and_phi_l_at_the_tip(view):
    q = np.array([2e-3, -4e-4, 1e-5])
    pose = view.from_truth(7 * T_NS, q, 0.012, -0.003)
    modes = solve_modes(RIG, 3)
    assert pose.source == TRUTH and pose.stamp_ns == 7 * T_NS
    assert pose.beam_y[0] == pytest.approx(0.012, abs=ROUND)  # phi_i(0) = 0: the clamp moves with X
    assert pose.tip_position == pytest.approx(0.012 + modes.phi_L @ q, abs=ROUND)
    x = np.linspace(0.0, RIG.L, 11)
    assert pose.beam_y == pytest.approx(0.012 + q @ modes.shape(x), abs=ROUND)
    assert pose.proof_mass_position == pytest.approx(pose.tip_position - 0.003, abs=ROUND)


def test_estimate_layouts_follow_the_design_model_state_order(view):
    assert [estimate_layout(n) for n in (6, 7, 8, 9)] == [(False, False), (False, True), (True, False), (True, True)]
    free = [1e-3, 9.0, -2e-4, 8.0, 0.02, 7.0, 0.004, 6.0, 5.0]  # q1 q1' q2 q2' X X' s s' x_I
    pose = view.from_estimate(3 * T_NS, free)
    same = view.from_truth(3 * T_NS, [1e-3, -2e-4], 0.02, 0.004)  # the two design modes
    assert pose.source == ESTIMATE
    assert pose.beam_y == pytest.approx(same.beam_y, abs=ROUND)
    assert pose.stroke == 0.004 and pose.base_position == 0.02
    clamped = view.from_estimate(3 * T_NS, free[:6])
    assert clamped.stroke == 0.0 and clamped.beam_y == pytest.approx(same.beam_y, abs=ROUND)
    for bad in (5, 10, 0):
        with pytest.raises(PlantError, match="state_estimate: .* entries; expected 6 or 7"):
            view.from_estimate(0, [0.0] * bad)
    with pytest.raises(PlantError, match="estimate: non-finite state"):
        view.from_estimate(0, [math.nan] + free[1:])
    with pytest.raises(PlantError, match="truth: non-finite state"):
        view.from_truth(0, [0.0, 0.0, 0.0], math.inf, 0.0)
    with pytest.raises(PlantError, match="modal coordinates: 4 given, the view has 3 modes"):
        view.from_truth(0, [0.0] * 4, 0.0, 0.0)


def test_markers_scale_the_lateral_coordinates_and_put_the_estimate_beside_the_truth(view):
    pose = view.from_truth(T_NS, [2e-3, 0.0, 0.0], 0.01, 0.002)
    beam, base, mass, label = view.markers(pose)
    assert [m.kind for m in (beam, base, mass, label)] == ["line_strip", "cube", "sphere", "text"]
    assert [m.id for m in (beam, base, mass, label)] == [0, 1, 2, 3]
    assert {m.ns for m in (beam, base, mass, label)} == {TRUTH} and beam.stamp_ns == T_NS
    assert [p[1] for p in beam.points] == pytest.approx(list(10.0 * pose.beam_y), abs=10 * ROUND)
    assert [p[0] for p in beam.points] == pytest.approx(list(np.linspace(0.0, RIG.L, 11)))
    assert {p[2] for p in beam.points} == {0.0}
    assert base.position[1] == pytest.approx(0.1)
    assert mass.position[1] == pytest.approx(10.0 * (pose.tip_position + 0.002), abs=10 * ROUND)
    assert "x10" in label.text
    estimate = view.markers(view.from_estimate(T_NS, [2e-3, 0, 0, 0, 0.01, 0, 0.002, 0]))
    assert {m.ns for m in estimate} == {ESTIMATE}
    assert {p[2] for p in estimate[0].points} == {0.15}
    assert estimate[0].colour != beam.colour
    assert [p[1] for p in estimate[0].points] == pytest.approx([p[1] for p in beam.points], abs=10 * ROUND)


def test_the_landmark_sits_on_the_tip_and_a_dropout_removes_it(view):
    (landmark,) = view.vision_markers(5 * T_NS, 0.004, True)
    assert landmark.ns == VISION and landmark.kind == "sphere"
    assert landmark.position == pytest.approx((RIG.L, 0.04, 0.15))
    assert [m.kind for m in view.vision_markers(5 * T_NS, 0.004, False)] == ["delete"]
    assert [m.kind for m in view.vision_markers(5 * T_NS, math.nan, True)] == ["delete"]


def test_bad_view_settings_are_refused():
    with pytest.raises(PlantError, match="stations: expected an integer >= 2"):
        BeamView(RIG, stations=1)
    with pytest.raises(PlantError, match="lateral_scale: expected a finite number > 0"):
        BeamView(RIG, lateral_scale=0.0)
    with pytest.raises(PlantError, match="estimate_offset_m: expected a finite number"):
        BeamView(RIG, estimate_offset_m=math.nan)
    with pytest.raises(PlantError, match="period_ns: expected an integer > 0"):
        StampDecimator(0)


def test_the_decimator_passes_the_first_stamp_of_each_bin_and_never_a_stamp_going_back():
    period = round(1e9 / 30)
    decimator = StampDecimator(period)
    stamps = [k * T_NS for k in range(501)]  # 1 s of steps
    passed = [s for s in stamps if decimator.due(s)]
    assert len(passed) == 31  # bins 0..30 of 1/30 s over [0, 1] s
    assert passed == [next(s for s in stamps if s >= b * period) for b in range(31)]
    assert not decimator.due(passed[-1])  # a re-send
    assert not decimator.due(0)  # going back
    assert decimator.due(2 * 10**9)


def test_the_stamp_is_read_from_the_cdr_bytes_of_either_byte_order():
    from rclpy.serialization import serialize_message

    truth = PlantState(modal_coordinates=[1.0, 2.0, 3.0])
    set_stamp(truth.header.stamp, 12_345_678_901)
    assert cdr_header_stamp_ns(serialize_message(truth)) == 12_345_678_901
    status = ControllerStatus(state_estimate=[0.0] * 8)
    set_stamp(status.header.stamp, 7 * T_NS)
    assert cdr_header_stamp_ns(serialize_message(status)) == 7 * T_NS
    big_endian = b"\x00\x00\x00\x00" + (3).to_bytes(4, "big") + (5).to_bytes(4, "big")
    assert cdr_header_stamp_ns(big_endian) == 3 * 10**9 + 5
    for bad, match in ((b"\x00\x01\x00", "not a CDR message"), (b"\x07\x01" + bytes(10), "not a CDR message"),
                       (b"\x00\x01\x00\x00" + bytes(4) + (2 * 10**9).to_bytes(4, "little"), "nanosec")):
        with pytest.raises(PlantError, match=match):
            cdr_header_stamp_ns(bad)


# ---------------------------------------------------------------------------- the node (graph)
class _Source(Node):
    def __init__(self, **kwargs):
        super().__init__("beam_source", **kwargs)
        self.truth = self.create_publisher(PlantState, topics.TRUTH, qos.SENSOR_QOS)
        self.status = self.create_publisher(ControllerStatus, topics.CONTROLLER_STATUS, qos.STATUS_QOS)
        self.vision = self.create_publisher(VisionPosition, topics.SENSOR_VISION, qos.SENSOR_QOS)
        self.arrays: list[MarkerArray] = []
        self.create_subscription(MarkerArray, topics.BEAM, self.arrays.append, qos.STATUS_QOS)


@pytest.mark.graph
def test_the_node_draws_each_source_decimated_and_counts_what_it_cannot_draw(graph):
    from mmam_plant_sim.beam_view_node import BeamViewNode

    node = graph.add(BeamViewNode(**graph.node_kwargs, parameter_overrides=[Parameter("stations", value=5)]))
    source = graph.add(_Source(**graph.node_kwargs))
    for publisher in (source.truth, source.status, source.vision):
        assert graph.wait_for_discovery(publisher)
    assert graph.spin_until(lambda: source.count_publishers(topics.BEAM) == 1)
    steps = 40  # 0..78 ms: bins 0, 1, 2 of 1/30 s
    for k in range(steps):
        truth = PlantState(modal_coordinates=[1e-3, 0.0, 0.0], base_position=0.01, stroke=0.002)
        set_stamp(truth.header.stamp, k * T_NS)
        source.truth.publish(truth)
        status = ControllerStatus(state_estimate=[1e-3, 0, 0, 0, 0.01, 0, 0.002, 0])
        set_stamp(status.header.stamp, k * T_NS)
        source.status.publish(status)
    bad = ControllerStatus(state_estimate=[0.0] * 5)
    set_stamp(bad.header.stamp, 200 * T_NS)
    source.status.publish(bad)
    source.truth.publish(b"\x00\x01\x00\x00" + bytes(4) + (2 * 10**9).to_bytes(4, "little"))  # undecodable
    sample = VisionPosition(position=0.004, valid=True)
    set_stamp(sample.header.stamp, 30 * T_NS)
    source.vision.publish(sample)
    assert graph.spin_until(lambda: len(source.arrays) == 7 and node.ignored == 2)
    assert node.published == {"truth": 3, "estimate": 3, "vision": 1}
    by_ns: dict[str, list[int]] = {}
    for array in source.arrays:
        for marker in array.markers:
            assert marker.header.frame_id == "world"
            by_ns.setdefault(marker.ns, []).append(stamp_to_ns(marker.header.stamp))
    assert sorted(set(by_ns[TRUTH])) == sorted(set(by_ns[ESTIMATE])) == [0, 17 * T_NS, 34 * T_NS]
    truth_beam = next(m for a in source.arrays for m in a.markers if m.ns == TRUTH and m.id == 0)
    assert truth_beam.type == Marker.LINE_STRIP and len(truth_beam.points) == 5
    tip = 0.01 + solve_modes(RIG, 3).phi_L[0] * 1e-3
    assert truth_beam.points[-1].y == pytest.approx(10.0 * tip, abs=1e-14)
    landmark = next(m for a in source.arrays for m in a.markers if m.ns == VISION)
    assert landmark.type == Marker.SPHERE and landmark.pose.position.y == pytest.approx(0.04)
