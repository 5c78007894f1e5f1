# Gain study: the position controller's error-dynamics gain lambda (s + lambda)^2 against the
# internal-force integral gain K_f, 5 x 5, for the paper's law and the distributed law.
# Run: scripts/coop sweep studies/gains.yaml   (-> runs/sweep-gains/: table, figures, report)
name: gains
description: >-
  lambda x K_f (5 x 5) on the reference scenario, both control laws: tracking error, internal
  wrench, mass estimate and leg forces over the last 5 s of an 8 s run.
base: paper
laws: [paper, distributed]
duration_s: 8.0
grid:
  control.lambda_rad_s: [4.0, 7.0, 10.0, 14.0, 20.0]
  control.internal_gain_K_f: [5.0, 10.0, 20.0, 40.0, 80.0]
metrics:
  - tracking.pos_err_rms_last5s_m
  - tracking.ori_err_rms_last5s_rad
  - internal_wrench.force_max_last5s_N
  - internal_wrench.error_force_max_last5s_N
  - estimate.mass_err_final_rel
  - legs.force_abs_max_N
