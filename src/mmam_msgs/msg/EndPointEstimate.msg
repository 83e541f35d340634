# Multirate Kalman estimate of the end point (Section 5), published at every accelerometer sample.
std_msgs/Header header
# Estimated absolute tip position y [m] and velocity y_dot [m/s].
float64 position
float64 velocity
# Error covariance of [y, y_dot], row-major 2x2: [P_yy, P_yv, P_vy, P_vv] [m^2, m^2/s, m^2/s, m^2/s^2].
float64[4] covariance
# Time since the last accepted vision sample [s].
float64 time_since_vision
# true while vision samples are overdue (estimate runs on the accelerometer alone).
bool vision_dropout
# true if this step included a vision measurement update.
bool vision_updated
