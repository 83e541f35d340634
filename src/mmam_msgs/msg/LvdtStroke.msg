# LVDT reading: proof-mass displacement relative to the beam tip, Y - y [m].
std_msgs/Header header
float64 stroke
