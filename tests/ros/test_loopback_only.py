"""Nothing a ROS process of ours sends leaves the loopback interface (strace as the witness).

A publisher process runs under ``strace -f`` while this process subscribes to it; every
address in a connect/sendto/sendmsg call must be loopback (127.0.0.0/8 or ::1) or a local socket.
"""

from __future__ import annotations

import ipaddress
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ADDR = re.compile(r'inet_addr\("([0-9.]+)"\)|inet_pton\(AF_INET6, "([0-9a-fA-F:.]+)"')


@pytest.mark.ros
def test_publisher_traffic_is_loopback_only(tmp_path: Path, ros_isolation: str) -> None:
    strace = shutil.which("strace")
    assert strace, "strace is required for this test (Debian: apt-get install strace)"
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String  # noqa: F401  (type support loaded before the child runs)

    sys.path.insert(0, str(HERE))
    from msg_samples import samples
    from proc import stop

    log = tmp_path / "strace.log"
    prefix = f"/coop_loopback_{os.getpid()}"
    cmd = [strace, "-f", "-qq", "-e", "trace=connect,sendto,sendmsg,sendmmsg", "-o", str(log)]
    pub = subprocess.Popen(
        [*cmd, sys.executable, str(HERE / "msg_publisher.py"), "--prefix", prefix, "--max-s", "8"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    ctx = Context()
    rclpy.init(context=ctx)
    got = []
    try:
        node = rclpy.create_node("coop_loopback_probe", context=ctx)
        msg = samples()["RunStatus"]
        node.create_subscription(type(msg), f"{prefix}/RunStatus", got.append, 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 30.0
        while len(got) < 20 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        stop(pub, timeout_s=20)
    assert len(got) >= 20, "the traced publisher was not heard: the check would be vacuous"
    text = log.read_text()
    addrs = [a or b for a, b in ADDR.findall(text)]
    assert addrs, "no network call traced at all: strace did not see the DDS traffic"
    outside = sorted({a for a in addrs if not ipaddress.ip_address(a).is_loopback})
    assert not outside, f"non-loopback destinations: {outside}"
