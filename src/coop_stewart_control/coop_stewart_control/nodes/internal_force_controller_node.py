"""``internal_force_controller``: integral internal-force control in null(G) (paper eq. 32).

Step k needs ``/object/state`` of step k and, from step 1 on, ``/object/contact_wrenches`` of
step k-1 (the F/T sensors' one-sample delay). It calls :meth:`InternalForceController.step` and
publishes the internal part of the leg forces ``/internal_force_controller/leg_forces`` (what
the coordinator waits for), then its controller state (reference P F_int_d, measured P F_e,
output, world).
"""

from __future__ import annotations

import sys
from typing import Any

from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import INTERNAL_FORCE_CONTROLLER
from coop_stewart_sim.nodes.lockstep import LockstepNode, main_of

from coop_stewart_control import build
from coop_stewart_msgs.msg import ContactWrenches, ControllerState, LegForces, ObjectState
from coop_stewart_sim import topics as tp

__all__ = ["InternalForceControllerNode", "main"]


class InternalForceControllerNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__(INTERNAL_FORCE_CONTROLLER, INTERNAL_FORCE_CONTROLLER)
        self.controller = build.internal_force_controller(self.scn)
        frames = [tp.grasp_frame(p) for p in self.platforms]
        self.pub_forces = self.publisher(LegForces, tp.INTERNAL_FORCES)
        self.pub_state = self.publisher(ControllerState, tp.INTERNAL_STATE)
        self.inputs(
            {
                tp.OBJECT_STATE: (ObjectState, 0, lambda m: cv.object_state_from_msg(m)[:2]),
                tp.OBJECT_CONTACT_WRENCHES: (
                    ContactWrenches,
                    1,
                    lambda m: cv.contact_wrenches_from_msg(m, frames),
                ),
            }
        )

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        F_e_prev = inputs.get(tp.OBJECT_CONTACT_WRENCHES)  # None at step 0
        out = self.controller.step(inputs[tp.OBJECT_STATE], F_e_prev, self.dt)
        dt = self.dt
        self.pub_forces.publish(cv.leg_forces(k, dt, tp.FRAME_WORLD, "internal", out.F_internal))
        self.sent()
        self.pub_state.publish(
            cv.internal_state(k, dt, self.platforms, out.reference_W, out.measured_W, out.output_W)
        )
        if k == self.steps - 1:
            self.finish()


def main(args: list[str] | None = None) -> int:
    return main_of(InternalForceControllerNode, INTERNAL_FORCE_CONTROLLER, args)


if __name__ == "__main__":
    sys.exit(main())
