# Published once when a trajectory ends (or is replaced, or aborted).
std_msgs/Header header
# Trajectory kind if known (the planner announces it on ~/trajectory_kind just
# before it publishes the trajectory), else "".
string kind
string[] joint_names
# completed | replaced | aborted
string outcome
# Trajectory duration (s) and the number of controller ticks it covered.
float64 duration
uint32 samples
# Per joint over the motion: max |e| and RMS e of the position error (rad),
# peak |commanded torque| (N m), ticks saturated.
float64[] max_abs_error
float64[] rms_error
float64[] peak_effort
uint32[] saturation_count
