"""The library of ``estimate_bag`` (:mod:`mmam_estimator.estimate_bag`, the command line): the
multirate Kalman filter over a recorded bag, the estimates written into a new bag (pure, no rclpy).

Reads the accelerometer and vision topics of a rosbag2 bag (MCAP or sqlite3) in record order,
runs the same core as the ``estimator`` node (:class:`mmam_estimator.core.EstimatorCore`, which
takes the inputs in stamp order by default, as the live node does), and writes every estimate
as ``mmam_msgs/msg/EndPointEstimate`` with the record timestamp of the accelerometer message it
answers and its header stamp.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mmam_bag.reader import BagError, read_bag, select_messages
from mmam_bag.typestore import get_typestore
from mmam_bag.writer import BagWriter
from mmam_common.cli import finite_or_null
from mmam_common.rig.stamps import NS_PER_S
from mmam_common.rig.validation import validate_values
from mmam_common.ros import topics
from mmam_estimator.core import ESTIMATOR_PARAMS, EstimatorCore
from mmam_estimator.kalman import Estimate

__all__ = ["ESTIMATE_MSGTYPE", "ACCEL_MSGTYPE", "VISION_MSGTYPE", "filter_bag", "compare_estimates"]

ESTIMATE_MSGTYPE = "mmam_msgs/msg/EndPointEstimate"
ACCEL_MSGTYPE = "mmam_msgs/msg/TipAcceleration"
VISION_MSGTYPE = "mmam_msgs/msg/VisionPosition"


def _stamp_ns(message: Any) -> int:
    return int(message.header.stamp.sec) * NS_PER_S + int(message.header.stamp.nanosec)


def filter_bag(
    bag: str | Path,
    out_dir: str | Path,
    values: dict[str, Any] | None = None,
    *,
    storage: str = "mcap",
    overwrite: bool = False,
    accel_topic: str = topics.SENSOR_ACCEL,
    vision_topic: str = topics.SENSOR_VISION,
    estimate_topic: str = "/" + topics.ESTIMATE,
    recover: bool = False,
    compare_topic: str | None = None,
) -> dict[str, Any]:
    """Filter the accelerometer and vision messages of ``bag`` with the estimator's core
    (parameters ``values``, the node's ESTIMATOR_PARAMS: validated, defaults for the rest) and
    write every estimate on ``estimate_topic`` into the new bag ``out_dir``; returns the summary
    (``estimate_bag --json``). ``recover``: read what is intact of a damaged bag;
    ``compare_topic``: an EndPointEstimate topic of ``bag`` to compare with, stamp by stamp.

    Raises
    ------
    ParameterError, mmam_bag.reader.BagError, mmam_bag.writer.BagWriteError
        With a message naming what is wrong.
    """
    values = validate_values(ESTIMATOR_PARAMS, values or {})
    core = EstimatorCore(values)
    kalman = core.kalman
    # One read, checked; with --recover the reading of `bag_check --repair` (reader.inspect_bag):
    # a killed recorder's bag (no metadata.yaml, MCAP without footer, sqlite3 WAL) gives its
    # intact messages, and what was wrong is reported in the summary ("recovered_from").
    contents = read_bag(bag, recover=recover)
    available = contents.topics
    selected = {}
    for role, topic, msgtype in (("accel", accel_topic, ACCEL_MSGTYPE), ("vision", vision_topic, VISION_MSGTYPE)):
        name = topic if topic in available else "/" + topic.lstrip("/")
        if name not in available:
            have = ", ".join(f"{t} ({m})" for t, m in sorted(available.items())) or "none"
            raise BagError(f"{bag}: has no {role} topic {topic!r}; it has: {have}")
        if available[name] != msgtype:
            raise BagError(f"{bag}: topic {name} is {available[name]}, expected {msgtype}")
        selected[role] = name
    if compare_topic is not None:
        name = compare_topic if compare_topic in available else "/" + compare_topic.lstrip("/")
        if available.get(name) != ESTIMATE_MSGTYPE:
            raise BagError(f"{bag}: has no {ESTIMATE_MSGTYPE} topic {compare_topic!r} to compare with")
        selected["compare"] = name
    out = Path(out_dir)
    if out.resolve() == Path(bag).resolve():
        raise BagError(f"{out_dir}: the output bag must differ from the input bag")
    messages = select_messages(contents, [selected["accel"], selected["vision"]])
    offline: dict[int, tuple[float, float]] = {}
    store = get_typestore()
    estimate_type = store.types[ESTIMATE_MSGTYPE]
    header_type = store.types["std_msgs/msg/Header"]
    time_type = store.types["builtin_interfaces/msg/Time"]
    counts = {"accel_messages": 0, "vision_messages": 0, "estimates_written": 0}
    last: Estimate | None = None
    with BagWriter(out, storage=storage, overwrite=overwrite, fsync=False,
                   custom_data={"source_bag": str(Path(bag).resolve())}) as writer:
        writer.add_topic(estimate_topic, ESTIMATE_MSGTYPE)
        def write(estimates: list[Estimate], record_ns: int, frame_id: str) -> None:
            nonlocal last
            for estimate in estimates:
                sec, nanosec = divmod(estimate.t_ns, NS_PER_S)
                output = estimate_type(
                    header=header_type(stamp=time_type(sec=sec, nanosec=nanosec), frame_id=frame_id),
                    position=float(estimate.position),
                    velocity=float(estimate.velocity),
                    covariance=np.asarray(estimate.covariance, dtype=np.float64).reshape(4),
                    time_since_vision=float(estimate.time_since_vision_s),
                    vision_dropout=bool(estimate.vision_dropout),
                    vision_updated=bool(estimate.vision_updated),
                )
                writer.write_message(estimate_topic, record_ns, output)
                counts["estimates_written"] += 1
                offline[estimate.t_ns] = (estimate.position, estimate.velocity)
                last = estimate

        # Offline there is no wait: steady time stands still (0) while reading, so input order
        # "stamp" waits for every due vision sample, and what is still held at the end of the
        # bag is released by a poll far past any timeout.
        frame_id = ""
        record_ns = 0
        for record in messages:
            message = record.message
            record_ns = record.timestamp_ns
            if record.topic == selected["vision"]:
                counts["vision_messages"] += 1
                write(core.vision(_stamp_ns(message), float(message.position), bool(message.valid), 0),
                      record_ns, frame_id)
                continue
            counts["accel_messages"] += 1
            frame_id = message.header.frame_id
            write(core.accel(_stamp_ns(message), float(message.acceleration), 0), record_ns, frame_id)
        write(core.poll(2**62), record_ns, frame_id)
    gate = kalman.gate_statistics()
    comparison = None
    if "compare" in selected:
        live = {_stamp_ns(r.message): (float(r.message.position), float(r.message.velocity))
                for r in select_messages(contents, [selected["compare"]])}
        comparison = compare_estimates(live, offline)
        comparison["topic"] = selected["compare"]

    return {
        "bag": str(bag),
        "out": str(out),
        "storage": storage,
        "accel_topic": selected["accel"],
        "vision_topic": selected["vision"],
        "estimate_topic": estimate_topic,
        **counts,
        "rejected": dict(kalman.rejected),
        "events": dict(kalman.events),
        "order": {} if core.order is None else dict(core.order.counts),
        "gate": {"fused": gate.fused, "gated": gate.gated, "forced": gate.forced,
                 "mean_nis_fused": finite_or_null(gate.mean_nis_fused), "max_nis": finite_or_null(gate.max_nis)},
        "final": None if last is None else {
            "t_ns": last.t_ns, "position_m": last.position, "velocity_mps": last.velocity,
            "std_y_m": math.sqrt(last.covariance[0, 0]), "std_ydot_mps": math.sqrt(last.covariance[1, 1]),
        },
        "parameters": values,
        "recovered_from": list(contents.problems),
        **({} if comparison is None else {"comparison": comparison}),
    }


def compare_estimates(live: dict[int, tuple[float, float]], offline: dict[int, tuple[float, float]]) -> dict[str, Any]:
    """Stamp-by-stamp difference of two estimate series ``{t_ns: (position [m], velocity [m/s])}``.

    Returns
    -------
    dict
        ``stamps_compared`` (stamps in both), ``only_live``, ``only_offline`` (stamps in one),
        ``differing`` (stamps whose position or velocity differ at all), and
        ``max_abs_position_diff_m``, ``max_abs_velocity_diff_mps`` over the common stamps.
    """
    common = sorted(set(live) & set(offline))
    position = [abs(live[t][0] - offline[t][0]) for t in common]
    velocity = [abs(live[t][1] - offline[t][1]) for t in common]
    return {
        "stamps_compared": len(common),
        "only_live": len(set(live) - set(offline)),
        "only_offline": len(set(offline) - set(live)),
        "differing": sum(1 for t in common if live[t] != offline[t]),
        "max_abs_position_diff_m": max(position, default=0.0),
        "max_abs_velocity_diff_mps": max(velocity, default=0.0),
    }
