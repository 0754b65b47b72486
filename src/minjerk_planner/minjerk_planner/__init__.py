"""minjerk_planner: the paper's minimum-jerk profiles, timing, PUMA kinematics
and Cartesian baselines (ROS-free core) and the planner node (thin shell)."""
