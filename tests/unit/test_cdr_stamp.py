"""coop_tools.cdr.stamp_ns against rosbags' serialiser, in both byte orders."""

from __future__ import annotations

import pytest
from coop_tools import cdr
from coop_tools.bag import make_typestore


@pytest.mark.unit
def test_stamp_of_a_clock_and_a_stamped_message_in_both_byte_orders() -> None:
    store = make_typestore()
    T = store.types
    for sec, nsec in [(0, 0), (3, 999_999_999), (2**31 - 1, 1), (12, 5_000_000)]:
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        msgs = {
            "rosgraph_msgs/msg/Clock": T["rosgraph_msgs/msg/Clock"](clock=stamp),
            "geometry_msgs/msg/PoseStamped": T["geometry_msgs/msg/PoseStamped"](
                header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="world"),
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            ),
        }
        for name, msg in msgs.items():
            little = bytes(store.serialize_cdr(msg, name))
            big = bytes(store.serialize_cdr(msg, name, little_endian=False))
            assert little != big
            for data in (little, big, memoryview(little)):
                assert cdr.stamp_ns(data) == sec * 1_000_000_000 + nsec, (name, sec, nsec)
