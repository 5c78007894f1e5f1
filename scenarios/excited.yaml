# The paper scenario with small orientation multisines (5 deg at 1.3 / 1.7 / 2.1 rad/s on roll,
# pitch and yaw) so that the inertia parameters become identifiable (PHYSICS.md sections 3, M).
extends: paper
name: excited
description: >-
  Paper scenario plus 5 deg roll/pitch/yaw multisines: persistent excitation of the inertia.
path:
  yaw: {offset: 0.0, terms: [{amplitude: 0.0872664626, omega_rad_s: 2.1}]}
  pitch: {offset: 0.0, terms: [{amplitude: 0.0872664626, omega_rad_s: 1.7}]}
  roll: {offset: 0.0, terms: [{amplitude: 0.0872664626, omega_rad_s: 1.3}]}
control:
  adaptation:
    # The angular regressor columns are of order 0.1-0.4 rad/s^2: larger inertia gains.
    gains: [0.01, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
