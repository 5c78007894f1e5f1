"""Stand-in for ``ros2 topic echo``: a separate rclpy process subscribing by standard types.

Subscribes to ``/platform1/grasp_wrench`` (WrenchStamped), ``/object/pose`` (PoseStamped),
``/platform1/legs`` (JointState) and ``/clock`` (Clock); once its subscriptions have matched
their publishers it says so on ``/run_status`` (node ``observer``), so that the launcher's
``--wait-for observer`` holds step 0 until it listens. It stops when it has ``--steps``
messages of each topic, when object_world reports the end of the run, or after ``--max-s``,
and prints one JSON line: per
topic, the stamps (ns) and frame ids received, and under ``nodes`` every node name it saw in the
graph while the run went (as ``ros2 node list`` would show them).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from coop_tools.isolation import OBSERVER_PREFIXES
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from coop_stewart_msgs.msg import RunStatus

TOPICS = {
    "/platform1/grasp_wrench": WrenchStamped,
    "/object/pose": PoseStamped,
    "/platform1/legs": JointState,
    "/clock": Clock,
}
NAME = "observer"
#: After matching, a moment for the publishers' side of the match to complete too (s).
SETTLE_S = 0.5
QUIET_S = 1.0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-s", type=float, default=60.0)
    ap.add_argument("--steps", type=int, default=0, help="stop once this many of each arrived")
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node(NAME)
    stream = QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        history=HistoryPolicy.KEEP_LAST,
        depth=1000,
        durability=DurabilityPolicy.VOLATILE,
    )
    latched = QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        depth=100,
        history=HistoryPolicy.KEEP_LAST,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    got: dict[str, dict[str, list]] = {t: {"stamps": [], "frames": [], "names": []} for t in TOPICS}
    state = {"ended": 0.0, "last": time.monotonic()}

    def on_msg(topic: str, m: object) -> None:
        if isinstance(m, Clock):
            stamp, frame = m.clock, ""
        else:
            stamp, frame = m.header.stamp, m.header.frame_id  # type: ignore[attr-defined]
        got[topic]["stamps"].append(stamp.sec * 1_000_000_000 + stamp.nanosec)
        got[topic]["frames"].append(frame)
        if isinstance(m, JointState) and not got[topic]["names"]:
            got[topic]["names"] = list(m.name)
        state["last"] = time.monotonic()

    def on_status(m: RunStatus) -> None:
        if m.node == "object_world" and m.state != RunStatus.RUNNING:
            state["ended"] = time.monotonic()

    subs = [
        node.create_subscription(cls, t, lambda m, t=t: on_msg(t, m), stream)
        for t, cls in TOPICS.items()
    ]
    node.create_subscription(RunStatus, "/run_status", on_status, latched)
    status = node.create_publisher(RunStatus, "/run_status", latched)
    deadline = time.monotonic() + args.max_s
    announced = False
    matched_at = None
    seen: set[str] = set()
    try:
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            now = time.monotonic()
            if not announced:
                if matched_at is None and all(s.get_publisher_count() >= 1 for s in subs):
                    matched_at = now
                if matched_at is not None and now - matched_at > SETTLE_S:
                    status.publish(RunStatus(state=RunStatus.RUNNING, node=NAME, message="ready"))
                    announced = True
            if announced and not state["ended"]:  # the run's nodes: not the launcher's look
                seen.update(n for n in node.get_node_names() if not n.startswith(OBSERVER_PREFIXES))
            if state["ended"] and now - max(state["ended"], state["last"]) > QUIET_S:
                break
            if args.steps and all(len(g["stamps"]) >= args.steps for g in got.values()):
                break
        print(json.dumps({**got, "nodes": sorted(seen - {NAME})}), flush=True)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
