# Three hexapods under a long part (4.5 m slab, 300 kg): the grasp map is 6 x 18 and the
# internal subspace has dimension 12. Same hexapod geometry as the paper scenario.
extends: paper
name: tri
description: >-
  Three platforms 2 m apart carry a 300 kg, 4.5 m long slab along the paper's path.
object:
  mass_kg: 300.0
  # uniform slab 0.995 x 4.5 x 0.173 m
  inertia_O_kg_m2: [[507.0, 0.0, 0.0], [0.0, 25.5, 0.0], [0.0, 0.0, 531.0]]
platforms:
  - name: platform1
    base_center_W_m: [0.0, -2.0, -1.39]
    grasp_O_m: [0.0, -2.0, -0.10]
  - name: platform2
    base_center_W_m: [0.0, 0.0, -1.39]
    grasp_O_m: [0.0, 0.0, -0.10]
  - name: platform3
    base_center_W_m: [0.0, 2.0, -1.39]
    grasp_O_m: [0.0, 2.0, -0.10]
control:
  # 200 N squeeze between the outer grasps, nothing at the middle one.
  internal_setpoint_O:
    - [0.0, 200.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, -200.0, 0.0, 0.0, 0.0, 0.0]
  adaptation:
    theta_initial: [220.0, 400.0, 0.0, 0.0, 20.0, 0.0, 430.0]
