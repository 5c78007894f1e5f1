"""``scripts/coop replay`` republishes a bag so that a live subscriber process receives it."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from coop_stewart_sim.scenario import load_scenario
from coop_tools.bag import write_bag
from coop_tools.sim import simulate
from coop_tools.workspace import ROOT, coop_environment

STEPS = 150
DEADLINE_S = 60.0


@pytest.mark.e2e
def test_replay_reaches_a_subscriber(tmp_path: Path, ros_isolation: str) -> None:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    series, outcome = simulate(load_scenario("paper"), steps=STEPS)
    assert outcome.state == "FINISHED"
    bag = tmp_path / "bag"
    write_bag(series, bag, storage="mcap")

    ctx = Context()
    rclpy.init(context=ctx)
    clocks: list[int] = []
    poses: list[tuple[int, float]] = []
    qos = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    try:
        node = rclpy.create_node("coop_replay_probe", context=ctx)
        node.create_subscription(
            Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), qos
        )
        node.create_subscription(
            PoseStamped,
            "/object/pose",
            lambda m: poses.append(
                (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.pose.position.z)
            ),
            qos,
        )
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        env = coop_environment(domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        cmd = [sys.executable, str(ROOT / "scripts" / "coop"), "replay", str(bag), "--rate", "0"]
        proc = subprocess.Popen(
            [*cmd, "--wait-for-subscribers", "2"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + DEADLINE_S
        while time.monotonic() < deadline and (len(clocks) < STEPS or len(poses) < STEPS):
            ex.spin_once(timeout_sec=0.05)
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate(timeout=10)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, err[-2000:]
    assert "published" in out
    assert len(clocks) == STEPS and len(poses) == STEPS
    assert all(b > a for a, b in itertools.pairwise(clocks))
    # The poses are the bag's: compare with the simulated heights.
    assert [z for _, z in poses] == pytest.approx(series.p_W[:, 2].tolist(), abs=1e-12)
