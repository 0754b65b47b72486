# The one PUMA 560 table of the suite. The URDF (src/puma_description), the
# planner's closed-form kinematics and limits, the simulator and the controller
# all read this file; nothing else states these numbers.
#
# Sources
#   [C94] P. Corke, B. Armstrong-Helouvry, "A search for consensus among model
#         parameters reported for the PUMA 560 robot", ICRA 1994, as encoded in
#         roboticstoolbox-python 1.5 (MIT), roboticstoolbox/models/DH/Puma560.py.
#   [A86] B. Armstrong, O. Khatib, J. Burdick, "The explicit dynamic model and
#         inertial parameters of the PUMA 560 arm", ICRA 1986 (C94's basis).
#   [T]   Values that circulate in teaching material built on Corke's model;
#         no authoritative published source exists (docs/PAPER_NOTES.md, Section 6: the paper gives none either). Stated
#         here as assumptions.
#   [A]   Our assumption, no published source; the reason is stated with the value.
#   [V]   Our change for physical validity, chosen so that it leaves the joint
#         torques unchanged (or changes them by the stated bound).
# The paper (Kyriakopoulos & Saridis 1988) drove a PUMA-600, kinematically the
# PUMA 560's sibling; we use the 560 numbers.
#
# Kinematics: standard DH, T(i-1,i) = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i),
# Corke's zero pose, base frame at the shoulder (C94's 0.6718 m pedestal d1 is
# left out: d1 = 0). SI units, angles in rad unless the key says _deg.

name: puma560
joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]

dh:                       # [C94]
  a:     [0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0]
  d:     [0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0]
  alpha: [1.5707963267948966, 0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 0.0]
  offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

# Tool frame relative to the flange (frame 6), as xyz (m). Zero: the tool point
# is the wrist centre, where the Section 6 poses are given.
tool_xyz: [0.0, 0.0, 0.0]

links:
  # mass (kg), centre of mass in the distal DH frame {i} (m), principal moments
  # about the COM along frame {i} axes (kg m^2); products of inertia are zero.
  mass: [0.001, 17.4, 4.8, 0.82, 0.34, 0.09]
  # link 1: [C94] gives 0 (unknown). [V] 0.001 kg at the frame-1 origin, which
  # lies on the joint-1 and joint-2 axes, changes no joint torque; PyBullet
  # needs a positive mass.
  com:
    - [0.0, 0.0, 0.0]
    - [-0.3638, 0.006, 0.2275]
    - [-0.0203, -0.0141, 0.070]
    - [0.0, 0.019, 0.0]
    - [0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.032]
  inertia:
    - [0.18, 0.35, 0.18]      # [C94] [0, 0.35, 0]; [V] link 1 turns only about y1 (= z0), so Ixx, Izz never enter a torque
    - [0.13, 0.524, 0.539]    # [C94]
    - [0.066, 0.086, 0.020]   # [C94] Izz 0.0125; [V] 0.020 meets the triangle inequality; changes only M11, by <= 0.0075 kg m^2
    - [1.8e-3, 1.3e-3, 1.8e-3]  # [C94]
    - [0.3e-3, 0.4e-3, 0.3e-3]  # [C94]
    - [0.15e-3, 0.15e-3, 0.04e-3]  # [C94]

motors:                   # [C94]
  Jm: [200.0e-6, 200.0e-6, 200.0e-6, 33.0e-6, 33.0e-6, 33.0e-6]   # rotor inertia (kg m^2)
  G: [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686]      # gear ratio
  B: [1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6]     # viscous friction, motor side (N m s/rad)
  Tc_pos: [0.395, 0.126, 0.132, 11.2e-3, 9.26e-3, 3.96e-3]       # Coulomb friction, motor side, q' > 0 (N m)
  Tc_neg: [-0.435, -0.071, -0.105, -16.9e-3, -14.5e-3, -10.5e-3] # Coulomb friction, motor side, q' < 0 (N m)
  # Joint side (derived in puma_description.table): armature Jm G^2, viscous
  # B G^2, Coulomb Tc |G|.

limits:
  position_deg:           # [C94]
    - [-160.0, 160.0]
    - [-45.0, 225.0]
    - [-225.0, 45.0]
    - [-110.0, 170.0]
    - [-100.0, 100.0]
    - [-266.0, 266.0]
  velocity: [8.0, 10.0, 10.0, 5.0, 5.0, 5.0]        # [T] rad/s
  acceleration: [10.0, 12.0, 12.0, 8.0, 8.0, 8.0]   # [T] rad/s^2
  effort: [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]     # [T] N m, joint side
  # [A] rad/s^3. No PUMA jerk limit is published. j_max = a_max / 0.05 s: the
  # acceleration (hence the torque) may swing through its full range in no
  # less than 50 ms, ten time constants of the 200 Hz actuator lag (config/sim.yaml).
  # On the Section 6 move the paper's smooth profiles at T = 1.8 s use at most
  # 0.21 of it (cartesian_triangular, joint 6), the bang-bang at its T_min
  # (1.115 s) 0.18 (joint 4: 4 a_max / (T_min j_max)), the quintic at its T_min
  # 0.55 and the triangular at its T_min 0.50: jerk binds no kinematic T_min.
  jerk: [200.0, 240.0, 240.0, 160.0, 160.0, 160.0]
