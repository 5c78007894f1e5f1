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
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys.store import Typestore
from scipy.spatial.transform import Rotation

__all__ = [
    "AXIS_LENGTH_M",
    "CYLINDER_FRACTION",
    "DEFAULT_RATE_HZ",
    "FORCE_ARROW_M_PER_N",
    "MOMENT_ARROW_M_PER_NM",
    "SCENE",
    "SCENE_TYPE",
    "TF",
    "TF_STATIC",
    "TF_TYPE",
    "SceneError",
    "SceneGeometry",
    "StepData",
    "box_from_inertia",
    "leg_force_color",
    "scene_every",
    "scene_messages",
    "static_transforms",
]

F64 = NDArray[np.float64]

SCENE = "/scene"
SCENE_TYPE = "visualization_msgs/msg/MarkerArray"
TF = "/tf"
TF_STATIC = "/tf_static"
TF_TYPE = "tf2_msgs/msg/TFMessage"
#: Scene messages per second of sim time unless the scenario says otherwise (``visualization``).
DEFAULT_RATE_HZ = 30.0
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
#: Smallest box edge drawn (m), for an inertia whose equivalent box is degenerate.
BOX_EDGE_MIN_M = 0.01

_WORLD = "world"
_OBJECT = "object"
_GREY = (0.75, 0.75, 0.75)
_PUSH = (0.85, 0.1, 0.1)
_PULL = (0.1, 0.3, 0.9)
_AXES_RGB = ((0.9, 0.1, 0.1), (0.1, 0.8, 0.1), (0.1, 0.2, 0.9))
_NS_PER_S = 1_000_000_000
_ARROW, _CUBE, _CYLINDER, _LINE_STRIP = 0, 1, 3, 4


class SceneError(ValueError):
    """Scene geometry or step data of the wrong shape, or not finite; the message names it."""


@dataclass(frozen=True)
class SceneGeometry:
    """What the scene needs to know about a run (SI units, world axes unless named).

    Attributes:
        platforms: platform names, scenario order (N).
        base_center_W: (N,3) origin of each ``<p>_base`` frame (axes = world).
        base_joints_W: (N,6,3) U joint centres ``b_k``.
        platform_joints_P: (N,6,3) S joint centres ``p_k`` in the platform (= grasp) frame.
        grasp_O: (N,3) grasp points in the object frame.
        R_OG: (N,3,3) grasp frames in the object frame.
        leg_min_m: (N,) retracted pin-to-pin leg length.
        force_peak_N: (N,) actuator peak rating: the colour scale of the legs.
        box_size_O: (3,) edges of the object box along the box axes.
        R_O_box: (3,3) box axes in the object frame (principal axes of the inertia).
        desired_path_W: (M,3) desired CoM positions over the whole run.
        rate_hz: scene messages per second of sim time.
    """

    platforms: tuple[str, ...]
    base_center_W: F64
    base_joints_W: F64
    platform_joints_P: F64
    grasp_O: F64
    R_OG: F64
    leg_min_m: F64
    force_peak_N: F64
    box_size_O: F64
    R_O_box: F64
    desired_path_W: F64
    rate_hz: float

    def __post_init__(self) -> None:
        n = len(self.platforms)
        shapes = {
            "base_center_W": (n, 3),
            "base_joints_W": (n, 6, 3),
            "platform_joints_P": (n, 6, 3),
            "grasp_O": (n, 3),
            "R_OG": (n, 3, 3),
            "leg_min_m": (n,),
            "force_peak_N": (n,),
            "box_size_O": (3,),
            "R_O_box": (3, 3),
        }
        for name, shape in shapes.items():
            try:
                value = np.asarray(getattr(self, name), dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise SceneError(f"scene geometry {name}: not a float array ({exc})") from None
            if value.shape != shape:
                raise SceneError(f"scene geometry {name}: shape {value.shape}, expected {shape}")
            if not np.all(np.isfinite(value)):
                raise SceneError(f"scene geometry {name}: not finite")
            object.__setattr__(self, name, value)
        path = np.asarray(self.desired_path_W, dtype=np.float64).reshape(-1, 3)
        object.__setattr__(self, "desired_path_W", path)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise SceneError(f"scene geometry rate_hz: {self.rate_hz} is not a positive number")

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (lists), the inverse of :meth:`from_dict`."""
        out: dict[str, Any] = {"platforms": list(self.platforms), "rate_hz": self.rate_hz}
        for name in (
            "base_center_W",
            "base_joints_W",
            "platform_joints_P",
            "grasp_O",
            "R_OG",
            "leg_min_m",
            "force_peak_N",
            "box_size_O",
            "R_O_box",
            "desired_path_W",
        ):
            out[name] = np.asarray(getattr(self, name)).tolist()
        return out

    @classmethod
    def from_dict(cls, raw: Any) -> SceneGeometry:
        """Geometry from :meth:`as_dict` output (e.g. ``RunInfo.extra["scene"]``).

        Raises:
            SceneError: not a mapping, a key is missing, or a value has the wrong shape.
        """
        if not isinstance(raw, dict):
            raise SceneError(f"scene geometry: expected a mapping, got {type(raw).__name__}")
        keys = [
            "platforms",
            "base_center_W",
            "base_joints_W",
            "platform_joints_P",
            "grasp_O",
            "R_OG",
            "leg_min_m",
            "force_peak_N",
            "box_size_O",
            "R_O_box",
            "desired_path_W",
            "rate_hz",
        ]
        if missing := [k for k in keys if k not in raw]:
            raise SceneError(f"scene geometry: missing keys {missing}")
        try:
            rate = float(raw["rate_hz"])
        except (TypeError, ValueError):
            raise SceneError(f"scene geometry rate_hz: {raw['rate_hz']!r} is no number") from None
        return cls(
            platforms=tuple(str(p) for p in raw["platforms"]),
            **{k: raw[k] for k in keys[1:-1]},
            rate_hz=rate,
        )


@dataclass(frozen=True)
class StepData:
    """One step's data for the scene (world axes, SI).

    Attributes:
        t_s: sim time of the step.
        p_W: (3,) object CoM position.
        q_WO: (4,) object orientation [x, y, z, w].
        leg_force_N: (N,6) applied leg forces (positive = push).
        F_e_W: (N,6) wrench each platform applies on the object at its grasp [f; tau].
        path_W: (M,3) object CoM positions so far (the ``object_path`` line; may be empty).
    """

    t_s: float
    p_W: F64
    q_WO: F64
    leg_force_N: F64
    F_e_W: F64
    path_W: F64


def box_from_inertia(mass_kg: float, inertia_O: Any) -> tuple[F64, F64]:
    """Edges (3,) and axes (3,3, columns in the object frame) of the uniform box of that inertia.

    For a uniform box ``I_xx = m (a_y^2 + a_z^2) / 12`` (and cyclic), so
    ``a_x = sqrt(6 (I_yy + I_zz - I_xx) / m)``, with the principal moments on the principal axes.
    An edge that comes out below :data:`BOX_EDGE_MIN_M` (an inertia no box has) is drawn at it.

    Raises:
        SceneError: mass not positive or inertia not a finite symmetric (3,3) matrix.
    """
    inertia = np.asarray(inertia_O, dtype=np.float64)
    if not (math.isfinite(mass_kg) and mass_kg > 0.0):
        raise SceneError(f"object mass {mass_kg} kg is not a positive number")
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        raise SceneError(f"object inertia: expected a finite (3,3) matrix, got {inertia.shape}")
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0.0:
        axes[:, 2] *= -1.0
    total = moments.sum()
    sq = 6.0 * (total - 2.0 * moments) / mass_kg
    edges = np.sqrt(np.maximum(sq, BOX_EDGE_MIN_M**2))
    return edges, axes


def scene_every(rate_hz: float, dt_s: float) -> int:
    """Steps between scene messages: the largest whole number giving at least ``rate_hz``."""
    return max(1, math.floor(1.0 / (rate_hz * dt_s) + 1e-9))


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
        points: Sequence[Sequence[float]] = (),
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
                points=[self.Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points],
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

    def transform(self, parent: str, child: str, p: Sequence[float], q: Sequence[float]) -> Any:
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
    _check_step(geom, step)
    b = _Builder(store, round(step.t_s * _NS_PER_S))
    p_W = np.asarray(step.p_W, dtype=np.float64)
    q_WO = np.asarray(step.q_WO, dtype=np.float64)
    R_WO = Rotation.from_quat(q_WO).as_matrix()
    R_W_box = R_WO @ geom.R_O_box
    q_box = Rotation.from_matrix(R_W_box).as_quat()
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
        p_G = p_W + R_WO @ geom.grasp_O[i]
        R_WP = R_WO @ geom.R_OG[i]
        b_k = geom.base_joints_W[i]
        a_k = p_G + geom.platform_joints_P[i] @ R_WP.T  # S joint centres, world
        centre = geom.base_center_W[i]
        base_r = float(np.linalg.norm(b_k - centre, axis=1).max())
        top_r = float(np.linalg.norm(geom.platform_joints_P[i], axis=1).max())
        up = np.array([0.0, 0.0, 1.0])
        b.segment(f"{name}/base", centre - 0.5 * DISC_THICKNESS_M * up, up,
                  DISC_THICKNESS_M, 2.0 * base_r, (0.35, 0.35, 0.4))  # fmt: skip
        n_P = R_WP[:, 2]
        b.segment(f"{name}/platform", p_G - 0.5 * DISC_THICKNESS_M * n_P, n_P,
                  DISC_THICKNESS_M, 2.0 * top_r, (0.5, 0.5, 0.6))  # fmt: skip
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
            b.segment(f"{name}/leg_cylinder [{tag}]", b_k[k], s, min(c_len, length),
                      CYLINDER_DIAMETER_M, rgb)  # fmt: skip
            b.markers[-1].id = k
            rod = max(length - c_len, 0.0)
            b.segment(f"{name}/leg_rod [{tag}]", a_k[k] - rod * s, s, rod, ROD_DIAMETER_M,
                      tuple(0.5 * (c + 1.0) for c in rgb))  # fmt: skip
            b.markers[-1].id = k
        tip_f = p_G + FORCE_ARROW_M_PER_N * F_e[i, :3]
        tip_m = p_G + MOMENT_ARROW_M_PER_NM * F_e[i, 3:]
        b.marker(f"{name}/contact_force [1 m = {1 / FORCE_ARROW_M_PER_N:g} N]", _ARROW,
                 scale=(0.03, 0.06, 0.08), rgba=(1.0, 0.85, 0.0, 1.0), points=(p_G, tip_f))  # fmt: skip
        b.marker(f"{name}/contact_moment [1 m = {1 / MOMENT_ARROW_M_PER_NM:g} N m]", _ARROW,
                 scale=(0.02, 0.04, 0.06), rgba=(0.8, 0.0, 0.8, 1.0), points=(p_G, tip_m))  # fmt: skip
        q_WP = Rotation.from_matrix(R_WP).as_quat()
        transforms.append(b.transform(f"{name}_base", name, p_G - centre, q_WP))
    if geom.desired_path_W.shape[0] >= 2:
        b.marker("desired_path", _LINE_STRIP, scale=(0.01, 0.0, 0.0), rgba=(0.1, 0.7, 0.2, 1.0),
                 points=_resample(geom.desired_path_W, PATH_POINTS_MAX))  # fmt: skip
    trail = np.asarray(step.path_W, dtype=np.float64).reshape(-1, 3)
    if trail.shape[0] >= 2:
        b.marker("object_path", _LINE_STRIP, scale=(0.01, 0.0, 0.0), rgba=(1.0, 0.5, 0.0, 1.0),
                 points=_resample(trail, PATH_POINTS_MAX))  # fmt: skip
    MarkerArray = store.types[SCENE_TYPE]
    return MarkerArray(markers=b.markers), b.TFMessage(transforms=transforms)


def static_transforms(geom: SceneGeometry, store: Typestore) -> Any:
    """TFMessage of the fixed frames: ``world -> <p>_base`` and ``object -> <p>_grasp``."""
    b = _Builder(store, 0)
    out = []
    for i, name in enumerate(geom.platforms):
        out.append(b.transform(_WORLD, f"{name}_base", geom.base_center_W[i], (0, 0, 0, 1)))
        q_OG = Rotation.from_matrix(geom.R_OG[i]).as_quat()
        out.append(b.transform(_OBJECT, f"{name}_grasp", geom.grasp_O[i], q_OG))
    return b.TFMessage(transforms=out)
