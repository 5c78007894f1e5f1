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

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    Accel,
    Inertia,
    InertiaStamped,
    Point,
    Pose,
    PoseStamped,
    Quaternion,
    Twist,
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
from coop_stewart_sim.model.coupled import PlatformContribution as Contribution
from coop_stewart_sim.model.integrator import ObjectState as State
from coop_stewart_sim.model.so3 import log_so3
from coop_stewart_sim.runtime.monitors import (
    MonitorEvent,
    diagnostic_statuses,
)

__all__ = [
    "ConversionError",
    "clock",
    "contact_wrenches",
    "contact_wrenches_from_msg",
    "contribution",
    "contribution_from_msg",
    "grasp_wrenches",
    "inertia",
    "internal_state",
    "joint_state",
    "leg_forces",
    "leg_forces_from_msg",
    "matrix_from_quaternion",
    "monitor_diagnostics",
    "object_state",
    "object_state_from_msg",
    "pose",
    "position_state",
    "quaternion_from_matrix",
    "run_status",
    "stamp_ns",
    "wrench_in_frame",
]

F64 = NDArray[np.float64]
NS_PER_S = 1_000_000_000
#: Max deviation of a received orientation quaternion from unit norm (-).
QUATERNION_NORM_TOL = 1e-6
POSITION_NAMES = ["x[m]", "y[m]", "z[m]", "rx[rad]", "ry[rad]", "rz[rad]"]
WRENCH_NAMES = ["fx[N]", "fy[N]", "fz[N]", "tx[N m]", "ty[N m]", "tz[N m]"]


class ConversionError(ValueError):
    """A received message is malformed: wrong frame, size, step or a non-finite value."""


# ------------------------------------------------------------------------------------ helpers


def stamp_ns(k: int, dt: float) -> int:
    """Sim time of step k in whole ns (``rint(k dt 1e9)``, as the embedded bag writer)."""
    return int(np.rint(k * dt * NS_PER_S))


#: The headers of the latest steps, shared by the messages of a step (about 20 a step in a run:
#: one Header and Time built each cost 3.5 us here). A message is not modified once published
#: (the rclcpp contract :mod:`coop_tools.intra` keeps), so neither is a header it holds.
_HEADERS: dict[tuple[int, float, str], Header] = {}
_HEADERS_MAX = 64


def _header(k: int, dt: float, frame: str) -> Header:
    key = (k, dt, frame)
    h = _HEADERS.get(key)
    if h is None:
        if len(_HEADERS) >= _HEADERS_MAX:
            _HEADERS.clear()
        ns = stamp_ns(k, dt)
        h = Header(stamp=Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S), frame_id=frame)
        _HEADERS[key] = h
    return h


def _vec(v: ArrayLike) -> Vector3:
    v = np.asarray(v, dtype=np.float64)
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _wrench(w: ArrayLike) -> Wrench:
    w = np.asarray(w, dtype=np.float64)
    return Wrench(force=_vec(w[0:3]), torque=_vec(w[3:6]))


def quaternion_from_matrix(R: ArrayLike) -> list[float]:
    """Unit quaternion ``[x, y, z, w]`` of a rotation matrix, bit for bit scipy's ``from_matrix``.

    The same branch choice (largest of the diagonal and the trace) and hence the same sign as
    the embedded simulation's bag, at a tenth of scipy's cost for a single rotation.
    """
    m = np.asarray(R, dtype=np.float64).reshape(3, 3).tolist()
    tr = m[0][0] + m[1][1] + m[2][2]
    vals = [m[0][0], m[1][1], m[2][2], tr]
    c = vals.index(max(vals))
    if c != 3:
        i, j, k = c, (c + 1) % 3, (c + 2) % 3
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 1.0 - tr + 2.0 * m[i][i]
        q[j] = m[j][i] + m[i][j]
        q[k] = m[k][i] + m[i][k]
        q[3] = m[k][j] - m[j][k]
    else:
        q = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1], 1.0 + tr]
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [x / n for x in q]


def matrix_from_quaternion(q: Sequence[float]) -> F64:
    """Rotation matrix of a quaternion ``[x, y, z, w]`` (normalised first, as scipy does)."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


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
    if not np.isfinite(arr).all():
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


def _frame(topic: str, header: Header, expected: str) -> None:
    if header.frame_id != expected:
        raise ConversionError(f"{topic}: frame_id {header.frame_id!r}, expected {expected!r}")


def _xyz(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _wrench_row(w: Wrench) -> tuple[float, ...]:
    return (*_xyz(w.force), *_xyz(w.torque))


# ------------------------------------------------------------------------------ object world


def clock(k: int, dt: float) -> Clock:
    return Clock(clock=_header(k, dt, "").stamp)


def object_state(k: int, dt: float, state: State, accel_prev: ArrayLike) -> ObjectState:
    """``/object/state`` of step k; ``accel_prev`` = ``[p_ddot; w_dot]`` of step k-1 (world)."""
    a = np.asarray(accel_prev, dtype=np.float64)
    return ObjectState(
        header=_header(k, dt, tp.FRAME_WORLD),
        step=k,
        pose=_pose(state.p_W, state.R_WO),
        twist=Twist(linear=_vec(state.v_W), angular=_vec(state.w_W)),
        accel=Accel(linear=_vec(a[:3]), angular=_vec(a[3:])),
    )


def object_state_from_msg(msg: ObjectState) -> tuple[int, State, F64]:
    """(k, state k, acceleration of step k-1) from ``/object/state`` (arrays read-only)."""
    if msg is _last_state.msg:
        return _last_state.value  # type: ignore[no-any-return]
    topic = tp.OBJECT_STATE
    _frame(topic, msg.header, tp.FRAME_WORLD)
    po, tw, ac = msg.pose, msg.twist, msg.accel
    o, pp = po.orientation, po.position
    q = (o.x, o.y, o.z, o.w)
    values = (
        pp.x, pp.y, pp.z, *_xyz(tw.linear), *_xyz(tw.angular),
        *_xyz(ac.linear), *_xyz(ac.angular), *q,
    )  # fmt: skip
    _finite_values(topic, _STATE_FIELDS, values)
    if abs(math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) - 1.0) > (
        QUATERNION_NORM_TOL
    ):
        raise ConversionError(f"{topic}: orientation {list(q)} is not a unit quaternion")
    arr = np.array(values[:15])
    R = matrix_from_quaternion(q)
    _frozen(arr, R)  # before the views are taken: they inherit it
    p, v, w, a = arr[0:3], arr[3:6], arr[6:9], arr[9:15]
    value = int(msg.step), State(p_W=p, R_WO=R, v_W=v, w_W=w), a
    _last_state.msg, _last_state.value = msg, value
    return value


def pose(k: int, dt: float, frame: str, p: ArrayLike, R: ArrayLike) -> PoseStamped:
    """PoseStamped of position ``p`` (m) and orientation ``R`` (body to ``frame``)."""
    return PoseStamped(header=_header(k, dt, frame), pose=_pose(p, R))


def contact_wrenches(k: int, dt: float, F_e: ArrayLike, frames: Sequence[str]) -> ContactWrenches:
    """``/object/contact_wrenches``: (6N,) wrenches by the platforms on the object, world."""
    rows = np.asarray(F_e, dtype=np.float64).reshape(-1, 6).tolist()
    return ContactWrenches(
        header=_header(k, dt, tp.FRAME_WORLD),
        step=k,
        wrench=[_wrench(r) for r in rows],
        frame_id=list(frames),
    )


def contact_wrenches_from_msg(msg: ContactWrenches, frames: Sequence[str]) -> tuple[int, F64]:
    """(k, (6N,) contact wrenches in world, platform order; read-only)."""
    if msg is _last_contact.msg and _last_contact.value[0] == list(frames):
        return _last_contact.value[1]  # type: ignore[no-any-return]
    topic = tp.OBJECT_CONTACT_WRENCHES
    _frame(topic, msg.header, tp.FRAME_WORLD)
    if list(msg.frame_id) != list(frames):
        raise ConversionError(
            f"{topic}: grasp frames {list(msg.frame_id)}, expected {list(frames)}"
        )
    rows = [_wrench_row(w) for w in msg.wrench]
    F = _finite(topic, "wrench", rows, 6 * len(frames)).reshape(-1)
    _frozen(F)
    value = int(msg.step), F
    _last_contact.msg, _last_contact.value = msg, (list(frames), value)
    return value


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
) -> LegForces:
    msg = LegForces(header=_header(k, dt, frame), step=k, part=part)
    msg.force = np.asarray(F, dtype=np.float64).tolist()
    if saturated is not None:
        msg.saturated = [bool(s) for s in np.asarray(saturated).tolist()]
    return msg


def leg_forces_from_msg(
    msg: LegForces, topic: str, *, part: str, frame: str, size: int
) -> tuple[int, F64, NDArray[np.bool_]]:
    """(k, forces (size,), saturation flags (size,), all False if the message has none)."""
    _frame(topic, msg.header, frame)
    if msg.part != part:
        raise ConversionError(f"{topic}: part {msg.part!r}, expected {part!r}")
    F = _finite(topic, "force", np.frombuffer(msg.force, dtype=np.float64), size)
    sat = np.asarray(msg.saturated, dtype=np.bool_) if len(msg.saturated) else np.zeros(size, bool)
    if sat.size != size:
        raise ConversionError(f"{topic}: saturated has {sat.size} entries, expected {size}")
    return int(msg.step), F, sat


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
) -> PlatformContribution:
    """``/<p>/contribution`` of platform ``index`` (1-based) at step k (world, grasp point)."""
    return PlatformContribution(
        header=_header(k, dt, frame),
        step=k,
        platform=index,
        apparent_inertia=np.ascontiguousarray(c.inertia, dtype=np.float64).reshape(36),
        bias_wrench=np.asarray(c.bias, dtype=np.float64),
        leg_length=np.asarray(lengths, dtype=np.float64),
        leg_velocity=np.asarray(velocities, dtype=np.float64),
        leg_force=np.asarray(forces, dtype=np.float64),
        cond_h=float(cond_H),
    )


def contribution_from_msg(
    msg: PlatformContribution, topic: str, *, frame: str, index: int
) -> tuple[int, Contribution]:
    _frame(topic, msg.header, frame)
    if msg.platform != index:
        raise ConversionError(f"{topic}: platform {msg.platform}, expected {index}")
    J = _finite(topic, "apparent_inertia", msg.apparent_inertia, 36).reshape(6, 6)
    b = _finite(topic, "bias_wrench", msg.bias_wrench, 6)
    return int(msg.step), Contribution(inertia=J, bias=b)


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


def _rotvec(R: ArrayLike) -> F64:
    return log_so3(R)


def position_state(
    k: int,
    dt: float,
    state: State,
    p_d: ArrayLike,
    R_d: ArrayLike,
    v_cmd: ArrayLike,
    theta_hat: ArrayLike,
    wrench_W: ArrayLike,
) -> ControllerState:
    """``/position_controller/state``: reference / feedback / error as [p (m); rotvec (rad)],
    output ``v_cmd``, the estimate ``theta_hat`` and the object wrench asked for (world)."""
    p, pd = state.p_W, np.asarray(p_d, dtype=np.float64)
    Rd = np.asarray(R_d, dtype=np.float64)
    msg = ControllerState(header=_header(k, dt, tp.FRAME_WORLD), step=k, names=POSITION_NAMES)
    msg.reference = np.concatenate([pd, _rotvec(Rd)]).tolist()
    msg.feedback = np.concatenate([p, _rotvec(state.R_WO)]).tolist()
    msg.error = np.concatenate([p - pd, _rotvec(state.R_WO @ Rd.T)]).tolist()
    msg.output = np.asarray(v_cmd, dtype=np.float64).tolist()
    msg.estimate = np.asarray(theta_hat, dtype=np.float64).tolist()
    msg.wrench = np.asarray(wrench_W, dtype=np.float64).tolist()
    return msg


def internal_state(
    k: int,
    dt: float,
    platforms: Sequence[str],
    reference: ArrayLike,
    measured: ArrayLike,
    output: ArrayLike,
) -> ControllerState:
    """``/internal_force_controller/state``: P F_int_d, P F_e (one step old), P (F_d - K_f y)."""
    ref = np.asarray(reference, dtype=np.float64)
    meas = np.asarray(measured, dtype=np.float64)
    msg = ControllerState(
        header=_header(k, dt, tp.FRAME_WORLD),
        step=k,
        names=[f"{p}.{u}" for p in platforms for u in WRENCH_NAMES],
    )
    msg.reference = ref.tolist()
    msg.feedback = meas.tolist()
    msg.error = (meas - ref).tolist()
    msg.output = np.asarray(output, dtype=np.float64).tolist()
    return msg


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
