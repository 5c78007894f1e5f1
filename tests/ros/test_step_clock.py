"""The lockstep nodes' clocks follow the steps (``nodes.lockstep.follow_steps``).

A node computing step k reads t_k = k dt from its clock (sim time: ``use_sim_time`` is true),
without a ``/clock`` subscription of its own. Checked on the real coordinator node, fed its two
inputs over DDS by a second node in the same process: the clock its ``on_step`` reads is the step's
stamp, and the only ``/clock`` subscription in the graph would be the recorder's.
"""

from __future__ import annotations

import time
from typing import Any

import pytest

STEPS = 4
DEADLINE_S = 20.0


@pytest.mark.ros
def test_a_node_computes_step_k_at_t_k_without_a_clock_subscription() -> None:
    import numpy as np
    import rclpy
    from coop_stewart_control.nodes.coordinator_node import CoordinatorNode
    from coop_stewart_sim.nodes import convert as cv
    from coop_stewart_sim.nodes.lockstep import step_qos
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.utilities import try_shutdown

    from coop_stewart_msgs.msg import LegForces
    from coop_stewart_sim import topics as tp

    seen: list[tuple[int, int]] = []

    class Probe(CoordinatorNode):
        def on_step(self, k: int, inputs: dict[str, Any]) -> None:
            seen.append((k, self.get_clock().now().nanoseconds))
            super().on_step(k, inputs)

    rclpy.init()
    try:
        node = Probe(
            cli_args=[
                "--ros-args",
                *("-p", "scenario_file:=paper"),
                *("-p", f"duration_s:={STEPS * 0.001}"),
                *("-p", "record:=false"),
            ]
        )
        feeder = Node("feeder")
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        ex.add_node(feeder)
        pubs = {t: feeder.create_publisher(LegForces, t, step_qos()) for t in
                (tp.MOTION_FORCES, tp.INTERNAL_FORCES)}  # fmt: skip
        # sim time is on, and no /clock subscription is there to drive it
        assert node.get_parameter("use_sim_time").value is True
        assert node.get_clock().ros_time_is_active
        assert [s.topic_name for s in node.subscriptions if s.topic_name == tp.CLOCK] == []
        end = time.monotonic() + DEADLINE_S
        while time.monotonic() < end and any(p.get_subscription_count() < 1 for p in pubs.values()):
            ex.spin_once(timeout_sec=0.05)
        n = 6 * len(node.platforms)
        dt = node.dt
        for k in range(STEPS):
            for topic, pub in pubs.items():
                part = "motion" if topic == tp.MOTION_FORCES else "internal"
                pub.publish(cv.leg_forces(k, dt, tp.FRAME_WORLD, part, np.zeros(n)))
        while time.monotonic() < end and len(seen) < STEPS:
            ex.spin_once(timeout_sec=0.05)
        assert seen == [(k, cv.stamp_ns(k, dt)) for k in range(STEPS)]
        assert feeder.get_subscriptions_info_by_topic(tp.CLOCK) == []
        # use_sim_time false and true again: rclpy's TimeSource subscribes to /clock again
        node.set_parameters([Parameter("use_sim_time", value=False)])  # type: ignore[no-untyped-call]
        assert not node.get_clock().ros_time_is_active
        node.set_parameters([Parameter("use_sim_time", value=True)])  # type: ignore[no-untyped-call]
        assert [s.topic_name for s in node.subscriptions if s.topic_name == tp.CLOCK] == [tp.CLOCK]
        ex.shutdown()
        node.destroy_node()
        feeder.destroy_node()
    finally:
        try_shutdown()


@pytest.mark.ros
def test_set_clock_through_the_c_time_point_and_through_rclpy_time_agree(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import rclpy
    from coop_stewart_sim.nodes import lockstep
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.utilities import try_shutdown

    rclpy.init()
    try:
        node = Node("clock_probe", parameter_overrides=[Parameter("use_sim_time", value=True)])  # type: ignore[no-untyped-call]
        clock = lockstep.follow_steps(node)
        assert lockstep._time_point is not None  # the pinned rclpy has the binding
        for ns in (1, 999_999_999, 20 * 10**9, 2**62):
            lockstep.set_clock(clock, ns)
            assert clock.now().nanoseconds == ns
        monkeypatch.setattr(lockstep, "_time_point", None)  # an rclpy without it: Time
        for ns in (7, 3 * 10**9 + 5):
            lockstep.set_clock(clock, ns)
            assert clock.now().nanoseconds == ns
        wall = Node("wall_probe")
        with pytest.raises(RuntimeError, match="use_sim_time"):
            lockstep.follow_steps(wall)
        wall.destroy_node()
        node.destroy_node()
    finally:
        try_shutdown()


@pytest.mark.ros
def test_the_nodes_of_a_container_share_one_step_clock() -> None:
    """``share_step_clock``: after any member set step k, every member's ``get_clock()`` reads
    t_k; a node with a timer keeps its own clock (its timer holds it)."""
    import rclpy
    from coop_stewart_control.nodes.coordinator_node import CoordinatorNode
    from coop_stewart_sim.nodes import convert as cv
    from coop_stewart_sim.nodes.lockstep import share_step_clock
    from rclpy.utilities import try_shutdown

    def coordinator(name: str) -> CoordinatorNode:
        args = ["-r", f"__node:={name}", "-p", "scenario_file:=paper", "-p", "duration_s:=0.01"]
        return CoordinatorNode(cli_args=["--ros-args", *args, "-p", "record:=false"])

    rclpy.init()
    try:
        a, b, c = coordinator("c_a"), coordinator("c_b"), coordinator("c_timer")
        timer = c.create_timer(10.0, lambda: None)
        share_step_clock([a, b, c])
        assert b.get_clock() is a.get_clock() and c.get_clock() is not a.get_clock()
        dt = a.dt
        for k, setter in ((3, a), (4, b), (4, a), (9, b)):
            setter.set_time(k)
            assert a.get_clock().now().nanoseconds == cv.stamp_ns(k, dt)
            assert b.get_clock().now().nanoseconds == cv.stamp_ns(k, dt)
        assert b.get_clock().ros_time_is_active
        c.set_time(2)
        assert c.get_clock().now().nanoseconds == cv.stamp_ns(2, dt)
        assert a.get_clock().now().nanoseconds == cv.stamp_ns(9, dt)
        c.destroy_timer(timer)
        for n in (a, b, c):
            n.destroy_node()
    finally:
        try_shutdown()
