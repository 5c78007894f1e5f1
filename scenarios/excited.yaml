# Ours: the paper scenario with small orientation multisines (5 deg at 1.3 / 1.7 / 2.1 rad/s on
# roll, pitch and yaw) so that the inertia parameters become identifiable (PHYSICS.md sections 3,
# M). The paper's x/y circle is kept; z_d's amplitude is halved (0.25 m instead of 0.5 m)
# because the paper's path already uses the workspace nearly to its ends (stroke margin 51 mm,
# base cones 30 of 32 deg): with the rotations added, the full z swing leaves the leg stroke
# and the base joint cones.
extends: paper
name: excited
description: >-
  Ours: paper path with z amplitude 0.25 m plus 5 deg roll/pitch/yaw multisines: persistent
  excitation of the inertia.
path:
  z: {offset: 1.0, terms: [{amplitude: 0.25, omega_rad_s: 0.5}]}
  yaw: {offset: 0.0, terms: [{amplitude: 0.0872664626, omega_rad_s: 2.1}]}
  pitch: {offset: 0.0, terms: [{amplitude: 0.0872664626, omega_rad_s: 1.7}]}
  roll: {offset: 0.0, terms: [{amplitude: 0.0872664626, omega_rad_s: 1.3}]}
control:
  adaptation:
    # The angular regressor columns are of order 0.1-0.4 rad/s^2: larger inertia gains than the
    # paper's gamma = 0.05 (kept for the mass).
    gains: [0.05, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
