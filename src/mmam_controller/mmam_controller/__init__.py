"""LQR output-feedback controller with observer, integral action, anti-windup and watchdog (Section 6)."""
