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

All quantities are SI (m, rad, kg, N, s). Each function checks its inputs once and calls one
compiled kernel of :mod:`._kernels` (the same kernels the plant's step and the controllers'
platform model run); :attr:`PlatformModel.params` is the model as the kernels' flat array.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels as kn
from .errors import ForwardKinematicsError, InfeasiblePoseError, ModelError
from .so3 import exp_so3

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
    #: the model as the kernels' flat parameter array (``_kernels.PP_*`` layout), read-only
    params: FloatArray = field(init=False, repr=False)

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
        m2 = self.rod_mass
        m1e1 = self.cylinder_mass * self.cylinder_com_offset
        m2e2 = m2 * self.rod_com_offset
        b2 = m1e1 * self.cylinder_com_offset + self.cylinder_inertia + self.rod_inertia
        b2 += m2e2 * self.rod_com_offset
        # mu - m2 = (b1 + b2/l)/l, kappa - m2 = b3/l (see _kernels.platform_dynamics)
        leg_consts = (m2, m2e2, -2.0 * m2e2, b2, m1e1 - m2e2)
        if not math.isfinite(sum(leg_consts)):
            # a product m e^2 overflowed: blame the largest of the leg's numbers
            attr = max(_LEG_FIELDS, key=lambda a: float(getattr(self, a)))
            raise ModelError(
                f"{attr}: value {getattr(self, attr):.6g} overflows the leg mass constants "
                f"m1 e1^2 + m2 e2^2 + It1 + It2 (limit: finite)"
            )
        params = np.concatenate(
            (
                self.platform_joints_P.reshape(-1),
                self.base_joints_W.reshape(-1),
                leg_consts,
                (self.mass,),
                self.com_P,
                ref.reshape(-1),
                self.gravity_W,
                normal,
                (self.leg_length_min, self.leg_length_max, self.radius_m),
                np.einsum("kj,kj->k", self.platform_joints_P, self.platform_joints_P),
            )
        )
        assert params.shape == (kn.PP_SIZE,)
        params.setflags(write=False)
        put("params", params)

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

    :func:`inverse_kinematics` returns read-only arrays.
    """

    lengths: FloatArray
    unit_W: FloatArray
    rho_W: FloatArray
    H: FloatArray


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
        values: the (18,) array the three are views of (:func:`report_from`), or None.
    """

    stroke_margin_min_m: float
    base_cone_max_rad: float
    top_cone_max_rad: float
    cond_H: float
    stroke_margin_m: FloatArray
    base_cone_rad: FloatArray
    top_cone_rad: FloatArray
    values: FloatArray | None = field(default=None, repr=False)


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
def _check_pose(p_W: object, R_WP: object) -> tuple[FloatArray, FloatArray]:
    """``(p_W, R_WP)`` as float64 arrays; ModelError unless finite (3,) and (3, 3) with a finite
    sum (no pose of a platform is so far away that its coordinates overflow)."""
    try:
        p = np.asarray(p_W, dtype=np.float64)
        R = np.asarray(R_WP, dtype=np.float64)
        ok = p.shape == (3,) and R.shape == (3, 3)
    except (TypeError, ValueError):
        ok = False
    if ok:
        with np.errstate(over="ignore", invalid="ignore"):
            if math.isfinite(float(p.sum() + R.sum())):
                return p, R
    p = _float_array("p_W", p_W, (3,))
    R = _float_array("R_WP", R_WP, (3, 3))
    raise ModelError(
        f"p_W: value {p.tolist()} with R_WP {R.tolist()} overflows (limit: finite entries "
        f"whose sum is finite)"
    )


def _kinematics_from(H: FloatArray, lengths: FloatArray, rho: FloatArray) -> PlatformKinematics:
    for arr in (H, lengths, rho):
        arr.flags.writeable = False
    return PlatformKinematics(lengths=lengths, unit_W=H[:3].T, rho_W=rho, H=H)


def inverse_kinematics(model: PlatformModel, p_W: ArrayLike, R_WP: ArrayLike) -> PlatformKinematics:
    """Leg lengths, directions and force map at platform pose ``(p_W, R_WP)``.

    ``p_W`` is the platform reference point (grasp point) in world [m], ``R_WP`` the platform
    rotation (platform to world). Only their shapes and finiteness are checked (the rotation is
    not checked to be one). The returned arrays are read-only.

    Raises:
        ModelError: if ``p_W`` is not a finite (3,) array or ``R_WP`` not a finite (3, 3) one.
    """
    p, R = _check_pose(p_W, R_WP)
    H = np.empty((6, 6))
    lengths = np.empty(6)
    rho = np.empty((6, 3))
    kn.inverse_kinematics(kn.arg(model.params), kn.arg(p), kn.arg(R), H, lengths, rho)
    return _kinematics_from(H, lengths, rho)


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
    or a non-finite direction."""
    for k in range(_N_LEGS):
        length = float(kin.lengths[k])
        h = kin.H[:, k].tolist()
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


def report_from(values: FloatArray, cond_H: float) -> WorkspaceReport:
    """:class:`WorkspaceReport` from the workspace kernel's 18 values (margins, base cones, top
    cones) and cond(H); ``values`` is made read-only and shared."""
    values.flags.writeable = False
    v = values.tolist()
    total = sum(v)
    if total == total:  # no NaN: Python's min and max of 6 floats, a third of numpy's time
        low, base, top = min(v[:6]), max(v[6:12]), max(v[12:])
    else:  # numpy's propagate NaN (Python's depend on where it is)
        low, base, top = (
            float(f) for f in (values[:6].min(), values[6:12].max(), values[12:].max())
        )
    return WorkspaceReport(
        stroke_margin_min_m=low,
        base_cone_max_rad=base,
        top_cone_max_rad=top,
        cond_H=cond_H,
        stroke_margin_m=values[:6],
        base_cone_rad=values[6:12],
        top_cone_rad=values[12:],
        values=values,
    )


def workspace_report(
    model: PlatformModel, kin: PlatformKinematics, R_WP: ArrayLike
) -> WorkspaceReport:
    """Stroke margins, joint cone angles and scaled cond(H) of one pose.

    cond(H) is the 2-norm condition number of H with its moment rows divided by ``radius_m``
    (from the eigenvalues of ``Hs Hs^T``).

    Raises:
        ModelError: if a leg of ``kin`` has zero length (a platform joint on its base joint) or
            a non-finite length or direction, or ``R_WP`` is not a finite (3, 3) array; a pose
            outside the limits raises nothing.
    """
    R = _float_array("R_WP", R_WP, (3, 3))
    values = np.empty(18)
    cond = kn.workspace(kn.arg(model.params), kn.arg(kin.lengths), kn.arg(kin.H), R, values)
    if cond != cond:  # nan: a degenerate leg
        _degenerate_leg(kin)
    return report_from(values, cond)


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

    ``kin`` must be :func:`inverse_kinematics` at the same pose. ``J`` and ``eta`` are
    read-only. The closed-chain test holds this to a Pinocchio multibody model of platform and
    legs.

    Raises:
        ModelError: if ``R_WP`` is not a finite (3, 3) array or ``twist`` not a finite (6,) one.
    """
    R = _float_array("R_WP", R_WP, (3, 3))
    t = _float_array("twist", twist, (6,))
    J = np.empty((6, 6))
    eta = np.empty(6)
    kn.platform_dynamics(
        kn.arg(model.params), kn.arg(kin.lengths), kn.arg(kin.H), kn.arg(kin.rho_W), R, t, J, eta
    )
    J.flags.writeable = False
    eta.flags.writeable = False
    return J, eta
