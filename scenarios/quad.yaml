# Four hexapods under a 6.5 m slab (400 kg), 2 m apart: grasp map 6 x 24, internal subspace 18.
extends: paper
name: quad
description: >-
  Four platforms 2 m apart carry a 400 kg, 6.5 m long slab along the paper's path.
object:
  mass_kg: 400.0
  # uniform slab 0.995 x 6.5 x 0.173 m
  inertia_O_kg_m2: [[1409.3, 0.0, 0.0], [0.0, 34.0, 0.0], [0.0, 0.0, 1441.4]]
platforms:
  - {name: platform1, base_center_W_m: [0.0, -3.0, -1.39], grasp_O_m: [0.0, -3.0, -0.10]}
  - {name: platform2, base_center_W_m: [0.0, -1.0, -1.39], grasp_O_m: [0.0, -1.0, -0.10]}
  - {name: platform3, base_center_W_m: [0.0, 1.0, -1.39], grasp_O_m: [0.0, 1.0, -0.10]}
  - {name: platform4, base_center_W_m: [0.0, 3.0, -1.39], grasp_O_m: [0.0, 3.0, -0.10]}
control:
  internal_setpoint_O:
    - [0.0, 200.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, -200.0, 0.0, 0.0, 0.0, 0.0]
  adaptation:
    theta_initial: [300.0, 1100.0, 0.0, 0.0, 30.0, 0.0, 1100.0]
