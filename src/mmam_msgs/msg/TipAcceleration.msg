# One accelerometer sample at the beam tip (every 2 ms).
# header.stamp: sample time. header.frame_id: sensor frame.
std_msgs/Header header
# Absolute (inertial-frame) tip acceleration along the bending direction [m/s^2],
# bias and noise included (what the sensor reads).
float64 acceleration
