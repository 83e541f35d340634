"""LQR output-feedback controller with observer, integral action and anti-windup; the disturbance-rejection experiment (Section 6)."""
