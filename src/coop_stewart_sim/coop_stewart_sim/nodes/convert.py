"""Messages <-> numpy: the only module that knows the layouts of the run's messages.

Builders take arrays in SI units (world frame unless a frame is named) and the lockstep step k;
stamps are the sim time ``t_k = k dt`` in whole nanoseconds, exactly as the embedded simulation's
bag writer computes them. Readers validate what arrives (``frame_id``, sizes, finiteness) and
raise :class:`ConversionError` naming the topic, the field and the value. The contents match
``coop_tools.bag.write_bag`` topic for topic, so that one analysis reads both kinds of bag.
The standard-typed topics (pose, legs, grasp and internal wrenches, estimate, ...) are built
here only for a live subscriber (the nodes publish them while someone listens); the bag gets
them from the recorder, which writes them from the step-tagged messages with the embedded
bag's writer (``coop_tools.derived``).
"""

from __future__ import annotations

import keyword
import math
import os
import struct
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    Inertia,
    InertiaStamped,
    Point,
    Pose,
    PoseStamped,
    Quaternion,
    Vector3,
    Wrench,
    WrenchStamped,
)
from numpy.typing import ArrayLike, NDArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from coop_stewart_msgs.msg import (
    ContactWrenches,
    ControllerState,
    LegForces,
    ObjectState,
    PlatformContribution,
    RunStatus,
)
from coop_stewart_sim import topics as tp
from coop_stewart_sim.model._kernels import arg as kn_arg
from coop_stewart_sim.model._kernels import pose_errors
from coop_stewart_sim.model.checks import all_finite
from coop_stewart_sim.model.coupled import PlatformContribution as Contribution
from coop_stewart_sim.model.integrator import ObjectState as State
from coop_stewart_sim.nodes.cdr import FixedWriter, field_element
from coop_stewart_sim.runtime.monitors import (
    MonitorEvent,
    diagnostic_statuses,
)

__all__ = [
    "ConversionError",
    "clock",
    "contact_wrenches",
    "contact_wrenches_from_cdr",
    "contact_wrenches_from_msg",
    "contribution",
    "contribution_from_cdr",
    "contribution_from_msg",
    "grasp_wrenches",
    "inertia",
    "internal_state",
    "joint_state",
    "leg_forces",
    "leg_forces_from_cdr",
    "leg_forces_from_msg",
    "matrix_from_quaternion",
    "monitor_diagnostics",
    "object_state",
    "object_state_from_cdr",
    "object_state_from_msg",
    "pose",
    "position_state",
    "quaternion_from_matrix",
    "run_status",
    "stamp_ns",
    "step_of_cdr",
    "wrench_in_frame",
]

F64 = NDArray[np.float64]
NS_PER_S = 1_000_000_000
#: Max deviation of a received orientation quaternion from unit norm (-).
QUATERNION_NORM_TOL = 1e-6
POSITION_NAMES = ["x[m]", "y[m]", "z[m]", "rx[rad]", "ry[rad]", "rz[rad]"]
WRENCH_NAMES = ["fx[N]", "fy[N]", "fz[N]", "tx[N m]", "ty[N m]", "tz[N m]"]


#: ``ROS_PYTHON_CHECK_FIELDS=1`` (rosidl's switch for its field checks): :func:`_new` then
#: builds messages with their own constructor, which checks every field.
_CHECK_FIELDS = os.environ.get("ROS_PYTHON_CHECK_FIELDS", "") == "1"
#: The maker :func:`_new` generated for each message class.
_MAKERS: dict[type, Callable[..., Any]] = {}


def _maker(cls: Any) -> Callable[..., Any]:
    """``make(*, field, ...)`` of message class ``cls``: the instance, rosidl's checks off, each
    field set as the class's own setter sets it with its checks off: an array or sequence of
    numbers through that setter (it makes the ``array.array`` or ``numpy`` array), any other
    field straight into its slot (which is all its setter does). Every field is a required
    keyword. Generated code, as :func:`coop_tools.cdr.encoder`'s."""
    types = cls.get_fields_and_field_types()  # name -> 'double', 'sequence<double>', ...
    names = list(types)
    if _CHECK_FIELDS or any(keyword.iskeyword(n) for n in names):

        def construct(**fields: Any) -> Any:
            if fields.keys() != set(names):
                raise TypeError("not every field given once")
            return cls(**fields)

        return construct
    lines = [f"def make(*, {', '.join(names)}):", "    m = new(cls)", "    m._check_fields = False"]
    for name in names:
        direct = not _numbers(types[name])
        lines.append(f"    m._{name} = {name}" if direct else f"    m.{name} = {name}")
    lines.append("    return m")
    scope: dict[str, Any] = {"new": cls.__new__, "cls": cls}
    exec(compile("\n".join(lines), f"<maker of {cls.__name__}>", "exec"), scope)
    return scope["make"]  # type: ignore[no-any-return]


def _numbers(field_type: str) -> bool:
    """Whether a rosidl field type (``sequence<double, 6>``, ``double[36]``, ``sequence<string>``,
    ``geometry_msgs/Wrench``, ...) is an array or sequence of numbers (or booleans)."""
    kind, element = field_element(field_type)
    return kind != "single" and "/" not in element and not element.startswith(("string", "wstring"))


def _new(cls: Any, **fields: Any) -> Any:
    """``cls(**fields)`` with every field of the message given, at a fraction of its cost.

    A rosidl-generated constructor first builds a default value of every sub-message, also for
    the fields it is given (and imports their classes again): ``ObjectState(...)`` costs
    13 us here before its fields are set. :func:`_maker` sets the given ones only. Under
    ``ROS_PYTHON_CHECK_FIELDS=1`` it is the constructor.

    Raises:
        TypeError: ``fields`` are not exactly the message's fields.
    """
    make = _MAKERS.get(cls)
    if make is None:
        make = _MAKERS[cls] = _maker(cls)
    try:
        return make(**fields)
    except TypeError as exc:
        names = sorted(cls.get_fields_and_field_types())
        raise TypeError(
            f"{cls.__name__}: fields {sorted(fields)} are not its fields {names} ({exc})"
        ) from None


class ConversionError(ValueError):
    """A received message is malformed: wrong frame, size, step or a non-finite value."""


# ------------------------------------------------------------------------------------ helpers


def stamp_ns(k: int, dt: float) -> int:
    """Sim time of step k in whole ns (``rint(k dt 1e9)``, as the embedded bag writer)."""
    return round(k * dt * NS_PER_S)  # ties to even, as np.rint


#: ``(sec, nanosec)`` of the latest steps' stamps, by ``(k, dt)``: the messages of a step
#: share them (about 11 a step on the critical path of a run).
_STAMPS: dict[tuple[int, float], tuple[int, int]] = {}
_STAMPS_MAX = 64


def _stamp(k: int, dt: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of step k's stamp."""
    key = (k, dt)
    st = _STAMPS.get(key)
    if st is None:
        if len(_STAMPS) >= _STAMPS_MAX:
            _STAMPS.clear()
        st = _STAMPS[key] = divmod(stamp_ns(k, dt), NS_PER_S)
    return st


def _header(k: int, dt: float, frame: str) -> Header:
    """A new Header of step k in ``frame`` (each message its own: a caller may modify it)."""
    sec, ns = _stamp(k, dt)
    return _new(Header, stamp=_new(Time, sec=sec, nanosec=ns), frame_id=frame)


#: The writer of each shape of step-tagged message published so far (a run has a handful).
_WRITERS: dict[tuple[Any, ...], FixedWriter] = {}


def _writer(key: tuple[Any, ...], sample: Callable[[], Any]) -> FixedWriter:
    """The :class:`~coop_stewart_sim.nodes.cdr.FixedWriter` of the messages shaped like
    ``sample()`` (made on first use of ``key``: the shape's strings and lengths)."""
    w = _WRITERS.get(key)
    if w is None:
        w = _WRITERS[key] = FixedWriter(sample())
    return w


_CLOCK = FixedWriter(Clock())
_OBJECT_STATE = FixedWriter(ObjectState(header=Header(frame_id=tp.FRAME_WORLD)))


def _wrench(w: ArrayLike) -> Wrench:
    fx, fy, fz, tx, ty, tz = np.asarray(w, dtype=np.float64).tolist()
    return _new(
        Wrench, force=_new(Vector3, x=fx, y=fy, z=fz), torque=_new(Vector3, x=tx, y=ty, z=tz)
    )


def quaternion_from_matrix(R: ArrayLike) -> list[float]:
    """Unit quaternion ``[x, y, z, w]`` of a rotation matrix, bit for bit scipy's ``from_matrix``.

    The same branch choice (largest of the diagonal and the trace) and hence the same sign as
    the embedded simulation's bag, at a tenth of scipy's cost for a single rotation.
    """
    return _quaternion_of_rows(np.asarray(R, dtype=np.float64).reshape(9).tolist())


def _quaternion_of_rows(m: Sequence[float]) -> list[float]:
    """:func:`quaternion_from_matrix` of the 9 entries of a rotation matrix, row-major."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    tr = m00 + m11 + m22
    vals = [m00, m11, m22, tr]
    c = vals.index(max(vals))
    if c == 0:
        q = [1.0 - tr + 2.0 * m00, m10 + m01, m20 + m02, m21 - m12]
    elif c == 1:
        q = [m01 + m10, 1.0 - tr + 2.0 * m11, m21 + m12, m02 - m20]
    elif c == 2:
        q = [m02 + m20, m12 + m21, 1.0 - tr + 2.0 * m22, m10 - m01]
    else:
        q = [m21 - m12, m02 - m20, m10 - m01, 1.0 + tr]
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [x / n for x in q]


def matrix_from_quaternion(q: Sequence[float]) -> F64:
    """Rotation matrix of a quaternion ``[x, y, z, w]`` (normalised first, as scipy does)."""
    return np.array(_rows_of_quaternion(q)).reshape(3, 3)


def _rows_of_quaternion(q: Sequence[float]) -> list[float]:
    """The 9 entries, row-major, of :func:`matrix_from_quaternion`."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return [
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w),
        2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w),
        2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y),
    ]  # fmt: skip


def _pose(p: ArrayLike, R: ArrayLike) -> Pose:
    q = quaternion_from_matrix(R)
    pv = np.asarray(p, dtype=np.float64)
    return Pose(
        position=Point(x=float(pv[0]), y=float(pv[1]), z=float(pv[2])),
        orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
    )


def _finite(topic: str, field: str, values: ArrayLike, size: int | None = None) -> F64:
    arr = np.asarray(values, dtype=np.float64)
    if size is not None and arr.size != size:
        raise ConversionError(f"{topic}: {field} has {arr.size} entries, expected {size}")
    if not all_finite(arr):
        raise ConversionError(f"{topic}: {field} is not finite: {arr.tolist()}")
    return arr


def _finite_values(
    topic: str, fields: Sequence[tuple[str, int, int]], values: Sequence[float]
) -> None:
    """Raise naming the first of ``fields`` (name, start, stop in ``values``) that holds a NaN
    or an inf."""
    if all(map(math.isfinite, values)):
        return
    for field, i, j in fields:
        part = list(values[i:j])
        if not all(map(math.isfinite, part)):
            raise ConversionError(f"{topic}: {field} is not finite: {part}")


def _frozen(*arrays: F64) -> None:
    for a in arrays:
        a.flags.writeable = False


class _LastMessage:
    """The result of a conversion for the last message object it was given.

    In a container (:mod:`coop_tools.intra`) every member's subscription gets the SAME message
    object, so the four subscribers of ``/object/state`` convert it once; between processes each
    message is a new object and this never hits. The arrays returned are read-only, as they
    are shared.
    """

    __slots__ = ("msg", "value")

    def __init__(self) -> None:
        self.msg: Any = None
        self.value: Any = None


_last_state = _LastMessage()
#: where each field of /object/state sits in the values object_state_from_msg checks
_STATE_FIELDS = (
    ("pose.position", 0, 3), ("twist.linear", 3, 6), ("twist.angular", 6, 9), ("accel", 9, 15),
    ("orientation", 15, 19),
)  # fmt: skip
_last_contact = _LastMessage()


def _frame_id(topic: str, frame_id: str, expected: str) -> None:
    if frame_id != expected:
        raise ConversionError(f"{topic}: frame_id {frame_id!r}, expected {expected!r}")


def _xyz(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _wrench_row(w: Wrench) -> tuple[float, ...]:
    return (*_xyz(w.force), *_xyz(w.torque))


# ------------------------------------------------------------------------- received bytes
#
# The nodes subscribe to their step inputs raw: rclpy's deserialisation builds the message
# object through its generated constructor (48 us for /object/state here, 15 to 30 us for
# the others), where these read the numbers straight from the CDR bytes (XCDR1 little endian,
# what ROS 2 sends: primitives aligned to their size counted from the end of the 4-byte
# encapsulation header, strings and sequences a uint32 length aligned to 4, no alignment before
# an empty sequence) and hand them to the same checks as the ``*_from_msg`` readers. Bytes of
# another encapsulation (big endian) go through rclpy's deserialisation and those readers.
# First, the leg forces, contributions and contact wrenches try the shape the subscriber
# expects (``FixedWriter.matches``: the length and the baked-in bytes of the frame, part, grasp
# names and lengths compared as bytes; the numbers then read where the writer puts them);
# bytes of another shape, another platform index or a number that is not finite go on to the
# general reading, which names what is wrong.

_CDR_LE = b"\x00\x01"
_U32 = struct.Struct("<I").unpack_from
_U64 = struct.Struct("<Q").unpack_from
_STEP_U32 = struct.Struct("<QI").unpack_from  # a step, then a uint32 (a length, an index)
_STATE_DOUBLES = struct.Struct("<19d").unpack_from
_F8 = np.dtype("<f8")
_U1 = np.dtype(np.uint8)
_MALFORMED = (struct.error, IndexError, UnicodeDecodeError, ValueError)


def _string_at(data: bytes, pos: int) -> tuple[str, int]:
    """The CDR string whose uint32 length is at ``pos`` (4-aligned), and the offset after it."""
    (n,) = _U32(data, pos)
    end = pos + 4 + n
    if n < 1 or data[end - 1] != 0:
        raise ValueError(f"no string at byte {pos}")
    return data[pos + 4 : end - 1].decode(), end


def _aligned(pos: int, n: int) -> int:
    """``pos`` (bytes, the 4-byte encapsulation header included) aligned to ``n``."""
    return pos + (-(pos - 4) % n)


def _head(data: bytes, topic: str, msg_type: Any) -> tuple[str, int] | None:
    """``header.frame_id`` and the offset of the step after it (8-aligned) of a step-tagged
    message, None if the bytes are not little-endian CDR (the stamp is not read: the step
    names the message)."""
    if len(data) < 16:
        raise ConversionError(f"{topic}: {len(data)} bytes are not a {msg_type.__name__}")
    if data[:2] != _CDR_LE:
        return None
    frame, end = _string_at(data, 12)
    return frame, _aligned(end, 8)


def _malformed(topic: str, msg_type: Any, data: bytes, exc: Exception) -> ConversionError:
    return ConversionError(f"{topic}: {len(data)} bytes are not a {msg_type.__name__}: {exc}")


def _deserialize(data: bytes, msg_type: Any) -> Any:
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, msg_type)


def step_of_cdr(data: bytes) -> int:
    """The step of a step-tagged message (a ``std_msgs/Header header`` then ``uint64 step``)
    from its CDR bytes, little or big endian.

    Raises:
        ConversionError: the bytes are too short or not CDR.
    """
    try:
        if data[:2] == _CDR_LE:
            return int(_U64(data, _aligned(_string_at(data, 12)[1], 8))[0])
        if data[:2] != b"\x00\x00":
            raise ValueError(f"encapsulation {data[:2].hex()}")
        (n,) = struct.unpack_from(">I", data, 12)
        return int(struct.unpack_from(">Q", data, _aligned(16 + n, 8))[0])
    except _MALFORMED as exc:
        raise ConversionError(f"{len(data)} bytes are not a step-tagged message: {exc}") from None


def object_state_from_cdr(data: bytes) -> tuple[int, State, F64]:
    """:func:`object_state_from_msg` of ``/object/state``'s CDR bytes."""
    if data is _last_state.msg:
        return _last_state.value  # type: ignore[no-any-return]
    topic = tp.OBJECT_STATE
    try:
        head = _head(data, topic, ObjectState)
        if head is None:
            return object_state_from_msg(_deserialize(data, ObjectState))
        frame, pos = head
        (step,) = _U64(data, pos)
        v = _STATE_DOUBLES(data, pos + 8)  # pose (p, q), twist (v, w), accel
    except ConversionError:
        raise  # a check of the message's values, or too few bytes: named already
    except _MALFORMED as exc:
        raise _malformed(topic, ObjectState, data, exc) from None
    value = _object_state(frame, step, (*v[0:3], *v[7:19], *v[3:7]))
    _last_state.msg, _last_state.value = data, value
    return value


def contact_wrenches_from_cdr(data: bytes, frames: Sequence[str]) -> tuple[int, F64]:
    """:func:`contact_wrenches_from_msg` of ``/object/contact_wrenches``' CDR bytes."""
    if data is _last_contact.msg and _last_contact.value[0] == list(frames):
        return _last_contact.value[1]  # type: ignore[no-any-return]
    w = _contact_writer(tuple(frames))
    if w.matches(data):
        F = np.frombuffer(data, _F8, 6 * len(frames), w.offsets["wrench[0].force.x"])
        if all_finite(F):
            value = (_U64(data, w.offsets["step"])[0], F)
            _last_contact.msg, _last_contact.value = data, (list(frames), value)
            return value
    topic = tp.OBJECT_CONTACT_WRENCHES
    try:
        head = _head(data, topic, ContactWrenches)
        if head is None:
            return contact_wrenches_from_msg(_deserialize(data, ContactWrenches), frames)
        frame, pos = head
        step, n = _STEP_U32(data, pos)
        pos = _aligned(pos + 12, 8) if n else pos + 12
        wrenches = np.frombuffer(data, _F8, 6 * n, pos)
        pos += 48 * n
        (count,) = _U32(data, pos)
        pos += 4
        grasps = []
        for _ in range(count):
            name, pos = _string_at(data, _aligned(pos, 4))
            grasps.append(name)
    except ConversionError:
        raise  # a check of the message's values, or too few bytes: named already
    except _MALFORMED as exc:
        raise _malformed(topic, ContactWrenches, data, exc) from None
    value = _contact_wrenches(frame, step, grasps, wrenches, frames)
    _last_contact.msg, _last_contact.value = data, (list(frames), value)
    return value


def leg_forces_from_cdr(
    data: bytes, topic: str, *, part: str, frame: str, size: int
) -> tuple[int, F64, NDArray[np.bool_]]:
    """:func:`leg_forces_from_msg` of a LegForces message's CDR bytes."""
    for m in (size, 0):  # with saturation flags, or none
        w = _legs_writer(frame, part, size, m)
        if w.matches(data):
            force = np.frombuffer(data, _F8, size, w.offsets["force[0]"])
            if all_finite(force):
                at = w.offsets["saturated[0]"] if m else 0
                sat = (
                    np.frombuffer(data, _U1, m, at).astype(np.bool_) if m else np.zeros(size, bool)
                )
                return _U64(data, w.offsets["step"])[0], force, sat
            break
    try:
        head = _head(data, topic, LegForces)
        if head is None:
            msg = _deserialize(data, LegForces)
            return leg_forces_from_msg(msg, topic, part=part, frame=frame, size=size)
        got_frame, pos = head
        (step,) = _U64(data, pos)
        got_part, pos = _string_at(data, pos + 8)
        pos = _aligned(pos, 4)
        (n,) = _U32(data, pos)
        pos = _aligned(pos + 4, 8) if n else pos + 4
        force = np.frombuffer(data, _F8, n, pos)
        pos = _aligned(pos + 8 * n, 4)
        (m,) = _U32(data, pos)
        sat = np.frombuffer(data, _U1, m, pos + 4).astype(np.bool_)
    except ConversionError:
        raise  # a check of the message's values, or too few bytes: named already
    except _MALFORMED as exc:
        raise _malformed(topic, LegForces, data, exc) from None
    return _leg_forces(got_frame, step, got_part, force, sat, topic,
                       part=part, frame=frame, size=size)  # fmt: skip


def contribution_from_cdr(
    data: bytes, topic: str, *, frame: str, index: int
) -> tuple[int, Contribution]:
    """:func:`contribution_from_msg` of a PlatformContribution message's CDR bytes."""
    w = _contribution_writer(frame)
    if w.matches(data):
        step, platform = _STEP_U32(data, w.offsets["step"])
        at = w.offsets["apparent_inertia[0]"]  # the bias follows the 36 entries
        J, b = np.frombuffer(data, _F8, 36, at), np.frombuffer(data, _F8, 6, at + 288)
        if platform == index and all_finite(J) and all_finite(b):
            return step, Contribution(inertia=J.reshape(6, 6), bias=b)
    try:
        head = _head(data, topic, PlatformContribution)
        if head is None:
            msg = _deserialize(data, PlatformContribution)
            return contribution_from_msg(msg, topic, frame=frame, index=index)
        got_frame, pos = head
        step, platform = _STEP_U32(data, pos)
        at = _aligned(pos + 12, 8)  # apparent inertia (36), bias (6), then the legs and cond
        inertia, bias = np.frombuffer(data, _F8, 36, at), np.frombuffer(data, _F8, 6, at + 288)
    except ConversionError:
        raise  # a check of the message's values, or too few bytes: named already
    except _MALFORMED as exc:
        raise _malformed(topic, PlatformContribution, data, exc) from None
    return _contribution(got_frame, step, platform, inertia, bias, topic,
                         frame=frame, index=index)  # fmt: skip


# ------------------------------------------------------------------------------ object world


def clock(k: int, dt: float) -> bytes:
    """``/clock`` of step k (CDR bytes)."""
    return _CLOCK.pack(*_stamp(k, dt))


def object_state(k: int, dt: float, state: State, accel_prev: ArrayLike) -> bytes:
    """``/object/state`` of step k (CDR bytes); ``accel_prev`` = ``[p_ddot; w_dot]`` of step
    k-1 (world)."""
    x = state.x.tolist()  # p (3), R row-major (9), v (3), w (3)
    a = np.asarray(accel_prev, dtype=np.float64).tolist()
    sec, ns = _stamp(k, dt)
    # header.stamp, step, pose (position, orientation x y z w), twist (v, w), accel
    return _OBJECT_STATE.pack(
        sec, ns, k, x[0], x[1], x[2], *_quaternion_of_rows(x[3:12]), *x[12:18], *a
    )


def object_state_from_msg(msg: ObjectState) -> tuple[int, State, F64]:
    """(k, state k, acceleration of step k-1) from ``/object/state`` (arrays read-only)."""
    if msg is _last_state.msg:
        return _last_state.value  # type: ignore[no-any-return]
    po, tw, ac = msg.pose, msg.twist, msg.accel
    o, pp = po.orientation, po.position
    values = (
        pp.x, pp.y, pp.z, *_xyz(tw.linear), *_xyz(tw.angular),
        *_xyz(ac.linear), *_xyz(ac.angular), o.x, o.y, o.z, o.w,
    )  # fmt: skip
    value = _object_state(msg.header.frame_id, int(msg.step), values)
    _last_state.msg, _last_state.value = msg, value
    return value


def _object_state(frame_id: str, step: int, values: Sequence[float]) -> tuple[int, State, F64]:
    """The checks and the result of :func:`object_state_from_msg`; ``values``: position,
    linear and angular velocity, linear and angular acceleration, quaternion ``[x, y, z, w]``."""
    topic = tp.OBJECT_STATE
    _frame_id(topic, frame_id, tp.FRAME_WORLD)
    _finite_values(topic, _STATE_FIELDS, values)
    q = values[15:19]
    if abs(math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) - 1.0) > (
        QUATERNION_NORM_TOL
    ):
        raise ConversionError(f"{topic}: orientation {list(q)} is not a unit quaternion")
    # [p, R row-major, v, w]: R of the normalised quaternion is a rotation by construction
    # and every value was checked finite above, so the state needs no second validation
    x = np.array((*values[0:3], *_rows_of_quaternion(q), *values[3:9]))
    a = np.array(values[9:15])
    a.flags.writeable = False
    return step, State.trusted(x), a


def pose(k: int, dt: float, frame: str, p: ArrayLike, R: ArrayLike) -> PoseStamped:
    """PoseStamped of position ``p`` (m) and orientation ``R`` (body to ``frame``)."""
    return PoseStamped(header=_header(k, dt, frame), pose=_pose(p, R))


def contact_wrenches(k: int, dt: float, F_e: ArrayLike, frames: Sequence[str]) -> bytes:
    """``/object/contact_wrenches`` (CDR bytes): (6N,) wrenches by the platforms on the
    object, world, one per grasp frame of ``frames``."""
    F = np.asarray(F_e, dtype=np.float64).reshape(-1).tolist()
    if len(F) != 6 * len(frames):
        raise ValueError(f"{len(F)} wrench entries for {len(frames)} grasp frames")
    # header.stamp, step, each wrench (force x y z, torque x y z)
    return _contact_writer(tuple(frames)).pack(*_stamp(k, dt), k, *F)


def _contact_writer(frames: tuple[str, ...]) -> FixedWriter:
    return _writer(
        ("contact", frames),
        lambda: ContactWrenches(
            header=Header(frame_id=tp.FRAME_WORLD),
            wrench=[Wrench() for _ in frames],
            frame_id=list(frames),
        ),
    )


def contact_wrenches_from_msg(msg: ContactWrenches, frames: Sequence[str]) -> tuple[int, F64]:
    """(k, (6N,) contact wrenches in world, platform order; read-only)."""
    if msg is _last_contact.msg and _last_contact.value[0] == list(frames):
        return _last_contact.value[1]  # type: ignore[no-any-return]
    rows = [_wrench_row(w) for w in msg.wrench]
    value = _contact_wrenches(msg.header.frame_id, int(msg.step), list(msg.frame_id), rows, frames)
    _last_contact.msg, _last_contact.value = msg, (list(frames), value)
    return value


def _contact_wrenches(
    frame_id: str, step: int, grasps: list[str], wrenches: Any, frames: Sequence[str]
) -> tuple[int, F64]:
    """The checks and the result of :func:`contact_wrenches_from_msg`."""
    topic = tp.OBJECT_CONTACT_WRENCHES
    _frame_id(topic, frame_id, tp.FRAME_WORLD)
    if grasps != list(frames):
        raise ConversionError(f"{topic}: grasp frames {grasps}, expected {list(frames)}")
    F = _finite(topic, "wrench", wrenches, 6 * len(frames)).reshape(-1)
    _frozen(F)
    return step, F


def wrench_in_frame(
    k: int, dt: float, frame: str, F_W: ArrayLike, R_WF: ArrayLike
) -> WrenchStamped:
    """WrenchStamped of the world wrench ``F_W`` (6,) expressed in the axes of frame F.

    The moment stays about the same point; only the coordinates change (``R_WF^T``).
    """
    F = np.asarray(F_W, dtype=np.float64)
    RT = np.asarray(R_WF, dtype=np.float64).T
    return WrenchStamped(
        header=_header(k, dt, frame), wrench=_wrench(np.concatenate([RT @ F[:3], RT @ F[3:]]))
    )


def grasp_wrenches(
    k: int,
    dt: float,
    frames: Sequence[str],
    F_W: ArrayLike,
    R_WO: ArrayLike,
    R_OG: Sequence[ArrayLike],
) -> list[WrenchStamped]:
    """One WrenchStamped per grasp from the stacked world wrenches ``F_W`` (6N,), each in the
    axes of its grasp frame ``R_WG = R_WO R_OG`` (moments about the grasp point)."""
    rows = np.asarray(F_W, dtype=np.float64).reshape(-1, 6)
    R = np.asarray(R_WO, dtype=np.float64)
    return [
        wrench_in_frame(k, dt, f, rows[i], R @ np.asarray(R_OG[i], dtype=np.float64))
        for i, f in enumerate(frames)
    ]


def inertia(k: int, dt: float, frame: str, theta: ArrayLike) -> InertiaStamped:
    """InertiaStamped of ``theta = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`` (kg, kg m^2), CoM."""
    th = [float(x) for x in np.asarray(theta, dtype=np.float64)]
    return InertiaStamped(
        header=_header(k, dt, frame),
        inertia=Inertia(
            m=th[0], com=Vector3(), ixx=th[1], ixy=th[2], ixz=th[3], iyy=th[4], iyz=th[5], izz=th[6]
        ),
    )


# ------------------------------------------------------------------------------- leg forces


def leg_forces(
    k: int, dt: float, frame: str, part: str, F: ArrayLike, saturated: ArrayLike | None = None
) -> bytes:
    """A LegForces message (CDR bytes): leg forces ``F`` (N) of ``part``, in ``frame``."""
    force = np.asarray(F, dtype=np.float64).reshape(-1).tolist()
    # a bool array's tolist() is Python bools (what struct's "?" packs)
    sat = [] if saturated is None else np.asarray(saturated, dtype=np.bool_).reshape(-1).tolist()
    # header.stamp, step, force, saturated
    return _legs_writer(frame, part, len(force), len(sat)).pack(*_stamp(k, dt), k, *force, *sat)


def _legs_writer(frame: str, part: str, n: int, m: int) -> FixedWriter:
    """LegForces in ``frame`` of ``part``, n forces and m saturation flags."""
    return _writer(
        ("legs", frame, part, n, m),
        lambda: LegForces(
            header=Header(frame_id=frame), part=part, force=[0.0] * n, saturated=[False] * m
        ),
    )


def leg_forces_from_msg(
    msg: LegForces, topic: str, *, part: str, frame: str, size: int
) -> tuple[int, F64, NDArray[np.bool_]]:
    """(k, forces (size,), saturation flags (size,), all False if the message has none)."""
    force = np.frombuffer(msg.force, dtype=np.float64)
    sat = np.asarray(msg.saturated, dtype=np.bool_)
    return _leg_forces(msg.header.frame_id, int(msg.step), msg.part, force, sat, topic,
                       part=part, frame=frame, size=size)  # fmt: skip


def _leg_forces(
    frame_id: str, step: int, got_part: str, force: F64, sat: NDArray[np.bool_], topic: str,
    *, part: str, frame: str, size: int,
) -> tuple[int, F64, NDArray[np.bool_]]:  # fmt: skip
    """The checks and the result of :func:`leg_forces_from_msg`."""
    _frame_id(topic, frame_id, frame)
    if got_part != part:
        raise ConversionError(f"{topic}: part {got_part!r}, expected {part!r}")
    F = _finite(topic, "force", force, size)
    if not sat.size:
        sat = np.zeros(size, bool)
    if sat.size != size:
        raise ConversionError(f"{topic}: saturated has {sat.size} entries, expected {size}")
    return step, F, sat


# --------------------------------------------------------------------------------- platforms


def contribution(
    k: int,
    dt: float,
    frame: str,
    index: int,
    c: Contribution,
    lengths: ArrayLike,
    velocities: ArrayLike,
    forces: ArrayLike,
    cond_H: float,
) -> bytes:
    """``/<p>/contribution`` of platform ``index`` (1-based) at step k (world, grasp point;
    CDR bytes)."""
    values = np.concatenate(
        [np.reshape(c.inertia, 36), np.reshape(c.bias, 6), np.reshape(lengths, 6),
         np.reshape(velocities, 6), np.reshape(forces, 6), [cond_H]]
    )  # fmt: skip
    return contribution_of_values(k, dt, frame, index, values)


def contribution_of_values(k: int, dt: float, frame: str, index: int, values: F64) -> bytes:
    """:func:`contribution` from its numbers in one (61,) array: apparent inertia (36,
    row-major), bias wrench, leg lengths, velocities, forces (6 each), cond(H)
    (``runtime.quiet.CONTRIBUTION_VALUES``)."""
    # header.stamp, step, platform, apparent inertia (row-major), bias, legs, cond_h
    return _contribution_writer(frame).pack(*_stamp(k, dt), k, index, *values.tolist())


def _contribution_writer(frame: str) -> FixedWriter:
    return _writer(
        ("contribution", frame), lambda: PlatformContribution(header=Header(frame_id=frame))
    )


def contribution_from_msg(
    msg: PlatformContribution, topic: str, *, frame: str, index: int
) -> tuple[int, Contribution]:
    return _contribution(
        msg.header.frame_id, int(msg.step), int(msg.platform), msg.apparent_inertia,
        msg.bias_wrench, topic, frame=frame, index=index,
    )  # fmt: skip


def _contribution(
    frame_id: str, step: int, platform: int, inertia: Any, bias: Any, topic: str,
    *, frame: str, index: int,
) -> tuple[int, Contribution]:  # fmt: skip
    """The checks and the result of :func:`contribution_from_msg`."""
    _frame_id(topic, frame_id, frame)
    if platform != index:
        raise ConversionError(f"{topic}: platform {platform}, expected {index}")
    J = _finite(topic, "apparent_inertia", inertia, 36).reshape(6, 6)
    b = _finite(topic, "bias_wrench", bias, 6)
    return step, Contribution(inertia=J, bias=b)


def joint_state(
    k: int, dt: float, frame: str, lengths: ArrayLike, velocities: ArrayLike, forces: ArrayLike
) -> JointState:
    """``/<p>/legs``: position = length (m), velocity (m/s), effort = applied force (N)."""
    return JointState(
        header=_header(k, dt, frame),
        name=tp.leg_names(),
        position=np.asarray(lengths, dtype=np.float64).tolist(),
        velocity=np.asarray(velocities, dtype=np.float64).tolist(),
        effort=np.asarray(forces, dtype=np.float64).tolist(),
    )


def monitor_diagnostics(
    k: int, dt: float, node: str, events: Sequence[MonitorEvent]
) -> DiagnosticArray:
    """``/diagnostics`` of one node's monitor events at step k: one status per platform
    (:func:`~coop_stewart_sim.runtime.monitors.diagnostic_statuses`)."""
    statuses = [
        DiagnosticStatus(
            level=bytes([st.level]),
            name=st.name,
            message=st.message,
            hardware_id=st.hardware_id,
            values=[KeyValue(key=key, value=value) for key, value in st.values],
        )
        for st in diagnostic_statuses(node, events)
    ]
    return DiagnosticArray(header=_header(k, dt, tp.FRAME_WORLD), status=statuses)


# ------------------------------------------------------------------------------- controllers


def position_state(
    k: int,
    dt: float,
    state: State,
    p_d: ArrayLike,
    R_d: ArrayLike,
    v_cmd: ArrayLike,
    theta_hat: ArrayLike,
    wrench_W: ArrayLike,
) -> bytes:
    """``/position_controller/state`` (CDR bytes): reference / feedback / error as
    [p (m); rotvec (rad)], output ``v_cmd``, the estimate ``theta_hat`` and the object wrench
    asked for (world)."""
    pose = np.empty(18)  # reference, feedback, error: [p; rotvec] each
    pose_errors(kn_arg(state.x), kn_arg(p_d).reshape(3), kn_arg(R_d).reshape(3, 3), pose)
    out = np.asarray(v_cmd, dtype=np.float64).reshape(-1).tolist()
    est = np.asarray(theta_hat, dtype=np.float64).reshape(-1).tolist()
    wrench = np.asarray(wrench_W, dtype=np.float64).reshape(-1).tolist()
    shape = (6, len(out), len(est), len(wrench))
    w = _writer(("position", *shape), lambda: _controller_sample(POSITION_NAMES, *shape))
    # header.stamp, step, reference, feedback, error, output, estimate, wrench
    return w.pack(*_stamp(k, dt), k, *pose.tolist(), *out, *est, *wrench)


def internal_state(
    k: int,
    dt: float,
    platforms: Sequence[str],
    reference: ArrayLike,
    measured: ArrayLike,
    output: ArrayLike,
) -> bytes:
    """``/internal_force_controller/state`` (CDR bytes): P F_int_d, P F_e (one step old),
    P (F_d - K_f y)."""
    ref = np.asarray(reference, dtype=np.float64).reshape(-1)
    meas = np.asarray(measured, dtype=np.float64).reshape(-1)
    out = np.asarray(output, dtype=np.float64).reshape(-1).tolist()
    names = [f"{p}.{u}" for p in platforms for u in WRENCH_NAMES]
    shape = (len(ref), len(out), 0, 0)
    w = _writer(("internal", tuple(names), *shape), lambda: _controller_sample(names, *shape))
    # header.stamp, step, reference, feedback, error, output (no estimate, no wrench)
    return w.pack(*_stamp(k, dt), k, *ref.tolist(), *meas.tolist(), *(meas - ref).tolist(), *out)


def _controller_sample(
    names: Sequence[str], n: int, n_out: int, n_est: int, n_wrench: int
) -> ControllerState:
    """A ControllerState of these names and lengths (reference, feedback and error n each)."""
    return ControllerState(
        header=Header(frame_id=tp.FRAME_WORLD), names=list(names), reference=[0.0] * n,
        feedback=[0.0] * n, error=[0.0] * n, output=[0.0] * n_out, estimate=[0.0] * n_est,
        wrench=[0.0] * n_wrench,
    )  # fmt: skip


# ---------------------------------------------------------------------------------- status


def run_status(
    k: int, dt: float, state: int, node: str, message: str = "", run_id: str = ""
) -> RunStatus:
    return RunStatus(
        header=_header(k, dt, tp.FRAME_WORLD),
        step=k,
        state=state,
        node=node,
        message=message,
        run_id=run_id,
    )
