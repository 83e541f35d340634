"""The recorder node in-process: graph topics, discovered topics, clean close; its parameter checks."""

from __future__ import annotations

import datetime

import pytest
import rclpy
from rclpy.parameter import Parameter

from mmam_bag.reader import read_messages
from mmam_bag.recorder_node import PARAMS, RecorderNode, default_output_name
from mmam_bag.typestore import TypestoreError, message_definition
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import qos


def test_parameter_checks_and_default_name():
    defaults = validate_values(PARAMS, {})
    assert defaults["storage"] == "mcap"
    with pytest.raises(ParameterError, match="storage: 'bag1' is not one of mcap, sqlite3"):
        validate_values(PARAMS, {"storage": "bag1"})
    with pytest.raises(ParameterError, match="compression: 'gzip' is not one of zstd, lz4, none"):
        validate_values(PARAMS, {"compression": "gzip"})
    with pytest.raises(ParameterError, match="flush_period: value 0.0 is below the minimum 0.01 s"):
        validate_values(PARAMS, {"flush_period": 0.0})
    when = datetime.datetime(2026, 1, 2, 3, 4, 5, tzinfo=datetime.UTC)
    assert default_output_name(when) == "mmam_2026_01_02-03_04_05"


def test_unknown_type_has_a_clear_error():
    with pytest.raises(TypestoreError, match="unknown message type 'nope/msg/X'"):
        message_definition("nope/msg/X")


@pytest.mark.graph
def test_records_graph_and_discovered_topics(graph, tmp_path):
    from std_msgs.msg import String

    from mmam_msgs.msg import LvdtStroke

    bag = tmp_path / "rec"
    recorder = graph.add(
        RecorderNode(
            **graph.node_kwargs,
            parameter_overrides=[
                Parameter("output", value=str(bag)),
                Parameter("topics", value="mmam/lvdt,/extra/text"),
                Parameter("discovery_period", value=0.02),
            ],
        )
    )
    source = graph.add(rclpy.create_node("source", **graph.node_kwargs))
    lvdt = source.create_publisher(LvdtStroke, "mmam/lvdt", qos.SENSOR_QOS)
    text = source.create_publisher(String, "/extra/text", qos.SENSOR_QOS)
    assert graph.spin_until(lambda: lvdt.get_subscription_count() >= 1 and text.get_subscription_count() >= 1,
                            wall_timeout_s=30)
    for k in range(20):
        message = LvdtStroke()
        message.header.stamp.nanosec = k * 2_000_000
        message.stroke = 1e-3 * k
        lvdt.publish(message)
        text.publish(String(data=f"m{k}"))
    assert graph.spin_until(lambda: recorder.message_count == 40, wall_timeout_s=30)
    recorder.close()
    messages = list(read_messages(bag))
    assert [m.message.stroke for m in messages if m.topic == "/mmam/lvdt"] == [1e-3 * k for k in range(20)]
    assert [m.message.data for m in messages if m.topic == "/extra/text"] == [f"m{k}" for k in range(20)]
    assert {m.msgtype for m in messages} == {"mmam_msgs/msg/LvdtStroke", "std_msgs/msg/String"}


def _record_backlog(graph, tmp_path, n_messages):
    """Publish n_messages while the recorder's executor is not spinning, then let it catch up."""
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile

    from mmam_msgs.msg import LvdtStroke

    recorder = graph.add(
        RecorderNode(**graph.node_kwargs, parameter_overrides=[
            Parameter("output", value=str(tmp_path / "backlog")), Parameter("topics", value="mmam/lvdt")])
    )
    source = graph.add(rclpy.create_node("backlog_source", **graph.node_kwargs))
    # KEEP_ALL on the test's side: the writer never drops; only the recorder's queue can.
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=qos.SENSOR_QOS.reliability,
                          durability=qos.SENSOR_QOS.durability)
    lvdt = source.create_publisher(LvdtStroke, "mmam/lvdt", keep_all)
    assert graph.spin_until(lambda: lvdt.get_subscription_count() >= 1, wall_timeout_s=30)
    for k in range(n_messages):
        message = LvdtStroke()
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
        message.stroke = float(k)
        lvdt.publish(message)
    assert lvdt.wait_for_all_acked(Duration(seconds=30))
    graph.spin_until(lambda: recorder.message_count >= n_messages, wall_timeout_s=20)
    recorder.close()
    return [int(m.message.stroke) for m in read_messages(tmp_path / "backlog")]


@pytest.mark.graph
def test_a_recorder_that_falls_behind_loses_nothing(graph, tmp_path):
    # 3x the graph QoS depth (200) queued while the executor is busy elsewhere.
    assert _record_backlog(graph, tmp_path, 600) == list(range(600))


def test_split_parameters_are_checked():
    assert validate_values(PARAMS, {})["max_bag_duration"] == 600.0
    with pytest.raises(ParameterError, match="max_bag_duration: value -1.0 is below the minimum 0"):
        validate_values(PARAMS, {"max_bag_duration": -1.0})
    with pytest.raises(ParameterError, match="max_bag_size: value -5 is below the minimum 0"):
        validate_values(PARAMS, {"max_bag_size": -5})


@pytest.mark.graph
def test_a_split_recording_keeps_every_message(graph, tmp_path):
    """max_bag_duration of 1 ms: each batch, sent after the last one arrived, opens a new file."""
    from mmam_msgs.msg import LvdtStroke

    bag = tmp_path / "split"
    recorder = graph.add(RecorderNode(**graph.node_kwargs, parameter_overrides=[
        Parameter("output", value=str(bag)), Parameter("topics", value="mmam/lvdt"),
        Parameter("max_bag_duration", value=0.001)]))
    source = graph.add(rclpy.create_node("split_source", **graph.node_kwargs))
    lvdt = source.create_publisher(LvdtStroke, "mmam/lvdt", qos.SENSOR_QOS)
    assert graph.spin_until(lambda: lvdt.get_subscription_count() >= 1, wall_timeout_s=30)
    for batch in range(5):
        for k in range(20 * batch, 20 * batch + 20):
            message = LvdtStroke()
            message.header.stamp.nanosec = k * 2_000_000
            message.stroke = float(k)
            lvdt.publish(message)
        assert graph.spin_until(lambda b=batch: recorder.message_count == 20 * b + 20, wall_timeout_s=30)
    recorder.close()
    assert len(recorder.writer.files) >= 3  # 5 unless two batches arrive within 1 ms
    assert [int(m.message.stroke) for m in read_messages(bag)] == list(range(100))
