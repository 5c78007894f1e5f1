"""The recorder's side of the 3D scene: write ``/scene``, ``/tf``, ``/tf_static`` into the bag
and publish them live while someone subscribes.

:class:`LiveScene` wraps a :class:`~coop_tools.scene_stream.SceneStream`. ``/tf_static`` is
published once, latched (transient local, as tf2's static broadcaster does); ``/scene`` and
``/tf`` are published only when the topic has a subscriber (a viewer, ``scripts/coop echo``),
as serialized bytes, so nothing is converted twice and the lockstep nodes never wait on them.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Writer
from rosbags.typesys.store import Typestore
from visualization_msgs.msg import MarkerArray

from coop_tools import bag
from coop_tools.scene import SCENE, TF, TF_STATIC
from coop_tools.scene_stream import SCENE_TOPICS, SceneStream
from coop_tools.series import RunInfo
from tf2_msgs.msg import TFMessage

__all__ = ["LiveScene"]

#: Depth of the live /scene and /tf publishers (viewers that fall behind drop old frames).
LIVE_DEPTH = 5


class LiveScene:
    """Scene topics of a multi-process run: bag connections, publishers, one :meth:`feed`.

    Raises:
        SceneError: ``info`` has no scene geometry.
    """

    def __init__(self, node: Node, info: RunInfo, store: Typestore, writer: Writer) -> None:
        self.stream = SceneStream(info, store)
        self.writer = writer
        self.conns: dict[str, Connection] = {}
        for topic, msgtype in SCENE_TOPICS.items():
            qos = bag.QOS_LATCHED if topic == TF_STATIC else bag.QOS_STREAM
            self.conns[topic] = writer.add_connection(
                topic, msgtype, typestore=store, offered_qos_profiles=[qos]
            )
        live = QoSProfile(  # type: ignore[no-untyped-call]
            history=HistoryPolicy.KEEP_LAST,
            depth=LIVE_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        latched = QoSProfile(  # type: ignore[no-untyped-call]
            history=HistoryPolicy.KEEP_LAST,
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.pubs = {
            SCENE: node.create_publisher(MarkerArray, SCENE, live),
            TF: node.create_publisher(TFMessage, TF, live),
        }
        self.static_pub = node.create_publisher(TFMessage, TF_STATIC, latched)
        self.static_pub.publish(self.stream.static())

    def feed(self, topic: str, data: bytes) -> None:
        """Pass one recorded message on; writes and publishes a scene step once it is complete."""
        for out_topic, stamp_ns, raw in self.stream.feed(topic, data):
            self.writer.write(self.conns[out_topic], stamp_ns, raw)
            pub = self.pubs.get(out_topic)
            if pub is not None and pub.get_subscription_count() > 0:
                pub.publish(raw)
