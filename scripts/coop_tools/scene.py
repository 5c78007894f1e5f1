"""The 3D scene of a run: ``/scene`` (visualization_msgs/MarkerArray) and ``/tf``, ``/tf_static``.

One pure function, :func:`scene_messages`, turns the data of one step (object pose, applied leg
forces, contact wrenches, the object path so far) and the run's :class:`SceneGeometry` into the
marker array and the transforms of that step. The embedded bag writer
(:func:`coop_tools.bag.write_bag`) and the multi-process recorder (through
:class:`coop_tools.scene_stream.SceneStream`) both call it, so both kinds of bag hold the same
scene. The geometry travels in ``/run_info`` (``RunInfo.extra["scene"]``), so any tool that reads
a bag can draw it again (the animation does).

What the markers show (frame ``world``, stamps = sim time; namespaces name colour scales):

* ``object_box``: the object as the uniform box with its true mass and inertia (principal axes;
  edge ``a_x = sqrt(6 (I_yy + I_zz - I_xx) / m)`` and so on), translucent; ``object_axes``:
  arrows x red, y green, z blue, :data:`AXIS_LENGTH_M` long.
* ``<p>/base``, ``<p>/platform``: base and moving platform as discs through their joint circles;
  ``<p>/base_axes``, ``<p>/grasp_axes``: their frames (the platform frame is the grasp frame).
* ``<p>/leg_cylinder ...`` (thick, from the U joint centre ``b_k`` along the leg) and
  ``<p>/leg_rod ...`` (thin, ending at the S joint centre ``a_k``): each leg as a cylinder of
  :data:`CYLINDER_FRACTION` of the retracted length and a rod, coloured by its applied force:
  red = push, blue = pull, grey = 0, full colour at the platform's peak rating (in the name).
* ``<p>/contact_force``, ``<p>/contact_moment``: the wrench the platform applies on the object at
  the grasp, arrows from the grasp point, scales in the namespace (m per N, m per N m).
* ``desired_path``: the desired CoM path of the whole run (green line); ``object_path``: the
  CoM path so far (orange line).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from rosbags.typesys.store import Typestore

from coop_tools.scene_geometry import SceneError, SceneGeometry, StepData, platform_poses

__all__ = [
    "AXIS_LENGTH_M",
    "CYLINDER_FRACTION",
    "FORCE_ARROW_M_PER_N",
    "MOMENT_ARROW_M_PER_NM",
    "SCENE",
    "SCENE_TYPE",
    "TF",
    "TF_STATIC",
    "TF_TYPE",
    "leg_force_color",
    "scene_messages",
    "static_transforms",
]

F64 = NDArray[np.float64]

SCENE = "/scene"
SCENE_TYPE = "visualization_msgs/msg/MarkerArray"
TF = "/tf"
TF_STATIC = "/tf_static"
TF_TYPE = "tf2_msgs/msg/TFMessage"
#: Length of the frame arrows (m).
AXIS_LENGTH_M = 0.3
#: The cylinder part of a leg is this fraction of the retracted (minimum) leg length.
CYLINDER_FRACTION = 0.6
CYLINDER_DIAMETER_M = 0.09
ROD_DIAMETER_M = 0.05
DISC_THICKNESS_M = 0.03
#: Contact force arrows: 1 m per 2000 N; moments: 1 m per 500 N m.
FORCE_ARROW_M_PER_N = 1.0 / 2000.0
MOMENT_ARROW_M_PER_NM = 1.0 / 500.0
#: Points of the desired path line at most (the path is resampled to this many).
PATH_POINTS_MAX = 400

_WORLD = "world"
_OBJECT = "object"
_GREY = (0.75, 0.75, 0.75)
_PUSH = (0.85, 0.1, 0.1)
_PULL = (0.1, 0.3, 0.9)
_AXES_RGB = ((0.9, 0.1, 0.1), (0.1, 0.8, 0.1), (0.1, 0.2, 0.9))
_NS_PER_S = 1_000_000_000
_ARROW, _CUBE, _CYLINDER, _LINE_STRIP = 0, 1, 3, 4
#: Point messages by typestore class and value (:meth:`_Builder.points`), at most this many.
POINT_CACHE_MAX = 4 * PATH_POINTS_MAX
_POINTS: dict[type, dict[tuple[float, ...], Any]] = {}


def leg_force_color(force_N: float, scale_N: float) -> tuple[float, float, float]:
    """Colour of a leg: grey at 0, red at +``scale_N`` (push), blue at -``scale_N`` (pull)."""
    x = max(-1.0, min(1.0, force_N / scale_N)) if scale_N > 0.0 else 0.0
    end = _PUSH if x >= 0.0 else _PULL
    a = abs(x)
    return (
        _GREY[0] + a * (end[0] - _GREY[0]),
        _GREY[1] + a * (end[1] - _GREY[1]),
        _GREY[2] + a * (end[2] - _GREY[2]),
    )


def _quat_z_to(u: F64) -> tuple[float, float, float, float]:
    """Quaternion [x, y, z, w] turning +z onto the unit vector ``u``."""
    x, y, z = float(u[0]), float(u[1]), float(u[2])
    if z < -1.0 + 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    # half-way quaternion: axis z x u, angle acos(z)
    w = 1.0 + z
    n = math.sqrt(w * w + x * x + y * y)
    return (-y / n, x / n, 0.0, w / n)


class _Builder:
    """Message classes of a typestore and the marker helpers of one scene message."""

    def __init__(self, store: Typestore, stamp_ns: int) -> None:
        T = store.types
        self.Time = T["builtin_interfaces/msg/Time"]
        self.Duration = T["builtin_interfaces/msg/Duration"]
        self.Header = T["std_msgs/msg/Header"]
        self.Point = T["geometry_msgs/msg/Point"]
        self.V3 = T["geometry_msgs/msg/Vector3"]
        self.Quat = T["geometry_msgs/msg/Quaternion"]
        self.Pose = T["geometry_msgs/msg/Pose"]
        self.Color = T["std_msgs/msg/ColorRGBA"]
        self.Marker = T["visualization_msgs/msg/Marker"]
        self.UV = T["visualization_msgs/msg/UVCoordinate"]
        self.Image = T["sensor_msgs/msg/CompressedImage"]
        self.Transform = T["geometry_msgs/msg/Transform"]
        self.TStamped = T["geometry_msgs/msg/TransformStamped"]
        self.TFMessage = T[TF_TYPE]
        self.stamp = self.Time(sec=stamp_ns // _NS_PER_S, nanosec=stamp_ns % _NS_PER_S)
        self.markers: list[Any] = []
        self.mesh_file_empty = T["visualization_msgs/msg/MeshFile"](
            filename="", data=np.zeros(0, dtype=np.uint8)
        )
        self._no_image = self.Image(
            header=self.Header(stamp=self.Time(sec=0, nanosec=0), frame_id=""),
            format="",
            data=np.zeros(0, dtype=np.uint8),
        )

    def points(self, points: ArrayLike, *, shared: bool) -> list[Any]:
        """``Point`` messages of the rows of ``points``; ``shared``: each made once per value.

        The lines are shared: the desired path is the same 400 points in every scene message,
        and the object path adds one point per message; the messages share their Point objects
        (no one modifies a message once built), so a scene costs no 800 new ones. An arrow's
        two points move with its frame and are made anew (they would only fill the cache).
        """
        rows = np.asarray(points, dtype=np.float64).reshape(-1, 3).tolist()
        if not shared:
            return [self.Point(x=x, y=y, z=z) for x, y, z in rows]
        cache = _POINTS.setdefault(self.Point, {})
        if len(cache) > POINT_CACHE_MAX:
            cache.clear()
        out = []
        for row in map(tuple, rows):
            pt = cache.get(row)
            if pt is None:
                pt = cache[row] = self.Point(x=row[0], y=row[1], z=row[2])
            out.append(pt)
        return out

    def header(self, frame: str) -> Any:
        return self.Header(stamp=self.stamp, frame_id=frame)

    def marker(
        self,
        ns: str,
        kind: int,
        *,
        position: Sequence[float] = (0.0, 0.0, 0.0),
        q: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        scale: Sequence[float] = (1.0, 1.0, 1.0),
        rgba: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
        points: ArrayLike = (),
        mid: int = 0,
    ) -> None:
        self.markers.append(
            self.Marker(
                header=self.header(_WORLD),
                ns=ns,
                id=mid,
                type=kind,
                action=0,
                pose=self.Pose(
                    position=self.Point(x=position[0], y=position[1], z=position[2]),
                    orientation=self.Quat(x=q[0], y=q[1], z=q[2], w=q[3]),
                ),
                scale=self.V3(x=scale[0], y=scale[1], z=scale[2]),
                color=self.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
                lifetime=self.Duration(sec=0, nanosec=0),
                frame_locked=False,
                points=self.points(points, shared=kind == _LINE_STRIP),
                colors=[],
                texture_resource="",
                texture=self._no_image,
                uv_coordinates=[],
                text="",
                mesh_resource="",
                mesh_file=self.mesh_file_empty,
                mesh_use_embedded_materials=False,
            )
        )

    def axes(self, ns: str, origin: F64, R: F64, length: float = AXIS_LENGTH_M) -> None:
        for j in range(3):
            tip = origin + length * R[:, j]
            self.marker(
                ns,
                _ARROW,
                scale=(0.02, 0.04, 0.06),
                rgba=(*_AXES_RGB[j], 1.0),
                points=(origin, tip),
                mid=j,
            )

    def segment(
        self, ns: str, start: F64, unit: F64, length: float, diameter: float, rgb: Sequence[float]
    ) -> None:
        """Cylinder marker of ``length`` from ``start`` along ``unit`` (its z axis)."""
        centre = start + 0.5 * length * unit
        self.marker(
            ns,
            _CYLINDER,
            position=centre.tolist(),
            q=_quat_z_to(unit),
            scale=(diameter, diameter, length),
            rgba=(*rgb, 1.0),
        )

    def transform(self, parent: str, child: str, p: ArrayLike, q: ArrayLike) -> Any:
        p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
        return self.TStamped(
            header=self.header(parent),
            child_frame_id=child,
            transform=self.Transform(
                translation=self.V3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=self.Quat(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
            ),
        )


def _resample(path: F64, n_max: int) -> F64:
    if path.shape[0] <= n_max:
        return path
    idx = np.unique(np.linspace(0, path.shape[0] - 1, n_max).round().astype(np.int64))
    return path[idx]


def _check_step(geom: SceneGeometry, step: StepData) -> None:
    n = len(geom.platforms)
    for name, shape in (
        ("p_W", (3,)),
        ("q_WO", (4,)),
        ("leg_force_N", (n, 6)),
        ("F_e_W", (n, 6)),
    ):
        value = np.asarray(getattr(step, name))
        if value.shape != shape:
            raise SceneError(f"scene step {name}: shape {value.shape}, expected {shape}")
        if not np.all(np.isfinite(value)):
            raise SceneError(f"scene step {name} at t = {step.t_s} s: not finite")


def scene_messages(geom: SceneGeometry, step: StepData, store: Typestore) -> tuple[Any, Any]:
    """``(MarkerArray, TFMessage)`` of one step, as message objects of ``store``.

    The TFMessage holds the moving frames: ``world -> object`` and, per platform,
    ``<p>_base -> <p>`` (the moving platform frame; :func:`static_transforms` has the fixed ones).

    Raises:
        SceneError: a step array has the wrong shape or is not finite.
    """
    from scipy.spatial.transform import Rotation  # here: its import takes 0.7 s

    _check_step(geom, step)
    b = _Builder(store, round(step.t_s * _NS_PER_S))
    p_W = np.asarray(step.p_W, dtype=np.float64)
    q_WO = np.asarray(step.q_WO, dtype=np.float64)
    R_WO = Rotation.from_quat(q_WO).as_matrix()
    R_W_box = R_WO @ geom.R_O_box
    p_Gs, R_WPs, a_all = platform_poses(geom, p_W, R_WO)
    # the box's and the platforms' quaternions in one call (each row as alone)
    q_box, *q_WPs = Rotation.from_matrix(np.concatenate([R_W_box[None], R_WPs])).as_quat()
    b.marker(
        "object_box",
        _CUBE,
        position=p_W.tolist(),
        q=q_box.tolist(),
        scale=geom.box_size_O.tolist(),
        rgba=(0.55, 0.45, 0.35, 0.6),
    )
    b.axes("object_axes", p_W, R_WO)
    transforms = [b.transform(_WORLD, _OBJECT, p_W, q_WO)]
    force = np.asarray(step.leg_force_N, dtype=np.float64)
    F_e = np.asarray(step.F_e_W, dtype=np.float64)
    for i, name in enumerate(geom.platforms):
        p_G, R_WP, a_k = p_Gs[i], R_WPs[i], a_all[i]  # grasp, platform frame, S joints
        b_k = geom.base_joints_W[i]
        centre = geom.base_center_W[i]
        base_r = float(np.linalg.norm(b_k - centre, axis=1).max())
        top_r = float(np.linalg.norm(geom.platform_joints_P[i], axis=1).max())
        up = np.array([0.0, 0.0, 1.0])
        b.segment(
            f"{name}/base",
            centre - 0.5 * DISC_THICKNESS_M * up,
            up,
            DISC_THICKNESS_M,
            2.0 * base_r,
            (0.35, 0.35, 0.4),
        )
        n_P = R_WP[:, 2]
        b.segment(
            f"{name}/platform",
            p_G - 0.5 * DISC_THICKNESS_M * n_P,
            n_P,
            DISC_THICKNESS_M,
            2.0 * top_r,
            (0.5, 0.5, 0.6),
        )
        b.axes(f"{name}/base_axes", centre, np.eye(3))
        b.axes(f"{name}/grasp_axes", p_G, R_WP)
        scale = float(geom.force_peak_N[i])
        c_len = CYLINDER_FRACTION * float(geom.leg_min_m[i])
        tag = f"red push, blue pull, full at {scale:g} N"
        for k in range(6):
            L = a_k[k] - b_k[k]
            length = float(np.linalg.norm(L))
            s = L / length
            rgb = leg_force_color(float(force[i, k]), scale)
            b.segment(
                f"{name}/leg_cylinder [{tag}]",
                b_k[k],
                s,
                min(c_len, length),
                CYLINDER_DIAMETER_M,
                rgb,
            )
            b.markers[-1].id = k
            rod = max(length - c_len, 0.0)
            b.segment(
                f"{name}/leg_rod [{tag}]",
                a_k[k] - rod * s,
                s,
                rod,
                ROD_DIAMETER_M,
                tuple(0.5 * (c + 1.0) for c in rgb),
            )
            b.markers[-1].id = k
        tip_f = p_G + FORCE_ARROW_M_PER_N * F_e[i, :3]
        tip_m = p_G + MOMENT_ARROW_M_PER_NM * F_e[i, 3:]
        b.marker(
            f"{name}/contact_force [1 m = {1 / FORCE_ARROW_M_PER_N:g} N]",
            _ARROW,
            scale=(0.03, 0.06, 0.08),
            rgba=(1.0, 0.85, 0.0, 1.0),
            points=(p_G, tip_f),
        )
        b.marker(
            f"{name}/contact_moment [1 m = {1 / MOMENT_ARROW_M_PER_NM:g} N m]",
            _ARROW,
            scale=(0.02, 0.04, 0.06),
            rgba=(0.8, 0.0, 0.8, 1.0),
            points=(p_G, tip_m),
        )
        transforms.append(b.transform(f"{name}_base", name, p_G - centre, q_WPs[i]))
    if geom.desired_path_W.shape[0] >= 2:
        b.marker(
            "desired_path",
            _LINE_STRIP,
            scale=(0.01, 0.0, 0.0),
            rgba=(0.1, 0.7, 0.2, 1.0),
            points=_resample(geom.desired_path_W, PATH_POINTS_MAX),
        )
    trail = np.asarray(step.path_W, dtype=np.float64).reshape(-1, 3)
    if trail.shape[0] >= 2:
        b.marker(
            "object_path",
            _LINE_STRIP,
            scale=(0.01, 0.0, 0.0),
            rgba=(1.0, 0.5, 0.0, 1.0),
            points=_resample(trail, PATH_POINTS_MAX),
        )
    MarkerArray = store.types[SCENE_TYPE]
    return MarkerArray(markers=b.markers), b.TFMessage(transforms=transforms)


def static_transforms(geom: SceneGeometry, store: Typestore) -> Any:
    """TFMessage of the fixed frames: ``world -> <p>_base`` and ``object -> <p>_grasp``."""
    from scipy.spatial.transform import Rotation  # here: its import takes 0.7 s

    b = _Builder(store, 0)
    out = []
    for i, name in enumerate(geom.platforms):
        out.append(b.transform(_WORLD, f"{name}_base", geom.base_center_W[i], (0, 0, 0, 1)))
        q_OG = Rotation.from_matrix(geom.R_OG[i]).as_quat()
        out.append(b.transform(_OBJECT, f"{name}_grasp", geom.grasp_O[i], q_OG))
    return b.TFMessage(transforms=out)
