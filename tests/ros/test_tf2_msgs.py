"""Our ``src/tf2_msgs`` is the upstream Jazzy type: same RIHS01 type hashes as upstream's.

Upstream: rosbags ships the ROS 2 Jazzy message definitions (tf2_msgs included) in its typestore
and computes their RIHS01 hash itself. Ours: the hash rosidl generated when it built the package
(``share/tf2_msgs/msg/*.json``) and the hash the middleware announces for a live publisher.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from coop_tools.workspace import ROOT
from rosbags.typesys import Stores, get_typestore

TYPES = ("tf2_msgs/msg/TFMessage", "tf2_msgs/msg/TF2Error")
DEADLINE_S = 10.0


def _upstream_hash(msgtype: str) -> str:
    return str(get_typestore(Stores.ROS2_JAZZY).hash_rihs01(msgtype))


@pytest.mark.ros
@pytest.mark.parametrize("msgtype", TYPES)
def test_built_type_hash_is_upstreams(msgtype: str) -> None:
    name = msgtype.rsplit("/", 1)[1]
    (json_file,) = (ROOT / "install" / "share" / "tf2_msgs" / "msg").glob(f"{name}.json")
    hashes = json.loads(Path(json_file).read_text())["type_hashes"]
    ours = {h["type_name"]: h["hash_string"] for h in hashes}
    assert ours[msgtype] == _upstream_hash(msgtype)
    assert ours[msgtype].startswith("RIHS01_")


@pytest.mark.ros
def test_live_publisher_announces_upstreams_hash(ros_isolation: str) -> None:
    import rclpy
    from rclpy.context import Context

    from tf2_msgs.msg import TFMessage

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("coop_tf2_hash_probe", context=ctx)
        topic = f"/coop_tf2_hash_probe_{id(node)}"
        node.create_publisher(TFMessage, topic, 1)
        deadline = time.monotonic() + DEADLINE_S
        infos = node.get_publishers_info_by_topic(topic)
        while not infos and time.monotonic() < deadline:
            time.sleep(0.05)
            infos = node.get_publishers_info_by_topic(topic)
        assert infos, f"no publisher of {topic} in the graph within {DEADLINE_S} s"
        assert infos[0].topic_type == "tf2_msgs/msg/TFMessage"
        assert str(infos[0].topic_type_hash) == _upstream_hash("tf2_msgs/msg/TFMessage")
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
