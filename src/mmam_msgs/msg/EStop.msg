# The rig's emergency-stop input (a button's driver, an operator console): the hardware bridge
# disarms the amplifiers at once while it is engaged and refuses to arm until it is released.
# header.stamp: when the input changed (or was last sent).
std_msgs/Header header
# true: stop (engaged); false: released (arming is possible again, the bridge stays disarmed).
bool engaged
