# Published once when a goal or trajectory ends (transient local, small depth), and
# carried in the ExecuteTrajectory result.
std_msgs/Header header
# The action goal's id as 32 hex digits; "" for a trajectory from the topic input.
string goal_id
# Trajectory kind as given with the goal, else "".
string kind
string[] joint_names
# succeeded | preempted | canceled | aborted | rejected
string outcome
# ExecuteTrajectory result code and reason (0 and "" on success).
int32 error_code
string error_string
# Trajectory duration (s) and the number of controller ticks it covered.
float64 duration
uint32 samples
# Per joint over the motion: max |e| and RMS e of the position error (rad),
# peak |commanded torque| (N m), and the number of ticks at which this joint's
# torque was saturated (joint-ticks: one tick can count on several joints).
float64[] max_abs_error
float64[] rms_error
float64[] peak_effort
uint32[] saturation_count
