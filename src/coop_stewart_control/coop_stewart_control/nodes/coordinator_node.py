"""``coordinator``: sums the motion and internal parts, applies the actuator limits, and splits
the 6N leg forces into one command per platform.

Step k needs ``/position_controller/leg_forces`` and ``/internal_force_controller/leg_forces``
of step k (the step gate watches that both arrive, in order, before the deadline). It calls
:meth:`Coordinator.step` and publishes ``/<p>/command`` for every platform (what the platforms
wait for, base frame), then the stacked applied forces ``/coordinator/leg_forces`` (world).
"""

from __future__ import annotations

import sys
from typing import Any

from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import COORDINATOR
from coop_stewart_sim.nodes.lockstep import LockstepNode, main_of

from coop_stewart_control import build
from coop_stewart_msgs.msg import LegForces
from coop_stewart_sim import topics as tp

__all__ = ["CoordinatorNode", "main"]


class CoordinatorNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__(COORDINATOR, COORDINATOR)
        self.coordinator = build.coordinator(self.scn)
        n = 6 * len(self.platforms)
        self.pub_commands = [
            self.publisher(LegForces, tp.platform_topic(p, "command")) for p in self.platforms
        ]
        self.pub_stacked = self.publisher(LegForces, tp.COMMAND_FORCES)
        self.base_frames = [tp.base_frame(p) for p in self.platforms]

        def parts(topic: str, part: str) -> Any:
            return (
                LegForces,
                0,
                lambda m: cv.leg_forces_from_msg(m, topic, part=part, frame=tp.FRAME_WORLD, size=n)[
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
        out = self.coordinator.step(inputs[tp.MOTION_FORCES], inputs[tp.INTERNAL_FORCES])
        dt = self.dt
        for i, pub in enumerate(self.pub_commands):
            sl = slice(6 * i, 6 * i + 6)
            pub.publish(
                cv.leg_forces(
                    k, dt, self.base_frames[i], "command", out.per_platform[i], out.saturated[sl]
                )
            )
        self.sent()
        self.pub_stacked.publish(
            cv.leg_forces(k, dt, tp.FRAME_WORLD, "command", out.F_command, out.saturated)
        )
        if k == self.steps - 1:
            self.finish()


def main(args: list[str] | None = None) -> int:
    return main_of(CoordinatorNode, COORDINATOR, args)


if __name__ == "__main__":
    sys.exit(main())
