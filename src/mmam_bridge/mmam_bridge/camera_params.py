"""Parameters of the camera nodes (ParamSpec), validated by the same functions the tests call. Pure."""

from __future__ import annotations

from typing import Any

from mmam_bridge.calibration import Calibration, load_calibration
from mmam_bridge.landmark import CameraModel
from mmam_bridge.node_params import default_calibration_file
from mmam_common.rig.validation import ParameterError, ParamSpec, validate_values

__all__ = ["CAMERA_VISION_PARAMS", "CAMERA_EMULATOR_PARAMS", "vision_settings", "camera_model"]

CAMERA_VISION_PARAMS = (
    ParamSpec("calibration_file", "", description="calibration YAML (camera section); '' = config/bridge_calibration.yaml"),
    ParamSpec("min_area_px", 50, 1, 100_000, "px", "smallest landmark blob"),
    ParamSpec("max_area_px", 2000, 1, 1_000_000, "px", "largest landmark blob"),
    ParamSpec("threshold", -1.0, -1.0, 255.0, "grey",
              "binarisation level; -1 = background + max(10 noise rms, min_contrast) per image"),
    ParamSpec("min_contrast", 50.0, 1.0, 255.0, "grey", "least landmark brightness above the background"),
)

CAMERA_EMULATOR_PARAMS = (
    ParamSpec("camera_port", 47102, 1024, 65535, "", "UDP port of the rig emulator's camera frames (loopback)"),
    ParamSpec("camera_source_port", 47104, 1024, 65535, "",
              "the camera's source port: frames from any other sender are dropped (foreign_source), as the bridge does"),
    ParamSpec("width", 640, 16, 8192, "px", "image width"),
    ParamSpec("height", 480, 16, 8192, "px", "image height"),
    ParamSpec("radius_px", 8.0, 1.0, 200.0, "px", "landmark disc radius"),
    ParamSpec("blur_sigma_px", 1.0, 0.0, 20.0, "px", "optical blur (Gaussian sigma)"),
    ParamSpec("noise_grey", 3.0, 0.0, 100.0, "grey", "sensor noise rms"),
    ParamSpec("dropout_probability", 0.0, 0.0, 1.0, "", "frames rendered without the landmark"),
    ParamSpec("seed", 4, 0, 2**31 - 1, "", "noise and dropout seed"),
)


def vision_settings(values: dict[str, Any]) -> tuple[dict[str, Any], Calibration]:
    v = validate_values(CAMERA_VISION_PARAMS, values)
    if v["min_area_px"] > v["max_area_px"]:
        raise ParameterError(f"min_area_px: {v['min_area_px']} exceeds max_area_px {v['max_area_px']}")
    try:
        calibration = load_calibration(v["calibration_file"] or default_calibration_file())
    except ValueError as exc:
        raise ParameterError(f"calibration_file: {exc}") from None
    return v, calibration


def camera_model(values: dict[str, Any]) -> tuple[dict[str, Any], CameraModel]:
    v = validate_values(CAMERA_EMULATOR_PARAMS, values)
    return v, CameraModel(width=v["width"], height=v["height"], radius_px=v["radius_px"],
                          blur_sigma_px=v["blur_sigma_px"], noise_grey=v["noise_grey"], row_px=v["height"] / 2)
