# Universal Robots UR5 (CB3), the URDF and meshes of the example-robot-data package (pip).
# Sources
#   [UR]  Universal Robots, "UR5 technical specifications" and the UR5 user manual: joint ranges
#         +-360 deg, joint speeds 180 deg/s; maximum joint torques 150 N m (base, shoulder,
#         elbow: size-3 joints) and 28 N m (wrists: size-1 joints). The URDF's <limit> carries
#         these (velocity 3.15 / 3.2 rad/s as ros-industrial's ur_description gives them).
#   [URDF] the elbow's +-pi range of ur_description's ur5_robot.urdf (the forearm meets the
#         upper arm beyond it), kept.
#   [A]   Our assumption: UR publishes no acceleration or jerk limit. a_max 8 rad/s^2 on the
#         size-3 joints and 12 rad/s^2 on the wrists (the order of what the UR controller's
#         default joint acceleration, 80 deg/s^2 ~ 1.4 rad/s^2, allows at its upper end of
#         40 rad/s^2); j_max = a_max / 0.05 s, as the PUMA table's jerk rule.
#   [A]   No actuator numbers are published: no armature, no friction (the realistic plant
#         then adds only its lag, quantisation and saturation).
name: ur5
description: Universal Robots UR5 (example-robot-data's ur5_robot.urdf)
urdf: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
base_link: base_link
tip_link: tool0
ik: numeric
joint_limits:
  shoulder_pan_joint:  {has_acceleration_limits: true, max_acceleration: 8.0, has_jerk_limits: true, max_jerk: 160.0}
  shoulder_lift_joint: {has_acceleration_limits: true, max_acceleration: 8.0, has_jerk_limits: true, max_jerk: 160.0}
  elbow_joint:         {has_acceleration_limits: true, max_acceleration: 8.0, has_jerk_limits: true, max_jerk: 160.0}
  wrist_1_joint:       {has_acceleration_limits: true, max_acceleration: 12.0, has_jerk_limits: true, max_jerk: 240.0}
  wrist_2_joint:       {has_acceleration_limits: true, max_acceleration: 12.0, has_jerk_limits: true, max_jerk: 240.0}
  wrist_3_joint:       {has_acceleration_limits: true, max_acceleration: 12.0, has_jerk_limits: true, max_jerk: 240.0}
demo:
  # Tool pointing down, elbow up; a 0.47 m diagonal line across the front of the base (reach
  # 0.37 -> 0.81 m from the base axis), orientation held. Every paper kind plans it (T_min 0.92 to
  # 1.24 s); duration the paper's 1.8 s.
  start_joints: [0.0, -1.9, 1.9, -1.5707963267948966, -1.5707963267948966, 0.0]
  goal_pose: {p: [0.70, 0.41, 0.31], n: [0.0, -1.0, 0.0], o: [-1.0, 0.0, 0.0], a: [0.0, 0.0, -1.0]}
  duration: 1.8
