# OUR scenario, not the paper's: a 200 N squeeze set-point on a small path. It keeps the values
# that stood in for the paper's experiment before PHYSICS.md section 7 listed the paper's own
# (a reconstruction: 0.1 m multisines at 0.5 and 1 rad/s, lambda 10, K_f 20, gamma 0.01 and a
# 150 kg initial estimate whose inertia only shares the eigenvalues of eq. 37). It shows the
# internal-force loop holding a non-zero set-point: the squeeze along the grasp line (y) is
# +200 N on grasp 1 and -200 N on grasp 2 (object frame), no internal moments.
extends: paper
name: squeeze
description: >-
  Ours: the 200 kg slab squeezed with 200 N between the grasps while it follows a small
  translational multisine (0.1 m at 0.5 and 1 rad/s, R_d = I), 20 s at 1 kHz.
path:
  x: {offset: 0.0, terms: [{amplitude: 0.10, omega_rad_s: 0.5}]}
  y: {offset: 0.0, terms: [{amplitude: 0.10, omega_rad_s: 1.0}]}
  z: {offset: 1.0, terms: [{amplitude: 0.05, omega_rad_s: 1.0, phase_rad: 1.5707963267948966}]}
initial:
  velocity: rest       # this path is slow enough at t = 0 (0.1 m/s) to start at rest
  position_offset_W_m: [0.0, 0.0, -0.01]
  rotation_offset_W_rad: [0.0, 0.0, 0.0]
control:
  lambda_rad_s: 10.0
  internal_gain_K_f: 20.0
  internal_setpoint_O:
    - [0.0, 200.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, -200.0, 0.0, 0.0, 0.0, 0.0]
  adaptation:
    gains: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
    # principal moments 14.79, 35.16, 56.05 kg m^2 as eq. 37's, other axes (not realizable)
    theta_initial: [150.0, 19.16, -6.08, 6.48, 35.03, 8.94, 51.81]
