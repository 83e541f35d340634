"""Plausibility limits of every measured input, from the rig (docs/reliability.md).

Pure module (no rclpy). A measured value beyond what the rig can physically produce is not a
measurement: the node that receives it rejects it, counts it and says so, and never drives a
command with it. The limits come from ``config/rig.yaml``: the proof-mass end stops
(``choices.stroke_limit``) and the ``sensors`` section (slide travel, accelerometer range,
camera field, and the margin), each widened by ``limit_margin``:

======================  =================================================================
input                   limit (with ``m`` = ``limit_margin``)
======================  =================================================================
LVDT stroke             ``|s| <= (1 + m) stroke_limit``
encoder slide position  ``|X| <= (1 + m) slide_travel``
accelerometer           ``|a| <= (1 + m) accel_range``
vision position         ``|y| <= (1 + m) vision_field``
estimated position      as vision (the estimate lives in the camera's frame)
estimated velocity      ``|v| <= (1 + m) sqrt(2 a_max 2 y_max)``: the speed of a tip
                        accelerated from rest at the accelerometer's full range across
                        the whole camera field
estimate variance       finite and ``>= 0``
======================  =================================================================

Frames: each topic's messages carry one ``frame_id`` (:data:`FRAMES`); another frame is a
message from somewhere else, rejected and counted the same way.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from typing import Any

from mmam_common.rig.params import _as_number, load_rig_document, rig_from_paper_units
from mmam_common.rig.units import to_si
from mmam_common.rig.validation import ParameterError

__all__ = ["FRAMES", "SENSOR_FIELDS", "InputLimits", "load_input_limits", "limits_from_document"]

FRAMES = {
    "lvdt": "lvdt",
    "encoder": "base_encoder",
    "accel": "tip_accelerometer",
    "vision": "camera",
    "truth": "world",
    "estimate": "tip_accelerometer",
}
"""The ``header.frame_id`` of each measured stream (the estimate carries its accelerometer's)."""

SENSOR_FIELDS = ("slide_travel", "accel_range", "vision_field", "limit_margin")
"""The entries of the ``sensors`` section of the rig file."""


@dataclasses.dataclass(frozen=True)
class InputLimits:
    """Largest plausible magnitude of each measured quantity (SI; module docstring table).

    Attributes
    ----------
    stroke : float
        [m]
    slide : float
        [m]
    accel : float
        [m/s^2]
    position : float
        Vision and estimated tip position [m].
    velocity : float
        Estimated tip velocity [m/s].
    margin : float
        The ``limit_margin`` they include [-].
    slide_travel : float
        The slide's half-travel itself, without the margin [m] (the range of a setpoint).
    """

    stroke: float
    slide: float
    accel: float
    position: float
    velocity: float
    margin: float
    slide_travel: float = math.inf

    def check(self, quantity: str, value: float) -> str:
        """'' if ``value`` is plausible for ``quantity`` (a field name), else the reason."""
        limit = getattr(self, quantity)
        if not math.isfinite(value):
            return f"{quantity} {value!r} is not finite"
        if abs(value) > limit:
            return f"{quantity} {value:.6g} beyond the plausible +/-{limit:.6g} (rig limit + {100 * self.margin:g} %)"
        return ""


def limits_from_document(document: Mapping[str, Any]) -> InputLimits:
    """The limits of a parsed rig document (``stroke_limit`` and the ``sensors`` section).

    Raises
    ------
    ParameterError
        Naming the entry, if a ``sensors`` entry is missing, malformed or not > 0 (the
        margin: >= 0).
    """
    rig = rig_from_paper_units(document)
    section = document.get("sensors")
    if not isinstance(section, Mapping):
        raise ParameterError("sensors: missing section (slide_travel, accel_range, vision_field, limit_margin)")
    values = {}
    for key in SENSOR_FIELDS:
        entry = section.get(key)
        if not isinstance(entry, Mapping) or "value" not in entry or "unit" not in entry:
            raise ParameterError(f"{key}: missing entry sensors.{key} with 'value' and 'unit'")
        raw = _as_number(key, entry["value"])
        if not math.isfinite(raw) or raw < 0 or (raw == 0 and key != "limit_margin"):
            raise ParameterError(f"{key}: value {raw!r} must be {'>= 0' if key == 'limit_margin' else '> 0'}")
        try:
            values[key] = to_si(raw, str(entry["unit"]))
        except ValueError as exc:
            raise ParameterError(f"{key}: {exc}") from None
    grow = 1.0 + values["limit_margin"]
    accel, field = values["accel_range"], values["vision_field"]
    return InputLimits(
        stroke=grow * rig.stroke_limit,
        slide=grow * values["slide_travel"],
        accel=grow * accel,
        position=grow * field,
        velocity=grow * math.sqrt(2.0 * accel * 2.0 * field),
        margin=values["limit_margin"],
        slide_travel=values["slide_travel"],
    )


_CACHE: dict[str, InputLimits] = {}


def load_input_limits(path: str | os.PathLike[str] | None = None) -> InputLimits:
    """The limits of a rig file (default ``config/rig.yaml``), read once per file.

    Raises
    ------
    ParameterError
        As :func:`limits_from_document`, naming the file.
    """
    key = str(path or "")
    if key not in _CACHE:
        document, file = load_rig_document(path or None)
        try:
            _CACHE[key] = limits_from_document(document)
        except ParameterError as exc:
            raise ParameterError(f"{exc} (in {file})") from None
    return _CACHE[key]
