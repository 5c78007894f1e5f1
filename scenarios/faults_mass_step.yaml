# Payload mass step: 40 kg are added to the 200 kg slab at t = 0.5 s (the inertia is kept). The
# controllers are not told; the paper's gradient law (gamma = 0.05, mass time constant about
# 1 / (0.05 g^2) = 0.2 s) brings the estimate back within 1 % in about 1 s.
# tests/unit/test_faults.py::test_mass_step_is_recovered_by_adaptation runs it.
extends: paper
name: faults_mass_step
description: >-
  The paper scenario with exact initial parameters and a +40 kg payload step at 0.5 s.
duration_s: 4.0
control:
  adaptation:
    theta_initial: [200.0, 38.0, 0.0, 0.0, 17.0, 0.0, 54.0]
faults:
  - payload: {at_s: 0.5, mass_kg: 240.0}
