# Parameters of the ct_pid_controller node (ros2 run ct_pid_controller ct_pid_controller
#   --ros-args --params-file config/controller.yaml). Descriptions: the node's
# PARAMETERS table (ct_pid_controller/node.py). Torque limits, armature and friction
# come from the PUMA table (config/puma560.yaml), not from here.
#
# Gains: tau = M(q) (qdd_d + Kv ed + Kp e + Ki int(e)) + h(q, qd) [+ friction].
# From natural_frequency w, all three closed-loop poles of s^3 + Kv s^2 + Kp s + Ki
# sit at s = -w: Kv = 3 w, Kp = 3 w^2, Ki = w^3 (1/s, 1/s^2, 1/s^3). kp/kv/ki
# override per joint: one value for all joints or six; a negative value keeps
# the gain from natural_frequency. 40 rad/s (w dt = 0.04 at 1 kHz): on a perfectly
# modelled 1 kHz simulated PUMA the planned moves track within 5e-5 rad (20 rad/s:
# 1.4e-4); numbers from src/ct_pid_controller/test/test_law.py.
ct_pid_controller:
  ros__parameters:
    start_type_description_service: false   # rclpy built-in service nobody here uses; one entity less in the wait set
    use_sim_time: true
    joint_names: [""]            # [""] = the PUMA table's joint names
    urdf_path: ""                # "" = puma_description's urdf/puma560.urdf
    rate: 1000.0                 # Hz, nominal lockstep rate; integrator steps are capped at 2/rate
    natural_frequency: 40.0      # rad/s; triple closed-loop pole at -natural_frequency
    kp: [-1.0]                   # 1/s^2; negative = 3 w^2
    kv: [-1.0]                   # 1/s;   negative = 3 w
    ki: [-1.0]                   # 1/s^3; negative = w^3 (0 = no integral action)
    integral_limit: 0.005        # rad s, |int(e)| clamp per joint (plus conditional integration)
    payload_mass: 0.0            # kg, payload estimate at the flange
    payload_com: [0.0, 0.0, 0.0] # m, payload centre of mass in the flange frame (DH frame 6)
    mass_scale: 1.0              # link mass/inertia scale of the controller's model (payload excluded)
    armature_compensation: true  # reflected rotor inertia Jm G^2 in the model
    friction_compensation: true  # feedforward of joint-side viscous + Coulomb friction at the desired velocity
    friction_velocity_epsilon: 0.01  # rad/s, Coulomb sign smoothed as tanh(qd_d / epsilon)
    start_tolerance: 0.01        # rad, a trajectory's first point vs the current (desired) state
    state_timeout: 1.0           # s of wall time without /joint_states before stop + report
    state_jump_threshold: 0.05   # rad between consecutive states: a reset (abort, hold the new position)
    new_trajectory_policy: replace   # replace | reject (a trajectory arriving while one runs)
    diagnostics_period: 1.0      # s of wall time between /diagnostics reports
    joint_states_topic: /joint_states
    effort_command_topic: /effort_command
    trajectory_topic: /minjerk_planner/joint_trajectory
    trajectory_kind_topic: /minjerk_planner/trajectory_kind
