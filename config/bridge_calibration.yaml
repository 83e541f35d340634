# Calibration of the hardware bridge (mmam_bridge.calibration): device volts and counts -> SI.
# These values are those of the rig emulator's device (mmam_bridge.emulator_core.DeviceConstants);
# on a rig, write this file with `scripts/ros2run mmam_bridge calibrate` with the rig at rest.
accel:
  volts_per_mps2: 0.0102
  bias_v: 0.0031
lvdt:
  volts_per_m: 1000.0
  zero_v: 0.042
encoder:
  counts_per_rev: 2000
  home_counts: 1000
camera:
  px_per_m: 2000.0
  u0_px: 320.0
