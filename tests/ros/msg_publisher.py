"""Publisher process for test_msgs_interprocess: publishes every sample until told to stop.

Bounded: it exits by itself after ``--max-s`` seconds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException

sys.path.insert(0, str(Path(__file__).resolve().parent))
from msg_samples import samples


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--max-s", type=float, default=60.0)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("coop_msg_publisher")
    msgs = samples()
    pubs = {k: node.create_publisher(type(v), f"{args.prefix}/{k}", 10) for k, v in msgs.items()}
    deadline = time.monotonic() + args.max_s
    try:
        while time.monotonic() < deadline:
            for k, v in msgs.items():
                pubs[k].publish(v)
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
