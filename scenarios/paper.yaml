# Reference scenario: the paper's section IV experiment (two 6-UPS platforms carrying 200 kg),
# with the corrected physics and the reference geometry of PHYSICS.md (section 5).
#
# Values not in shared/ PHYSICS.md (the paper's own text is not part of this repository):
# the desired path (paper eq. 38), the gains and the initial estimate's off-diagonal entries are
# reconstructions that reproduce what PHYSICS.md states about the experiment (a path excited at
# 0.5 and 1 rad/s, R_d = I, an initial inertia estimate with principal moments 14.79, 35.16 and
# 56.05 kg m^2 that is not physically realizable). Change them here, not in code.
name: paper
description: >-
  Two hexapods rigidly holding a 200 kg slab move it along a translational multisine path
  (R_d = I) for 20 s at 1 kHz; adaptive feedback linearisation plus internal-force control.
duration_s: 20.0
gravity_W_m_s2: [0.0, 0.0, -9.81]

object:
  mass_kg: 200.0
  # diag(38, 17, 54) kg m^2 (paper eq. 36): a uniform slab 0.995 x 1.50 x 0.173 m, long along y.
  inertia_O_kg_m2: [[38.0, 0.0, 0.0], [0.0, 17.0, 0.0], [0.0, 0.0, 54.0]]

# Shared geometry of every platform (a platform may override it with its own `hexapod:`).
hexapod: &hexapod
  base_radius_m: 0.90
  base_angles_deg: [12.0, 108.0, 132.0, 228.0, 252.0, 348.0]
  platform_radius_m: 0.50
  platform_angles_deg: [48.0, 72.0, 168.0, 192.0, 288.0, 312.0]
  leg_min_m: 1.74          # pin-to-pin, retracted
  leg_max_m: 3.04          # pin-to-pin, extended
  base_cone_max_deg: 32.0  # U joint
  top_cone_max_deg: 36.0   # S joint
  force_continuous_N: 2000.0
  force_peak_N: 3000.0
  cond_max: 10.0           # cond(H), moment rows divided by the platform radius (6.2 at mid-stroke)
  body_mass_kg: 80.0
  body_com_P_m: [0.0, 0.0, -0.05]
  body_inertia_com_kg_m2: [[7.0, 0.0, 0.0], [0.0, 7.0, 0.0], [0.0, 0.0, 12.0]]
  legs:
    cylinder_mass_kg: 30.0
    cylinder_com_from_base_m: 0.60
    cylinder_inertia_kg_m2: 7.2   # transverse, about the part's CoM
    rod_mass_kg: 10.0
    rod_com_from_top_m: 0.75
    rod_inertia_kg_m2: 2.1

platforms:
  - name: platform1
    base_center_W_m: [0.0, -1.10, -1.39]
    grasp_O_m: [0.0, -1.10, -0.10]
  - name: platform2
    base_center_W_m: [0.0, 1.10, -1.39]
    grasp_O_m: [0.0, 1.10, -0.10]

# Desired object CoM path (world, m) and Z-Y-X Euler angles (rad): offset + sum a sin(w t + phi).
path:
  x: {offset: 0.0, terms: [{amplitude: 0.10, omega_rad_s: 0.5}]}
  y: {offset: 0.0, terms: [{amplitude: 0.10, omega_rad_s: 1.0}]}
  z: {offset: 1.0, terms: [{amplitude: 0.05, omega_rad_s: 1.0, phase_rad: 1.5707963267948966}]}

initial:
  position_offset_W_m: [0.0, 0.0, -0.01]

control:
  law: paper
  rate_hz: 1000.0
  lambda_rad_s: 10.0                 # error dynamics (s + lambda)^2
  internal_gain_K_f: 20.0            # 1/s, integral internal-force gain
  # 200 N squeeze along the grasp line (y), no internal moments; object frame, per grasp.
  internal_setpoint_O:
    - [0.0, 200.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, -200.0, 0.0, 0.0, 0.0, 0.0]
  weighted_pinv_length_m: 1.0        # 1 m: Moore-Penrose in SI, as the paper
  force_limit: peak
  adaptation:
    law: gradient
    regressor: ideal
    gains: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
    # Paper eq. 37: 150 kg and an inertia with principal moments 14.79, 35.16, 56.05 kg m^2
    # (14.79 + 35.16 < 56.05: not realizable; it is projected before use).
    theta_initial: [150.0, 19.16, -6.08, 6.48, 35.03, 8.94, 51.81]
    mass_min_kg: 10.0
    mass_max_kg: 2000.0
