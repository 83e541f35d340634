"""The bridge node's parameters (ParamSpec) and the one function that turns them into its
configuration. Pure: the node and the tests call the same :func:`bridge_settings`."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from mmam_bridge.bridge_core import BridgeConfig, Peers
from mmam_bridge.calibration import Calibration, load_calibration
from mmam_bridge.protocol import FrameKey, load_key, required_baud
from mmam_common.rig.loop_params import input_depth_spec
from mmam_common.rig.params import default_config_dir, load_rig_parameters
from mmam_common.rig.validation import ParameterError, ParamSpec, validate_values

__all__ = ["BRIDGE_PARAMS", "BridgeSettings", "bridge_settings", "default_calibration_file"]

BRIDGE_PARAMS = (
    ParamSpec("transport", "udp", description="udp | serial (docs/hardware_protocol.md)", choices=("udp", "serial")),
    ParamSpec("device_address", "127.0.0.1", description="the device's IPv4 address (udp)"),
    ParamSpec("device_port", 47100, 1024, 65535, "", "the device's command port (udp)"),
    ParamSpec("listen_port", 47101, 1024, 65535, "", "local port for sensor frames (udp)"),
    ParamSpec("camera_port", 47102, 0, 65535, "",
              "local port for smart-camera frames (udp; 0 = none: a camera node publishes mmam/vision)"),
    ParamSpec("listen_address", "127.0.0.1", description="local address to bind (udp)"),
    ParamSpec("camera_address", "127.0.0.1", description="the smart camera's IPv4 address: camera frames from "
              "anyone else are dropped (udp)"),
    ParamSpec("camera_source_port", 47104, 1024, 65535, "", "the port the smart camera sends from (udp)"),
    ParamSpec("key_file", "", description="frame key file (hex, mode 600): version-2 authenticated frames; "
              "'' = version 1 (docs/hardware_protocol.md)"),
    ParamSpec("accept_v1", False, description="with key_file: also take version-1 frames (a device being migrated)"),
    ParamSpec("serial_port", "", description="serial device, e.g. /dev/ttyUSB0 (serial)"),
    ParamSpec("serial_baud", 460800, 9600, 4_000_000, "Bd", "serial line rate (>= protocol.required_baud())"),
    ParamSpec("calibration_file", "", description="calibration YAML; '' = config/bridge_calibration.yaml"),
    ParamSpec("rig_file", "", description="rig YAML for r / N; '' = config/rig.yaml"),
    ParamSpec("voltage_limit", 10.0, 0.1, 10.0, "V", "command saturation (the +/-10 V amplifier input)"),
    ParamSpec("command_timeout_s", 0.05, 0.004, 1.0, "s", "no command this long: zero commands"),
    input_depth_spec("command"),
    ParamSpec("sensor_timeout_s", 0.05, 0.004, 1.0, "s", "no sensor frame this long: device lost, disarmed"),
    ParamSpec("stroke_arm_limit_m", 0.002, 1e-5, 0.01, "m", "largest |stroke| at which arming is allowed"),
    ParamSpec("slide_soft_limit_m", 0.15, 0.001, 1.0, "m", "|X| beyond which outward base commands are zeroed"),
    ParamSpec("auto_arm", False, description="arm once, as soon as the arming conditions hold (emulator runs)"),
    ParamSpec("frame_log", "", description="raw frame log file, both directions ('' = none)"),
    ParamSpec("diagnostics_period_s", 1.0, 0.05, 60.0, "s", "/diagnostics period (and on each state change)"),
    ParamSpec("report_file", "", description="JSON report of the counts written at exit ('' = none)"),
)


def default_calibration_file() -> Path:
    return default_config_dir() / "bridge_calibration.yaml"


@dataclasses.dataclass(frozen=True)
class BridgeSettings:
    values: dict[str, Any]
    calibration: Calibration
    config: BridgeConfig
    peers: Peers = Peers()
    key: FrameKey | None = None


def bridge_settings(values: dict[str, Any]) -> BridgeSettings:
    """Validate the parameters and load the calibration and rig (ParameterError on any fault)."""
    v = validate_values(BRIDGE_PARAMS, values)
    if v["transport"] == "serial" and not v["serial_port"]:
        raise ParameterError("serial_port: required with transport serial")
    key = FrameKey(load_key(v["key_file"]), bool(v["accept_v1"])) if v["key_file"] else None
    if v["transport"] == "serial":
        needed = required_baud(version=1 if key is None else 2)
        if v["serial_baud"] < needed:
            raise ParameterError(f"serial_baud: {v['serial_baud']} Bd is below the {needed:.0f} Bd the "
                                 "2 ms frames need (docs/hardware_protocol.md)")
    # A serial line has one peer; on UDP the device sends from its command port and the
    # camera from its own (docs/hardware_protocol.md, "Peers").
    peers = Peers() if v["transport"] == "serial" else \
        Peers((v["device_address"], int(v["device_port"])),
              (v["camera_address"], int(v["camera_source_port"])) if v["camera_port"] else None)
    try:
        calibration = load_calibration(v["calibration_file"] or default_calibration_file())
    except ValueError as exc:
        raise ParameterError(f"calibration_file: {exc}") from None
    rig = load_rig_parameters(v["rig_file"] or None)
    config = BridgeConfig(
        voltage_limit=v["voltage_limit"],
        command_timeout_ns=int(round(v["command_timeout_s"] * 1e9)),
        sensor_timeout_ns=int(round(v["sensor_timeout_s"] * 1e9)),
        stroke_arm_limit_m=v["stroke_arm_limit_m"],
        slide_soft_limit_m=v["slide_soft_limit_m"],
        meters_per_motor_rad=rig.meters_per_motor_rad,
    )
    return BridgeSettings(v, calibration, config, peers, key)
