"""``position_controller``: adaptive feedback-linearising object control (paper eq. 15-16, 22).

Step k needs ``/object/state`` of step k (its ``accel`` is the acceleration of step k-1) and,
from step 1 on, ``/object/contact_wrenches`` of step k-1 (one sample of F/T sensor delay). It
calls :meth:`PositionController.step` with ``previous = (state k-1, xdd k-1, F_e k-1)`` exactly
as the embedded simulation does, and publishes the motion part of the leg forces
``/position_controller/leg_forces`` (what the coordinator waits for), then the estimate, the
controller state, the desired pose and the object wrench it asks for.

Parameters (besides the common ones): ``law`` (``paper`` or ``distributed``; empty = scenario).
"""

from __future__ import annotations

import sys
from typing import Any

from coop_stewart_sim.model.integrator import ObjectState as State
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import POSITION_CONTROLLER
from coop_stewart_sim.nodes.lockstep import LockstepNode, main_of
from geometry_msgs.msg import InertiaStamped, PoseStamped, WrenchStamped
from numpy.typing import NDArray

from coop_stewart_control import build
from coop_stewart_msgs.msg import ContactWrenches, ControllerState, LegForces, ObjectState
from coop_stewart_sim import topics as tp

__all__ = ["PositionControllerNode", "main"]


class PositionControllerNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__(POSITION_CONTROLLER, POSITION_CONTROLLER)
        self.law = self.p["law"] or self.scn.control.law
        self.controller = build.position_controller(self.scn, self.law)
        frames = [tp.grasp_frame(p) for p in self.platforms]
        self.pub_forces = self.publisher(LegForces, tp.MOTION_FORCES)
        self.pub_estimate = self.publisher(InertiaStamped, tp.ESTIMATE)
        self.pub_state = self.publisher(ControllerState, tp.POSITION_STATE)
        self.pub_desired = self.publisher(PoseStamped, tp.OBJECT_POSE_DESIRED)
        self.pub_wrench = self.publisher(WrenchStamped, tp.OBJECT_WRENCH_COMMAND)
        self.inputs(
            {
                tp.OBJECT_STATE: (ObjectState, 0, _state_in),
                tp.OBJECT_CONTACT_WRENCHES: (
                    ContactWrenches,
                    1,
                    lambda m: cv.contact_wrenches_from_msg(m, frames),
                ),
            }
        )
        self._previous_state: State | None = None

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        state, xdd_prev = inputs[tp.OBJECT_STATE]
        previous = None
        if k > 0:
            assert self._previous_state is not None
            previous = (self._previous_state, xdd_prev, inputs[tp.OBJECT_CONTACT_WRENCHES])
        out = self.controller.step(k * self.dt, state, previous=previous, dt=self.dt)
        self._previous_state = state
        dt = self.dt
        self.pub_forces.publish(cv.leg_forces(k, dt, tp.FRAME_WORLD, "motion", out.F_motion))
        self.sent()
        self.pub_estimate.publish(cv.inertia(k, dt, tp.FRAME_OBJECT, out.theta_hat))
        des = out.desired
        self.pub_state.publish(cv.position_state(k, dt, state, des.p, des.R, out.v_cmd))
        self.pub_desired.publish(cv.pose(k, dt, tp.FRAME_WORLD, des.p, des.R))
        self.pub_wrench.publish(
            cv.wrench_in_frame(k, dt, tp.FRAME_OBJECT, out.wrench_cmd, state.R_WO)
        )
        if k == self.steps - 1:
            self.finish()


def _state_in(msg: ObjectState) -> tuple[int, tuple[State, NDArray[Any]]]:
    k, state, accel_prev = cv.object_state_from_msg(msg)
    return k, (state, accel_prev)


def main(args: list[str] | None = None) -> int:
    return main_of(PositionControllerNode, POSITION_CONTROLLER, args)


if __name__ == "__main__":
    sys.exit(main())
