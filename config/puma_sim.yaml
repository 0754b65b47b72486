# Parameters of the puma_sim node (ros2 run puma_sim puma_sim --ros-args --params-file
# config/puma_sim.yaml). Rules and descriptions: the node's SCHEMA (puma_sim/node.py;
# `ros2 param describe /puma_sim <name>`). Read-only (fixed at start-up): robot, profile,
# sim_config, mode, dt, initial_positions, gui; the rest can be changed at run time with
# `ros2 param set` and takes effect at once.
# The robot file (`robot`) is the one source of the joint names, limits, actuators and URDF.
# The plant profiles themselves (armature, friction, lag, encoders, ...) live in
# config/sim.yaml, a plain YAML file that rcl cannot read as a params file (it has
# top-level values outside any ros__parameters); `profile` picks one of them.
# Do not set use_sim_time here: the sim is the source of /clock.
puma_sim:
  ros__parameters:
    start_type_description_service: false   # rclpy built-in service nobody here uses; one entity less in the wait set
    robot: puma560               # a name of config/robots (puma560, ur5, panda) or a robot file path
    profile: realistic           # ideal | realistic (a profile of config/sim.yaml)
    # sim_config: /path/to/sim.yaml   # default '' = the suite's config/sim.yaml
    mode: lockstep               # lockstep | realtime
    dt: 0.001                    # s, integration step (a whole number of ns)
    # initial_positions: [...]   # rad, one per joint of the robot, at rest; default (and shown) = the robot file's
    #                             # demo.start_joints, else 0 inside each joint's limits (or the middle of
    #                             # its range): puma560 all 0
    command_timeout: 0.1         # s of wall time without a valid command before the brake (realtime)
    command_max_age: 0.05        # s of sim time: older commands (or ones stamped ahead) are refused (realtime)
    lockstep_republish_period: 0.1   # s of wall time before an unanswered state is published again
    lockstep_watchdog_timeout: 1.0   # s of wall time without a command before WARN "commander gone" (lockstep)
    diagnostics_period: 1.0      # s of wall time between /diagnostics reports
    clock_period: 0.01           # s of sim time between /clock messages (each /joint_states has its exact stamp)
    log_throttle_period: 2.0     # s between two log lines of one kind
    gui: false                   # PyBullet GUI
