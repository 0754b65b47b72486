# Franka Emika Panda (7 joints: redundant), the URDF and meshes of example-robot-data (pip).
# The fingers (panda_finger_joint1/2) are fixed at zero: the chain is panda_link0 -> panda_hand_tcp.
# Sources
#   [FCI] Franka Control Interface documentation, "Robot and interface specifications"
#         (limits for Panda): q_min/q_max, dq_max 2.175 (joints 1-4) / 2.61 rad/s (5-7),
#         ddq_max 15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2, dddq_max 7500, 3750, 5000, 6250, 7500,
#         10000, 10000 rad/s^3, tau_max 87 (1-4) / 12 N m (5-7). The URDF's <limit> carries the
#         positions, velocities and torques; acceleration and jerk are added here.
#   [A]   No actuator numbers are published by the maker: no armature, no friction (the
#         realistic plant then adds only its lag, quantisation and saturation).
name: panda
description: Franka Emika Panda (example-robot-data's panda.urdf), hand fixed
urdf: package://example-robot-data/robots/panda_description/urdf/panda.urdf
base_link: panda_link0
tip_link: panda_hand_tcp
ik: numeric
joint_limits:
  panda_joint1: {has_acceleration_limits: true, max_acceleration: 15.0, has_jerk_limits: true, max_jerk: 7500.0}
  panda_joint2: {has_acceleration_limits: true, max_acceleration: 7.5, has_jerk_limits: true, max_jerk: 3750.0}
  panda_joint3: {has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 5000.0}
  panda_joint4: {has_acceleration_limits: true, max_acceleration: 12.5, has_jerk_limits: true, max_jerk: 6250.0}
  panda_joint5: {has_acceleration_limits: true, max_acceleration: 15.0, has_jerk_limits: true, max_jerk: 7500.0}
  panda_joint6: {has_acceleration_limits: true, max_acceleration: 20.0, has_jerk_limits: true, max_jerk: 10000.0}
  panda_joint7: {has_acceleration_limits: true, max_acceleration: 20.0, has_jerk_limits: true, max_jerk: 10000.0}
demo:
  # Hand pointing down; a 0.52 m line from the right of the base to its left front, rising 0.1 m,
  # orientation held (the redundancy resolved by the least-norm joint motion along it). Every
  # paper kind plans it (T_min 0.73 to 1.0 s); duration the paper's 1.8 s.
  start_joints: [-0.6, -0.4, 0.0, -2.4, 0.0, 2.0, 0.18539816339744828]
  goal_pose: {p: [0.45, 0.26, 0.46], n: [1.0, 0.0, 0.0], o: [0.0, -1.0, 0.0], a: [0.0, 0.0, -1.0]}
  duration: 1.8
