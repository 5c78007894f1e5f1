"""``coordinator``: sums the motion and internal parts, applies the actuator limits, and splits
the 6N leg forces into one command per platform.

Step k needs ``/position_controller/leg_forces`` and ``/internal_force_controller/leg_forces``
of step k (the step gate watches that both arrive, in order, before the deadline). It calls
:meth:`Coordinator.step` and publishes ``/<p>/command`` for every platform (what the platforms
wait for, base frame); the stacked applied forces ``/coordinator/leg_forces`` (world) only while
something subscribes (the recorder writes them into the bag from the commands).

Its share of the runtime monitors is ``actuator_force`` (the demand ``F_motion + F_internal``
against the peak rating, the command against the continuous one), one ``/diagnostics`` status
per platform. A stop (its own monitor's) goes through
:class:`~coop_stewart_sim.runtime.monitors.SafeHold`: the command of step k is not sent, the last
safe one (step k-1, which the platforms applied) stays the last command of the run, and the run
ends with ``RunStatus STOPPED`` and the monitor's message.
"""

from __future__ import annotations

import sys
from typing import Any

from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import COORDINATOR
from coop_stewart_sim.nodes.lockstep import LockstepNode, exit_process, main_of
from coop_stewart_sim.nodes.monitoring import DiagnosticsOutput
from coop_stewart_sim.runtime import monitors as mon
from diagnostic_msgs.msg import DiagnosticArray

from coop_stewart_control import build
from coop_stewart_control.core.quiet import CoordinatorQuietStep
from coop_stewart_msgs.msg import LegForces
from coop_stewart_sim import build as plant_build
from coop_stewart_sim import topics as tp

__all__ = ["CoordinatorNode", "main"]


class CoordinatorNode(LockstepNode):
    def __init__(self, *, cli_args: list[str] | None = None) -> None:
        super().__init__(COORDINATOR, COORDINATOR, cli_args=cli_args)
        self.coordinator = build.coordinator(self.scn)
        n = 6 * len(self.platforms)
        self.pub_commands = [
            self.publisher(LegForces, tp.platform_topic(p, "command")) for p in self.platforms
        ]
        self.live_stacked = self.live(LegForces, tp.COMMAND_FORCES)
        self.base_frames = [tp.base_frame(p) for p in self.platforms]
        self.monitor_cfg = plant_build.monitor_config(self.scn)
        self.models = [gp.model for gp in plant_build.grasped_platforms(self.scn)]
        self.monitor_gate = mon.MonitorGate(self.monitor_cfg, self.models, self.steps)
        self.hold = mon.SafeHold()
        self.quiet = CoordinatorQuietStep(self.coordinator, self.monitor_gate)
        self.diagnostics = DiagnosticsOutput(
            self.publisher(DiagnosticArray, tp.DIAGNOSTICS), COORDINATOR, self.dt, self.steps
        )

        def parts(topic: str, part: str) -> Any:
            return (
                LegForces,
                0,
                lambda m: cv.leg_forces_from_cdr(m, topic, part=part, frame=tp.FRAME_WORLD, size=n)[
                    :2
                ],
            )

        self.inputs(
            {
                tp.MOTION_FORCES: parts(tp.MOTION_FORCES, "motion"),
                tp.INTERNAL_FORCES: parts(tp.INTERNAL_FORCES, "internal"),
            }
        )

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        F_motion, F_internal = inputs[tp.MOTION_FORCES], inputs[tp.INTERNAL_FORCES]
        q = self.quiet
        worst = q(F_motion, F_internal)
        if worst >= 0 and not self.monitor_gate.needs_report(k, worst):
            # quiet (core.quiet): the command and the monitors in one call
            self.hold.update(q.F_command, mon.QUIET)
            self._publish(k, q.F_command, q.saturated)
            return
        out = self.coordinator.step(F_motion, F_internal)
        worst = self.monitor_gate.coordinator(F_motion, F_internal, out.F_command)
        report = self.monitor_gate.report(k, worst, lambda: mon.coordinator_report(
            self.monitor_cfg, self.platforms, self.models, F_motion, F_internal, out.per_platform
        ))  # fmt: skip
        self.hold.update(out.F_command, report)
        if self.check(k, report, self.diagnostics):
            held = (
                "none (stopped at the first step)"
                if self.hold.last_safe is None
                else (f"the command of step {k - 1}")
            )
            print(f"coop {self.label}: holding the last safe command: {held}", file=sys.stderr,
                  flush=True)  # fmt: skip
            return
        self._publish(k, out.F_command, out.saturated)

    def _publish(self, k: int, F_command: Any, saturated: Any) -> None:
        """Step k's command of each platform (what the platforms wait for); the stacked
        command while someone subscribes."""
        dt = self.dt
        for i, pub in enumerate(self.pub_commands):
            sl = slice(6 * i, 6 * i + 6)
            pub.publish(
                cv.leg_forces(k, dt, self.base_frames[i], "command", F_command[sl], saturated[sl])
            )
        self.sent()
        self.live_stacked.publish(
            lambda: cv.leg_forces(k, dt, tp.FRAME_WORLD, "command", F_command, saturated)
        )
        if k == self.steps - 1:
            self.finish()


def main(args: list[str] | None = None) -> int:
    return main_of(CoordinatorNode, COORDINATOR, args)


if __name__ == "__main__":
    exit_process(main())
