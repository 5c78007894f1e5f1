"""``internal_force_controller``: integral internal-force control in null(G) (paper eq. 32).

Step k needs ``/object/state`` of step k and, from step 1 on, ``/object/contact_wrenches`` of
step k-1 (the F/T sensors' one-sample delay). It calls :meth:`InternalForceController.step` and
publishes the internal part of the leg forces ``/internal_force_controller/leg_forces`` (what
the coordinator waits for), then its controller state (reference P F_int_d, measured P F_e,
output, world).

Faults and monitors as the embedded loop (``coop_tools.sim``): a ``grasp_offset`` fault that
starts at step k replaces the controller's grasp model; the contact wrenches it uses are the
measured ones (:class:`~coop_stewart_sim.runtime.faults.MeasuredWrenches`), so the state's
``feedback`` is ``P`` times the measured, not the true, wrenches. Its share of the monitors:
``internal_wrench`` and ``internal_error`` per grasp and ``non_finite`` of its output (one
``/diagnostics`` status per platform); a stop ends the run before step k's internal part is
published.
"""

from __future__ import annotations

from typing import Any

from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import INTERNAL_FORCE_CONTROLLER
from coop_stewart_sim.nodes.lockstep import LockstepNode, exit_process, main_of
from coop_stewart_sim.nodes.monitoring import DiagnosticsOutput
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.runtime.faults import MeasuredWrenches
from diagnostic_msgs.msg import DiagnosticArray

from coop_stewart_control import build
from coop_stewart_control.core.quiet import InternalQuietStep
from coop_stewart_msgs.msg import ContactWrenches, ControllerState, LegForces, ObjectState
from coop_stewart_sim import build as plant_build
from coop_stewart_sim import topics as tp

__all__ = ["InternalForceControllerNode", "main"]


class InternalForceControllerNode(LockstepNode):
    def __init__(self, *, cli_args: list[str] | None = None) -> None:
        super().__init__(INTERNAL_FORCE_CONTROLLER, INTERNAL_FORCE_CONTROLLER, cli_args=cli_args)
        self.controller = build.internal_force_controller(self.scn)
        frames = [tp.grasp_frame(p) for p in self.platforms]
        self.pub_forces = self.publisher(LegForces, tp.INTERNAL_FORCES)
        self.pub_state = self.publisher(ControllerState, tp.INTERNAL_STATE)
        gps = plant_build.grasped_platforms(self.scn)
        self.schedule = fl.FaultSchedule(plant_build.faults(self.scn), self.dt)
        self.wrenches = MeasuredWrenches(
            self.schedule, [gp.R_OG for gp in gps], self.dt, platforms=self.platforms
        )
        self.monitor_cfg = plant_build.monitor_config(self.scn)
        # Names and models only: the internal-wrench monitors need the platform names.
        self.signals = [mon.PlatformSignals(name=p, model=gp.model)
                        for p, gp in zip(self.platforms, gps, strict=True)]  # fmt: skip
        self.monitor_gate = mon.MonitorGate(self.monitor_cfg, [gp.model for gp in gps], self.steps)
        self.quiet = InternalQuietStep(self.controller, self.monitor_gate)
        self.diagnostics = DiagnosticsOutput(
            self.publisher(DiagnosticArray, tp.DIAGNOSTICS), INTERNAL_FORCE_CONTROLLER, self.dt,
            self.steps,
        )  # fmt: skip
        self._previous_state: Any = None
        self.inputs(
            {
                tp.OBJECT_STATE: (ObjectState, 0, lambda m: cv.object_state_from_cdr(m)[:2]),
                tp.OBJECT_CONTACT_WRENCHES: (
                    ContactWrenches,
                    1,
                    lambda m: cv.contact_wrenches_from_cdr(m, frames),
                ),
            }
        )

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        for f in build.start_grasp_offsets(self.scn, self.schedule, k, (self.controller,)):
            self.injected(k, f)
            self.quiet.refresh()
        state = inputs[tp.OBJECT_STATE]
        F_recv = self.wrenches.receive(
            k, inputs.get(tp.OBJECT_CONTACT_WRENCHES), self._previous_state
        )  # None at step 0
        self._previous_state = state
        received = F_recv is not None
        q = self.quiet
        worst = q(state, F_recv, self.dt)
        if worst >= 0 and not self.monitor_gate.needs_report(k, worst):
            # quiet (core.quiet): the controller's step and its monitors in one call
            q.commit()
            self._publish(k, q.F, q.reference_W, q.measured_W, q.output_W)
            return
        out = self.controller.step(state, F_recv, self.dt)
        worst = self.monitor_gate.internal(
            out.F_internal, out.measured_W, out.reference_W, received
        )
        report = self.monitor_gate.report(k, worst, lambda: mon.internal_report(
            self.monitor_cfg, self.signals, out.F_internal, out.measured_W, out.reference_W,
            received,
        ))  # fmt: skip
        if self.check(k, report, self.diagnostics):
            return
        self._publish(k, out.F_internal, out.reference_W, out.measured_W, out.output_W)

    def _publish(self, k: int, F: Any, reference: Any, measured: Any, output: Any) -> None:
        """Step k's internal part (what the coordinator waits for), then the controller
        state."""
        dt = self.dt
        self.pub_forces.publish(cv.leg_forces(k, dt, tp.FRAME_WORLD, "internal", F))
        self.sent()
        self.pub_state.publish(
            cv.internal_state(k, dt, self.platforms, reference, measured, output)
        )
        if k == self.steps - 1:
            self.finish()


def main(args: list[str] | None = None) -> int:
    return main_of(InternalForceControllerNode, INTERNAL_FORCE_CONTROLLER, args)


if __name__ == "__main__":
    exit_process(main())
