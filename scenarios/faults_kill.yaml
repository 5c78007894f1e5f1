# Node kill, for the multi-process run (scripts/coop run): the launcher kills
# position_controller at t = 1 s. The embedded simulation (scripts/coop sim) rejects this
# scenario with a ScenarioError: it has no processes to kill.
extends: paper
name: faults_kill
description: >-
  The paper scenario with the position controller process killed at 1 s (multi-process only).
duration_s: 3.0
faults:
  - kill: {node: position_controller, at_s: 1.0}
