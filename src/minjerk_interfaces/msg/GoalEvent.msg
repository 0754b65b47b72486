# Internal, not for clients: ct_pid_controller -> its front door, what happens to a goal the front
# door relayed, in order on one topic (a goal's feedback never overtakes its result).
uint8[16] goal_id
# false: feedback (the fields of ExecuteTrajectory's feedback); true: the goal ended (summary)
bool finished
std_msgs/Header header
string[] joint_names
float64 trajectory_time
trajectory_msgs/JointTrajectoryPoint desired
trajectory_msgs/JointTrajectoryPoint actual
trajectory_msgs/JointTrajectoryPoint error
# the goal's end: error_code, error_string and the motion's statistics (the action's result)
MotionSummary summary
