"""The live tools' text and field helpers on real message classes (no graph needed).

Oracle for the text: the YAML parser reads ``echo``'s output back into the message's values.
"""

from __future__ import annotations

import pytest
import yaml
from coop_tools.live_graph import LiveError, field_paths_ok, get_field, message_to_text


@pytest.mark.ros
def test_echo_text_is_yaml_of_the_message() -> None:
    from geometry_msgs.msg import Point
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import Marker, MarkerArray

    js = JointState(name=["leg1", "leg2"], position=[1.5, -2.25], effort=[0.1, 3e-17, 1e300])
    js.header.frame_id = "platform1_base"
    js.header.stamp.sec, js.header.stamp.nanosec = 3, 250
    back = yaml.safe_load(message_to_text(js))
    assert back["header"] == {"stamp": {"sec": 3, "nanosec": 250}, "frame_id": "platform1_base"}
    assert back["name"] == ["leg1", "leg2"]
    assert back["position"] == [1.5, -2.25] and back["effort"] == [0.1, 3e-17, 1e300]
    arr = MarkerArray(markers=[Marker(ns="a", id=1), Marker(ns="b", id=2)])
    arr.markers[1].points = [Point(x=1.0, y=2.0, z=3.0)]
    back = yaml.safe_load(message_to_text(arr))
    assert [m["ns"] for m in back["markers"]] == ["a", "b"]
    assert back["markers"][1]["points"] == [{"x": 1.0, "y": 2.0, "z": 3.0}]


@pytest.mark.ros
def test_fields_by_path_and_errors_that_name_them() -> None:
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import Marker, MarkerArray

    msg = PoseStamped()
    msg.pose.position.z = 1.25
    assert get_field(msg, "pose.position.z", "geometry_msgs/msg/PoseStamped") == 1.25
    arr = MarkerArray(markers=[Marker(ns="box")])
    assert get_field(arr, "markers[0].ns", "visualization_msgs/msg/MarkerArray") == "box"
    assert get_field(arr, "markers.0.ns", "visualization_msgs/msg/MarkerArray") == "box"
    with pytest.raises(LiveError, match=r"'pose.nope'.*'nope' is not one of"):
        field_paths_ok(PoseStamped, ["pose.nope"], "geometry_msgs/msg/PoseStamped")
    with pytest.raises(LiveError, match="index 3 is out of range"):
        get_field(arr, "markers[3].ns", "visualization_msgs/msg/MarkerArray")
    with pytest.raises(LiveError, match="cannot parse"):
        field_paths_ok(PoseStamped, ["pose..x"], "geometry_msgs/msg/PoseStamped")
    field_paths_ok(MarkerArray, ["markers[0].ns"], "visualization_msgs/msg/MarkerArray")
