"""Message <-> core conversions of the nodes (coop_stewart_sim.nodes.convert): round trips
against scipy's rotations, the errors that name a bad field, and the one-message memo that
serves the subscribers of one published object in a container."""

from __future__ import annotations

import math

import numpy as np
import pytest
from coop_stewart_sim.nodes import convert as cv
from scipy.spatial.transform import Rotation


def _state(seed: int) -> tuple[object, np.ndarray]:
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    s = cv.State(p_W=rng.normal(size=3), R_WO=R, v_W=rng.normal(size=3), w_W=rng.normal(size=3))
    return s, rng.normal(size=6)


def _obj(data: bytes, msg_type: type) -> object:
    """The message object of a builder's CDR bytes (rclpy's own deserialisation)."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, msg_type)


def _state_msg(k: int, s: object, a: np.ndarray) -> object:
    from coop_stewart_msgs.msg import ObjectState

    return _obj(cv.object_state(k, 0.001, s, a), ObjectState)


def test_object_state_round_trip_equals_scipy_rotation() -> None:
    s, a = _state(1)
    msg = _state_msg(7, s, a)
    q = msg.pose.orientation
    ref = Rotation.from_matrix(s.R_WO).as_quat()  # [x, y, z, w]
    assert np.allclose([q.x, q.y, q.z, q.w], ref, atol=1e-15) or np.allclose(
        [q.x, q.y, q.z, q.w], -ref, atol=1e-15
    )
    k, got, acc = cv.object_state_from_msg(msg)
    assert k == 7
    np.testing.assert_allclose(got.R_WO, s.R_WO, atol=1e-15)
    for name in ("p_W", "v_W", "w_W"):
        np.testing.assert_array_equal(getattr(got, name), getattr(s, name))
    np.testing.assert_array_equal(acc, a)


@pytest.mark.parametrize(
    ("path", "field"),
    [
        ("pose.position.y", "pose.position"),
        ("twist.linear.z", "twist.linear"),
        ("twist.angular.x", "twist.angular"),
        ("accel.angular.z", "accel"),
        ("pose.orientation.w", "orientation"),
    ],
)
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_state_names_its_field(path: str, field: str, bad: float) -> None:
    s, a = _state(2)
    msg = _state_msg(3, s, a)
    *parents, leaf = path.split(".")
    obj = msg
    for p in parents:
        obj = getattr(obj, p)
    setattr(obj, leaf, bad)
    with pytest.raises(cv.ConversionError, match=rf"^/object/state: {field} is not finite"):
        cv.object_state_from_msg(msg)


def test_a_non_unit_quaternion_and_a_wrong_frame_are_refused() -> None:
    s, a = _state(3)
    msg = _state_msg(3, s, a)
    msg.pose.orientation.w *= 1.01
    with pytest.raises(cv.ConversionError, match="is not a unit quaternion"):
        cv.object_state_from_msg(msg)
    msg = _state_msg(3, s, a)
    msg.header.frame_id = "map"
    with pytest.raises(cv.ConversionError, match="frame_id 'map', expected 'world'"):
        cv.object_state_from_msg(msg)


def test_the_memo_serves_the_same_object_only_and_its_arrays_are_read_only() -> None:
    s1, a1 = _state(4)
    s2, a2 = _state(5)
    m1, m2 = _state_msg(1, s1, a1), _state_msg(2, s2, a2)
    first = cv.object_state_from_msg(m1)
    assert cv.object_state_from_msg(m1) is first  # a container's second subscriber
    k, got, acc = cv.object_state_from_msg(m2)  # another object: converted, never the memo
    assert k == 2
    np.testing.assert_array_equal(got.p_W, s2.p_W)
    np.testing.assert_array_equal(acc, a2)
    with pytest.raises(ValueError, match="read-only"):
        acc[0] = 0.0
    # a message changed in place is a new conversion only if it is a new object: the
    # contract of intra-process delivery (never modify a published message) is what holds it
    m3 = _state_msg(9, s1, a1)
    assert cv.object_state_from_msg(m3)[0] == 9


def test_contact_wrenches_memo_checks_the_frames_each_time() -> None:
    from coop_stewart_msgs.msg import ContactWrenches

    F = np.arange(12.0)
    msg = _obj(
        cv.contact_wrenches(4, 0.001, F, ["platform1_grasp", "platform2_grasp"]), ContactWrenches
    )
    k, got = cv.contact_wrenches_from_msg(msg, ["platform1_grasp", "platform2_grasp"])
    assert k == 4
    np.testing.assert_array_equal(got, F)
    assert cv.contact_wrenches_from_msg(msg, ["platform1_grasp", "platform2_grasp"])[1] is got
    with pytest.raises(cv.ConversionError, match="grasp frames"):
        cv.contact_wrenches_from_msg(msg, ["platform2_grasp", "platform1_grasp"])
    msg2 = _obj(
        cv.contact_wrenches(5, 0.001, F, ["platform1_grasp", "platform2_grasp"]), ContactWrenches
    )
    msg2.wrench[1].torque.y = math.nan
    with pytest.raises(cv.ConversionError, match="wrench is not finite"):
        cv.contact_wrenches_from_msg(msg2, ["platform1_grasp", "platform2_grasp"])


def test_quaternions_are_scipys_bit_for_bit_on_every_branch() -> None:
    rng = np.random.default_rng(5)
    # random rotations, and half turns about each axis (the branches of the largest diagonal)
    rots = [
        Rotation.from_rotvec(rng.normal(size=3) * s) for s in (0.1, 1.0, 3.0) for _ in range(50)
    ]
    rots += [Rotation.from_rotvec(math.pi * 0.999 * np.eye(3)[i]) for i in range(3)]
    branches = set()
    for r in rots:
        R = r.as_matrix()
        got = cv.quaternion_from_matrix(R)
        assert got == Rotation.from_matrix(R).as_quat().tolist()
        branches.add(int(np.argmax([*np.diag(R), np.trace(R)])))
    assert branches == {0, 1, 2, 3}


def _messages() -> list[object]:
    """What the object builders (the people-facing standard types, run status) make."""
    from coop_stewart_sim.runtime.monitors import Level, MonitorEvent

    s, a = _state(3)
    F = np.arange(12.0) - 5.5
    event = MonitorEvent("tracking", "", "position", 0.2, 0.1, "m", Level.WARN, "flag")
    return [
        cv.pose(12, 0.001, "world", s.p_W, s.R_WO),
        cv.inertia(12, 0.001, "object", np.arange(7.0)),
        cv.joint_state(12, 0.001, "base1", a, a + 1.0, a - 1.0),
        cv.wrench_in_frame(12, 0.001, "g1", F[:6], s.R_WO),
        *cv.grasp_wrenches(12, 0.001, ["g1", "g2"], F, s.R_WO, [np.eye(3), s.R_WO]),
        cv.monitor_diagnostics(12, 0.001, "coordinator", [event]),
        cv.run_status(12, 0.001, 3, "coordinator", "leg 3 stuck", "run-1"),
    ]


@pytest.mark.ros
def test_messages_built_without_their_constructor_equal_rclpys_round_trip() -> None:
    """The builders make messages without the rosidl constructor (``convert._new``): each must
    equal, field by field, what rclpy's own deserialisation (which calls the constructor)
    makes of its bytes. (Not the bytes again: rclpy leaves CDR's padding bytes as they were
    in memory, so two serialisations of one message can differ there.)"""
    from rclpy.serialization import deserialize_message, serialize_message

    for msg in _messages():
        data = serialize_message(msg)
        back = deserialize_message(data, type(msg))
        assert back == msg, type(msg).__name__
        assert repr(back) == repr(msg)


def test_new_refuses_a_message_with_fields_missing_or_unknown() -> None:
    from geometry_msgs.msg import Vector3

    with pytest.raises(TypeError, match="Vector3: fields"):
        cv._new(Vector3, x=1.0, y=2.0)
    with pytest.raises(TypeError, match="Vector3: fields"):
        cv._new(Vector3, x=1.0, y=2.0, z=3.0, w=4.0)
    assert cv._new(Vector3, x=1.0, y=2.0, z=3.0) == Vector3(x=1.0, y=2.0, z=3.0)


def test_huge_finite_values_pass_and_non_finite_ones_are_named() -> None:
    from coop_stewart_sim.topics import FRAME_WORLD as W

    F = np.full(12, 1e300)  # finite, but its sum of squares overflows
    data = cv.leg_forces(3, 0.001, W, "motion", F)
    assert (
        cv.leg_forces_from_cdr(data, "/x", part="motion", frame=W, size=12)[1].tolist()
        == F.tolist()
    )
    for bad in (math.nan, math.inf, -math.inf):
        F[4] = bad
        data = cv.leg_forces(3, 0.001, W, "motion", F)
        with pytest.raises(cv.ConversionError, match="/x: force is not finite"):
            cv.leg_forces_from_cdr(data, "/x", part="motion", frame=W, size=12)


def test_each_message_has_its_own_header() -> None:
    """A caller may modify a message it built: nothing else changes with it."""
    from coop_stewart_sim.topics import FRAME_WORLD as W

    a = cv.pose(9, 0.001, W, np.zeros(3), np.eye(3))
    a.header.frame_id = "elsewhere"
    a.header.stamp.sec = 77
    b = cv.pose(9, 0.001, W, np.zeros(3), np.eye(3))
    assert (b.header.frame_id, b.header.stamp.sec, b.header.stamp.nanosec) == (W, 0, 9_000_000)


def test_the_builders_pass_rosidls_own_field_checks() -> None:
    """Under ``ROS_PYTHON_CHECK_FIELDS=1`` every message is built by its rosidl constructor,
    which checks each field's type and range: the builders give it what it accepts, and the
    messages equal the ones built without it."""
    import os
    import pickle
    import subprocess
    import sys

    code = (
        "import pickle, sys\n"
        "from tests.unit.test_convert import _messages\n"
        "sys.stdout.buffer.write(pickle.dumps([repr(m) for m in _messages()]))\n"
    )
    env = {**os.environ, "ROS_PYTHON_CHECK_FIELDS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, timeout=60, check=True
    )
    assert pickle.loads(out.stdout) == [repr(m) for m in _messages()]


@pytest.mark.parametrize(
    ("field_type", "numbers"),
    [
        ("double", False), ("sequence<double>", True), ("sequence<double, 6>", True),
        ("double[36]", True), ("sequence<boolean>", True), ("sequence<string>", False),
        ("string<8>[2]", False), ("sequence<geometry_msgs/Wrench>", False),
        ("geometry_msgs/Wrench[2]", False), ("std_msgs/Header", False), ("octet", False),
    ],
)  # fmt: skip
def test_the_maker_knows_which_fields_its_setter_converts(field_type: str, numbers: bool) -> None:
    assert cv._numbers(field_type) is numbers


def _cdr_cases() -> list[tuple[object, object, object]]:
    """(message, reader of the message, reader of its CDR bytes) for each step input."""
    from coop_stewart_sim.topics import FRAME_WORLD as W

    frames = ["g1", "g2"]
    s, a = _state(8)
    F = np.random.default_rng(2).normal(size=12)
    from coop_stewart_sim.model.coupled import PlatformContribution

    c = PlatformContribution(inertia=np.arange(36.0).reshape(6, 6) + 0.5, bias=a)
    sat = np.array([True, False, False, True, False, True])
    leg = {"part": "command", "frame": "base1", "size": 6}
    from coop_stewart_msgs.msg import ContactWrenches, LegForces, ObjectState
    from coop_stewart_msgs.msg import PlatformContribution as Msg

    return [
        (
            _obj(cv.object_state(5, 0.001, s, a), ObjectState),
            cv.object_state_from_msg,
            cv.object_state_from_cdr,
        ),
        (
            _obj(cv.contact_wrenches(5, 0.001, F, frames), ContactWrenches),
            lambda m: cv.contact_wrenches_from_msg(m, frames),
            lambda d: cv.contact_wrenches_from_cdr(d, frames),
        ),
        (
            _obj(cv.leg_forces(5, 0.001, "base1", "command", F[:6], sat), LegForces),
            lambda m: cv.leg_forces_from_msg(m, "/p/command", **leg),
            lambda d: cv.leg_forces_from_cdr(d, "/p/command", **leg),
        ),
        (
            _obj(cv.leg_forces(5, 0.001, W, "motion", F), LegForces),  # no flags: all False
            lambda m: cv.leg_forces_from_msg(m, "/m", part="motion", frame=W, size=12),
            lambda d: cv.leg_forces_from_cdr(d, "/m", part="motion", frame=W, size=12),
        ),
        (
            _obj(cv.contribution(5, 0.001, "g1", 1, c, a, a, a, 2.5), Msg),
            lambda m: cv.contribution_from_msg(m, "/c", frame="g1", index=1),
            lambda d: cv.contribution_from_cdr(d, "/c", frame="g1", index=1),
        ),
    ]


def _flat(value: object) -> list[object]:
    """A reader's result as plain numbers, for comparison."""
    out: list[object] = []
    for v in value if isinstance(value, tuple) else (value,):
        if isinstance(v, np.ndarray):
            out.append(v.tolist())
        elif hasattr(v, "x"):  # an ObjectState
            out.append(v.x.tolist())
        elif hasattr(v, "inertia"):  # a PlatformContribution
            out.append((v.inertia.tolist(), v.bias.tolist()))
        else:
            out.append(v)
    return out


@pytest.mark.ros
def test_the_step_inputs_read_from_their_bytes_equal_the_readers_of_the_message() -> None:
    """The oracle: rclpy's serialisation of the message, and the message's own reader."""
    from rclpy.serialization import serialize_message

    for msg, of_msg, of_cdr in _cdr_cases():
        data = serialize_message(msg)
        assert _flat(of_cdr(data)) == _flat(of_msg(msg)), type(msg).__name__
        # bytes past the message (as rclpy's serialisation may leave) are not the writer's
        # shape: the general reading, the same result
        assert _flat(of_cdr(data + b"\x00\x00")) == _flat(of_msg(msg)), type(msg).__name__
        if type(msg).__name__ in ("ObjectState", "ContactWrenches"):
            # the subscribers of one published message in a container read it once
            assert of_cdr(data) is of_cdr(data)


def _error(read: object, arg: object) -> str:
    try:
        read(arg)  # type: ignore[operator]
    except cv.ConversionError as exc:
        return str(exc)
    return "no error"


@pytest.mark.ros
def test_bad_inputs_read_from_their_bytes_name_what_the_message_readers_name() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    for msg, of_msg, of_cdr in _cdr_cases():
        name = type(msg).__name__
        bad = [("header", "frame_id", "elsewhere")]
        if name == "LegForces":
            bad += [("", "part", "internal"), ("", "force", [1.0, math.nan, 2.0])]
        if name == "PlatformContribution":
            bad += [("", "platform", 2), ("", "bias_wrench", np.array([math.inf] * 6))]
        if name == "ObjectState":
            bad += [("pose.orientation", "w", 3.0), ("twist.linear", "y", math.nan)]
        if name == "ContactWrenches":
            bad += [("", "frame_id", ["g2", "g1"])]
        for path, field, value in bad:
            m = deserialize_message(serialize_message(msg), type(msg))  # a copy
            target = m
            for part in [p for p in path.split(".") if p]:
                target = getattr(target, part)
            setattr(target, field, value)
            want = _error(of_msg, m)
            assert want != "no error", (name, field)
            assert _error(of_cdr, serialize_message(m)) == want, (name, field)
        data = serialize_message(msg)
        for cut in (3, 20, len(data) // 2):
            got = _error(of_cdr, data[:cut])
            assert got.startswith("/") and "bytes are not a" in got, (name, got)


@pytest.mark.ros
def test_big_endian_bytes_are_read_through_rclpy() -> None:
    from coop_tools.bag import make_typestore
    from rclpy.serialization import serialize_message

    store = make_typestore()
    for msg, of_msg, of_cdr in _cdr_cases():
        name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
        little = serialize_message(msg)
        big = bytes(
            store.serialize_cdr(store.deserialize_cdr(little, name), name, little_endian=False)
        )
        assert big[:2] == b"\x00\x00"
        assert _flat(of_cdr(big)) == _flat(of_msg(msg)), name


@pytest.mark.ros
def test_the_step_of_every_step_tagged_message_is_read_from_its_bytes() -> None:
    from coop_tools.bag import make_typestore
    from coop_tools.cdr import encoder
    from rclpy.serialization import serialize_message

    store = make_typestore()
    tagged = [expected for _, expected in _tagged()[1:]]  # all but the Clock
    for msg in [*tagged, _messages()[-1]]:  # and RunStatus: a header, then the step
        name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
        little = serialize_message(msg)
        exact = encoder(name, store)(msg)  # rosbags refuses rclpy's overlong ControllerState
        big = bytes(
            store.serialize_cdr(store.deserialize_cdr(exact, name), name, little_endian=False)
        )
        assert cv.step_of_cdr(little) == cv.step_of_cdr(big) == msg.step == 12, name
    with pytest.raises(cv.ConversionError, match="not a step-tagged message"):
        cv.step_of_cdr(b"\x00\x01\x00\x00\x00")


def _tagged() -> list[tuple[bytes, object]]:
    """(what a step-tagged builder writes, the message it must be, built here field by field
    with the rosidl constructors and scipy's rotations)."""
    from builtin_interfaces.msg import Time
    from coop_stewart_sim.model.coupled import PlatformContribution as Contribution
    from geometry_msgs.msg import Accel, Point, Pose, Quaternion, Twist, Vector3, Wrench
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header

    from coop_stewart_msgs.msg import (
        ContactWrenches,
        ControllerState,
        LegForces,
        ObjectState,
        PlatformContribution,
    )

    k, dt = 12, 0.001
    rng = np.random.default_rng(21)
    s, a = _state(6)
    F = rng.normal(size=12) * 100.0

    def head(frame: str) -> Header:
        return Header(stamp=Time(sec=0, nanosec=12_000_000), frame_id=frame)

    def v3(x: np.ndarray) -> Vector3:
        return Vector3(x=float(x[0]), y=float(x[1]), z=float(x[2]))

    def rotvec(R: np.ndarray) -> list[float]:
        return Rotation.from_matrix(R).as_rotvec().tolist()

    q = Rotation.from_matrix(s.R_WO).as_quat()
    c = Contribution(inertia=rng.normal(size=(6, 6)), bias=rng.normal(size=6))
    p_d, R_d = s.p_W + 0.01, Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix() @ s.R_WO
    v_cmd, theta, wrench = rng.normal(size=6), rng.normal(size=10), rng.normal(size=6)
    sat = F[:6] > 0
    names = [f"{p}.{u}" for p in ("p1", "p2") for u in cv.WRENCH_NAMES]
    return [
        (cv.clock(k, dt), Clock(clock=Time(sec=0, nanosec=12_000_000))),
        (
            cv.object_state(k, dt, s, a),
            ObjectState(
                header=head("world"), step=k,
                pose=Pose(position=Point(x=s.p_W[0], y=s.p_W[1], z=s.p_W[2]),
                          orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])),
                twist=Twist(linear=v3(s.v_W), angular=v3(s.w_W)),
                accel=Accel(linear=v3(a[:3]), angular=v3(a[3:])),
            ),
        ),
        (
            cv.contact_wrenches(k, dt, F, ["g1", "platform2_grasp"]),
            ContactWrenches(
                header=head("world"), step=k, frame_id=["g1", "platform2_grasp"],
                wrench=[Wrench(force=v3(F[i:]), torque=v3(F[i + 3:])) for i in (0, 6)],
            ),
        ),
        (
            cv.leg_forces(k, dt, "world", "motion", F),
            LegForces(header=head("world"), step=k, part="motion", force=F.tolist()),
        ),
        (
            cv.leg_forces(k, dt, "base1", "command", F[:6], sat),
            LegForces(header=head("base1"), step=k, part="command", force=F[:6].tolist(),
                      saturated=sat.tolist()),
        ),
        (
            cv.contribution(k, dt, "g1", 2, c, a, a + 1.0, F[:6], 3.5),
            PlatformContribution(
                header=head("g1"), step=k, platform=2,
                apparent_inertia=c.inertia.reshape(36).tolist(), bias_wrench=c.bias.tolist(),
                leg_length=a.tolist(), leg_velocity=(a + 1.0).tolist(), leg_force=F[:6].tolist(),
                cond_h=3.5,
            ),
        ),
        (
            cv.position_state(k, dt, s, p_d, R_d, v_cmd, theta, wrench),
            ControllerState(
                header=head("world"), step=k, names=cv.POSITION_NAMES,
                reference=[*p_d, *rotvec(R_d)], feedback=[*s.p_W, *rotvec(s.R_WO)],
                error=[*(s.p_W - p_d), *rotvec(s.R_WO @ R_d.T)], output=v_cmd.tolist(),
                estimate=theta.tolist(), wrench=wrench.tolist(),
            ),
        ),
        (
            cv.internal_state(k, dt, ["p1", "p2"], F, F + 1.0, F - 1.0),
            ControllerState(
                header=head("world"), step=k, names=names, reference=F.tolist(),
                feedback=(F + 1.0).tolist(), error=((F + 1.0) - F).tolist(),
                output=(F - 1.0).tolist(),
            ),
        ),
    ]  # fmt: skip


@pytest.mark.ros
def test_the_step_tagged_builders_write_the_message_field_by_field() -> None:
    """The bytes a node publishes (``convert``'s writers) against the message built here by
    name: rclpy reads back the same numbers (the rotation vectors, which the builders get from
    ``log_so3``, to 1e-12 of scipy's), the same strings and lengths, and the bytes are the
    recorder's encoder's own (zero padding, exact length)."""
    from coop_stewart_sim.nodes.cdr import FixedWriter
    from coop_tools.bag import make_typestore
    from coop_tools.cdr import encoder
    from coop_tools.intra import type_name

    store = make_typestore()
    for data, expected in _tagged():
        name = type(expected).__name__
        back = _obj(data, type(expected))
        shape = FixedWriter(back)
        want = FixedWriter(expected).values(expected)
        np.testing.assert_allclose(shape.values(back), want, rtol=0, atol=1e-12, err_msg=name)
        # the strings and lengths: the expected numbers in what was read make the expected bytes
        exact = encoder(type_name(type(expected)), store)
        assert shape.pack(*want) == exact(expected), name
        assert data == exact(back), name


def test_a_contact_wrench_per_frame_is_required() -> None:
    with pytest.raises(ValueError, match="12 wrench entries for 3 grasp frames"):
        cv.contact_wrenches(1, 0.001, np.zeros(12), ["a", "b", "c"])
