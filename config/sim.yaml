# Plant profiles of the simulator (puma_sim.plant; loaded with
# puma_sim.plant.load_sim_config). Plain YAML, not a ROS params file. The profiles
# hold for any robot: the robot's numbers (joint limits, torque limits, armature,
# viscous and Coulomb friction, gear ratios) come from its robot file
# (config/robots/<name>.yaml; the PUMA's from its table, config/puma560.yaml);
# this file only switches effects on and sets the simulator's own constants.
# No value here is per joint. A robot file without actuator numbers (ur5, panda)
# has zero armature and friction, so `realistic` adds lag, quantisation and
# saturation at its effort limits only; a robot without gear ratios (every robot
# but the PUMA) has its encoder resolution from encoder.default_gear_ratio.
#
# Tags on every value:
#   [C94]  the robot's actuator numbers (robot.armature, .viscous, .coulomb_pos/neg); for the
#          PUMA: Corke & Armstrong-Helouvry 1994 via its table (config/puma560.yaml).
#   [T]    the robot's torque limits (robot.tau_max: its robot file's max_effort or URDF effort;
#          the PUMA's are the table's teaching-material values, see that file).
#   [S]    standard value.
#   [P]    PyBullet setting; the reason is given.
#   [A]    assumption; the reason is given.
#   [D]    design choice of the simulator; the reason is given.

default_profile: realistic     # [D] experiments run on the realistic plant unless they ask for `ideal`

common:
  gravity: [0.0, 0.0, -9.81]   # [S] m/s^2, in the URDF's root frame, z up (the PUMA: the DH z0 axis, joint 1's axis)
  max_joint_velocity: 1000.0   # [P] rad/s; PyBullet clamps at 100 rad/s by default. A numerical guard only: the shipped robots' limits are <= 10 rad/s
  limit_tolerance: 1.0e-6      # [D] rad; limit_hit when the joint is within this of (or beyond) a position limit of the robot, which PyBullet enforces

profiles:
  # The rigid-body model alone: what PyBullet integrates from the URDF, torque in = torque applied.
  ideal:
    armature: false            # [D] no rotor inertia
    friction:
      viscous: false           # [D]
      coulomb: false           # [D]
      coulomb_tanh_width: 0.02 # [A] rad/s; unused here (see realistic)
    saturation: false          # [D] commands pass unclipped
    actuator_lag:
      enabled: false           # [D] torque applied in the step it is commanded
      bandwidth_hz: 200.0      # [A] unused here (see realistic)
    command_delay_steps: 0     # [D] no delay
    payload:
      mass: 0.0                # [D] kg, none
      com: [0.0, 0.0, 0.0]     # [D] m, in the robot's tip_link frame (the PUMA's tool0 = its flange, DH frame {6})
      inertia: [0.0, 0.0, 0.0] # [D] kg m^2, principal moments about the COM along the tip_link axes
    encoder:
      enabled: false           # [D] exact positions
      lines: 1000              # [A] unused here (see realistic)
      quadrature: 4            # [A] unused here
      velocity: exact          # [D] the integrator's velocity
      default_gear_ratio: 100.0  # [A] unused here (see realistic)

  # The arm as the paper's experiments would see it (default).
  realistic:
    armature: true             # [C94] reflected rotor inertia (robot.armature; PUMA: Jm G^2); PyBullet has none, the plant adds it (see plant.py)
    friction:
      viscous: true            # [C94] robot.viscous (PUMA: B G^2), joint side
      coulomb: true            # [C94] robot.coulomb_pos/neg (PUMA: |Tc+-| |G|), joint side, asymmetric as RTB's Link.friction
      # [A] rad/s; Coulomb friction is tanh(qd / width) times its level (96% at 2 widths).
      # A discontinuous sign() would chatter at qd = 0 on a 1 ms explicit step; 0.02 keeps
      # dt * d(friction)/d(qd) / (M + Ia) <= 0.6 on every joint at dt = 1 ms (< 1: no sign
      # flip per step) for the PUMA. The plant refuses a width/dt pair that breaks the linearised
      # stability bound (< 2) with the armature alone as the inertia.
      coulomb_tanh_width: 0.02
    saturation: true           # [T] commands clipped to +-tau_max (robot.tau_max), joint side, before the lag
    actuator_lag:
      enabled: true            # [A] first-order lag from command to motor torque (current loop + amplifier)
      # [A] Hz, every robot; current loops of PWM servo amplifiers of the PUMA's era reach several hundred Hz
      # to ~1 kHz; 200 Hz is the conservative end and still 5x above the suite's control
      # bandwidth. Discretised exactly (zero-order hold): gain 1 - exp(-2 pi f dt).
      bandwidth_hz: 200.0
    # [A] 0: the lockstep protocol answers each state before the step, i.e. zero
    # computation delay; set 1 to model a controller that applies its torque one sample late.
    command_delay_steps: 0
    payload:
      mass: 0.0                # [D] kg; the paper's experiments state no payload
      com: [0.0, 0.0, 0.0]     # [D] m, in the robot's tip_link frame
      inertia: [0.0, 0.0, 0.0] # [D] kg m^2 about the COM
    encoder:
      enabled: true            # [A] incremental encoders on the motor shafts
      lines: 1000              # [A] lines per motor revolution; no authoritative PUMA figure in our sources
      quadrature: 4            # [A] x4 quadrature decoding; joint resolution 2 pi / (lines * 4 * |G|): PUMA (table G) 1.5e-5 .. 2.9e-5 rad
      # [A] `exact`: the reported velocity is the integrator's (as from a tachometer or a good
      # observer); `difference`: backward difference of the quantised positions over dt.
      velocity: exact
      # [A] the motor-to-joint ratio G of every joint of a robot whose data has no gear ratios
      # (only the PUMA's table has G): 100, our assumption of the order of the strain-wave
      # (harmonic) gears of today's arms, no maker's figure in our sources; joint resolution
      # 2 pi / (1000 * 4 * 100) = 1.6e-5 rad, the PUMA's order.
      default_gear_ratio: 100.0
