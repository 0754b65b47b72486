# Parameters of the ct_pid_controller node, loaded with
#   ros2 run ct_pid_controller ct_pid_controller --ros-args --params-file config/controller.yaml
# (path relative to the repository root). Descriptions, units, ranges and which ones are
# read-only: the node's SCHEMA (ct_pid_controller/node.py; `ros2 param describe` shows them).
# The arm is `robot` (a name in config/robots or a robot file's path): its joints (names and
# order of commands and reports), URDF, limits, armature and friction are the controller's.
# Goals may carry positions only, or positions + velocities (as JTC accepts them): the rest is
# fitted (minimum-jerk spline from the desired state at the goal's start to rest), then checked
# against limit_checks like any goal. /ct_pid_controller/desired_state answers the desired
# (q, q', q'') at a sim time, for a planner that splices a new goal at a stamp ahead.
#
# Gains: tau = M(q) (qdd_d + Kv ed + Kp e + Ki int(e)) + h(q, qd) [+ friction].
# From natural_frequency w, all three closed-loop poles of s^3 + Kv s^2 + Kp s + Ki
# sit at s = -w: Kv = 3 w, Kp = 3 w^2, Ki = w^3 (1/s, 1/s^2, 1/s^3). kp/kv/ki (not in
# this file: [-1.0], a negative value = derived from w) override per joint: one value for
# all joints or one per joint of the robot, a negative one keeping that joint's derived gain.
# path_velocity_tolerance (not in this file): 0 = no check. `ros2 param dump` shows them all.
ct_pid_controller:
  ros__parameters:
    start_type_description_service: false   # rclpy built-in service nobody here uses; one entity less in the wait set
    use_sim_time: true
    robot: puma560               # a name in config/robots (puma560, ur5, panda) or a robot file's path
    rate: 1000.0                 # Hz, nominal lockstep rate; integrator steps are capped at 2/rate
    natural_frequency: 40.0      # rad/s; triple closed-loop pole at -natural_frequency
    integral_limit: 0.005        # rad s, |int(e)| clamp per joint (plus conditional integration)
    payload_mass: 0.0            # kg, payload estimate at the robot's tip_link
    payload_com: [0.0, 0.0, 0.0] # m, payload centre of mass in the tip_link frame (PUMA: tool0 = flange, DH frame 6)
    mass_scale: 1.0              # link mass/inertia scale of the controller's model (payload excluded)
    armature_compensation: true  # the robot's reflected rotor inertia (armature, Jm G^2) in the model
    friction_compensation: true  # feedforward of joint-side viscous + Coulomb friction at the desired velocity
    friction_velocity_epsilon: 0.01  # rad/s, Coulomb sign smoothed as tanh(qd_d / epsilon)
    start_tolerance: 0.01        # rad, a goal's first point vs the desired state at its start
    path_position_tolerance: 0.05    # rad, |e| while a goal runs (a goal's JointTolerance 0 = this)
    goal_position_tolerance: 0.01    # rad, |e| at the end for SUCCESSFUL
    goal_velocity_tolerance: 0.05    # rad/s, |e'| at the end for SUCCESSFUL
    goal_time_tolerance: 0.5     # s after the end for the goal tolerance to be met
    limit_slack: 0.01            # v/a/j/torque of a goal's interpolated curve may pass the robot's limits by 1%
    limit_checks: [position, velocity, acceleration, jerk, effort]  # what every goal is checked against
    state_timeout: 1.0           # s of wall time without /joint_states before abort + stop commanding
    state_jump_threshold: 0.05   # rad between consecutive states: a reset (abort, hold the new position)
    new_trajectory_policy: replace   # replace | reject (a goal arriving while one runs)
    feedback_rate: 20.0          # Hz of sim time, action feedback
    diagnostics_period: 1.0      # s of wall time between /diagnostics reports
