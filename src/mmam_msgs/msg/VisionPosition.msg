# One landmark-vision measurement of the tip position (every N x 2 ms).
# header.stamp: the instant the image was exposed (not when it was processed),
# so that a late sample can be fused at the right time.
std_msgs/Header header
# Absolute (inertial-frame) tip position along the bending direction [m].
float64 position
# false when the landmark was not found (dropout); position is then meaningless.
bool valid
