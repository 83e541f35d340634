"""The recorder as a real process: SIGKILL loses at most the last 0.5 s; SIGINT/SIGTERM close cleanly."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rosbags.highlevel import AnyReader

from mmam_bag.reader import BagError, inspect_bag, read_messages
from mmam_bag.typestore import get_typestore
from mmam_common.ros import qos
from mmam_testing.graph_harness import GraphHarness, next_domain_id

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

ROOT = Path(__file__).resolve().parents[3]
ROS2RUN = ROOT / "scripts" / "ros2run"
KILL_LOSS_BOUND_NS = 500_000_000


def start(executable: str, domain: int, *args: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen(
        [str(ROS2RUN), "mmam_bag", executable, *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def start_recorder(bag: Path, domain: int, storage: str) -> subprocess.Popen:
    return start(
        "recorder", domain, "--ros-args", "-p", f"output:={bag}", "-p", "topics:=mmam/accel",
        "-p", f"storage:={storage}", "-p", "flush_period:=0.25",
    )


def accel_publisher(harness: GraphHarness):
    from mmam_msgs.msg import TipAcceleration

    node = harness.add(rclpy.create_node("test_publisher", **harness.node_kwargs))
    return node.create_publisher(TipAcceleration, "mmam/accel", qos.SENSOR_QOS), TipAcceleration


def publish(publisher, cls, k: int) -> None:
    message = cls()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
    message.acceleration = float(k)
    publisher.publish(message)


def kill(process: subprocess.Popen, timeout_s: float | None = 30) -> None:
    """SIGKILL the process group of ``process`` and wait for it."""
    os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=timeout_s)


def reap(process: subprocess.Popen) -> None:
    """Kill ``process`` if it still runs (a test's ``finally``)."""
    if process.poll() is None:
        kill(process, None)


def wait_for_subscriber(harness, publisher, process) -> None:
    ok = harness.spin_until(lambda: publisher.get_subscription_count() >= 1 or process.poll() is not None,
                            wall_timeout_s=60)
    assert ok and process.poll() is None, process.stderr.read() if process.poll() is not None else "no match"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_loses_at_most_the_last_half_second(tmp_path, storage):
    bag = tmp_path / "killed"
    domain = next_domain_id()
    recorder = start_recorder(bag, domain, storage)
    try:
        with GraphHarness(domain_id=domain) as harness:
            publisher, cls = accel_publisher(harness)
            wait_for_subscriber(harness, publisher, recorder)
            published_at = []
            start_ns = time.time_ns()
            k = 0
            while time.time_ns() - start_ns < 1_500_000_000:
                publish(publisher, cls, k)
                published_at.append(time.time_ns())
                k += 1
                time.sleep(0.002)  # pacing of the 2 ms stream, not a correctness wait
            kill_ns = time.time_ns()
            kill(recorder)
    finally:
        reap(recorder)
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match="not closed cleanly"):
        list(read_messages(bag))
    recovered = {int(m.message.acceleration) for m in read_messages(bag, recover=True)}
    must_have = {i for i, t in enumerate(published_at) if t < kill_ns - KILL_LOSS_BOUND_NS}
    assert len(must_have) > 200
    assert must_have <= recovered, f"lost {sorted(must_have - recovered)[:10]}"
    assert recovered <= set(range(len(published_at)))

    repair = subprocess.run(
        [str(ROS2RUN), "mmam_bag", "bag_check", str(bag), "--repair", "--json"],
        capture_output=True, text=True, timeout=120,
    )
    assert repair.returncode == 0, repair.stderr
    report = json.loads(repair.stdout)
    assert report["ok"] and report["message_count"] == len(recovered)
    assert report["repair_actions"]
    plain = [int(m.message.acceleration) for m in read_messages(bag)]
    assert set(plain) == recovered
    with AnyReader([bag], default_typestore=get_typestore()) as reader:
        assert sum(1 for _ in reader.messages()) == len(recovered)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_close_the_bag_cleanly(tmp_path, signum):
    bag = tmp_path / "clean"
    domain = next_domain_id()
    recorder = start_recorder(bag, domain, "mcap")
    try:
        with GraphHarness(domain_id=domain) as harness:
            publisher, cls = accel_publisher(harness)
            wait_for_subscriber(harness, publisher, recorder)
            for k in range(100):
                publish(publisher, cls, k)
            # Condition, not a sleep: the recorder has flushed all 100 to disk (it flushes every 0.25 s).
            assert harness.spin_until(
                lambda: len(inspect_bag(bag).messages) == 100, wall_timeout_s=60
            )
        os.killpg(recorder.pid, signum)
        out, err = recorder.communicate(timeout=60)
    finally:
        reap(recorder)
    assert recorder.returncode == 0, err
    assert "Traceback" not in err
    contents = inspect_bag(bag)
    assert contents.problems == [] and contents.closed_cleanly and contents.has_metadata
    assert [int(m.message.acceleration) for m in read_messages(bag)] == list(range(100))


def test_recorder_rejects_bad_parameters(tmp_path):
    process = start("recorder", next_domain_id(), "--ros-args", "-p", f"output:={tmp_path / 'x'}", "-p", "storage:=rosbag1")
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2
    assert "error: storage: 'rosbag1' is not one of mcap, sqlite3" in err and "Traceback" not in err


def _run_tool(package: str, executable: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROS2RUN), package, executable, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_estimate_bag_recover_reads_a_killed_recorders_bag_as_bag_check_repair_does(tmp_path, storage):
    # Issue 13: estimate_bag --recover refused a killed recorder's bag ("metadata.yaml: missing").
    from mmam_msgs.msg import VisionPosition

    bag = tmp_path / "killed"
    domain = next_domain_id()
    recorder = start(
        "recorder", domain, "--ros-args", "-p", f"output:={bag}", "-p", "topics:=mmam/accel,mmam/vision",
        "-p", f"storage:={storage}", "-p", "flush_period:=0.25",
    )
    try:
        with GraphHarness(domain_id=domain) as harness:
            from mmam_msgs.msg import TipAcceleration

            node = harness.add(rclpy.create_node("test_publisher", **harness.node_kwargs))
            publisher, cls = node.create_publisher(TipAcceleration, "mmam/accel", qos.SENSOR_QOS), TipAcceleration
            vision = node.create_publisher(VisionPosition, "mmam/vision", qos.SENSOR_QOS)
            wait_for_subscriber(harness, publisher, recorder)
            assert harness.spin_until(lambda: vision.get_subscription_count() >= 1, wall_timeout_s=60)
            for k in range(600):
                if k % 15 == 0:
                    sample = VisionPosition()
                    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
                    sample.position, sample.valid = 0.0, True
                    vision.publish(sample)
                publish(publisher, cls, k)
                time.sleep(0.002)  # pacing of the 2 ms stream, not a correctness wait
            # Condition, not a sleep: the first 300 samples are on disk (flushed), then kill.
            assert harness.spin_until(lambda: len(inspect_bag(bag).messages) >= 300, wall_timeout_s=60)
            kill(recorder)
    finally:
        reap(recorder)
    assert not (bag / "metadata.yaml").exists()
    repaired = tmp_path / "repaired"
    shutil.copytree(bag, repaired)
    repair = _run_tool("mmam_bag", "bag_check", str(repaired), "--repair", "--no-completeness")
    assert repair.returncode == 0, repair.stdout + repair.stderr

    refused = _run_tool("mmam_estimator", "estimate_bag", "--bag", str(bag), "--out", str(tmp_path / "no"))
    assert refused.returncode == 2 and "not closed cleanly" in refused.stderr and "Traceback" not in refused.stderr
    recovered = _run_tool("mmam_estimator", "estimate_bag", "--bag", str(bag), "--out", str(tmp_path / "e1"),
                          "--recover", "--json")
    assert recovered.returncode == 0, recovered.stderr
    plain = _run_tool("mmam_estimator", "estimate_bag", "--bag", str(repaired), "--out", str(tmp_path / "e2"),
                      "--json")
    assert plain.returncode == 0, plain.stderr
    first, second = json.loads(recovered.stdout), json.loads(plain.stdout)
    assert any("metadata.yaml: missing" in p for p in first["recovered_from"])
    assert second["recovered_from"] == []
    for key in ("accel_messages", "vision_messages", "estimates_written", "gate", "final"):
        assert first[key] == second[key], key
    assert first["accel_messages"] >= 300 and first["vision_messages"] >= 20
    # the same estimates, byte for byte; the killed bag itself was not modified by reading it
    assert [m.rawdata for m in read_messages(tmp_path / "e1")] == [m.rawdata for m in read_messages(tmp_path / "e2")]
    assert not (bag / "metadata.yaml").exists()
