# Reference scenario: the paper's section IV experiment (Jafari & Alasty), value by value as listed
# in shared/PHYSICS.md section 7, with the corrected physics and the reference geometry of
# PHYSICS.md section 5 (the paper does not state a geometry).
#
# Each value is marked [paper] (stated in the paper, equation number given) or [ours] (the paper
# does not state it; our choice, PHYSICS.md section 7 "not stated"). Change the [paper] values
# only in another scenario that says so (`extends: paper`); tests/unit/test_scenario.py compares
# this file with the paper item by item.
name: paper
description: >-
  The paper's section IV experiment: two hexapods rigidly holding a 200 kg slab move it along
  x = 0.5 sin t, y = 0.5 cos t, z = 1 + 0.5 sin(t/2) with R_d = I; adaptive feedback
  linearisation (lambda 5, gamma 0.05, initial estimate 195 kg) plus internal-force control
  (K_f 8) towards a zero internal wrench; 20 s at 1 kHz.
duration_s: 20.0            # [ours] at least one period of z_d (4 pi s = 12.57 s)
gravity_W_m_s2: [0.0, 0.0, -9.81]

object:
  # [paper, eq. 36] true object: 200 kg, diag(38, 17, 54) kg m^2 (body frame, about the CoM):
  # a uniform slab 0.995 x 1.50 x 0.173 m, long along y (PHYSICS.md finding L).
  mass_kg: 200.0
  inertia_O_kg_m2: [[38.0, 0.0, 0.0], [0.0, 17.0, 0.0], [0.0, 0.0, 54.0]]

# [ours] geometry, masses and limits of PHYSICS.md section 5 (the paper states none; all platform
# and leg parameters are known to the controllers, as in the paper).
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

# [paper, eq. 38] desired object CoM path (world, m, t in s); Euler angles zero (R_d = I).
# Each axis is offset + sum amplitude sin(omega t + phase): y = 0.5 cos t = 0.5 sin(t + pi/2).
path:
  x: {offset: 0.0, terms: [{amplitude: 0.5, omega_rad_s: 1.0}]}
  y: {offset: 0.0, terms: [{amplitude: 0.5, omega_rad_s: 1.0, phase_rad: 1.5707963267948966}]}
  z: {offset: 1.0, terms: [{amplitude: 0.5, omega_rad_s: 0.5}]}

# [ours] the paper does not state the initial state. The object starts on the path moving with
# the path's velocity at t = 0 (velocity: path), offset by +10 mm in x, -20 mm in z and 1 deg
# about x, so that the convergence is visible (paper Figs. 2-5). Starting at rest on a path whose
# velocity at t = 0 is 0.5 m/s would ask one leg for about 2.9 kN at t = 0 (above the 2 kN rating).
initial:
  velocity: path
  position_offset_W_m: [0.01, 0.0, -0.02]
  rotation_offset_W_rad: [0.017453292519943295, 0.0, 0.0]   # 1 deg about world x

control:
  law: paper                          # [paper] eq. 15 + 32 (the distributed law is ours)
  rate_hz: 1000.0                     # [ours] the paper does not state the control rate
  lambda_rad_s: 5.0                   # [paper, eq. 16] error dynamics (s + lambda)^2
  internal_gain_K_f: 8.0              # [paper, eq. 32] 1/s, integral internal-force gain
  # [paper] desired internal wrench: zero at each grasp (object frame, [f (N); tau (N m)]).
  internal_setpoint_O:
    - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  weighted_pinv_length_m: 1.0         # [ours] 1 m: Moore-Penrose in SI, as the paper (finding F)
  force_limit: peak                   # [ours] clip at the 3 kN peak rating
  adaptation:
    law: gradient                     # [paper, eq. 22]
    regressor: ideal                  # [ours] the plant's acceleration (simulation)
    # [paper, eq. 22] gamma = 0.05 for all 7 parameters [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz].
    gains: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # [paper, eq. 37] 195 kg and I = [[35, -2, 1], [-2, 15, 0.5], [1, 0.5, 56]] kg m^2
    # (principal moments 14.79 + 35.16 < 56.05: not realizable, finding K; projected before use,
    # raw and projected both reported).
    theta_initial: [195.0, 35.0, -2.0, 1.0, 15.0, 0.5, 56.0]
    mass_min_kg: 10.0                 # [ours] projection bounds
    mass_max_kg: 2000.0
