# Parameters of the minjerk_planner node (ros2 run minjerk_planner minjerk_planner
#   --ros-args --params-file config/planner.yaml, the path relative to the repository
# root). The schema (types, ranges, choices, read-only) is minjerk_planner/node.py's
# SCHEMA; `ros2 param describe /minjerk_planner <name>` shows it. Limits and kinematics
# come from the robot file (config/robots/<robot>.yaml), not from here.
minjerk_planner:
  ros__parameters:
    start_type_description_service: false   # rclpy built-in service nobody here uses; one entity less in the wait set
    robot: puma560            # read-only; a name in config/robots or a robot file's path (all three nodes take the same)
    default_kind: minmax_jerk # changeable at run time
    sample_period: 0.01       # s, > 0; changeable at run time; requests may ask for another (0 = this)
    max_waypoints: 50         # most waypoints per time_parameterize request (2..100); bounds its cost
    replan_lead: 0.6          # s of sim time: a goal executed while one runs takes over this far ahead, from the controller's desired state
    execute_timeout: 10.0     # s; how long `execute` waits for the controller to accept or refuse a goal
    prebuild_section5: false  # read-only; true = build the Section 5 solvers at start-up in a background thread (the first such request does not pay for the build)
