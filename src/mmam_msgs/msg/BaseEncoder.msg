# Optical encoder on the base motor axis.
std_msgs/Header header
# Encoder count on the motor axis (quantized reading).
int64 counts
# Motor axis angle [rad] = counts * 2 pi / counts_per_rev.
float64 motor_angle
# Slide base position X [m] = motor_angle * r / N.
float64 position
