"""Six-DOF Stewart platform (6-UPS): geometry, IK, FK, force map H, workspace, dynamics with legs.

Frames and names (PHYSICS.md sections 1 and 5):

* ``W`` world (z up). Base joints ``b_k`` are given in world coordinates (``base_joints_W``).
* ``P`` the moving platform frame. Its origin ``o`` is the platform reference point, which is
  the grasp point; platform joints ``p_k`` are given in ``P`` (``platform_joints_P``).
* ``rho_k = R_WP p_k``, ``a_k = o + rho_k``, ``L_k = a_k - b_k``, ``l_k = |L_k|``,
  ``s_k = L_k / l_k``; ``H = [s_1 .. s_6; rho_1 x s_1 .. rho_6 x s_6]`` (6x6, one column per leg).
* Twist ``t = [v_o; w]``: velocity of the reference point and angular velocity, both world.
  ``l_dot = H^T t``; leg forces ``F`` (positive = push/extension) give the wrench ``H F`` on the
  platform at ``o``.
* Dynamics: ``J t_dot + eta = H F - F_e`` where ``F_e`` is the wrench the platform applies ON the
  object at the grasp (PHYSICS.md finding A). ``J`` and ``eta`` include the platform body and all
  six legs (cylinder mass ``m1`` at ``e1`` from the base U joint, rod mass ``m2`` at ``e2`` from
  the platform S joint, transverse inertias ``It1``, ``It2`` about each part's CoM, zero axial
  inertia).

All quantities are SI (m, rad, kg, N, s). The hot-path functions (:func:`inverse_kinematics`,
:func:`platform_dynamics`, :func:`workspace_report`) trust their inputs (validated once in the
frozen models and at process boundaries) except for cheap checks (the pose's shape and
finiteness in :func:`inverse_kinematics` on a miss of its memo, one nan test of cond(H) in
:func:`workspace_report` for a degenerate leg) and loop over the six legs in python
floats, which beats numpy's per-call overhead on arrays this small. :func:`inverse_kinematics` and
:func:`platform_dynamics` return read-only arrays and remember their last result per model
values: a repeated call with bit-identical arguments (as the controllers and the plant make
within one step) returns the same result objects.
"""

from __future__ import annotations

import itertools
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ForwardKinematicsError, InfeasiblePoseError, ModelError
from .so3 import _rotated_inertia, exp_so3

__all__ = [
    "GRAVITY_W",
    "PlatformKinematics",
    "PlatformModel",
    "WorkspaceReport",
    "check_workspace",
    "forward_kinematics",
    "hexapod",
    "inverse_kinematics",
    "leg_velocities",
    "massless_legs",
    "platform_dynamics",
    "reference_hexapod",
    "workspace_report",
]

FloatArray = NDArray[np.float64]

#: Standard gravity acceleration in the world frame [m/s^2] (PHYSICS.md section 1).
GRAVITY_W: FloatArray = np.array([0.0, 0.0, -9.81])
GRAVITY_W.setflags(write=False)

_N_LEGS = 6

# Memo of inverse_kinematics and platform_dynamics. In the embedded loop the position
# controller, the internal-force controller and the plant evaluate them at bit-identical
# inputs, each with its own (equal) model, so a model is keyed by an id of its values. One
# entry per model: the arguments as python floats and the (immutable) result.
_VALUE_IDS: dict[tuple[float, ...], int] = {}
_NEXT_VALUE_ID = itertools.count()
_IK_MEMO: dict[int, tuple[tuple[float, ...], PlatformKinematics]] = {}
_DYN_MEMO: dict[int, tuple[PlatformKinematics, tuple[float, ...], FloatArray, FloatArray]] = {}
#: Entries kept per table before it is emptied (bounds memory for many short-lived models).
_MEMO_MAX = 1024


def _value_id(values: tuple[float, ...]) -> int:
    """Id shared by all models with these values (ids are never reused)."""
    vid = _VALUE_IDS.get(values)
    if vid is None:
        if len(_VALUE_IDS) >= _MEMO_MAX:
            _VALUE_IDS.clear()
        vid = _VALUE_IDS[values] = next(_NEXT_VALUE_ID)
    return vid


#: The leg mass fields of :class:`PlatformModel`.
_LEG_FIELDS = (
    "cylinder_mass",
    "cylinder_com_offset",
    "cylinder_inertia",
    "rod_mass",
    "rod_com_offset",
    "rod_inertia",
)

#: Relative tolerance of the symmetry check of inertia matrices.
_SYMMETRY_RTOL = 1e-9


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _float_array(name: str, value: object, shape: tuple[int, ...]) -> FloatArray:
    """``value`` as a new (writable) finite float array of ``shape``; text is not a number."""
    try:
        if np.asarray(value).dtype.kind in "USV":
            raise TypeError("text is not a number")
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ModelError(
            f"{name}: value {value!r} is not convertible to a float array ({exc})"
        ) from None
    if arr.shape != shape:
        raise ModelError(f"{name}: shape {arr.shape} does not match required shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name}: value {arr.tolist()} is not finite (limit: all entries finite)")
    return arr


def _frozen_array(name: str, value: object, shape: tuple[int, ...]) -> FloatArray:
    arr = _float_array(name, value, shape)
    arr.setflags(write=False)
    return arr


def _scalar(
    name: str, value: object, *, lower: float, strict: bool, upper: float = math.inf
) -> float:
    try:
        if isinstance(value, (str, bytes)):
            raise TypeError("text is not a number")
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name}: value {value!r} is not a number") from exc
    if not math.isfinite(x):
        raise ModelError(f"{name}: value {x} is not finite (limit: finite)")
    if (strict and x <= lower) or (not strict and x < lower):
        op = ">" if strict else ">="
        raise ModelError(f"{name}: value {x:.6g} violates limit {op} {lower:.6g}")
    if x > upper:
        raise ModelError(f"{name}: value {x:.6g} violates limit <= {upper:.6g}")
    return x


def _check_inertia(name: str, inertia: FloatArray, *, allow_zero: bool) -> None:
    scale = max(float(np.max(np.abs(inertia))), 1.0)
    asym = float(np.max(np.abs(inertia - inertia.T)))
    if asym > _SYMMETRY_RTOL * scale:
        raise ModelError(
            f"{name}: asymmetry {asym:.3e} violates limit {_SYMMETRY_RTOL * scale:.3e}"
        )
    eig = np.linalg.eigvalsh(inertia)
    lowest = float(eig[0])
    if (allow_zero and lowest < -_SYMMETRY_RTOL * scale) or (not allow_zero and lowest <= 0.0):
        raise ModelError(f"{name}: smallest eigenvalue {lowest:.6g} violates limit > 0")


# --------------------------------------------------------------------------------------------
# models
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PlatformModel:
    """Immutable model of one 6-UPS Stewart platform with its legs.

    Attributes:
        name: platform name (used in messages).
        base_joints_W: (6, 3) base U-joint centres ``b_k`` in world [m].
        platform_joints_P: (6, 3) platform S-joint centres ``p_k`` in the platform frame [m]; the
            platform frame origin is the platform reference point = the grasp point.
        leg_length_min: pin-to-pin length, fully retracted [m].
        leg_length_max: pin-to-pin length, fully extended [m].
        base_cone_max_rad: max angle between a leg and ``base_normal_W`` (U joint) [rad].
        top_cone_max_rad: max angle between a leg and the platform normal ``R_WP z`` (S joint).
        force_continuous_N: continuous actuator rating, push and pull [N].
        force_peak_N: peak actuator rating [N].
        radius_m: length that scales the moment rows of H for cond(H) [m].
        cond_max: max admissible cond(H) (moment rows divided by ``radius_m``).
        mass: platform body mass [kg].
        com_P: (3,) platform body CoM in the platform frame [m].
        inertia_com_P: (3, 3) platform body inertia about its CoM, platform axes [kg m^2].
        cylinder_mass: ``m1``, mass of each leg's cylinder [kg] (0 for massless legs).
        cylinder_com_offset: ``e1``, distance of the cylinder CoM from the base U joint [m].
        cylinder_inertia: ``It1``, cylinder transverse inertia about its CoM [kg m^2].
        rod_mass: ``m2``, mass of each leg's rod [kg].
        rod_com_offset: ``e2``, distance of the rod CoM from the platform S joint [m].
        rod_inertia: ``It2``, rod transverse inertia about its CoM [kg m^2].
        gravity_W: (3,) gravity acceleration in world [m/s^2].
        base_normal_W: (3,) unit axis of the base U-joint cones (base z axis) in world.

    Raises:
        ModelError: on a wrong shape, a non-finite entry or a value out of its range; the
            message names the field, the value and the limit.
    """

    name: str
    base_joints_W: FloatArray
    platform_joints_P: FloatArray
    leg_length_min: float
    leg_length_max: float
    base_cone_max_rad: float
    top_cone_max_rad: float
    force_continuous_N: float
    force_peak_N: float
    radius_m: float
    cond_max: float
    mass: float
    com_P: FloatArray
    inertia_com_P: FloatArray
    cylinder_mass: float
    cylinder_com_offset: float
    cylinder_inertia: float
    rod_mass: float
    rod_com_offset: float
    rod_inertia: float
    gravity_W: FloatArray = field(default_factory=lambda: GRAVITY_W.copy())
    base_normal_W: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    # derived constants of the hot path as python floats, computed in __post_init__
    #: per leg ``(p_k (3), b_k (3), |p_k|^2)``
    _legs: tuple[tuple[float, float, float, float, float, float, float], ...] = field(
        init=False, repr=False
    )
    #: leg mass constants ``(m2, m2 e2, b1, b2, b3)``, see :func:`platform_dynamics`
    _leg_consts: tuple[float, float, float, float, float] = field(init=False, repr=False)
    #: platform body ``(m, com_P (3), inertia about o in platform axes, row-major (9))``
    _body: tuple[float, ...] = field(init=False, repr=False)
    _gravity: tuple[float, float, float] = field(init=False, repr=False)
    _normal: tuple[float, float, float] = field(init=False, repr=False)
    #: (6, 1) divisors of the rows of H for cond(H): 1 (force rows), radius_m (moment rows)
    _row_scale: FloatArray = field(init=False, repr=False)
    #: equal for models with equal values (key of the memo of the hot-path functions)
    _value_id: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        def put(attr: str, value: object) -> None:
            object.__setattr__(self, attr, value)

        if not isinstance(self.name, str):
            raise ModelError(f"name: value {self.name!r} is not a str")
        put("base_joints_W", _frozen_array("base_joints_W", self.base_joints_W, (_N_LEGS, 3)))
        put(
            "platform_joints_P",
            _frozen_array("platform_joints_P", self.platform_joints_P, (_N_LEGS, 3)),
        )
        lmin = _scalar("leg_length_min", self.leg_length_min, lower=0.0, strict=True)
        put("leg_length_min", lmin)
        put(
            "leg_length_max",
            _scalar("leg_length_max", self.leg_length_max, lower=lmin, strict=True),
        )
        half_pi = 0.5 * math.pi
        for attr in ("base_cone_max_rad", "top_cone_max_rad"):
            put(attr, _scalar(attr, getattr(self, attr), lower=0.0, strict=True, upper=half_pi))
        cont = _scalar("force_continuous_N", self.force_continuous_N, lower=0.0, strict=True)
        put("force_continuous_N", cont)
        put("force_peak_N", _scalar("force_peak_N", self.force_peak_N, lower=cont, strict=False))
        put("radius_m", _scalar("radius_m", self.radius_m, lower=0.0, strict=True))
        put("cond_max", _scalar("cond_max", self.cond_max, lower=1.0, strict=False))
        put("mass", _scalar("mass", self.mass, lower=0.0, strict=True))
        put("com_P", _frozen_array("com_P", self.com_P, (3,)))
        inertia = _frozen_array("inertia_com_P", self.inertia_com_P, (3, 3))
        _check_inertia("inertia_com_P", inertia, allow_zero=False)
        put("inertia_com_P", inertia)
        for attr in _LEG_FIELDS:
            put(attr, _scalar(attr, getattr(self, attr), lower=0.0, strict=False))
        put("gravity_W", _frozen_array("gravity_W", self.gravity_W, (3,)))
        normal = _frozen_array("base_normal_W", self.base_normal_W, (3,))
        norm = float(np.linalg.norm(normal))
        if abs(norm - 1.0) > 1e-9:
            raise ModelError(f"base_normal_W: norm {norm:.12g} violates limit 1 +/- 1e-9")
        put("base_normal_W", normal)
        c = self.com_P
        # body inertia about the reference point o, platform axes (parallel-axis theorem)
        with np.errstate(over="ignore", invalid="ignore"):
            ref = inertia + self.mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
        if not np.all(np.isfinite(ref)):
            raise ModelError(
                f"com_P: value {c.tolist()} with mass {self.mass:.6g} kg overflows the body "
                f"inertia about the platform reference point (limit: mass |com_P|^2 finite)"
            )
        legs = []
        for (x, y, z), (bx, by, bz) in zip(
            self.platform_joints_P.tolist(), self.base_joints_W.tolist(), strict=True
        ):
            legs.append((x, y, z, bx, by, bz, x * x + y * y + z * z))  # |rho_k|^2 = |p_k|^2
        put("_legs", tuple(legs))
        m2 = self.rod_mass
        m1e1 = self.cylinder_mass * self.cylinder_com_offset
        m2e2 = m2 * self.rod_com_offset
        b2 = m1e1 * self.cylinder_com_offset + self.cylinder_inertia + self.rod_inertia
        b2 += m2e2 * self.rod_com_offset
        leg_consts = (m2, m2e2, -2.0 * m2e2, b2, m1e1 - m2e2)
        if not math.isfinite(sum(leg_consts)):
            # a product m e^2 overflowed: blame the largest of the leg's numbers
            attr = max(_LEG_FIELDS, key=lambda a: float(getattr(self, a)))
            raise ModelError(
                f"{attr}: value {getattr(self, attr):.6g} overflows the leg mass constants "
                f"m1 e1^2 + m2 e2^2 + It1 + It2 (limit: finite)"
            )
        put("_leg_consts", leg_consts)
        put("_body", (self.mass, *self.com_P.tolist(), *ref.reshape(9).tolist()))
        gx, gy, gz = self.gravity_W.tolist()
        put("_gravity", (gx, gy, gz))
        nx, ny, nz = normal.tolist()
        put("_normal", (nx, ny, nz))
        put("_value_id", _value_id(self._values()))
        row_scale = np.array(
            [[1.0], [1.0], [1.0], [self.radius_m], [self.radius_m], [self.radius_m]]
        )
        row_scale.setflags(write=False)
        put("_row_scale", row_scale)

    def _values(self) -> tuple[float, ...]:
        """Every number of the model (equal tuples: interchangeable models)."""
        return (
            *self.base_joints_W.reshape(-1).tolist(),
            *self.platform_joints_P.reshape(-1).tolist(),
            self.leg_length_min,
            self.leg_length_max,
            self.base_cone_max_rad,
            self.top_cone_max_rad,
            self.force_continuous_N,
            self.force_peak_N,
            self.radius_m,
            self.cond_max,
            self.mass,
            *self.com_P.tolist(),
            *self.inertia_com_P.reshape(-1).tolist(),
            self.cylinder_mass,
            self.cylinder_com_offset,
            self.cylinder_inertia,
            self.rod_mass,
            self.rod_com_offset,
            self.rod_inertia,
            *self.gravity_W.tolist(),
            *self.base_normal_W.tolist(),
        )

    def __setstate__(self, state: dict[str, object]) -> None:
        # unpickled in another process: the memo id is only meaningful in this one
        self.__dict__.update(state)
        object.__setattr__(self, "_value_id", _value_id(self._values()))

    @property
    def leg_mass(self) -> float:
        """Mass of one leg, cylinder plus rod [kg]."""
        return self.cylinder_mass + self.rod_mass


@dataclass(frozen=True, eq=False)
class PlatformKinematics:
    """Inverse-kinematics result at one pose (all world coordinates).

    Attributes:
        lengths: (6,) pin-to-pin leg lengths ``l_k`` [m].
        unit_W: (6, 3) leg unit vectors ``s_k`` (base to platform).
        rho_W: (6, 3) ``rho_k = R_WP p_k``, reference point to platform joint k [m].
        H: (6, 6) force map, column k = ``[s_k; rho_k x s_k]``; ``l_dot = H^T t``.

    :func:`inverse_kinematics` returns read-only arrays (views of one buffer) and keeps the same
    numbers per leg as python floats for :func:`platform_dynamics` and :func:`workspace_report`.
    """

    lengths: FloatArray
    unit_W: FloatArray
    rho_W: FloatArray
    H: FloatArray
    #: per leg ``(l, s (3), rho x s (3), rho (3))``; None unless made by inverse_kinematics
    _legs: tuple[tuple[float, ...], ...] | None = field(default=None, init=False, repr=False)


@dataclass(frozen=True, eq=False)
class WorkspaceReport:
    """Distances of one pose to the workspace limits.

    Attributes:
        stroke_margin_min_m: min over legs of ``min(l - l_min, l_max - l)`` [m] (< 0: outside).
        base_cone_max_rad: largest leg angle to the base normal [rad].
        top_cone_max_rad: largest leg angle to the platform normal ``R_WP z`` [rad].
        cond_H: 2-norm condition number of H with moment rows divided by ``radius_m``.
        stroke_margin_m: (6,) per-leg stroke margin [m].
        base_cone_rad: (6,) per-leg angle at the base U joint [rad].
        top_cone_rad: (6,) per-leg angle at the platform S joint [rad].
    """

    stroke_margin_min_m: float
    base_cone_max_rad: float
    top_cone_max_rad: float
    cond_H: float
    stroke_margin_m: FloatArray
    base_cone_rad: FloatArray
    top_cone_rad: FloatArray


# --------------------------------------------------------------------------------------------
# construction
# --------------------------------------------------------------------------------------------
def hexapod(
    name: str,
    base_center_W: ArrayLike,
    base_radius: float,
    base_angles_deg: Sequence[float],
    platform_radius: float,
    platform_angles_deg: Sequence[float],
    leg_pairs: Sequence[tuple[int, int]],
    *,
    leg_length_min: float,
    leg_length_max: float,
    base_cone_max_rad: float,
    top_cone_max_rad: float,
    force_continuous_N: float,
    force_peak_N: float,
    mass: float,
    com_P: ArrayLike,
    inertia_com_P: ArrayLike,
    cylinder_mass: float,
    cylinder_com_offset: float,
    cylinder_inertia: float,
    rod_mass: float,
    rod_com_offset: float,
    rod_inertia: float,
    cond_max: float,
    radius_m: float | None = None,
    gravity_W: ArrayLike = GRAVITY_W,
) -> PlatformModel:
    """Build a hexapod from joint circles (base axes = world axes, platform plane z = 0).

    Base joint j sits at ``base_center_W + base_radius (cos a_j, sin a_j, 0)``, platform joint j
    at ``platform_radius (cos c_j, sin c_j, 0)`` in the platform frame. Leg k connects base joint
    ``leg_pairs[k][0]`` to platform joint ``leg_pairs[k][1]``. ``radius_m`` defaults to
    ``platform_radius``. Other keywords are the :class:`PlatformModel` fields.

    Raises:
        ModelError: on a radius that is not a positive finite number, angles that are not six
            finite numbers, leg pairs that are not six pairs of indices in [0, 6), and from
            :class:`PlatformModel` validation; the message names the argument.
    """
    b_radius = _scalar("base_radius", base_radius, lower=0.0, strict=True)
    p_radius = _scalar("platform_radius", platform_radius, lower=0.0, strict=True)
    counts = []
    for arg, angles in (
        ("base_angles_deg", base_angles_deg),
        ("platform_angles_deg", platform_angles_deg),
    ):
        try:
            counts.append(len(angles))
        except TypeError:
            raise ModelError(
                f"{arg}: value {angles!r} is not a sequence of {_N_LEGS} angles"
            ) from None
    if counts != [_N_LEGS, _N_LEGS]:
        raise ModelError(
            f"hexapod: got {counts[0]} base and {counts[1]} platform "
            f"angles, required {_N_LEGS} each"
        )
    base_ang = np.radians(_float_array("base_angles_deg", base_angles_deg, (_N_LEGS,)))
    plat_ang = np.radians(_float_array("platform_angles_deg", platform_angles_deg, (_N_LEGS,)))
    try:
        n_pairs = len(leg_pairs)
    except TypeError:
        raise ModelError(f"leg_pairs: value {leg_pairs!r} is not a sequence of pairs") from None
    if n_pairs != _N_LEGS:
        raise ModelError(f"leg_pairs: {n_pairs} pairs, required {_N_LEGS}")
    center = _frozen_array("base_center_W", base_center_W, (3,))
    base_circle = np.stack(
        (b_radius * np.cos(base_ang), b_radius * np.sin(base_ang), np.zeros(_N_LEGS)), axis=1
    )
    plat_circle = np.stack(
        (p_radius * np.cos(plat_ang), p_radius * np.sin(plat_ang), np.zeros(_N_LEGS)),
        axis=1,
    )
    base_idx: list[int] = []
    plat_idx: list[int] = []
    for k, pair in enumerate(leg_pairs):
        try:
            if isinstance(pair, (str, bytes)):
                raise TypeError
            first, second = pair
            bi, pj = operator.index(first), operator.index(second)
        except (TypeError, ValueError):
            raise ModelError(
                f"leg_pairs[{k}]: value {pair!r} is not a pair of integer joint indices "
                f"(limit: [0, {_N_LEGS}))"
            ) from None
        if not (0 <= bi < _N_LEGS and 0 <= pj < _N_LEGS):
            raise ModelError(f"leg_pairs[{k}]: indices ({bi}, {pj}) outside limit [0, {_N_LEGS})")
        base_idx.append(bi)
        plat_idx.append(pj)
    return PlatformModel(
        name=name,
        base_joints_W=center + base_circle[base_idx],
        platform_joints_P=plat_circle[plat_idx],
        leg_length_min=leg_length_min,
        leg_length_max=leg_length_max,
        base_cone_max_rad=base_cone_max_rad,
        top_cone_max_rad=top_cone_max_rad,
        force_continuous_N=force_continuous_N,
        force_peak_N=force_peak_N,
        radius_m=p_radius if radius_m is None else radius_m,
        cond_max=cond_max,
        mass=mass,
        com_P=_float_array("com_P", com_P, (3,)),
        inertia_com_P=_float_array("inertia_com_P", inertia_com_P, (3, 3)),
        cylinder_mass=cylinder_mass,
        cylinder_com_offset=cylinder_com_offset,
        cylinder_inertia=cylinder_inertia,
        rod_mass=rod_mass,
        rod_com_offset=rod_com_offset,
        rod_inertia=rod_inertia,
        gravity_W=_float_array("gravity_W", gravity_W, (3,)),
    )


#: Reference geometry of PHYSICS.md section 5 (both hexapods identical).
REFERENCE_BASE_RADIUS_M = 0.90
REFERENCE_BASE_ANGLES_DEG = (12.0, 108.0, 132.0, 228.0, 252.0, 348.0)
REFERENCE_PLATFORM_RADIUS_M = 0.50
REFERENCE_PLATFORM_ANGLES_DEG = (48.0, 72.0, 168.0, 192.0, 288.0, 312.0)
#: leg 2k: base(120k+12) -> platform(120k+48); leg 2k+1: base(120k+108) -> platform(120k+72).
REFERENCE_LEG_PAIRS = ((0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (5, 5))
#: Admissible cond(H) (moment rows / platform radius). It is 6.15 at mid-stroke (object CoM at
#: z = 1.0 m) and stays below 8.0 wherever stroke and cones are satisfied near the reference.
REFERENCE_COND_MAX = 10.0


def reference_hexapod(
    name: str,
    base_center_W: ArrayLike,
    *,
    leg_mass: bool = True,
    gravity_W: ArrayLike = GRAVITY_W,
) -> PlatformModel:
    """The reference hexapod of PHYSICS.md section 5 with its base centred at ``base_center_W``.

    Base radius 0.90 m at 12, 108, 132, 228, 252, 348 deg; platform radius 0.50 m at 48, 72,
    168, 192, 288, 312 deg; stroke 1.74-3.04 m; 2 kN continuous, 3 kN peak; cones 32/36 deg;
    platform 80 kg, CoM 0.05 m below the platform frame, I_c = diag(7, 7, 12) kg m^2; cylinder
    30 kg, e1 0.60 m, It1 7.2 kg m^2; rod 10 kg, e2 0.75 m, It2 2.1 kg m^2. With
    ``leg_mass=False`` the leg masses and inertias are zero. The paper's two platforms use
    base centres (0, -1.10, -1.39) and (0, +1.10, -1.39) m.
    """
    return hexapod(
        name,
        base_center_W,
        REFERENCE_BASE_RADIUS_M,
        REFERENCE_BASE_ANGLES_DEG,
        REFERENCE_PLATFORM_RADIUS_M,
        REFERENCE_PLATFORM_ANGLES_DEG,
        REFERENCE_LEG_PAIRS,
        leg_length_min=1.74,
        leg_length_max=3.04,
        base_cone_max_rad=math.radians(32.0),
        top_cone_max_rad=math.radians(36.0),
        force_continuous_N=2000.0,
        force_peak_N=3000.0,
        mass=80.0,
        com_P=(0.0, 0.0, -0.05),
        inertia_com_P=np.diag([7.0, 7.0, 12.0]),
        cylinder_mass=30.0 if leg_mass else 0.0,
        cylinder_com_offset=0.60,
        cylinder_inertia=7.2 if leg_mass else 0.0,
        rod_mass=10.0 if leg_mass else 0.0,
        rod_com_offset=0.75,
        rod_inertia=2.1 if leg_mass else 0.0,
        cond_max=REFERENCE_COND_MAX,
        gravity_W=gravity_W,
    )


def massless_legs(model: PlatformModel) -> PlatformModel:
    """Copy of ``model`` with zero leg masses and inertias (geometry and body unchanged)."""
    return replace(model, cylinder_mass=0.0, cylinder_inertia=0.0, rod_mass=0.0, rod_inertia=0.0)


# --------------------------------------------------------------------------------------------
# kinematics
# --------------------------------------------------------------------------------------------
def _rows(R: ArrayLike) -> list[list[float]]:
    """A (3, 3) matrix as nested python float lists."""
    rows: list[list[float]] = np.asarray(R, dtype=np.float64).tolist()
    return rows


def _kin_legs(kin: PlatformKinematics) -> tuple[tuple[float, ...], ...]:
    """Per leg ``(l, s (3), rho x s (3), rho (3))`` of ``kin`` (cached by inverse_kinematics)."""
    legs = kin._legs
    if legs is None:
        lengths: list[float] = kin.lengths.tolist()
        h_t: list[list[float]] = np.asarray(kin.H).T.tolist()
        rho: list[list[float]] = kin.rho_W.tolist()
        legs = tuple((l, *h, *r) for l, h, r in zip(lengths, h_t, rho, strict=True))
    return legs


def _check_pose(p_W: object, R_WP: object) -> NoReturn:
    """Raise the ModelError naming ``p_W`` or ``R_WP`` (slow path of inverse_kinematics).

    Values whose sum overflows (all entries finite but huge) are rejected too: no pose of a
    platform is that far away.
    """
    p = _float_array("p_W", p_W, (3,))
    R = _float_array("R_WP", R_WP, (3, 3))
    raise ModelError(
        f"p_W: value {p.tolist()} with R_WP {R.tolist()} overflows (limit: finite entries "
        f"whose sum is finite)"
    )


def inverse_kinematics(model: PlatformModel, p_W: ArrayLike, R_WP: ArrayLike) -> PlatformKinematics:
    """Leg lengths, directions and force map at platform pose ``(p_W, R_WP)``.

    ``p_W`` is the platform reference point (grasp point) in world [m], ``R_WP`` the platform
    rotation (platform to world). Only their shapes and finiteness are checked (hot path: the
    rotation is not checked to be one). The returned arrays are read-only; a call with the same
    model values and bit-identical arguments as the previous one for that model returns the
    same object.

    Raises:
        ModelError: if ``p_W`` is not a finite (3,) array or ``R_WP`` not a finite (3, 3) one.
    """
    try:
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _rows(R_WP)
        px, py, pz = np.asarray(p_W, dtype=np.float64).tolist()
    except (TypeError, ValueError):  # wrong shape or not numbers
        unpacked = False
    else:
        unpacked = True
    if not unpacked:
        _check_pose(p_W, R_WP)
    key = (px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    memo = _IK_MEMO.get(model._value_id)
    if memo is not None and memo[0] == key:
        return memo[1]
    try:  # a list entry (a wrong shape) raises, a nan or inf gives False
        finite = math.isfinite(px + py + pz + r00 + r01 + r02 + r10 + r11 + r12 + r20 + r21 + r22)
    except TypeError:
        finite = False
    if not finite:
        _check_pose(p_W, R_WP)
    h_t: list[float] = []  # H^T row-major: one row [s; rho x s] per leg
    rho: list[float] = []
    lengths: list[float] = []
    legs = []
    for x, y, z, bx, by, bz, _ in model._legs:
        rx = r00 * x + r01 * y + r02 * z
        ry = r10 * x + r11 * y + r12 * z
        rz = r20 * x + r21 * y + r22 * z
        lx = rx + (px - bx)
        ly = ry + (py - by)
        lz = rz + (pz - bz)
        length = math.sqrt(lx * lx + ly * ly + lz * lz)
        try:
            sx = lx / length
            sy = ly / length
            sz = lz / length
        except ZeroDivisionError:  # coincident joints: nan/inf (and numpy's warning) as before
            sx, sy, sz = (np.array([lx, ly, lz]) / length).tolist()
        mx = ry * sz - rz * sy
        my = rz * sx - rx * sz
        mz = rx * sy - ry * sx
        h_t += (sx, sy, sz, mx, my, mz)
        rho += (rx, ry, rz)
        lengths.append(length)
        legs.append((length, sx, sy, sz, mx, my, mz, rx, ry, rz))
    buf = np.array(h_t + rho + lengths)
    buf.flags.writeable = False
    ht = buf[:36].reshape(6, 6)
    kin = object.__new__(PlatformKinematics)
    kin.__dict__.update(
        lengths=buf[54:],
        unit_W=ht[:, :3],
        rho_W=buf[36:54].reshape(6, 3),
        H=ht.T,
        _legs=tuple(legs),
    )
    if len(_IK_MEMO) >= _MEMO_MAX:
        _IK_MEMO.clear()
    _IK_MEMO[model._value_id] = (key, kin)
    return kin


def leg_velocities(kin: PlatformKinematics, twist: ArrayLike) -> FloatArray:
    """Leg rates ``l_dot = H^T t`` [m/s] for the platform twist ``t = [v_o; w]`` (world)."""
    result: FloatArray = kin.H.T @ np.asarray(twist, dtype=np.float64)
    return result


def forward_kinematics(
    model: PlatformModel,
    lengths: ArrayLike,
    p_guess: ArrayLike,
    R_guess: ArrayLike,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
) -> tuple[FloatArray, FloatArray]:
    """Platform pose ``(p_W, R_WP)`` whose leg lengths equal ``lengths`` [m].

    Newton iteration on the IK residual with the update ``p += dp``, ``R = exp(dphi) R``, where
    ``H^T [dp; dphi] = -(l(p, R) - lengths)``. Converges to the assembly mode nearest the guess.

    Raises:
        ModelError: if ``lengths`` is not a finite positive (6,) array, ``p_guess`` not a finite
            (3,) one or ``R_guess`` not a finite (3, 3) one.
        ForwardKinematicsError: if ``max|l - lengths| > tol`` after ``max_iter`` iterations or
            if H is singular on the way.
    """
    target = _frozen_array("lengths", lengths, (_N_LEGS,))
    shortest = float(np.min(target))
    if not shortest > 0.0:
        raise ModelError(
            f"lengths: value {target.tolist()} violates limit > 0 (leg {int(np.argmin(target))} "
            f"is {shortest:.6g} m)"
        )
    p = _float_array("p_guess", p_guess, (3,))
    R = _float_array("R_guess", R_guess, (3, 3))
    residual = math.inf
    for iteration in range(max_iter + 1):
        kin = inverse_kinematics(model, p, R)
        err = kin.lengths - target
        residual = float(np.max(np.abs(err)))
        if residual <= tol:
            return p, R
        if iteration == max_iter or not math.isfinite(residual):
            break
        try:
            delta = np.linalg.solve(kin.H.T, -err)
        except np.linalg.LinAlgError as exc:
            raise ForwardKinematicsError(iteration, residual, tol, "singular H") from exc
        if not math.isfinite(float(np.sum(np.abs(delta)))):
            raise ForwardKinematicsError(iteration, residual, tol, "non-finite Newton step")
        p = p + delta[:3]
        R = exp_so3(delta[3:]) @ R
    raise ForwardKinematicsError(max_iter, residual, tol)


def _degenerate_leg(kin: PlatformKinematics) -> NoReturn:
    """Raise the ModelError naming the first leg of ``kin`` with a zero or non-finite length
    or a non-finite direction (slow path of :func:`workspace_report`)."""
    for k, (length, *h, _, _, _) in enumerate(_kin_legs(kin)):
        if not math.isfinite(length):
            raise ModelError(f"leg {k}: length {length} m is not finite (limit: finite)")
        if not length > 0.0:
            raise ModelError(
                f"leg {k}: length {length:.6g} m violates limit > 0 (a platform joint coincides "
                f"with its base joint)"
            )
        if not all(map(math.isfinite, h)):
            raise ModelError(f"leg {k}: column {h} of H is not finite (limit: all finite)")
    raise ModelError("kin: H is not finite (limit: all entries finite)")


def workspace_report(
    model: PlatformModel, kin: PlatformKinematics, R_WP: ArrayLike
) -> WorkspaceReport:
    """Stroke margins, joint cone angles and scaled cond(H) of one pose.

    Raises:
        ModelError: if a leg of ``kin`` has zero length (a platform joint on its base joint) or
            a non-finite length or direction; a pose outside the limits raises nothing.
    """
    _, _, (zx, zy, zz) = np.asarray(R_WP, dtype=np.float64).T.tolist()  # platform normal R e_z
    nx, ny, nz = model._normal
    l_min, l_max = model.leg_length_min, model.leg_length_max
    acos = math.acos
    margin: list[float] = []
    base: list[float] = []
    top: list[float] = []
    for length, sx, sy, sz, _, _, _, _, _, _ in _kin_legs(kin):
        retracted = length - l_min
        extended = l_max - length
        margin.append(retracted if retracted < extended else extended)
        # cosines clipped to [-1, 1] (a nan stays nan)
        cb = sx * nx + sy * ny + sz * nz
        ct = sx * zx + sy * zy + sz * zz
        base.append(acos(1.0 if cb > 1.0 else -1.0 if cb < -1.0 else cb))
        top.append(acos(1.0 if ct > 1.0 else -1.0 if ct < -1.0 else ct))
    # cond = s_max / s_min of H with the moment rows divided by radius_m, as np.linalg.cond
    # gives it, without its stack handling
    try:
        sv = np.linalg.svd(kin.H / model._row_scale, compute_uv=False).tolist()
    except np.linalg.LinAlgError:  # H not finite
        sv = [math.nan]
    s_max, s_min = sv[0], sv[-1]
    if s_max != s_max:  # nan: a degenerate leg
        _degenerate_leg(kin)
    buf = np.array(margin + base + top)
    buf.flags.writeable = False
    return WorkspaceReport(
        stroke_margin_min_m=min(margin),
        base_cone_max_rad=max(base),
        top_cone_max_rad=max(top),
        cond_H=s_max / s_min if s_min != 0.0 else math.inf,
        stroke_margin_m=buf[:6],
        base_cone_rad=buf[6:12],
        top_cone_rad=buf[12:],
    )


def check_workspace(
    model: PlatformModel, kin: PlatformKinematics, R_WP: ArrayLike
) -> WorkspaceReport:
    """:func:`workspace_report`, raising if any limit is violated.

    Raises:
        InfeasiblePoseError: for the first violated limit, in the order leg stroke (leg by leg),
            base cone, top cone, cond(H); the message names the limit, value and limit value.
    """
    rep = workspace_report(model, kin, R_WP)
    for k in range(_N_LEGS):
        length = float(kin.lengths[k])
        if length < model.leg_length_min:
            raise InfeasiblePoseError(
                f"leg {k} stroke (length, retracted)",
                length,
                model.leg_length_min,
                platform=model.name,
            )
        if length > model.leg_length_max:
            raise InfeasiblePoseError(
                f"leg {k} stroke (length, extended)",
                length,
                model.leg_length_max,
                platform=model.name,
            )
    for k in range(_N_LEGS):
        if rep.base_cone_rad[k] > model.base_cone_max_rad:
            raise InfeasiblePoseError(
                f"leg {k} base cone [rad]",
                float(rep.base_cone_rad[k]),
                model.base_cone_max_rad,
                platform=model.name,
            )
    for k in range(_N_LEGS):
        if rep.top_cone_rad[k] > model.top_cone_max_rad:
            raise InfeasiblePoseError(
                f"leg {k} top cone [rad]",
                float(rep.top_cone_rad[k]),
                model.top_cone_max_rad,
                platform=model.name,
            )
    if not rep.cond_H <= model.cond_max:
        raise InfeasiblePoseError("cond(H)", rep.cond_H, model.cond_max, platform=model.name)
    return rep


# --------------------------------------------------------------------------------------------
# dynamics
# --------------------------------------------------------------------------------------------
def platform_dynamics(
    model: PlatformModel, kin: PlatformKinematics, R_WP: ArrayLike, twist: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Task-space inertia ``J`` (6x6, SPD) and bias ``eta`` (6,) of platform body plus legs.

    ``J t_dot + eta = H F - F_e`` at the reference point, world coordinates, with ``F_e`` the
    wrench applied ON the object at the grasp. ``eta`` holds Coriolis, centrifugal and gravity
    terms. This is exactly PHYSICS.md section 5: ``Q_k = M_ak a_a + q_k``,
    ``J = J_p + sum J_ak^T M_ak J_ak``, ``eta = eta_p + sum J_ak^T (M_ak (w x (w x rho_k)) + q_k)``
    with ``J_ak = [I3, -[rho_k]x]``, evaluated without a loop over the legs:

    * ``M_ak = m2 s s^T + mu_k (I - s s^T) = mu_k I + nu_k s s^T`` with
      ``mu_k = (m1 e1^2 + m2 (l - e2)^2 + It1 + It2) / l^2`` and ``nu_k = m2 - mu_k``, so
      ``sum J_ak^T M_ak J_ak = H diag(nu) H^T`` plus the spatial inertia of point masses
      ``mu_k`` at ``rho_k``;
    * ``z_k = M_ak (w x (w x rho_k)) + q_k = mu_k (w x (w x rho_k)) + a_k s_k + c_k v_a,k -
      kappa_k g`` with ``kappa_k = (m1 e1 + m2 (l - e2)) / l`` and scalars ``a_k``, ``c_k``
      that depend on ``l_dot_k`` and ``|w_L,k|``, so
      ``sum J_ak^T z_k = H a`` plus weighted moments ``sum (mu, c, kappa)_k rho_k`` and
      ``sum (mu, c)_k rho_k rho_k^T w``.

    ``kin`` must be :func:`inverse_kinematics` at the same pose. Inputs are not validated.
    ``J`` and ``eta`` are read-only; a call with the same ``kin`` object, model values and
    bit-identical ``R_WP`` and ``twist`` as the previous one for that model returns the same
    arrays. The closed-chain test holds this to a Pinocchio multibody model of platform and legs.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _rows(R_WP)
    vx, vy, vz, wx, wy, wz = np.asarray(twist, dtype=np.float64).tolist()
    key = (r00, r01, r02, r10, r11, r12, r20, r21, r22, vx, vy, vz, wx, wy, wz)
    memo = _DYN_MEMO.get(model._value_id)
    if memo is not None and memo[0] is kin and memo[1] == key:
        return memo[2], memo[3]
    ww = wx * wx + wy * wy + wz * wz
    gx, gy, gz = model._gravity
    # leg constants: mu - m2 = (b1 + b2/l)/l, kappa - m2 = b3/l, gam = -(b1 + 2 b2/l) l_dot/l
    m2, m2e2, b1, b2, b3 = model._leg_consts

    # ---- per-leg scalars and their sums over the legs k (python floats: 6 legs are too few
    # for numpy's per-call overhead) ----
    # weighted moments: h_mu = sum mu rho, h_c = sum c rho, h_k = sum kappa rho,
    # S_mu w = sum mu (rho.w) rho, S_c w = sum c (rho.w) rho
    hmx = hmy = hmz = hcx = hcy = hcz = hkx = hky = hkz = 0.0
    smx = smy = smz = scx = scy = scz = 0.0
    mu_sum = mu_rsq = c_sum = c_rsq = kappa_sum = 0.0
    e0 = e1 = e2 = e3 = e4 = e5 = 0.0  # H a
    # sum mu_m2 h h^T (h = column k of H, upper triangle) and sum mu rho rho^T
    j00 = j01 = j02 = j03 = j04 = j05 = j11 = j12 = j13 = j14 = j15 = 0.0
    j22 = j23 = j24 = j25 = j33 = j34 = j35 = j44 = j45 = j55 = 0.0
    q00 = q01 = q02 = q11 = q12 = q22 = 0.0
    for (length, sx, sy, sz, mx, my, mz, rx, ry, rz), joint in zip(
        _kin_legs(kin), model._legs, strict=True
    ):
        rsq = joint[6]
        try:
            inv_l = 1.0 / length
        except ZeroDivisionError:  # coincident joints: inf (and numpy's warning) as before
            inv_l = float(np.divide(1.0, length))
        inv_l2 = inv_l * inv_l
        l_dot = sx * vx + sy * vy + sz * vz + mx * wx + my * wy + mz * wz  # H^T t
        vax = vx + (wy * rz - wz * ry)  # v_a = v + w x rho
        vay = vy + (wz * rx - wx * rz)
        vaz = vz + (wx * ry - wy * rx)
        perp_sq = vax * vax + vay * vay + vaz * vaz - l_dot * l_dot  # l^2 |w_L|^2
        sw = sx * wx + sy * wy + sz * wz
        sg = sx * gx + sy * gy + sz * gz
        rw = rx * wx + ry * wy + rz * wz
        s_cen = sw * rw - ww * (sx * rx + sy * ry + sz * rz)  # s . (w x (w x rho))
        mu_m2 = (b1 + b2 * inv_l) * inv_l
        mu = mu_m2 + m2
        kappa_m2 = b3 * inv_l
        kappa = kappa_m2 + m2
        c_va = -(b1 + 2.0 * b2 * inv_l) * l_dot * inv_l2  # gam / l
        # z_k = M_ak (w x (w x rho_k)) + q_k = mu cen_k + a_k s_k + c_k v_a,k - kappa_k g
        a_s = m2e2 * perp_sq * inv_l2 + kappa_m2 * sg - mu_m2 * s_cen - c_va * l_dot
        e0 += a_s * sx
        e1 += a_s * sy
        e2 += a_s * sz
        e3 += a_s * mx
        e4 += a_s * my
        e5 += a_s * mz
        tx = mu * rx
        ty = mu * ry
        tz = mu * rz
        hmx += tx
        hmy += ty
        hmz += tz
        q00 += tx * rx
        q01 += tx * ry
        q02 += tx * rz
        q11 += ty * ry
        q12 += ty * rz
        q22 += tz * rz
        hcx += c_va * rx
        hcy += c_va * ry
        hcz += c_va * rz
        hkx += kappa * rx
        hky += kappa * ry
        hkz += kappa * rz
        mrw = mu * rw
        smx += mrw * rx
        smy += mrw * ry
        smz += mrw * rz
        crw = c_va * rw
        scx += crw * rx
        scy += crw * ry
        scz += crw * rz
        mu_sum += mu
        mu_rsq += mu * rsq
        c_sum += c_va
        c_rsq += c_va * rsq
        kappa_sum += kappa
        ux = mu_m2 * sx
        uy = mu_m2 * sy
        uz = mu_m2 * sz
        ox = mu_m2 * mx
        oy = mu_m2 * my
        oz = mu_m2 * mz
        j00 += ux * sx
        j01 += ux * sy
        j02 += ux * sz
        j03 += ux * mx
        j04 += ux * my
        j05 += ux * mz
        j11 += uy * sy
        j12 += uy * sz
        j13 += uy * mx
        j14 += uy * my
        j15 += uy * mz
        j22 += uz * sz
        j23 += uz * mx
        j24 += uz * my
        j25 += uz * mz
        j33 += ox * mx
        j34 += ox * my
        j35 += ox * mz
        j44 += oy * my
        j45 += oy * mz
        j55 += oz * mz

    # ---- platform body: CoM offset c = R com_P, inertia about o i_ref = R I_ref R^T ----
    m, cpx, cpy, cpz, a00, a01, a02, a10, a11, a12, a20, a21, a22 = model._body
    cx = r00 * cpx + r01 * cpy + r02 * cpz
    cy = r10 * cpx + r11 * cpy + r12 * cpz
    cz = r20 * cpx + r21 * cpy + r22 * cpz
    i00, i01, i02, i11, i12, i22, ix, iy, iz = _rotated_inertia(
        r00, r01, r02, r10, r11, r12, r20, r21, r22,
        a00, a01, a02, a10, a11, a12, a20, a21, a22,
        wx, wy, wz,
    )  # fmt: skip
    wc = wx * cx + wy * cy + wz * cz
    cc = cx * cx + cy * cy + cz * cz
    # I_c w = I_ref w - m (|c|^2 w - c (c.w)), minus S_mu w
    ix -= m * (cc * wx - cx * wc) + smx
    iy -= m * (cc * wy - cy * wc) + smy
    iz -= m * (cc * wz - cz * wc) + smz

    # ---- eta = H a + moment terms + platform body ----
    # force : w x (w x (m c + h_mu)) + w x h_c + (sum c) v - (m + sum kappa) g
    # torque: w x (I_c w - S_mu w) + (sum c |rho|^2) w - S_c w + h_c x v - h_k x g
    #         + m c x (w x (w x c) - g),  c x (w x (w x c)) = (w.c) c x w
    fx, fy, fz = m * cx + hmx, m * cy + hmy, m * cz + hmz
    wf = wx * fx + wy * fy + wz * fz
    mg = m + kappa_sum
    # w x (I_c w - S_mu w) + (sum c |rho|^2) w - S_c w
    tx = wy * iz - wz * iy + c_rsq * wx - scx
    ty = wz * ix - wx * iz + c_rsq * wy - scy
    tz = wx * iy - wy * ix + c_rsq * wz - scz
    # + h_c x v - h_k x g
    tx += hcy * vz - hcz * vy - (hky * gz - hkz * gy)
    ty += hcz * vx - hcx * vz - (hkz * gx - hkx * gz)
    tz += hcx * vy - hcy * vx - (hkx * gy - hky * gx)
    # + m ((w.c) c x w - c x g)
    tx += m * (wc * (cy * wz - cz * wy) - (cy * gz - cz * gy))
    ty += m * (wc * (cz * wx - cx * wz) - (cz * gx - cx * gz))
    tz += m * (wc * (cx * wy - cy * wx) - (cx * gy - cy * gx))
    eta = np.array(
        [
            e0 + (wx * wf - ww * fx + wy * hcz - wz * hcy + c_sum * vx - mg * gx),
            e1 + (wy * wf - ww * fy + wz * hcx - wx * hcz + c_sum * vy - mg * gy),
            e2 + (wz * wf - ww * fz + wx * hcy - wy * hcx + c_sum * vz - mg * gz),
            e3 + tx,
            e4 + ty,
            e5 + tz,
        ]
    )

    # ---- J = H diag(nu) H^T + point masses mu_k at rho_k + platform body, nu = -mu_m2 ----
    mt = m + mu_sum
    d0 = mt - j00
    d1 = mt - j11
    d2 = mt - j22
    d3 = i00 - q00 + mu_rsq - j33
    d4 = i11 - q11 + mu_rsq - j44
    d5 = i22 - q22 + mu_rsq - j55
    k01, k02, k03, k04, k05 = -j01, -j02, -j03, fz - j04, -fy - j05
    k12, k13, k14, k15 = -j12, -fz - j13, -j14, fx - j15
    k23, k24, k25 = fy - j23, -fx - j24, -j25
    k34, k35, k45 = i01 - q01 - j34, i02 - q02 - j35, i12 - q12 - j45
    # fmt: off
    J = np.array([
        d0, k01, k02, k03, k04, k05,
        k01, d1, k12, k13, k14, k15,
        k02, k12, d2, k23, k24, k25,
        k03, k13, k23, d3, k34, k35,
        k04, k14, k24, k34, d4, k45,
        k05, k15, k25, k35, k45, d5,
    ]).reshape(6, 6)
    # fmt: on
    J.flags.writeable = False
    eta.flags.writeable = False
    if kin._legs is not None:  # made by inverse_kinematics: immutable, so `is` identifies it
        if len(_DYN_MEMO) >= _MEMO_MAX:
            _DYN_MEMO.clear()
        _DYN_MEMO[model._value_id] = (kin, key, J, eta)
    return J, eta
