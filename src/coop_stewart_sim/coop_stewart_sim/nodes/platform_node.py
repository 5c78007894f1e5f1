"""``platform<i>``: the plant of one Stewart platform (one process per platform of the scenario).

Step k: applies the scenario's actuator faults of this platform that start at step k (a stuck or
weakened leg, :meth:`PlatformPlant.set_actuator_fault`), takes ``/object/state`` (step k) and its
``/<p>/command`` (step k), calls :meth:`PlatformPlant.step`, runs its share of the runtime
monitors (stroke, joint cones, cond(H) at the pose; ``actuator_tracking``: applied vs commanded
force; ``actuator_force`` is the coordinator's, which has the demand), and publishes its
task-space contribution ``/<p>/contribution`` (what object_world waits for); ``/<p>/legs`` only
while something subscribes (the recorder writes it into the bag from the contribution).
A monitor's stop ends the run before the contribution of step k is published, as the embedded
simulation ends it before step k is integrated. ``/diagnostics``: one status for this platform
(see :class:`~coop_stewart_sim.nodes.monitoring.DiagnosticsOutput`).

A quiet step (no monitor of its share at ERROR, not a ``/diagnostics`` step, no degenerate
leg) is one compiled call (:class:`~coop_stewart_sim.runtime.quiet.PlatformQuietStep`: the
plant's step, the monitors' levels and the contribution's numbers); any other step goes on
with the checked one from the same work (``output_from``, the monitor report).

Parameters (besides the common ones): ``platform_index`` (1-based, scenario order).
"""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

import coop_stewart_sim.build as build
from coop_stewart_msgs.msg import LegForces, ObjectState, PlatformContribution
from coop_stewart_sim import topics as tp
from coop_stewart_sim.model.plant import output_from
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import PLATFORM_ROLE
from coop_stewart_sim.nodes.lockstep import LockstepNode, exit_process, main_of
from coop_stewart_sim.nodes.monitoring import DiagnosticsOutput
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.runtime.quiet import PlatformQuietStep

__all__ = ["PlatformNode", "main"]


class PlatformNode(LockstepNode):
    def __init__(self, *, cli_args: list[str] | None = None) -> None:
        super().__init__(PLATFORM_ROLE, "platform", cli_args=cli_args)
        index = int(self.p["platform_index"])
        if index > len(self.platforms):
            raise ValueError(
                f"platform_index: {index} > number of platforms {len(self.platforms)} "
                f"of scenario {self.scn.name}"
            )
        self.index = index
        self.label = self.platforms[index - 1]
        self.plant = build.plants(self.scn)[index - 1]
        self.schedule = fl.FaultSchedule(build.faults(self.scn), self.dt)
        self.monitor_cfg = mon.platform_config(build.monitor_config(self.scn))
        self.monitor_gate = mon.MonitorGate(self.monitor_cfg, [self.plant.gp.model], self.steps)
        self.quiet = PlatformQuietStep(self.plant, self.monitor_gate, 0)
        self.grasp_frame = tp.grasp_frame(self.label)
        self.base_frame = tp.base_frame(self.label)
        cmd = self.command_topic = tp.platform_topic(self.label, "command")
        self.pub_contribution = self.publisher(
            PlatformContribution, tp.platform_topic(self.label, "contribution")
        )
        self.live_legs = self.live(JointState, tp.platform_topic(self.label, "legs"))
        self.diagnostics = DiagnosticsOutput(
            self.publisher(DiagnosticArray, tp.DIAGNOSTICS), self.label, self.dt, self.steps
        )
        self.inputs(
            {
                tp.OBJECT_STATE: (ObjectState, 0, self._state_in),
                cmd: (LegForces, 0, self._command_in),
            }
        )

    @staticmethod
    def _state_in(data: bytes) -> tuple[int, Any]:
        k, state, _ = cv.object_state_from_cdr(data)
        return k, state

    def _command_in(self, data: bytes) -> tuple[int, Any]:
        k, F, _sat = cv.leg_forces_from_cdr(
            data, self.command_topic, part="command", frame=self.base_frame, size=6
        )
        return k, F

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        for f in self.schedule.start_actuator_faults(k, self.label, self.plant):
            self.injected(k, f)
        state = inputs[tp.OBJECT_STATE]
        applied, command = self.plant.actuate(inputs[self.command_topic])
        worst = self.quiet(state.x, applied, command)
        if worst >= 0 and not self.monitor_gate.needs_report(k, worst):
            # quiet (runtime.quiet): the plant's step and the contribution's numbers in one call
            values = self.quiet.values
            self.pub_contribution.publish(
                cv.contribution_of_values(k, self.dt, self.grasp_frame, self.index, values)
            )
            self.sent()
            self._publish_legs(k, values[42:48], values[48:54], applied)
            if k == self.steps - 1:
                self.finish()
            return
        # the checked step from the same work (raises for a degenerate leg)
        out = output_from(self.quiet.take_work(), applied, command, self.plant.gp.model)
        report = self.monitor_gate.report(
            k,
            worst,
            lambda: mon.platform_report(self.monitor_cfg, self.label, self.plant.gp.model, out),
        )
        if self.check(k, report, self.diagnostics):
            return
        lengths = out.kinematics.lengths
        self.pub_contribution.publish(
            cv.contribution(
                k,
                self.dt,
                self.grasp_frame,
                self.index,
                out.contribution,
                lengths,
                out.leg_velocity,
                out.leg_force,
                out.cond_H,
            )
        )
        self.sent()
        self._publish_legs(k, lengths, out.leg_velocity, out.leg_force)
        if k == self.steps - 1:
            self.finish()

    def _publish_legs(self, k: int, lengths: Any, velocities: Any, forces: Any) -> None:
        """Live: ``/<p>/legs`` of step k."""
        self.live_legs.publish(
            lambda: cv.joint_state(k, self.dt, self.base_frame, lengths, velocities, forces)
        )


def main(args: list[str] | None = None) -> int:
    return main_of(PlatformNode, "platform", args)


if __name__ == "__main__":
    exit_process(main())
