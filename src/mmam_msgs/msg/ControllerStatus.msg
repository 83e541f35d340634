# State of the LQR controller, published every control period.
# header.stamp: the control step t_k it reports on.
std_msgs/Header header
# Controller state: one of the STATE_* constants (dimensionless).
uint8 STATE_OK=0
uint8 STATE_WAITING=1
uint8 STATE_WATCHDOG=2
uint8 STATE_INVALID_INPUT=3
uint8 state
# Human-readable reason when state != STATE_OK.
string reason
# Control mode: base, base_integral, mmam.
string mode
# Commands sent this period, after saturation [V], and whether each saturated.
float64 coil_voltage
float64 base_voltage
bool coil_saturated
bool base_saturated
# Integral of the end-point position (Eq. 34) [m s].
float64 integral_state
# Observer estimate of the design-model state vector (Eq. 29 ordering, docs/controller.md):
# mmam: q1, q1_dot, q2, q2_dot [kg^0.5 m, kg^0.5 m/s], X [m], X_dot [m/s], s [m], s_dot [m/s];
# base modes: the first six; with integral action x_I [m s] last.
float64[] state_estimate
# Count of rejected (non-finite or late) inputs since start.
uint64 rejected_inputs
