"""Input/output records for identification: topic specs, bag reading, alignment on the grid.

The alignment (:func:`align_on_grid`) is pure numpy. :func:`load_record` reads a bag through
``mmam_bag.reader`` (pure Python, no rclpy).

Topic spec syntax: ``TOPIC[:FIELD]``, e.g. ``mmam/command:coil_voltage`` or ``mmam/lvdt``.
``FIELD`` is a (dotted) numeric field of the message; when left out, the experiment's
default field for that topic is used (:data:`DEFAULT_FIELDS`). A leading ``/`` on the topic
is optional.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
from numpy.typing import ArrayLike

from mmam_bag.reader import BagError, read_arrays
from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.validation import RenamedAttribute, renamed_keywords
from mmam_common.ros import topics
from mmam_ident.models import IdentificationError

__all__ = [
    "TopicSpec",
    "Record",
    "EXPERIMENT_DEFAULTS",
    "DEFAULT_FIELDS",
    "parse_topic_spec",
    "infer_experiment",
    "align_on_grid",
    "load_record",
]

EXPERIMENT_DEFAULTS: dict[str, tuple[str, str]] = {
    "actuator": (f"{topics.COMMAND}:coil_voltage", f"{topics.SENSOR_LVDT}:stroke"),
    "base": (f"{topics.COMMAND}:base_voltage", f"{topics.SENSOR_ENCODER}:position"),
}
"""Default (input, output) specs per experiment: V_m -> LVDT stroke, V_b -> slide X."""

DEFAULT_FIELDS: dict[str, dict[str, str]] = {
    "actuator": {
        topics.COMMAND: "coil_voltage",
        topics.SENSOR_LVDT: "stroke",
        topics.TRUTH: "stroke",
        topics.SENSOR_ENCODER: "position",
    },
    "base": {
        topics.COMMAND: "base_voltage",
        topics.SENSOR_LVDT: "stroke",
        topics.TRUTH: "base_position",
        topics.SENSOR_ENCODER: "position",
    },
}
"""Field taken from a topic when its spec names none, per experiment."""


@dataclasses.dataclass(frozen=True)
class TopicSpec:
    """A topic and one numeric field of its messages."""
    topic: str
    field: str

    def __str__(self) -> str:
        return f"{self.topic}:{self.field}"


@dataclasses.dataclass(frozen=True)
class Record:
    """An aligned input/output record on a uniform grid.

    Attributes
    ----------
    u, y : ndarray, shape (N,)
        Input and output; ``y[k]`` is sampled at ``t0 + k T``, ``u[k]`` is applied over
        ``[t0 + k T, t0 + (k + 1) T)`` (so y responds to u with one sample of delay).
    t0_ns : int
        Stamp of the first sample [ns].
    sample_time_s : float
        Grid period T [s].
    late_output_samples : int
        Input samples before the first output sample, dropped (0 when the record starts
        with the excitation, as it must to start from rest).
    """

    u: FloatArray
    y: FloatArray
    t0_ns: int
    sample_time_s: float
    late_output_samples: int = 0

    sample_time = RenamedAttribute("sample_time_s")
    """Deprecated: :attr:`sample_time_s`."""


_BASE_FIELDS = ("base_voltage", "base_position", "base_velocity")


def infer_experiment(input_spec: str | None, output_spec: str | None) -> str:
    """The experiment a pair of ``TOPIC[:FIELD]`` specs describes, when none is named.

    ``base`` if the output is the encoder (``mmam/encoder``, the slide X) or either spec names
    a base field (``base_voltage``, ``base_position``, ``base_velocity``); ``actuator``
    otherwise (the paper's first experiment, Eq. 20). So the issue's bare form
    ``--input mmam/command --output mmam/encoder`` identifies the base from V_b.
    """
    for spec in (input_spec, output_spec):
        if isinstance(spec, str) and spec.partition(":")[2].strip() in _BASE_FIELDS:
            return "base"
    if isinstance(output_spec, str) and output_spec.partition(":")[0].strip().strip("/") == topics.SENSOR_ENCODER:
        return "base"
    return "actuator"


def parse_topic_spec(spec: str, experiment: str) -> TopicSpec:
    """Parse ``TOPIC[:FIELD]`` (see the module docstring).

    Raises
    ------
    IdentificationError
        For an empty topic or field, or a topic without a default field when none is given.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise IdentificationError("topic spec: empty; expected TOPIC[:FIELD], e.g. mmam/lvdt:stroke")
    topic, sep, field = spec.strip().partition(":")
    topic = topic.strip()
    if not topic.strip("/"):
        raise IdentificationError(f"topic spec {spec!r}: no topic name before ':'")
    if sep and not field.strip():
        raise IdentificationError(f"topic spec {spec!r}: empty field after ':'")
    if not field:
        defaults = DEFAULT_FIELDS.get(experiment, {})
        field = defaults.get(topic.lstrip("/"), "")
        if not field:
            known = ", ".join(f"{t}:{f}" for t, f in defaults.items())
            raise IdentificationError(
                f"topic spec {spec!r}: no default field for this topic; name one (TOPIC:FIELD), defaults: {known}"
            )
    return TopicSpec(topic, field.strip())


@renamed_keywords(sample_time="sample_time_s")
def align_on_grid(
    input_stamps_ns: ArrayLike,
    u: ArrayLike,
    output_stamps_ns: ArrayLike,
    y: ArrayLike,
    sample_time_s: float,
    duration_s: float | None = None,
) -> Record:
    """Put input and output samples on the common grid ``t0 + k T`` by header stamp.

    The grid starts at the first input stamp (the start of the excitation), or at the first
    output stamp if that comes later. Stamps are rounded to the nearest grid point; they
    must lie within T/4 of it. The record ends at the earlier of the two last samples, or
    ``duration_s`` after the first input. Every grid point in between must have an input
    and an output sample (a repeated stamp keeps its first sample).

    Parameters
    ----------
    input_stamps_ns, output_stamps_ns : array_like of int
        Header stamps [ns].
    u, y : array_like of float
        Values, same lengths as their stamps.
    sample_time_s : float
        Grid period T [s] (0.002 on the rig).
    duration_s : float, optional
        Keep at most this much from t0 [s].

    Raises
    ------
    IdentificationError
        For empty streams, off-grid stamps, gaps, or no overlap.
    """
    if not (sample_time_s > 0):
        raise IdentificationError(f"sample time: must be > 0, got {sample_time_s!r}")
    period_ns = int(round(sample_time_s * 1e9))
    ts_u = np.asarray(input_stamps_ns, dtype=np.int64)
    ts_y = np.asarray(output_stamps_ns, dtype=np.int64)
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if ts_u.size == 0:
        raise IdentificationError("data: the input topic has no messages")
    if ts_y.size == 0:
        raise IdentificationError("data: the output topic has no messages")
    # Grid phase: the median offset of the input stamps from the first one (robust to the
    # jitter of a real rig's timestamps, exact in lockstep).
    first_stamp = int(ts_u.min())
    residual = (ts_u - first_stamp + period_ns // 2) % period_ns - period_ns // 2
    t0 = first_stamp + int(np.median(residual))
    grids = []
    for name, ts in (("input", ts_u), ("output", ts_y)):
        offset = ts - t0
        k = np.round(offset / period_ns).astype(np.int64)
        off_grid = np.abs(offset - k * period_ns) > period_ns // 4
        if np.any(off_grid):
            raise IdentificationError(
                f"data: {np.count_nonzero(off_grid)} {name} stamps are not on the {sample_time_s * 1e3:g} ms grid "
                f"(first off by {int(np.abs(offset - k * period_ns)[off_grid][0])} ns); check the sample time"
            )
        grids.append(k)
    k_u, k_y = grids
    # A recorder that matched the output publisher a few samples late still gives a usable
    # record: start where both streams have begun.
    first = max(0, int(k_y.min()))
    k_u = k_u - first
    k_y = k_y - first
    last = min(int(k_u.max()), int(k_y.max()))
    if duration_s is not None:
        last = min(last, int(round(duration_s / sample_time_s)) - 1 - first)
    if last < 0:
        raise IdentificationError("data: the input and output records do not overlap in time")
    n = last + 1
    out = {}
    for name, k, values in (("input", k_u, u), ("output", k_y, y)):
        keep = (k >= 0) & (k <= last)
        series = np.full(n, np.nan)
        have = np.zeros(n, dtype=bool)
        # First sample wins for a repeated stamp (a re-sent message).
        order = np.argsort(k[keep], kind="stable")[::-1]
        series[k[keep][order]] = values[keep][order]
        have[k[keep]] = True
        missing = n - np.count_nonzero(have)
        if missing:
            first = int(np.flatnonzero(~have)[0])
            raise IdentificationError(
                f"data: the {name} misses {missing} of {n} samples on the grid "
                f"(first at t0 + {first * sample_time_s:.3f} s); the record must be gap-free"
            )
        out[name] = series
    return Record(out["input"], out["output"], t0 + first * period_ns, float(sample_time_s), first)


@renamed_keywords(sample_time="sample_time_s")
def load_record(
    bag_dir: str | os.PathLike[str],
    input_spec: TopicSpec,
    output_spec: TopicSpec,
    sample_time_s: float = 0.002,
    duration_s: float | None = None,
) -> Record:
    """Read the input and output fields from a bag and align them (:func:`align_on_grid`).

    Raises
    ------
    IdentificationError
        For a bag that cannot be read, a missing topic (naming the topics it has), a missing
        field, a message type without a header stamp, or alignment problems.
    """

    arrays = {}
    for role, spec in (("input", input_spec), ("output", output_spec)):
        try:
            data = read_arrays(bag_dir, spec.topic, [spec.field])
        except BagError as exc:
            raise IdentificationError(str(exc)) from None
        if "stamp_ns" not in data:
            raise IdentificationError(f"{spec.topic}: messages have no header stamp; cannot align the {role}")
        arrays[role] = (data["stamp_ns"], data[spec.field])
    (ts_u, u), (ts_y, y) = arrays["input"], arrays["output"]
    if u.ndim != 1 or y.ndim != 1:
        raise IdentificationError("data: input and output fields must be scalars, not arrays")
    return align_on_grid(ts_u, u, ts_y, y, sample_time_s, duration_s)
