# Parameters of the puma_sim node (ros2 run puma_sim puma_sim --ros-args --params-file
# config/puma_sim.yaml). Descriptions: the node's PARAMETERS table (puma_sim/node.py).
# The plant profiles themselves (armature, friction, lag, encoders, ...) live in
# config/sim.yaml, a plain YAML file that rcl cannot read as a params file (it has
# top-level values outside any ros__parameters); `profile` picks one of them.
# Do not set use_sim_time here: the sim is the source of /clock.
puma_sim:
  ros__parameters:
    start_type_description_service: false   # rclpy built-in service nobody here uses; one entity less in the wait set
    profile: realistic           # ideal | realistic (a profile of config/sim.yaml)
    sim_config: ""               # "" = the suite's config/sim.yaml
    mode: lockstep               # lockstep | realtime
    dt: 0.001                    # s, integration step (a whole number of ns)
    initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # rad, joint_1..joint_6, at rest
    command_timeout: 0.1         # s of wall time without a valid command before the brake (realtime)
    lockstep_republish_period: 0.1   # s of wall time before an unanswered state is published again
    diagnostics_period: 1.0      # s of wall time between /diagnostics reports
    clock_period: 0.01           # s of sim time between /clock messages (each /joint_states has its exact stamp)
    log_throttle_period: 2.0     # s between two log lines of one kind
    gui: false                   # PyBullet GUI
    urdf_path: ""                # "" = puma_description's installed urdf/puma560.urdf
    table_path: ""               # "" = the suite's config/puma560.yaml
