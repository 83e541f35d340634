# Voltages commanded to the two amplifiers.
std_msgs/Header header
# MMAM coil amplifier input V_m [V] (saturates at +/-10 V in the plant).
float64 coil_voltage
# Base DC-motor amplifier input V_b [V] (saturates at +/-10 V in the plant).
float64 base_voltage
