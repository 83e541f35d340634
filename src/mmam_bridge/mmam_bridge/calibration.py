"""The bridge's calibration: device counts and volts -> SI, read from / written to YAML. Pure.

File layout (``config/bridge_calibration.yaml``; :func:`save_calibration` writes it)::

    accel:   {volts_per_mps2: 0.0102, bias_v: 0.0031}
    lvdt:    {volts_per_m: 1000.0, zero_v: 0.042}
    encoder: {counts_per_rev: 2000, home_counts: 1000}
    camera:  {px_per_m: 2000.0, u0_px: 320.0}

Conversions: ``a = (V - bias_v) / volts_per_mps2``; ``s = (V - zero_v) / volts_per_m``;
``counts = raw - home_counts``, ``motor_angle = counts 2 pi / counts_per_rev``,
``X = motor_angle r / N`` (r, N from the rig file); ``y = (u - u0_px) / px_per_m``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import yaml

from mmam_bridge.errors import BridgeError

__all__ = ["Calibration", "load_calibration", "save_calibration", "calibration_from_document"]


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Sensor conversions (module docstring). Units in the field names."""

    accel_volts_per_mps2: float = 0.0102
    accel_bias_v: float = 0.0
    lvdt_volts_per_m: float = 1000.0
    lvdt_zero_v: float = 0.0
    encoder_counts_per_rev: int = 2000
    encoder_home_counts: int = 0
    camera_px_per_m: float = 2000.0
    camera_u0_px: float = 0.0

    def __post_init__(self) -> None:
        for name in ("accel_volts_per_mps2", "lvdt_volts_per_m", "camera_px_per_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value == 0:
                raise BridgeError(f"{name}: expected a finite non-zero number, got {value!r}")
        for name in ("accel_bias_v", "lvdt_zero_v", "camera_u0_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise BridgeError(f"{name}: expected a finite number, got {value!r}")
        if isinstance(self.encoder_counts_per_rev, bool) or not isinstance(self.encoder_counts_per_rev, int) \
                or self.encoder_counts_per_rev < 1:
            raise BridgeError(f"encoder_counts_per_rev: expected an integer >= 1, got {self.encoder_counts_per_rev!r}")
        if isinstance(self.encoder_home_counts, bool) or not isinstance(self.encoder_home_counts, int):
            raise BridgeError(f"encoder_home_counts: expected an integer, got {self.encoder_home_counts!r}")

    def acceleration(self, volts: float) -> float:
        """Tip acceleration [m/s^2] from the accelerometer's volts."""
        return (volts - self.accel_bias_v) / self.accel_volts_per_mps2

    def stroke(self, volts: float) -> float:
        """Stroke Y - y [m] from the LVDT's volts."""
        return (volts - self.lvdt_zero_v) / self.lvdt_volts_per_m

    def encoder(self, raw_counts: int, meters_per_motor_rad: float) -> tuple[int, float, float]:
        """(counts from home, motor angle [rad], slide position X [m])."""
        counts = int(raw_counts) - self.encoder_home_counts
        angle = counts * 2.0 * math.pi / self.encoder_counts_per_rev
        return counts, angle, angle * meters_per_motor_rad

    def camera_position(self, u_px: float) -> float:
        """Tip position y [m] from the landmark's image column [px]."""
        return (u_px - self.camera_u0_px) / self.camera_px_per_m

    def as_document(self) -> dict[str, Any]:
        return {
            "accel": {"volts_per_mps2": self.accel_volts_per_mps2, "bias_v": self.accel_bias_v},
            "lvdt": {"volts_per_m": self.lvdt_volts_per_m, "zero_v": self.lvdt_zero_v},
            "encoder": {"counts_per_rev": self.encoder_counts_per_rev, "home_counts": self.encoder_home_counts},
            "camera": {"px_per_m": self.camera_px_per_m, "u0_px": self.camera_u0_px},
        }


_KEYS = {
    ("accel", "volts_per_mps2"): "accel_volts_per_mps2", ("accel", "bias_v"): "accel_bias_v",
    ("lvdt", "volts_per_m"): "lvdt_volts_per_m", ("lvdt", "zero_v"): "lvdt_zero_v",
    ("encoder", "counts_per_rev"): "encoder_counts_per_rev", ("encoder", "home_counts"): "encoder_home_counts",
    ("camera", "px_per_m"): "camera_px_per_m", ("camera", "u0_px"): "camera_u0_px",
}


def calibration_from_document(document: Any, source: str = "calibration") -> Calibration:
    """A :class:`Calibration` from a parsed YAML mapping (every key required, none unknown)."""
    if not isinstance(document, dict):
        raise BridgeError(f"{source}: expected a mapping with sections accel, lvdt, encoder, camera")
    values: dict[str, Any] = {}
    sections = {section for section, _ in _KEYS}
    for section in document:
        if section not in sections:
            raise BridgeError(f"{source}: unknown section {section!r}; known: {', '.join(sorted(sections))}")
    for (section, key), field in _KEYS.items():
        entries = document.get(section)
        if not isinstance(entries, dict) or key not in entries:
            raise BridgeError(f"{source}: {section}.{key} is missing")
        values[field] = entries[key]
    for section in sections:
        unknown = set(document[section]) - {key for s, key in _KEYS if s == section}
        if unknown:
            raise BridgeError(f"{source}: unknown key {section}.{sorted(unknown)[0]}")
    return Calibration(**values)


def load_calibration(path: str | os.PathLike[str]) -> Calibration:
    """Read a calibration YAML file (module docstring).

    Raises
    ------
    BridgeError
        Naming the file and the entry, if it is missing, unreadable or has a bad value.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BridgeError(f"calibration file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise BridgeError(f"calibration file {path}: not YAML ({str(exc).splitlines()[0]})") from None
    return calibration_from_document(document, f"calibration file {path}")


def save_calibration(path: str | os.PathLike[str], calibration: Calibration, comment: str = "") -> Path:
    """Write ``calibration`` as YAML (with ``comment`` lines on top); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path.write_text(header + yaml.safe_dump(calibration.as_document(), sort_keys=False), encoding="utf-8")
    load_calibration(path)
    return path
