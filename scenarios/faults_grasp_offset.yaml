# Grasp offset error: the controllers believe platform1 grasps the object 5 cm further along x
# than it does (the plant keeps the true grasp). Distributed law with exact object parameters,
# where the internal error is zero without the fault: tracking stays bounded, the internal
# wrench error becomes non-zero and the internal_error monitor (tight bound) reports it.
# tests/unit/test_faults.py::test_grasp_offset_error_is_bounded_and_reported runs it.
extends: paper
name: faults_grasp_offset
description: >-
  Distributed law, exact parameters, controllers' platform1 grasp off by 5 cm along x.
duration_s: 2.0
# No initial rotation offset: while the object turns, the one-sample delay of the F/T
# measurement shows as an internal error of order 1e-6 N; without it the healthy run's internal
# error is round-off (1e-13 N), which is what the fault is compared against.
initial:
  rotation_offset_W_rad: [0.0, 0.0, 0.0]
control:
  law: distributed
  adaptation:
    law: none
    theta_initial: [200.0, 38.0, 0.0, 0.0, 17.0, 0.0, 54.0]
monitors:
  internal_error: {force_max_N: 1.0, moment_max_Nm: 1.0, warn_fraction: 0.001, reaction: flag}
faults:
  - grasp_offset: {platform: platform1, offset_O_m: [0.05, 0.0, 0.0]}
