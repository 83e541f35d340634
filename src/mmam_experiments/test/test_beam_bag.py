"""A demo bag holds ``mmam/beam``, and Foxglove's MCAP decoder (``mcap-ros2-support``) reads it.

The run is the demo's (``run_graph --record-beam``: the seven processes, lockstep, recorded),
shortened to 0.6 s. The bag is read with ``mcap.reader`` and ``mcap_ros2.decoder`` only, from the
schemas the bag itself carries (no ``.msg`` file installed): what Foxglove does.
"""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from mmam_bag.completeness import check_bag_completeness
from mmam_bag.reader import inspect_bag
from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.case import paper_case
from mmam_experiments.runners.run_graph import run_graph_case
from mmam_plant_sim.beam import solve_modes

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

RATE_PERIOD_NS = round(1e9 / 30)  # beam_view's default rate_hz
LATERAL_SCALE = 10.0  # beam_view's default lateral_scale


def _stamp(header) -> int:
    return header.stamp.sec * 10**9 + header.stamp.nanosec


@pytest.mark.slow
def test_a_demo_bag_holds_mmam_beam_and_the_foxglove_decoder_reads_it(tmp_path):
    case = paper_case("mmam", duration_s=0.6, strike_time_s=0.2)
    result = run_graph_case(case, tmp_path / "run", timeout_s=300.0, record_beam=True, log=lambda line: None)
    assert result.ok, result.errors
    assert set(result.exits) >= {"beam_view", "plant", "recorder"}

    contents = inspect_bag(result.bag)
    completeness = check_bag_completeness(contents)
    assert contents.problems == [] and completeness.problems == [] and completeness.lockstep
    assert any(note.startswith("/mmam/beam: ") and "optional" in note for note in completeness.notes)

    truth: dict[int, object] = {}
    arrays = []
    (mcap_file,) = result.bag.glob("*.mcap")
    with open(mcap_file, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages(topics=["/mmam/beam", "/mmam/truth"]):
            if channel.topic == "/mmam/truth":
                truth[_stamp(decoded.header)] = decoded
            else:
                assert schema.name == "visualization_msgs/msg/MarkerArray"
                arrays.append(decoded)
    assert len(truth) == 301  # 0.6 s of 2 ms steps

    by_ns: dict[str, list] = {}
    for array in arrays:
        for marker in array.markers:
            by_ns.setdefault(marker.ns, []).append(marker)
    assert set(by_ns) == {"truth", "estimate", "vision"}
    # One drawing per 1/30 s bin of stamp time, per source: 0.6 s -> bins 0..18.
    truth_beams = [m for m in by_ns["truth"] if m.id == 0]
    stamps = [_stamp(m.header) for m in truth_beams]
    assert stamps == sorted(stamps) and len(stamps) == 19
    assert sorted({s // RATE_PERIOD_NS for s in stamps}) == list(range(19))
    assert len([m for m in by_ns["estimate"] if m.id == 0]) == 19

    # The drawn beam is the plant's state at the same stamp: clamp at X, tip at y, shape Eq. 3.
    phi = solve_modes(load_rig_parameters(), 3)
    x = np.array([p.x for p in truth_beams[0].points])
    for beam in truth_beams:
        state = truth[_stamp(beam.header)]
        drawn = np.array([p.y for p in beam.points]) / LATERAL_SCALE
        expected = state.base_position + np.asarray(state.modal_coordinates) @ phi.shape(x)
        assert drawn[0] == pytest.approx(state.base_position, abs=1e-15)
        assert drawn[-1] == pytest.approx(state.tip_position, abs=1e-12)
        assert drawn == pytest.approx(expected, abs=1e-12)
    # After the strike the beam bends: the drawing is not a straight line.
    struck = [b for b in truth_beams if _stamp(b.header) > 0.25e9]
    assert max(abs(b.points[-1].y - b.points[0].y) for b in struck) > LATERAL_SCALE * 1e-4
