# The end-point setpoint of the controller (mmam/setpoint): the tip position to track and,
# optionally, its rate (a trajectory sample). It applies from the control step stamped at or
# after header.stamp until the next setpoint; before any, the setpoint is 0 (the paper's
# regulator). A setpoint that is non-finite or outside the slide's travel is refused (counted,
# the controller's status says why) and the previous one kept. frame_id "world".
std_msgs/Header header
# Absolute tip position y_ref [m] (within the slide's half-travel, rig sensors.slide_travel).
float64 position
# Its rate y_ref_dot [m/s] (0: a setpoint to hold); feeds forward the slide's damping.
float64 velocity
