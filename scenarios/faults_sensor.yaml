# F/T sensor faults and message faults on the contact wrenches the controllers receive (never on
# the plant): noise and a bias on both grasp sensors from 0.2 s, 5 contact-wrench messages
# dropped at 0.5 s (the controllers reuse the last one), a 3-step delay from 0.8 s to 1.2 s.
# The run finishes; tracking stays within a few mm.
# tests/unit/test_faults.py::test_sensor_and_message_faults_keep_the_run_bounded runs it.
extends: paper
name: faults_sensor
description: >-
  The paper scenario with F/T noise and bias, dropped and delayed contact-wrench messages.
duration_s: 2.0
faults:
  - ft_sensor: {at_s: 0.2, noise_std: [5.0, 5.0, 5.0, 1.0, 1.0, 1.0],
                bias: [10.0, 0.0, 0.0, 0.0, 0.0, 2.0], seed: 7}
  - drop: {at_s: 0.5, steps: 5}
  - delay: {at_s: 0.8, steps: 3, duration_s: 0.4}
