# An external force on the beam tip: a rectangular pulse of `force` [N] lasting
# `duration` [s] from header.stamp (duration 0: one control period). The paper's
# steel-ball strike is a pulse of impulse force * duration [N s].
std_msgs/Header header
float64 force
float64 duration
