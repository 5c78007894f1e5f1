"""``object_world``: the rigid object, the grasp constraints and the clock of the lockstep loop.

Once every node of the run (and the recorder, and any ``wait_for`` observer) announced itself
ready, it publishes ``/object/state`` of step 0 (and ``/clock``, while something subscribes
to it: the run's nodes follow the steps). Step k is complete when the
contributions of all N platforms for step k are in: :meth:`ObjectWorld.step` solves the object
acceleration and the contact wrenches at state k and integrates to state k+1. It then publishes
``/clock`` and ``/object/state`` of step k+1 and ``/object/contact_wrenches`` of step k (what the
controllers wait for: the wrenches measured at step k are used at step k+1). For people and
tools, only while something subscribes to them (the recorder writes them into the bag from the
step-tagged messages): ``/<p>/grasp_wrench`` and ``/<p>/internal_wrench`` (stamp t_k, grasp
frame) and ``/object/pose``, ``/object/inertia_true`` of step k+1. After the
last step it reports FINISHED on ``/run_status``.

A ``payload`` fault of the scenario that starts at step k changes the true object
(:meth:`ObjectWorld.set_object`) before step k is solved, as in the embedded loop;
``/object/inertia_true`` then carries the new parameters. The contact wrenches it publishes are
the true ones; F/T noise, bias, drops and delays are applied where they are measured and
received, in the controllers (:class:`~coop_stewart_sim.runtime.faults.MeasuredWrenches`).

Paced (``real_time_factor`` > 0), each step's state waits for its wall-clock due time
(:class:`~coop_stewart_sim.runtime.pacing.Pacer`); the FINISHED line then says how many steps
started late and the worst lateness (the launcher puts it into metrics.json and its summary).

Parameters (besides the common ones): ``real_time_factor`` (0 = as fast as possible),
``wait_for`` (observers to wait for before step 0).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import InertiaStamped, PoseStamped, WrenchStamped
from rosgraph_msgs.msg import Clock

import coop_stewart_sim.build as build
from coop_stewart_msgs.msg import ContactWrenches, ObjectState, PlatformContribution
from coop_stewart_sim import topics as tp
from coop_stewart_sim.model.checks import all_finite
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.grasp import internal_wrench
from coop_stewart_sim.model.integrator import ObjectState as State
from coop_stewart_sim.model.rigid_object import theta_from_object
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import OBJECT_WORLD, RECORDER, lockstep_nodes
from coop_stewart_sim.nodes.lockstep import LiveTopic, LockstepNode, exit_process, main_of
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.runtime.pacing import Pacer

__all__ = ["ObjectWorldNode", "main"]


class ObjectWorldNode(LockstepNode):
    def __init__(self, *, cli_args: list[str] | None = None) -> None:
        super().__init__(OBJECT_WORLD, OBJECT_WORLD, cli_args=cli_args)
        scn = self.scn
        self.world = build.object_world(scn)
        self.grasped = build.grasped_platforms(scn)
        self.R_OG = [gp.R_OG for gp in self.grasped]  # the grasp frames in the object (fixed)
        self.length_scale_m = scn.control.weighted_pinv_length_m
        self.theta_true = theta_from_object(build.object_model(scn))
        self.grasp_frames = [tp.grasp_frame(p) for p in self.platforms]
        extra = [n.strip() for n in str(self.p["wait_for"]).split(",") if n.strip()]
        self.expected_peers = {
            *(n for n in lockstep_nodes(self.platforms) if n != OBJECT_WORLD),
            *([RECORDER] if self.record else []),
            *extra,
        }
        # for tools and a user's own nodes with use_sim_time: the run's nodes follow the steps,
        # and the bag's /clock is derived from them (graph.recorded_topics)
        self.pub_clock = LiveTopic(self.publisher(Clock, tp.CLOCK))
        self.pub_state = self.publisher(ObjectState, tp.OBJECT_STATE)
        self.pub_contact = self.publisher(ContactWrenches, tp.OBJECT_CONTACT_WRENCHES)
        # for people and tools, while someone subscribes (the bag gets them from the recorder)
        self.live_pose = self.live(PoseStamped, tp.OBJECT_POSE)
        self.live_inertia = self.live(InertiaStamped, tp.OBJECT_INERTIA_TRUE)
        self.live_grasp = [
            self.live(WrenchStamped, tp.platform_topic(p, "grasp_wrench")) for p in self.platforms
        ]
        self.live_internal = [
            self.live(WrenchStamped, tp.platform_topic(p, "internal_wrench"))
            for p in self.platforms
        ]
        self.contribution_topics = [tp.platform_topic(p, "contribution") for p in self.platforms]
        self.inputs(
            {
                topic: (PlatformContribution, 0, self._contribution_in(topic, i + 1))
                for i, topic in enumerate(self.contribution_topics)
            }
        )
        pace = float(self.p["real_time_factor"])
        self.pacer = Pacer(self.dt, pace) if pace > 0.0 else None
        self.schedule = fl.FaultSchedule(build.faults(scn), self.dt)
        self._wall_start = 0.0

    def _contribution_in(self, topic: str, index: int) -> Callable[[Any], tuple[int, Any]]:
        frame = self.grasp_frames[index - 1]
        return lambda m: cv.contribution_from_cdr(m, topic, frame=frame, index=index)

    def peers_missing(self) -> list[str]:
        missing = sorted(self.expected_peers - self.peers_ready)
        return [f"no RunStatus RUNNING from {', '.join(missing)}"] if missing else []

    def on_start(self) -> None:
        started = time.monotonic()
        print(
            f"coop {self.label}: {len(self.expected_peers)} peers ready after "
            f"{started - self._t_start:.2f} s; running {self.steps} steps",
            file=sys.stderr,
            flush=True,
        )
        self._wall_start = started
        self._apply_faults(0)
        self._publish_state(0, self.world.state, np.zeros(6))
        self._publish_pose(0, self.world.state)

    def _publish_state(
        self, k: int, state: State, accel_prev: np.ndarray, contact: bytes | None = None
    ) -> None:
        """/clock and /object/state of step k (and the contact wrenches of k-1) in one burst.

        The controllers need both the state of k and the wrenches of k-1: sending them back to
        back, built beforehand, wakes each subscriber once instead of twice.
        """
        self.set_time(k)
        msg = cv.object_state(k, self.dt, state, accel_prev)
        clock = cv.clock(k, self.dt) if self.pub_clock.wanted() else None
        if self.pacer is not None and (delay := self.pacer.wait_s(k, time.monotonic())) > 0.0:
            time.sleep(delay)
        if clock is not None:
            self.pub_clock.publisher.publish(clock)
        self.pub_state.publish(msg)
        if contact is not None:
            self.pub_contact.publish(contact)

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        state = self.world.state
        contributions = [inputs[t] for t in self.contribution_topics]
        res = self.world.step(contributions)
        if not (all_finite(res.xdd) and all_finite(res.F_e)):
            raise ModelError(f"non-finite acceleration or contact wrench at step {k}")
        contact = cv.contact_wrenches(k, self.dt, res.F_e, self.grasp_frames)
        last = k == self.steps - 1
        if last:
            self.pub_contact.publish(contact)
        else:
            self._publish_state(k + 1, res.next_state, res.xdd, contact)
        self.sent()
        self._publish_live_wrenches(k, state, res.F_e)
        if last:
            wall = time.monotonic() - self._wall_start
            print(
                f"coop {self.label}: FINISHED {self.steps} steps in {wall:.3f} s "
                f"({self.steps / wall:.0f} steps/s)"
                + ("" if self.pacer is None else f"; {self.pacer.summary().line()}"),
                file=sys.stderr,
                flush=True,
            )
            self.finish()
        else:
            self._apply_faults(k + 1)
            self._publish_pose(k + 1, res.next_state)

    def _apply_faults(self, k: int) -> None:
        """Payload changes that start at step k (nothing reads the object before step k)."""
        for f in self.schedule.start_payload_changes(k, self.world):
            self.theta_true = theta_from_object(self.world.obj)
            self.injected(k, f)

    def _publish_pose(self, k: int, state: State) -> None:
        """Live: the pose and the true parameters of step k."""
        dt = self.dt
        self.live_pose.publish(lambda: cv.pose(k, dt, tp.FRAME_WORLD, state.p_W, state.R_WO))
        self.live_inertia.publish(lambda: cv.inertia(k, dt, tp.FRAME_OBJECT, self.theta_true))

    def _publish_live_wrenches(self, k: int, state: State, F_e: np.ndarray) -> None:
        """Live: the measured and internal wrenches at state k, in the grasp frames."""
        if any(t.wanted() for t in self.live_grasp):
            measured = cv.grasp_wrenches(k, self.dt, self.grasp_frames, F_e, state.R_WO, self.R_OG)
            for live, m in zip(self.live_grasp, measured, strict=True):
                if live.wanted():
                    live.publisher.publish(m)
        if any(t.wanted() for t in self.live_internal):
            F_int = internal_wrench(self.grasped, state.R_WO, F_e, self.length_scale_m)
            internal = cv.grasp_wrenches(
                k, self.dt, self.grasp_frames, F_int, state.R_WO, self.R_OG
            )
            for live, m in zip(self.live_internal, internal, strict=True):
                if live.wanted():
                    live.publisher.publish(m)


def main(args: list[str] | None = None) -> int:
    return main_of(ObjectWorldNode, OBJECT_WORLD, args)


if __name__ == "__main__":
    exit_process(main())
