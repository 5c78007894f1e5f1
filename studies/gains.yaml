# Gain study: the position controller's error-dynamics gain lambda (s + lambda)^2 against the
# internal-force integral gain K_f, 5 x 5, for the paper's law and the distributed law.
# Run: scripts/coop sweep studies/gains.yaml   (-> runs/sweep-gains/: table, figures, report)
name: gains
description: >-
  lambda x K_f (5 x 5) around the paper's values (lambda 5, K_f 8) on the reference scenario,
  both control laws: tracking error, internal wrench, mass estimate and leg forces over the
  last 5 s of a 6 s run.
base: paper
laws: [paper, distributed]
duration_s: 6.0
grid:
  control.lambda_rad_s: [2.5, 3.5, 5.0, 7.0, 10.0]
  control.internal_gain_K_f: [2.0, 4.0, 8.0, 16.0, 32.0]
metrics:
  - tracking.pos_err_rms_last5s_m
  - tracking.ori_err_rms_last5s_rad
  - internal_wrench.force_max_last5s_N
  - internal_wrench.error_force_max_last5s_N
  - estimate.mass_err_final_rel
  - legs.force_abs_max_N
