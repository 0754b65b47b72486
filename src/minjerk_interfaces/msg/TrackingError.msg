# One controller tick: desired against actual state, the error and the command.
std_msgs/Header header
string[] joint_names
# Time since the active trajectory started (s); negative when holding.
float64 trajectory_time
float64[] desired_position
float64[] actual_position
float64[] desired_velocity
float64[] actual_velocity
# desired - actual (rad, rad/s)
float64[] position_error
float64[] velocity_error
# Commanded joint torque after saturation (N m).
float64[] commanded_effort
# True where the torque was clipped at tau_max this tick.
bool[] saturated
