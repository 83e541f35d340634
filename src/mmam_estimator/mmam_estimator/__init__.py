"""Multirate Kalman estimator of the end point from a 2 ms accelerometer and slow landmark vision (Section 5)."""
