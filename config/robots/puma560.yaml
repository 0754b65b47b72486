# The PUMA 560 of the paper (Kyriakopoulos & Saridis 1988, Section 6), the suite's default robot.
# Its numbers live in the PUMA table (../puma560.yaml, with the source of each): the limits and
# actuators below come from there, and the URDF is generated from it
# (python -m puma_description.generate_urdf). Nothing here restates a PUMA number.
name: puma560
description: Unimation PUMA 560, Corke & Armstrong-Helouvry's consensus model (see the table)
urdf: package://puma_description/urdf/puma560.urdf
base_link: base_link
tip_link: tool0
table: ../puma560.yaml
ik: puma560
demo:
  # The paper's Section 6 move: the wrist centre from (0, 0.4, 0.2) to (0.4, 0.4, -0.2) m,
  # orientation n = (0, 0, -1), o = (-1, 0, 0), a = (0, 1, 0) held, in "right up flip".
  start_pose: {p: [0.0, 0.4, 0.2], n: [0.0, 0.0, -1.0], o: [-1.0, 0.0, 0.0], a: [0.0, 1.0, 0.0]}
  configuration: right up flip
  goal_pose: {p: [0.4, 0.4, -0.2], n: [0.0, 0.0, -1.0], o: [-1.0, 0.0, 0.0], a: [0.0, 1.0, 0.0]}
  duration: 1.8
