"""Hardware bridge of the MMAM graph: frame protocol, bridge node, rig emulator.
Re-exported here: the pure cores (the nodes import rclpy)."""

from __future__ import annotations

from mmam_bridge.bridge_core import (
    BridgeConfig,
    BridgeCore,
    SafetyState,
    SensorSample,
    StateEvent,
    VisionSample,
)
from mmam_bridge.calibration import (
    Calibration,
    calibration_from_document,
    load_calibration,
    save_calibration,
)
from mmam_bridge.clock_map import (
    MAX_SLEW,
    ClockEstimate,
    ClockMapper,
)
from mmam_bridge.emulator_core import (
    TRUTH_FIELDS,
    DeviceConstants,
    EmulatorConfig,
    RigEmulatorCore,
    TruthRow,
)
from mmam_bridge.errors import (
    BridgeError,
)
from mmam_bridge.faults import (
    FaultConfig,
    FaultInjector,
)
from mmam_bridge.protocol import (
    BAUD_MARGIN,
    BITS_PER_BYTE,
    COMMAND_ARM,
    MAGIC,
    SERIAL_BAUD,
    STATUS_AMP_FAULT,
    STATUS_ARMED,
    STATUS_END_STOP,
    STATUS_WATCHDOG,
    VERSION,
    CommandFrame,
    Drop,
    DropCounts,
    DropReason,
    Kind,
    SensorFrame,
    StreamDeframer,
    VisionFrame,
    decode,
    encode,
    frame_length,
    required_baud,
)
from mmam_bridge.sequence import (
    Arrival,
    SequenceCounts,
    SequenceTracker,
)

__all__ = [
    "Arrival",
    "BAUD_MARGIN",
    "BITS_PER_BYTE",
    "BridgeConfig",
    "BridgeCore",
    "BridgeError",
    "COMMAND_ARM",
    "Calibration",
    "ClockEstimate",
    "ClockMapper",
    "CommandFrame",
    "DeviceConstants",
    "Drop",
    "DropCounts",
    "DropReason",
    "EmulatorConfig",
    "FaultConfig",
    "FaultInjector",
    "Kind",
    "MAGIC",
    "MAX_SLEW",
    "RigEmulatorCore",
    "SERIAL_BAUD",
    "STATUS_AMP_FAULT",
    "STATUS_ARMED",
    "STATUS_END_STOP",
    "STATUS_WATCHDOG",
    "SafetyState",
    "SensorFrame",
    "SensorSample",
    "SequenceCounts",
    "SequenceTracker",
    "StateEvent",
    "StreamDeframer",
    "TRUTH_FIELDS",
    "TruthRow",
    "VERSION",
    "VisionFrame",
    "VisionSample",
    "calibration_from_document",
    "decode",
    "encode",
    "frame_length",
    "load_calibration",
    "required_baud",
    "save_calibration",
]
