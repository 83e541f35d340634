"""Simulator of the flexible beam, MMAM proof-mass actuator and slide base (Section 3), with
accelerometer and landmark-vision sensor nodes."""
