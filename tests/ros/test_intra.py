"""Intra-process delivery in a container (coop_tools.intra) and the exact CDR length it relies on
(coop_tools.cdr), checked against DDS itself and against rosbags' serialiser."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
DEADLINE_S = 20.0


def _store() -> Any:
    from coop_tools.bag import make_typestore

    return make_typestore()


@pytest.mark.ros
def test_exact_length_equals_rosbags_serialiser_for_every_message_of_a_run() -> None:
    from coop_tools.cdr import exact_length
    from coop_tools.intra import type_name
    from rclpy.serialization import deserialize_message, serialize_message

    from coop_stewart_msgs.msg import ControllerState

    sys.path.insert(0, str(HERE))
    from msg_samples import samples

    store = _store()
    msgs = list(samples().values())
    # the case rclpy over-serialises: empty sequences of float64 (the internal-force
    # controller's state has no estimate and no wrench)
    msgs.append(ControllerState(step=3, names=["a", "bc"], reference=[1.0, 2.0]))
    msgs.append(ControllerState(step=4))
    for msg in msgs:
        name = type_name(type(msg))
        raw = serialize_message(msg)
        n = exact_length(raw, name, store)
        oracle = store.serialize_cdr(
            store.deserialize_cdr(raw[:n], name), name
        )  # rosbags reads the cut bytes and writes the same length
        assert n == len(oracle), name
        assert deserialize_message(raw[:n], type(msg)) == msg, name
        with pytest.raises(ValueError, match="longer than"):
            exact_length(raw[: n - 1], name, store)


def _encoder_cases() -> list[Any]:
    """The samples, the over-serialised case, and the standard types of a run with strings of
    every length 0-8 in front of 8-byte numbers (every padding)."""
    import numpy as np
    from coop_stewart_sim.nodes import convert as cv
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from coop_stewart_msgs.msg import ContactWrenches, ControllerState, LegForces

    sys.path.insert(0, str(HERE))
    from msg_samples import samples

    cases = [*samples().values(), ControllerState(step=4), Clock()]
    cases.append(ControllerState(step=3, names=["a", "bc"], reference=[1.0, 2.0]))
    rng = np.random.default_rng(7)
    for n in range(9):
        frame = "f" * n
        cases.append(LegForces(step=n, part=frame, force=rng.normal(size=n).tolist()))
        cases.append(cv.joint_state(n, 1e-3, frame, *rng.normal(size=(3, 6))))
        cases.append(cv.pose(n, 1e-3, frame, rng.normal(size=3), np.eye(3)))
        cases.append(cv.inertia(n, 1e-3, frame, rng.normal(size=10)))
        contact = cv.contact_wrenches(n, 1e-3, rng.normal(size=12), [frame, frame + "g"])
        cases.append(deserialize_message(contact, ContactWrenches))
        cases.append(JointState(name=[frame] * n, position=rng.normal(size=n).tolist()))
        status = DiagnosticStatus(level=bytes([n % 3]), name=frame, message="é" * n)
        status.values = [KeyValue(key=frame, value="v" * k) for k in range(n)]
        cases.append(DiagnosticArray(status=[status] * (n % 3)))
    return cases


@pytest.mark.ros
def test_encoder_writes_what_rosbags_writes_and_rclpy_reads_back() -> None:
    """The container's recorder encodes members' messages itself (coop_tools.cdr.encoder):
    the bytes equal rosbags' serialisation of what rclpy's own bytes hold (rosbags zeroes the
    padding, as the encoder; Fast DDS leaves garbage there), and rclpy reads them back equal."""
    from coop_tools.cdr import encoder, exact_length
    from coop_tools.intra import type_name
    from rclpy.serialization import deserialize_message, serialize_message

    store = _store()
    for msg in _encoder_cases():
        name = type_name(type(msg))
        raw = serialize_message(msg)
        raw = raw[: exact_length(raw, name, store)]
        out = encoder(name, store)(msg)
        oracle = store.serialize_cdr(store.deserialize_cdr(raw, name), name)
        assert out == bytes(oracle), (name, msg)
        assert len(out) == len(raw), name
        assert deserialize_message(out, type(msg)) == msg, name


@pytest.mark.ros
def test_fixed_writer_writes_what_the_encoder_writes_for_every_shape() -> None:
    """The nodes' per-step writer (coop_stewart_sim.nodes.cdr.FixedWriter, made from a sample)
    against the recorder's encoder, itself held to rosbags' serialiser above: the same bytes
    for every case (strings of every length before 8-byte numbers, nested and empty
    sequences), and for other numbers in the same shape."""
    import struct

    import numpy as np
    from coop_stewart_sim.nodes.cdr import FixedWriter
    from coop_tools.cdr import encoder
    from coop_tools.intra import type_name
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    store = _store()
    rng = np.random.default_rng(11)
    for msg in _encoder_cases():
        w = FixedWriter(msg)
        data = w.pack(*w.values(msg))
        assert data == encoder(type_name(type(msg)), store)(msg), type(msg).__name__
        assert len(data) == w.size
        # other numbers, same shape: written where rclpy reads them
        values = [
            (not v) if isinstance(v, bool) else v + 1 if isinstance(v, int) else float(x)
            for v, x in zip(w.values(msg), rng.normal(size=len(w.names)), strict=True)
        ]
        back = deserialize_message(w.pack(*values), type(msg))
        assert FixedWriter(back).values(back) == values, type(msg).__name__
        # the shape test, and where each number is
        other = w.pack(*values)
        assert w.matches(other) and w.matches(data), type(msg).__name__
        for name, value in zip(w.names, values, strict=True):
            got = struct.unpack_from("<" + w.codes[name], other, w.offsets[name])[0]
            assert got == value, (type(msg).__name__, name)
        assert not w.matches(data + b"\x00")
        assert not w.matches(b"\x00\x00" + data[2:])  # big endian
        if len(data) > 13 and data[12] > 1:  # a string first: another of the same length
            assert not w.matches(data[:16] + bytes([data[16] ^ 1]) + data[17:])
    with pytest.raises(TypeError, match="numbers expected"):
        FixedWriter(Clock()).pack(1)


@pytest.mark.ros
def test_fixed_writer_writes_a_char_as_rclpy_does_and_refuses_a_wstring() -> None:
    """rosidl's Python types give ``char`` as ``uint8`` (one byte, as CDR writes it), which the
    encoder above refuses; the writer's bytes are rclpy's."""
    from coop_stewart_sim.nodes.cdr import FixedWriter, ShapeError
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Char

    w = FixedWriter(Char(data=65))
    assert w.pack(66) == serialize_message(Char(data=66))[: w.size]

    class Wide:  # no message of this install has a wstring field
        @staticmethod
        def get_fields_and_field_types() -> dict[str, str]:
            return {"text": "wstring"}

        text = "é"

    with pytest.raises(ShapeError, match="text: wstring is not supported"):
        FixedWriter(Wide())


@pytest.mark.ros
def test_encoder_refuses_a_field_it_cannot_write_and_serialiser_falls_back_to_the_library() -> None:
    from coop_tools.cdr import encoder, serialiser
    from coop_tools.intra import _encoder
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Char

    with pytest.raises(ValueError, match="cannot encode a char field"):
        encoder("std_msgs/msg/Char", _store())
    out = _encoder("std_msgs/msg/Char")(Char(data=65))  # rclpy's bytes, cut to the message
    assert out == serialize_message(Char(data=65))[: len(out)]
    assert _store().deserialize_cdr(out, "std_msgs/msg/Char").data == 65
    # the scene's rosbags messages fall back to rosbags' serialiser, with the same bytes
    store = _store()
    char = store.types["std_msgs/msg/Char"](data=65)
    assert serialiser("std_msgs/msg/Char", store, kind="rosbags")(char) == out


class _Probe:
    """A node with a publisher on /t (volatile) and /latched (transient local) and plain and raw
    subscriptions to both, in the given context."""

    def __init__(self, ctx: Any, name: str, topic: str) -> None:
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.node = rclpy.create_node(name, context=ctx)
        self.pub = self.node.create_publisher(String, topic, qos)
        self.pub_latched = self.node.create_publisher(String, topic + "_latched", latched)
        self.got: list[Any] = []
        self.raw: list[bytes] = []
        self.latched: list[Any] = []
        self.node.create_subscription(String, topic, self.got.append, qos)
        self.node.create_subscription(String, topic, self.raw.append, qos, raw=True)
        self.node.create_subscription(String, topic + "_latched", self.latched.append, latched)


def _spin_until(step: Callable[[], None], done: Callable[[], bool]) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not done():
        step()
        assert time.monotonic() < deadline, "not done within the deadline"


@pytest.fixture
def two_contexts(ros_isolation: str) -> Iterator[tuple[Any, Any]]:
    import rclpy
    from rclpy.context import Context

    a, b = Context(), Context()
    rclpy.init(context=a)
    rclpy.init(context=b)
    try:
        yield a, b
    finally:
        rclpy.try_shutdown(context=a)
        rclpy.try_shutdown(context=b)


@pytest.mark.ros
def test_members_get_the_published_object_once_and_outsiders_get_it_through_dds(
    two_contexts: tuple[Any, Any],
) -> None:
    from coop_tools.intra import OUTSIDE_CHECK_S, IntraProcess
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    ctx, other = two_contexts
    topic = f"/coop_intra_{time.monotonic_ns()}"
    member = _Probe(ctx, "member", topic)
    bus = IntraProcess([member.node], lambda t: 1)
    assert set(bus.links) == {topic}  # the latched topic stays on DDS
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(member.node)
    loop = bus.executor(ex)

    # alone: members only (nothing outside), so nothing goes through DDS
    sent = [String(data=f"m{i}") for i in range(5)]
    for m in sent[:2]:
        member.pub.publish(m)
    assert bus.pending() == 4 and not member.got  # queued, not delivered inside publish()
    bus.drain()
    assert member.got == sent[:2] and all(a is b for a, b in zip(member.got, sent, strict=False))
    assert [deserialize_message(r, String) for r in member.raw] == sent[:2]

    # an outsider matches: from at most OUTSIDE_CHECK_S later every message also goes to DDS,
    # once
    outsider = _Probe(other, "outsider", topic)
    ex_out = SingleThreadedExecutor(context=other)
    ex_out.add_node(outsider.node)
    _spin_until(
        lambda: ex_out.spin_once(timeout_sec=0.01), lambda: member.pub.get_subscription_count() == 4
    )
    time.sleep(OUTSIDE_CHECK_S)
    for m in sent[2:]:
        member.pub.publish(m)
    member.pub_latched.publish(String(data="latched"))
    _spin_until(
        lambda: (loop.spin_once(0.01), ex_out.spin_once(timeout_sec=0.01)),
        lambda: len(outsider.got) == 3 and len(outsider.raw) == 3 and outsider.latched != [],
    )
    end = time.monotonic() + 0.5  # DDS copies to the member's own subscriptions are dropped
    while time.monotonic() < end:
        loop.spin_once(0.01)
    assert member.got == sent and len(member.raw) == len(sent)
    assert outsider.got == sent[2:]
    assert [deserialize_message(r, String) for r in outsider.raw] == sent[2:]
    assert member.raw[2:] == outsider.raw  # the bytes a member records are the bytes DDS sends
    assert [m.data for m in member.latched] == ["latched"]  # latched: through DDS, as before
    for e, n in ((ex, member.node), (ex_out, outsider.node)):
        e.shutdown()
        n.destroy_node()


@pytest.mark.ros
def test_a_topic_with_a_publisher_outside_stays_on_dds_and_delivery_is_not_reentrant(
    two_contexts: tuple[Any, Any],
) -> None:
    import rclpy
    from coop_tools.intra import IntraProcess
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt64

    ctx, _ = two_contexts
    topic = f"/coop_intra_{time.monotonic_ns()}"
    probe = _Probe(ctx, "member2", topic)
    assert IntraProcess([probe.node], lambda t: 2).links == {}

    # ping-pong of 20,000 messages between two members: a delivery made inside publish()
    # would recurse 20,000 deep
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    a, b = (rclpy.create_node(n, context=ctx) for n in ("ping", "pong"))
    pa = a.create_publisher(UInt64, topic + "_ping", qos)
    pb = b.create_publisher(UInt64, topic + "_pong", qos)
    seen: list[int] = []

    def on_ping(m: UInt64) -> None:
        seen.append(m.data)
        pb.publish(UInt64(data=m.data + 1))

    def on_pong(m: UInt64) -> None:
        if m.data < 20_000:
            pa.publish(UInt64(data=m.data + 1))

    b.create_subscription(UInt64, topic + "_ping", on_ping, qos)
    a.create_subscription(UInt64, topic + "_pong", on_pong, qos)
    bus = IntraProcess([a, b], lambda t: 1)
    pa.publish(UInt64(data=0))
    deadline = time.monotonic() + DEADLINE_S
    while bus.pending():
        bus.drain()
        assert time.monotonic() < deadline
    assert seen == list(range(0, 20_001, 2))
    for n in (a, b, probe.node):
        n.destroy_node()
