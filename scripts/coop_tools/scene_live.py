"""The recorder's live side of the 3D scene: publish ``/scene``, ``/tf``, ``/tf_static`` while
someone subscribes (the bag's copies are the bag writer's, :mod:`coop_tools.bag_writer`).

:class:`LiveScene` wraps a :class:`~coop_tools.scene_stream.SceneStream`. ``/tf_static`` is
published once, latched (transient local, as tf2's static broadcaster does); ``/scene`` and
``/tf`` are published only when the topic has a subscriber (a viewer, ``scripts/coop echo``),
as serialized bytes, so nothing is converted twice and the lockstep nodes never wait on them.
"""

from __future__ import annotations

from coop_stewart_sim.nodes.lockstep import LiveTopic
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.typesys.store import Typestore
from visualization_msgs.msg import MarkerArray

from coop_tools.scene import SCENE, TF, TF_STATIC
from coop_tools.scene_stream import SceneStream
from coop_tools.series import RunInfo
from tf2_msgs.msg import TFMessage

__all__ = ["LiveScene"]

#: Depth of the live /scene and /tf publishers (viewers that fall behind drop old frames).
LIVE_DEPTH = 5


class LiveScene:
    """Live scene topics of a multi-process run: publishers, one :meth:`feed`.

    The bag's ``/scene``, ``/tf`` and ``/tf_static`` are the bag writer's
    (:mod:`coop_tools.bag_writer`); this builds the scene only while ``/scene`` or ``/tf`` has a
    subscriber (looked at every :data:`~coop_stewart_sim.nodes.lockstep.LIVE_CHECK_S`).

    Raises:
        SceneError: ``info`` has no scene geometry.
    """

    def __init__(self, node: Node, info: RunInfo, store: Typestore) -> None:
        self.stream = SceneStream(info, store)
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
            SCENE: LiveTopic(node.create_publisher(MarkerArray, SCENE, live)),
            TF: LiveTopic(node.create_publisher(TFMessage, TF, live)),
        }
        self.static_pub = node.create_publisher(TFMessage, TF_STATIC, latched)
        self.static_pub.publish(self.stream.static())

    def feed(self, topic: str, data: bytes) -> None:
        """Pass one recorded message on; publishes a scene step once it is complete, while
        someone subscribes."""
        if not (self.pubs[SCENE].wanted() or self.pubs[TF].wanted()):
            return
        for out_topic, _stamp_ns, raw in self.stream.feed(topic, data):
            pub = self.pubs.get(out_topic)
            if pub is not None and pub.wanted():
                pub.publisher.publish(raw)
