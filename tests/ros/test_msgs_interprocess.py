"""Every custom message crosses a process boundary intact (publisher process -> this process)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
DEADLINE_S = 30.0


@pytest.mark.ros
def test_each_custom_message_between_two_processes(ros_isolation: str) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    sys.path.insert(0, str(HERE))
    from msg_samples import samples
    from proc import stop

    expected = samples()
    prefix = f"/coop_test_{os.getpid()}"
    pub = subprocess.Popen(
        [sys.executable, str(HERE / "msg_publisher.py"), "--prefix", prefix, "--max-s", "45"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    ctx = Context()
    rclpy.init(context=ctx)
    got: dict[str, Any] = {}
    try:
        node = rclpy.create_node("coop_msg_probe", context=ctx)
        for name, msg in expected.items():
            node.create_subscription(
                type(msg), f"{prefix}/{name}", lambda m, n=name: got.setdefault(n, m), 10
            )
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + DEADLINE_S
        while len(got) < len(expected) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
            assert pub.poll() is None, f"publisher died: {pub.communicate()[1][-2000:]}"
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        stop(pub)
    missing = sorted(set(expected) - set(got))
    assert not missing, f"not received within {DEADLINE_S} s: {missing}"
    for name, msg in expected.items():
        assert got[name] == msg, name
