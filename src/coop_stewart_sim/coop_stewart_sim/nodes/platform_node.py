"""``platform<i>``: the plant of one Stewart platform (one process per platform of the scenario).

Step k: takes ``/object/state`` (step k) and its ``/<p>/command`` (step k), calls
:meth:`PlatformPlant.step`, and publishes its task-space contribution ``/<p>/contribution``
(what object_world waits for), then ``/<p>/legs`` and, every
:data:`~coop_stewart_sim.nodes.convert.DIAGNOSTICS_PERIOD_STEPS` steps and at the last one,
its workspace status on ``/diagnostics``.

Parameters (besides the common ones): ``platform_index`` (1-based, scenario order).
"""

from __future__ import annotations

import sys
from typing import Any

import coop_stewart_control.build as build
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from coop_stewart_msgs.msg import LegForces, ObjectState, PlatformContribution
from coop_stewart_sim import topics as tp
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import PLATFORM_ROLE
from coop_stewart_sim.nodes.lockstep import LockstepNode, main_of

__all__ = ["PlatformNode", "main"]


class PlatformNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__(PLATFORM_ROLE, "platform")
        index = int(self.p["platform_index"])
        if index > len(self.platforms):
            raise ValueError(
                f"platform_index: {index} > number of platforms {len(self.platforms)} "
                f"of scenario {self.scn.name}"
            )
        self.index = index
        self.label = self.platforms[index - 1]
        self.plant = build.plants(self.scn)[index - 1]
        self.grasp_frame = tp.grasp_frame(self.label)
        self.base_frame = tp.base_frame(self.label)
        cmd = self.command_topic = tp.platform_topic(self.label, "command")
        self.pub_contribution = self.publisher(
            PlatformContribution, tp.platform_topic(self.label, "contribution")
        )
        self.pub_legs = self.publisher(JointState, tp.platform_topic(self.label, "legs"))
        self.pub_diag = self.publisher(DiagnosticArray, tp.DIAGNOSTICS)
        self.inputs(
            {
                tp.OBJECT_STATE: (ObjectState, 0, self._state_in),
                cmd: (LegForces, 0, self._command_in),
            }
        )
        self._window_reset()

    @staticmethod
    def _state_in(msg: ObjectState) -> tuple[int, Any]:
        k, state, _ = cv.object_state_from_msg(msg)
        return k, state

    def _command_in(self, msg: LegForces) -> tuple[int, Any]:
        k, F, sat = cv.leg_forces_from_msg(
            msg, self.command_topic, part="command", frame=self.base_frame, size=6
        )
        return k, (F, sat)

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        state = inputs[tp.OBJECT_STATE]
        F, sat = inputs[tp.platform_topic(self.label, "command")]
        out = self.plant.step(state, F)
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
        self.pub_legs.publish(
            cv.joint_state(k, self.dt, self.base_frame, lengths, out.leg_velocity, out.leg_force)
        )
        self._window_add(out.stroke_margin_min_m, out.cond_H, out.leg_force, sat)
        last = k == self.steps - 1
        if k % cv.DIAGNOSTICS_PERIOD_STEPS == 0 or last:
            self.pub_diag.publish(
                cv.workspace_diagnostics(
                    k,
                    self.dt,
                    self.label,
                    self._margin,
                    self._cond,
                    self._force,
                    int(np.count_nonzero(self._saturated)),
                )
            )
            self._window_reset()
        if last:
            self.finish()

    # Worst values since the last /diagnostics message (the core computes each step's).
    def _window_reset(self) -> None:
        self._margin, self._cond, self._force = np.inf, 0.0, 0.0
        self._saturated = np.zeros(6, dtype=np.bool_)

    def _window_add(self, margin: float, cond: float, force: np.ndarray, sat: np.ndarray) -> None:
        self._margin = min(self._margin, margin)
        self._cond = max(self._cond, cond)
        self._force = max(self._force, float(np.max(np.abs(force))))
        self._saturated |= sat


def main(args: list[str] | None = None) -> int:
    return main_of(PlatformNode, "platform", args)


if __name__ == "__main__":
    sys.exit(main())
