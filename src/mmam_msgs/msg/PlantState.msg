# Ground truth of the simulated plant (simulation only; a hardware bridge does not publish it).
std_msgs/Header header
# Absolute tip position y = X + w(L) [m], velocity [m/s], acceleration [m/s^2].
float64 tip_position
float64 tip_velocity
float64 tip_acceleration
# Tip deflection relative to the slide base, w(L) [m].
float64 tip_deflection
# Proof-mass stroke Y - y [m] and its rate [m/s].
float64 stroke
float64 stroke_velocity
# Slide base position X [m] and velocity [m/s]; motor axis angle [rad].
float64 base_position
float64 base_velocity
float64 motor_angle
# Modal coordinates q_i [kg^0.5 m] and rates (Eq. 3), n modes.
float64[] modal_coordinates
float64[] modal_velocities
# Voltages actually applied after saturation and dead zone [V].
float64 coil_voltage_applied
float64 base_voltage_applied
# Coil current [A] and external tip force in effect [N].
float64 coil_current
float64 external_force
# Non-linear states: proof mass on an end stop, slide held by stiction, drive inside its backlash.
bool stroke_at_stop
bool base_stuck
bool in_backlash
