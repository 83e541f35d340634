"""Command-line tools: kalman_design and estimate_bag."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mmam_common.rig.validation import validate_values
from mmam_estimator import estimate_bag, kalman_design
from mmam_estimator.core import ESTIMATOR_PARAMS, config_from_values
from mmam_estimator.equations import periodic_steady_state
from mmam_estimator.kalman import MultirateKalman
from mmam_estimator.synthetic import simulate

ROS2RUN = Path(__file__).resolve().parents[3] / "scripts" / "ros2run"


def test_kalman_design_json_is_the_lifted_riccati_solution(capsys):
    code = kalman_design.main(["--period", "0.002", "--vision-every", "15", "--accel-std", "0.05",
                               "--vision-std", "0.0005", "--json"])
    assert code == 0
    out = capsys.readouterr().out
    figures = json.loads(out)
    assert out.count("\n") == 1
    steady = periodic_steady_state(15, 0.002, 0.05**2, 0.0005**2)
    assert figures["std_y_prior_m"] == pytest.approx(np.sqrt(steady.P_prior[0, 0]), rel=1e-12)
    assert figures["std_ydot_post_mps"] == pytest.approx(np.sqrt(steady.P_post[1, 1]), rel=1e-12)
    assert figures["gain"] == pytest.approx(steady.gain.tolist(), rel=1e-12)
    assert set(figures) == {"std_y_prior_m", "std_y_post_m", "std_ydot_prior_mps", "std_ydot_post_mps", "gain"}


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--period", "-1"], "argument --period: must be in [1e-05, 1] s, got -1"),
        (["--vision-every", "0"], "argument --vision-every: must be in [1, 100000], got 0"),
        # issue 13: 10^8 gave a posterior std of 0.0; the node's range (T_v <= 200 s) bounds it
        (["--vision-every", "100000000"], "argument --vision-every: must be in [1, 100000], got 100000000"),
        (["--vision-std", "inf"], "argument --vision-std: must be finite, in [1e-09, 10] m, got 'inf'"),
        (["--accel-std", "abc"], "argument --accel-std: expected a number in [1e-09, 10000] m/s^2, got 'abc'"),
        (["--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_kalman_design_bad_arguments_exit_2_with_one_line(argv, match, usage_error):
    assert match in usage_error(kalman_design.main, argv)


@pytest.mark.graph
def test_kalman_design_through_ros2run():
    result = subprocess.run([str(ROS2RUN), "mmam_estimator", "kalman_design", "--json"],
                            capture_output=True, text=True, env=os.environ.copy(), timeout=60)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["gain"][0] == pytest.approx(0.19392780100664164, rel=1e-9)


def _write_input_bag(path, run, storage="mcap", vision_delay_ns=5_000_000):
    from mmam_bag.typestore import get_typestore
    from mmam_bag.writer import BagWriter

    store = get_typestore()
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Accel, Vision = store.types["mmam_msgs/msg/TipAcceleration"], store.types["mmam_msgs/msg/VisionPosition"]
    records = []
    for t, a in zip(run.t_ns.tolist(), run.acceleration.tolist()):
        records.append((t + 100_000, "/mmam/accel", Accel(header=Header(stamp=Time(*divmod(t, 10**9)), frame_id="acc"),
                                                           acceleration=a)))
    for k, z in zip(run.vision_steps.tolist(), run.vision.tolist()):
        t = int(run.t_ns[k])
        records.append((t + vision_delay_ns, "/mmam/vision",
                        Vision(header=Header(stamp=Time(*divmod(t, 10**9)), frame_id="cam"), position=z, valid=True)))
    records.sort(key=lambda r: r[0])
    with BagWriter(path, storage=storage, fsync=False) as writer:
        writer.add_topic("/mmam/accel", "mmam_msgs/msg/TipAcceleration")
        writer.add_topic("/mmam/vision", "mmam_msgs/msg/VisionPosition")
        for stamp, topic, message in records:
            writer.write_message(topic, stamp, message)
    return records


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_estimate_bag_writes_the_core_estimates(tmp_path, capsys, storage):
    from mmam_bag.reader import read_messages

    run = simulate(np.random.default_rng(6), 400, accel_std=0.05, vision_std=0.0005)
    records = _write_input_bag(tmp_path / "in", run, storage=storage)
    code = estimate_bag.main(["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--storage", storage,
                              "--accel-std", "0.05", "--input-order", "arrival", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    summary = json.loads(out)
    assert summary["estimates_written"] == 400 and summary["vision_messages"] == run.vision.size
    assert summary["events"]["replays"] == run.vision.size  # each vision recorded 5 ms after exposure
    # the same core, fed in record order (--input-order arrival)
    kalman = MultirateKalman(config_from_values(validate_values(ESTIMATOR_PARAMS, {"accel_noise_std": 0.05})))
    expected = {}
    for stamp, topic, message in records:
        t = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
        if topic == "/mmam/vision":
            kalman.vision_update(t, message.position)
        else:
            expected[stamp] = kalman.accel_update(t, message.acceleration)
    written = list(read_messages(tmp_path / "out"))
    assert [m.topic for m in written] == ["/mmam/estimate"] * 400
    assert [m.timestamp_ns for m in written] == sorted(expected)
    for record in written:
        msg, ref = record.message, expected[record.timestamp_ns]
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == ref.t_ns
        assert msg.position == ref.position and msg.velocity == ref.velocity
        assert msg.covariance.tolist() == ref.covariance.reshape(4).tolist()
        assert msg.vision_updated == ref.vision_updated and msg.header.frame_id == "acc"


def test_estimate_bag_errors_are_one_line(tmp_path, capsys, usage_error):
    run = simulate(np.random.default_rng(1), 30, accel_std=0.05, vision_std=0.0005)
    _write_input_bag(tmp_path / "in", run)
    cases = [
        (["--bag", str(tmp_path / "missing"), "--out", str(tmp_path / "o1")], "missing"),
        (["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "o2"), "--accel-topic", "/imu"],
         "has no accel topic '/imu'; it has: /mmam/accel (mmam_msgs/msg/TipAcceleration)"),
        (["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "o3"), "--vision-topic", "/mmam/accel"],
         "topic /mmam/accel is mmam_msgs/msg/TipAcceleration, expected mmam_msgs/msg/VisionPosition"),
        (["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "in")], "the output bag must differ from the input"),
        (["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "taken")], "exists already"),
    ]
    (tmp_path / "taken").mkdir()
    for argv, match in cases:
        assert estimate_bag.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and match in err and err.count("\n") == 1, err
    assert "the following arguments are required: --bag" in usage_error(estimate_bag.main, ["--out", "x"])
    # out of the node's range: refused by argparse, naming the option and the range
    for option, value, match in [("--accel-std", "-1", "must be in [1e-09, 10000] m/s^2, got -1"),
                                 ("--vision-every", "1e300", "expected an integer in [1, 100000], got '1e300'"),
                                 ("--gate-threshold", "nan", "must be finite, in [0.001, 1e+09], got 'nan'")]:
        argv = ["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "o4"), option, value]
        assert usage_error(estimate_bag.main, argv) == f"error: argument {option}: {match}\n"


def test_estimate_bag_output_passes_bag_check_and_is_compared_with_the_live_topic(tmp_path, capsys):
    from mmam_bag import bag_check
    from mmam_bag.typestore import get_typestore
    from mmam_bag.writer import BagWriter

    steps = 300
    run = simulate(np.random.default_rng(8), steps, accel_std=0.05, vision_std=0.0005)
    store = get_typestore()
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Accel, Vision = store.types["mmam_msgs/msg/TipAcceleration"], store.types["mmam_msgs/msg/VisionPosition"]
    Estimate = store.types["mmam_msgs/msg/EndPointEstimate"]
    # The "live" node saw every vision sample on time (before the accel sample of its stamp);
    # the recorder got each one 5 ms late, after the accel samples stamped t_e, t_e + T, t_e + 2T.
    # (the synthetic tip moves from t = 0: no start at rest)
    live = MultirateKalman(config_from_values(validate_values(ESTIMATOR_PARAMS, {"initialise_at_rest": False})))
    vision = dict(zip(run.vision_steps.tolist(), run.vision.tolist()))
    records = []
    for k in range(steps):
        t = int(run.t_ns[k])
        header = Header(stamp=Time(*divmod(t, 10**9)), frame_id="")
        if k in vision:
            live.vision_update(t, vision[k])
            records.append((t + 5_000_000, "/mmam/vision", Vision(header=header, position=vision[k], valid=True)))
        estimate = live.accel_update(t, float(run.acceleration[k]))
        records.append((t + 100_000, "/mmam/accel", Accel(header=header, acceleration=float(run.acceleration[k]))))
        records.append((t + 200_000, "/mmam/estimate", Estimate(
            header=header, position=estimate.position, velocity=estimate.velocity,
            covariance=estimate.covariance.reshape(4), time_since_vision=estimate.time_since_vision_s,
            vision_dropout=estimate.vision_dropout, vision_updated=estimate.vision_updated)))
    records.sort(key=lambda r: r[0])
    with BagWriter(tmp_path / "in", fsync=False) as writer:
        for topic, msgtype in (("/mmam/accel", "TipAcceleration"), ("/mmam/vision", "VisionPosition"),
                               ("/mmam/estimate", "EndPointEstimate")):
            writer.add_topic(topic, f"mmam_msgs/msg/{msgtype}")
        for stamp, topic, message in records:
            writer.write_message(topic, stamp, message)

    # Stamp order (the default, as the live node): the recorder's arrival order does not matter.
    code = estimate_bag.main(["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "out"),
                              "--compare-topic", "mmam/estimate", "--moving-start", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    comparison = summary["comparison"]
    assert comparison["topic"] == "/mmam/estimate" and comparison["stamps_compared"] == steps
    assert comparison["only_live"] == comparison["only_offline"] == 0
    assert comparison["differing"] == 0 and comparison["max_abs_position_diff_m"] == 0.0
    assert summary["order"]["vision_wait_timeouts"] == 0 and summary["order"]["accel_held"] > 0
    # Arrival (record) order: only the three estimates made before each late sample arrived
    # differ; the replay makes every later one identical to the live filter's.
    code = estimate_bag.main(["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "arrival"),
                              "--compare-topic", "mmam/estimate", "--input-order", "arrival", "--moving-start",
                              "--json"])
    assert code == 0
    comparison = json.loads(capsys.readouterr().out)["comparison"]
    assert comparison["stamps_compared"] == steps
    assert comparison["differing"] == 3 * len(vision)
    assert 0 < comparison["max_abs_position_diff_m"] < 0.01

    assert bag_check.main([str(tmp_path / "out"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["problems"] == []

    assert estimate_bag.main(["--bag", str(tmp_path / "in"), "--out", str(tmp_path / "o2"),
                              "--compare-topic", "/mmam/accel"]) == 2
    err = capsys.readouterr().err
    assert err == (f"error: {tmp_path / 'in'}: has no mmam_msgs/msg/EndPointEstimate topic '/mmam/accel' "
                   "to compare with\n")
    assert not (tmp_path / "o2").exists()
