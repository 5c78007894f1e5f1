"""``position_controller``: adaptive feedback-linearising object control (paper eq. 15-16, 22).

Step k needs ``/object/state`` of step k (its ``accel`` is the acceleration of step k-1) and,
from step 1 on, ``/object/contact_wrenches`` of step k-1 (one sample of F/T sensor delay). It
calls :meth:`PositionController.step` with ``previous = (state k-1, xdd k-1, F_e k-1)`` exactly
as the embedded simulation does, and publishes the motion part of the leg forces
``/position_controller/leg_forces`` (what the coordinator waits for), then its controller
state (which carries the estimate and the object wrench it asks for). The estimate, the desired
pose and the object wrench as standard types go out only while something subscribes (the
recorder writes them into the bag from the controller state).

Faults and monitors as the embedded loop (``coop_tools.sim``): a ``grasp_offset`` fault that
starts at step k replaces the controller's grasp model; the contact wrenches it uses are the
measured ones (:class:`~coop_stewart_sim.runtime.faults.MeasuredWrenches`: F/T noise and bias,
dropped and delayed messages). Its share of the monitors: ``tracking`` and ``non_finite`` of the
object state, the estimate, the motion part and the wrenches received (``/diagnostics`` status
``position_controller/object``); a stop ends the run before step k's motion part is published.

Parameters (besides the common ones): ``law`` (``paper`` or ``distributed``; empty = scenario).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from coop_stewart_sim.model.integrator import ObjectState as State
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import POSITION_CONTROLLER
from coop_stewart_sim.nodes.lockstep import LockstepNode, exit_process, main_of
from coop_stewart_sim.nodes.monitoring import DiagnosticsOutput
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.runtime.faults import MeasuredWrenches
from coop_stewart_sim.runtime.quiet import at_rest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped, PoseStamped, WrenchStamped
from numpy.typing import NDArray

from coop_stewart_control import build
from coop_stewart_control.core.quiet import PositionQuietStep
from coop_stewart_msgs.msg import ContactWrenches, ControllerState, LegForces, ObjectState
from coop_stewart_sim import build as plant_build
from coop_stewart_sim import topics as tp

__all__ = ["PositionControllerNode", "main"]


class PositionControllerNode(LockstepNode):
    def __init__(self, *, cli_args: list[str] | None = None) -> None:
        super().__init__(POSITION_CONTROLLER, POSITION_CONTROLLER, cli_args=cli_args)
        self.law = self.p["law"] or self.scn.control.law
        self.controller = build.position_controller(self.scn, self.law)
        frames = [tp.grasp_frame(p) for p in self.platforms]
        self.pub_forces = self.publisher(LegForces, tp.MOTION_FORCES)
        self.pub_state = self.publisher(ControllerState, tp.POSITION_STATE)
        # for people and tools, while someone subscribes (the bag gets them from the recorder)
        self.live_estimate = self.live(InertiaStamped, tp.ESTIMATE)
        self.live_desired = self.live(PoseStamped, tp.OBJECT_POSE_DESIRED)
        self.live_wrench = self.live(WrenchStamped, tp.OBJECT_WRENCH_COMMAND)
        self.inputs(
            {
                tp.OBJECT_STATE: (ObjectState, 0, _state_in),
                tp.OBJECT_CONTACT_WRENCHES: (
                    ContactWrenches,
                    1,
                    lambda m: cv.contact_wrenches_from_cdr(m, frames),
                ),
            }
        )
        self._previous_state: State | None = None
        self.schedule = fl.FaultSchedule(plant_build.faults(self.scn), self.dt)
        self.wrenches = MeasuredWrenches(
            self.schedule,
            [gp.R_OG for gp in plant_build.grasped_platforms(self.scn)],
            self.dt,
            platforms=self.platforms,
        )
        self.monitor_cfg = plant_build.monitor_config(self.scn)
        self.monitor_gate = mon.MonitorGate(self.monitor_cfg, [], self.steps)
        self.quiet = PositionQuietStep(self.controller, self.monitor_gate)
        # its state message's kernel too, now rather than at the first step: a dry message
        cv.position_state(
            0, self.dt, State.from_vector(at_rest()), np.zeros(3), np.eye(3), np.zeros(6),
            np.zeros(7), np.zeros(6),
        )  # fmt: skip
        self.diagnostics = DiagnosticsOutput(
            self.publisher(DiagnosticArray, tp.DIAGNOSTICS), POSITION_CONTROLLER, self.dt,
            self.steps,
        )  # fmt: skip

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        for f in build.start_grasp_offsets(self.scn, self.schedule, k, (self.controller,)):
            self.injected(k, f)
            self.quiet.refresh()
        state, xdd_prev = inputs[tp.OBJECT_STATE]
        F_recv = self.wrenches.receive(
            k, inputs.get(tp.OBJECT_CONTACT_WRENCHES), self._previous_state
        )
        previous = None
        if self._previous_state is not None and F_recv is not None:
            previous = (self._previous_state, xdd_prev, F_recv)
        q = self.quiet
        worst = q(k * self.dt, state, previous, F_recv, self.dt)
        if worst >= 0 and not self.monitor_gate.needs_report(k, worst):
            # quiet (core.quiet): the controller's step and its monitors in one call
            q.commit()
            self._previous_state = state
            ds = q.ds
            self._publish(k, state, ds[0:3], ds[9:18].reshape(3, 3), q.F, q.v_cmd, q.theta,
                          q.wrench)  # fmt: skip
            return
        out = self.controller.step(k * self.dt, state, previous=previous, dt=self.dt)
        self._previous_state = state
        des = out.desired
        worst = self.monitor_gate.position(state, out.theta_hat, out.F_motion, des.p, des.R, F_recv)
        report = self.monitor_gate.report(k, worst, lambda: mon.position_report(
            self.monitor_cfg, state, out.theta_hat, out.F_motion, des.p, des.R, F_recv
        ))  # fmt: skip
        if self.check(k, report, self.diagnostics):
            return
        self._publish(k, state, des.p, des.R, out.F_motion, out.v_cmd, out.theta_hat,
                      out.wrench_cmd)  # fmt: skip

    def _publish(
        self, k: int, state: State, p_d: Any, R_d: Any, F_motion: Any, v_cmd: Any, theta: Any,
        wrench: Any,
    ) -> None:  # fmt: skip
        """Step k's motion part (what the coordinator waits for), then the controller state;
        the live topics while someone subscribes."""
        dt = self.dt
        self.pub_forces.publish(cv.leg_forces(k, dt, tp.FRAME_WORLD, "motion", F_motion))
        self.sent()
        self.pub_state.publish(cv.position_state(k, dt, state, p_d, R_d, v_cmd, theta, wrench))
        self.live_estimate.publish(lambda: cv.inertia(k, dt, tp.FRAME_OBJECT, theta))
        self.live_desired.publish(lambda: cv.pose(k, dt, tp.FRAME_WORLD, p_d, R_d))
        self.live_wrench.publish(
            lambda: cv.wrench_in_frame(k, dt, tp.FRAME_OBJECT, wrench, state.R_WO)
        )
        if k == self.steps - 1:
            self.finish()


def _state_in(data: bytes) -> tuple[int, tuple[State, NDArray[Any]]]:
    k, state, accel_prev = cv.object_state_from_cdr(data)
    return k, (state, accel_prev)


def main(args: list[str] | None = None) -> int:
    return main_of(PositionControllerNode, POSITION_CONTROLLER, args)


if __name__ == "__main__":
    exit_process(main())
