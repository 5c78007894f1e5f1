# Robustness study: 200 Monte Carlo cases of the reference scenario with the paper's law.
# Each case draws, from its own seeded stream:
#   - payload: the true object's mass AND inertia scaled by one factor in [0.8, 1.2] (+-20 %;
#     the controller's initial estimate is unchanged, so the adaptation has more or less to do);
#   - grasp1, grasp2: the controllers' grasp point of each platform off by a vector drawn
#     uniformly in a ball of 2 cm (the plant keeps the true grasp; see faults.grasp_offset);
#   - ft_noise: F/T sensor noise on both grasps, std = factor in [0, 1] x (10 N, 1 N m) per axis,
#     with its own noise seed (ft_seed).
# Run: scripts/coop sweep studies/robustness.yaml   (-> runs/sweep-robustness/)
name: robustness
description: >-
  200 Monte Carlo cases: payload mass and inertia +-20 %, grasp offsets up to 2 cm on both
  platforms, F/T noise up to 10 N / 1 N m (std), 1.5 s each, the paper's law.
base: paper
laws: [paper]
duration_s: 1.5
overrides:
  faults:
    - grasp_offset: {platform: platform1, offset_O_m: [0.0, 0.0, 0.0]}
    - grasp_offset: {platform: platform2, offset_O_m: [0.0, 0.0, 0.0]}
    - ft_sensor: {noise_std: [10.0, 10.0, 10.0, 1.0, 1.0, 1.0], seed: 0}
monte_carlo:
  cases: 200
  seed: 2026
  draws:
    payload: {keys: [object.mass_kg, object.inertia_O_kg_m2], scale_uniform: [0.8, 1.2]}
    grasp1: {keys: [faults.0.grasp_offset.offset_O_m], ball: 0.02}
    grasp2: {keys: [faults.1.grasp_offset.offset_O_m], ball: 0.02}
    ft_noise: {keys: [faults.2.ft_sensor.noise_std], scale_uniform: [0.0, 1.0]}
    ft_seed: {keys: [faults.2.ft_sensor.seed], integers: [0, 1000000000]}
metrics:
  - tracking.pos_err_final_m
  - tracking.pos_err_rms_last5s_m
  - tracking.ori_err_final_rad
  - internal_wrench.force_max_last5s_N
  - internal_wrench.error_force_max_last5s_N
  - estimate.mass_err_final_rel
  - legs.force_abs_max_N
  - legs.stroke_margin_min_m
