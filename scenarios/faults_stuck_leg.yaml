# Leg 3 of platform1 sticks at t = 0.3 s: it keeps applying the force it had. The coordinator's
# command goes on changing, so applied and commanded force part; the actuator_tracking monitor
# (tolerance 10 N, reaction stop) ends the run with state STOPPED some 30 ms later.
# tests/unit/test_faults.py::test_stuck_leg_is_caught_and_stops_the_run runs it.
extends: paper
name: faults_stuck_leg
description: >-
  The paper scenario with platform1's leg 3 actuator stuck from 0.3 s; the monitors stop it.
duration_s: 2.0
monitors:
  actuator_tracking: {tolerance_N: 10.0, reaction: stop}
faults:
  - actuator: {at_s: 0.3, platform: platform1, leg: 3, mode: stuck}
