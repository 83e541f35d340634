"""Crash-safe rosbag2 recorder, deterministic lockstep player and checked reader for the MMAM graph."""
