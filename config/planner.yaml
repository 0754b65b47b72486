# Parameters of the minjerk_planner node (ros2 run minjerk_planner minjerk_planner
#   --ros-args --params-file config/planner.yaml). Descriptions: the node's
# PARAMETERS table (minjerk_planner/node.py). Limits and kinematics come from
# the PUMA table, not from here.
minjerk_planner:
  ros__parameters:
    start_type_description_service: false   # rclpy built-in service nobody here uses; one entity less in the wait set
    joint_names: [""]        # [""] = the PUMA table's joint names
    limits_file: ""          # "" = the installed config/puma560.yaml
    default_kind: minmax_jerk
    sample_period: 0.01      # s; requests may ask for another (0 = this)
