"""Geometry and step data of the 3D scene (:mod:`coop_tools.scene`), checked once.

:class:`SceneGeometry` is what the scene needs to know about a run; it travels as
``RunInfo.extra["scene"]`` (:meth:`SceneGeometry.as_dict`). :class:`StepData` is one step's
input. SI units, world axes unless named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BOX_EDGE_MIN_M",
    "DEFAULT_RATE_HZ",
    "SceneError",
    "SceneGeometry",
    "StepData",
    "box_from_inertia",
    "platform_poses",
    "scene_every",
]

F64 = NDArray[np.float64]

#: Scene messages per second of sim time unless the scenario says otherwise (``visualization``).
DEFAULT_RATE_HZ = 30.0
#: Smallest box edge drawn (m), for an inertia whose equivalent box is degenerate.
BOX_EDGE_MIN_M = 0.01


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


def platform_poses(geom: SceneGeometry, p_W: F64, R_WO: F64) -> tuple[F64, F64, F64]:
    """``(p_G (N,3), R_WP (N,3,3), a (N,6,3))``: grasp points, platform frames, S joint centres.

    The rigid grasp: ``p_G = p + R r_i_b``, ``R_WP = R R_OG``; the S joints
    ``a_k = p_G + R_WP p_k`` (the plant's inverse kinematics puts them there too).
    """
    p_G = p_W + geom.grasp_O @ R_WO.T
    R_WP = np.einsum("ab,nbc->nac", R_WO, geom.R_OG)
    a = p_G[:, None, :] + np.einsum("nab,nkb->nka", R_WP, geom.platform_joints_P)
    return p_G, R_WP, a
