"""The rig's domain, pure (numpy only, no rclpy): units, parameters, plausibility, stamps, the time rule."""
