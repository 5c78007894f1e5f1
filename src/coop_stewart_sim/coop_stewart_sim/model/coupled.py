"""Exact rigid-grasp coupling of one object and N >= 2 platforms (DESIGN.md, PHYSICS.md sec. 1).

Split the way the processes split it:

1. Each platform i (own process) evaluates its dynamics at its pose and twist and publishes its
   :class:`PlatformContribution`: apparent inertia ``Lambda_i = J_i`` and bias wrench
   ``b_i = H_i F_i - eta_i - J_i gdot_i`` at the grasp, where ``gdot_i = [w x (w x r_i); 0]``.
   Then the wrench it applies on the object is ``F_e,i = b_i - Lambda_i G_i^T xdd``.
2. The object process solves ``(M + sum G_i Lambda_i G_i^T) xdd = sum G_i b_i - n`` (SPD 6x6),
   integrates, and recovers every ``F_e,i`` (:func:`contact_wrenches`).

This equals the reduced model ``M_c xdd + h_c = G H F`` with ``M_c = M + G J G^T`` and
``h_c = n + G J Gdot^T xd + G eta`` (PHYSICS.md finding B: the paper's ``G J G^T - M`` and
``G eta - G_l`` have the object's inertia and weight with the wrong sign).

:func:`cooperative_rhs` is the whole plant as one python-control style ``f(t, x, u, params)``
for use with ``scipy.integrate.solve_ivp`` in tests and offline studies.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels as kn
from .errors import ModelError
from .grasp import grasp_velocity_bias
from .platform import GRAVITY_W, PlatformModel
from .rigid_object import ObjectModel, object_terms
from .so3 import hat

__all__ = [
    "STATE_SIZE",
    "CooperativeSystem",
    "PlatformContribution",
    "contact_wrenches",
    "cooperative_accelerations",
    "cooperative_rhs",
    "object_force_map",
    "platform_contribution",
    "platform_poses",
    "reduced_dynamics",
    "solve_object_acceleration",
]

FloatArray = NDArray[np.float64]

#: Size of the plant state ``x = [p (3), R row-major (9), v (3), w (3)]``.
STATE_SIZE = 18


@dataclass(frozen=True, eq=False)
class PlatformContribution:
    """What platform i reports to the object at its grasp (world coordinates, grasp point).

    Attributes:
        inertia: (6, 6) apparent spatial inertia ``Lambda_i = J_i`` [kg, kg m, kg m^2].
        bias: (6,) bias wrench ``b_i = H_i F_i - eta_i - J_i gdot_i`` [N, N m].
    """

    inertia: FloatArray
    bias: FloatArray


def _check_count(r_W: FloatArray, count: int, what: str) -> None:
    if r_W.ndim != 2 or r_W.shape[1] != 3 or r_W.shape[0] < 2:
        raise ModelError(f"r_W: shape {r_W.shape} does not match required shape (N >= 2, 3)")
    if count != r_W.shape[0]:
        raise ModelError(f"{what}: {count} entries, required one per grasp ({r_W.shape[0]})")


def platform_contribution(
    J: ArrayLike, eta: ArrayLike, H: ArrayLike, leg_forces: ArrayLike, gdot_i: ArrayLike
) -> PlatformContribution:
    """``Lambda_i = J_i``, ``b_i = H_i F_i - eta_i - J_i gdot_i`` (see module docstring).

    ``J, eta`` from :func:`~.platform.platform_dynamics`, ``H`` from the platform's kinematics,
    ``leg_forces`` (6,) [N] held over the step, ``gdot_i`` the (6,) block of
    :func:`~.grasp.grasp_velocity_bias` for this grasp.

    Raises:
        ModelError: if an argument has the wrong shape.
    """
    j = _array("J", J, (6, 6))
    bias = np.empty(6)
    kn.platform_contribution(
        j,
        _array("eta", eta, (6,)),
        _array("H", H, (6, 6)),
        _array("leg_forces", leg_forces, (6,)),
        _array("gdot_i", gdot_i, (6,)),
        bias,
    )
    return PlatformContribution(inertia=j, bias=bias)


def _array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    arr = kn.arg(value)
    if arr.shape != shape:
        raise ModelError(f"{name}: shape {arr.shape} does not match required shape {shape}")
    return arr


def _stacked(
    r_W: ArrayLike, contributions: Sequence[PlatformContribution]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(r (N, 3), Lambda (N, 6, 6), b (N, 6))`` of the contributions, one per grasp."""
    r = kn.arg(r_W)
    _check_count(r, len(contributions), "contributions")
    lam = np.array([c.inertia for c in contributions], dtype=np.float64)
    bias = np.array([c.bias for c in contributions], dtype=np.float64)
    if lam.shape != (r.shape[0], 6, 6) or bias.shape != (r.shape[0], 6):
        raise ModelError("contributions: each needs a (6, 6) inertia and a (6,) bias")
    return r, lam, bias


def not_positive_definite() -> np.linalg.LinAlgError:
    """The error of a combined object inertia that is not positive definite."""
    return np.linalg.LinAlgError("combined object inertia is not positive definite (Cholesky)")


def solve_object_acceleration(
    obj: ObjectModel,
    R_WO: ArrayLike,
    w_W: ArrayLike,
    r_W: ArrayLike,
    contributions: Sequence[PlatformContribution],
    gravity_W: ArrayLike,
) -> FloatArray:
    """Object acceleration ``xdd = [p_ddot; w_dot]`` (world) of the rigidly coupled system.

    Solves ``(M + sum G_i Lambda_i G_i^T) xdd = sum G_i b_i - n`` by Cholesky (the combined
    inertia is SPD).

    Raises:
        ModelError: if the number of contributions differs from the number of grasps.
        numpy.linalg.LinAlgError: if the combined inertia is not positive definite (not for
            valid models).
    """
    r, lam, bias = _stacked(r_W, contributions)
    xdd = np.empty(6)
    if not kn.solve_object_acceleration(
        kn.arg(obj.params), kn.arg(gravity_W), kn.arg(R_WO), kn.arg(w_W), r, lam, bias, xdd
    ):
        raise not_positive_definite()
    return xdd


def contact_wrenches(
    r_W: ArrayLike, contributions: Sequence[PlatformContribution], xdd: ArrayLike
) -> FloatArray:
    """Stacked grasp wrenches ``F_e`` (6N,) ON the object: ``F_e,i = b_i - Lambda_i G_i^T xdd``."""
    r, lam, bias = _stacked(r_W, contributions)
    F_e = np.empty(6 * r.shape[0])
    kn.contact_wrenches(r, lam, bias, _array("xdd", xdd, (6,)), F_e)
    return F_e


def reduced_dynamics(
    obj: ObjectModel,
    R_WO: ArrayLike,
    w_W: ArrayLike,
    r_W: ArrayLike,
    J_list: Sequence[ArrayLike],
    eta_list: Sequence[ArrayLike],
    gravity_W: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """Reduced closed-chain model ``M_c xdd + h_c = G H F`` (corrected signs, finding B).

    ``M_c = M + G J G^T`` (6x6 SPD), ``h_c = n + G J Gdot^T xd + G eta`` (6,), with ``J``,
    ``eta`` block-diagonal/stacked over the platforms and ``Gdot^T xd`` from
    :func:`~.grasp.grasp_velocity_bias`.

    Raises:
        ModelError: if the list lengths differ from the number of grasps.
    """
    r = np.asarray(r_W, dtype=np.float64)
    _check_count(r, len(J_list), "J_list")
    _check_count(r, len(eta_list), "eta_list")
    M_c, h_c = object_terms(obj, R_WO, w_W, gravity_W)
    gdot = grasp_velocity_bias(r, w_W).reshape(-1, 6)
    J = np.array([np.asarray(j, dtype=np.float64) for j in J_list])
    eta = np.array([np.asarray(e, dtype=np.float64) for e in eta_list])
    # h_c = n + sum G_i (J_i gdot_i + eta_i), M_c = M + sum G_i J_i G_i^T
    kn.grasp_block_sum(kn.arg(r), J, np.einsum("nij,nj->ni", J, gdot) + eta, M_c, h_c)
    return M_c, h_c


def object_force_map(r_W: ArrayLike, H_list: Sequence[ArrayLike]) -> FloatArray:
    """``B = G blkdiag(H_1, ..., H_N)`` (6 x 6N): total leg-force wrench about the CoM.

    Leg forces in ``null(B)`` change only the internal wrench (PHYSICS.md section 1).
    """
    r = kn.arg(r_W)
    _check_count(r, len(H_list), "H_list")
    B = np.empty((6, 6 * r.shape[0]))
    kn.object_force_map(r, np.array([np.asarray(h, dtype=np.float64) for h in H_list]), B)
    return B


# --------------------------------------------------------------------------------------------
# whole plant as f(t, x, u, params)
# --------------------------------------------------------------------------------------------
def _identity_rotations(count: int) -> FloatArray:
    return np.tile(np.eye(3), (count, 1, 1))


@dataclass(frozen=True, eq=False)
class CooperativeSystem:
    """Parameters of the cooperative plant for :func:`cooperative_rhs`.

    Attributes:
        obj: object mass properties.
        platforms: N >= 2 platform models (platform i holds grasp i).
        grasp_offsets_B: (N, 3) grasp points ``r_i_b`` in the object frame [m].
        grasp_rotations: (N, 3, 3) constant ``R_oi`` (platform i frame in the object frame);
            empty means identity for all.
        gravity_W: (3,) gravity acceleration [m/s^2]; must equal each platform's ``gravity_W``.

    Raises:
        ModelError: on mismatched counts or shapes.
    """

    obj: ObjectModel
    platforms: tuple[PlatformModel, ...]
    grasp_offsets_B: FloatArray
    grasp_rotations: FloatArray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    gravity_W: FloatArray = field(default_factory=lambda: GRAVITY_W.copy())
    #: (N, PP_SIZE) platform kernel parameters, (N, GR_SIZE) grasp kernel parameters
    platform_params: FloatArray = field(init=False, repr=False)
    grasp_params: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.platforms)
        if n < 2:
            raise ModelError(f"platforms: {n} platforms violates limit >= 2")
        object.__setattr__(self, "platforms", tuple(self.platforms))
        offsets = np.array(self.grasp_offsets_B, dtype=np.float64)
        if offsets.shape != (n, 3) or not np.all(np.isfinite(offsets)):
            raise ModelError(
                f"grasp_offsets_B: shape {offsets.shape} (finite) does not match required ({n}, 3)"
            )
        rot = np.array(self.grasp_rotations, dtype=np.float64)
        if rot.size == 0:
            rot = _identity_rotations(n)
        if rot.shape != (n, 3, 3):
            raise ModelError(f"grasp_rotations: shape {rot.shape} does not match ({n}, 3, 3)")
        ortho = float(np.max(np.abs(np.einsum("nij,nkj->nik", rot, rot) - np.eye(3))))
        if ortho > 1e-9 or np.any(np.linalg.det(rot) <= 0.0):
            raise ModelError(f"grasp_rotations: orthonormality error {ortho:.3e} > limit 1e-9")
        g = np.array(self.gravity_W, dtype=np.float64)
        if g.shape != (3,):
            raise ModelError(f"gravity_W: shape {g.shape} does not match required (3,)")
        for plat in self.platforms:
            if not np.array_equal(plat.gravity_W, g):
                raise ModelError(
                    f"platform {plat.name!r}: gravity_W {plat.gravity_W.tolist()} differs from "
                    f"the system's {g.tolist()}"
                )
        for arr in (offsets, rot, g):
            arr.setflags(write=False)
        object.__setattr__(self, "grasp_offsets_B", offsets)
        object.__setattr__(self, "grasp_rotations", rot)
        object.__setattr__(self, "gravity_W", g)
        object.__setattr__(self, "platform_params", np.array([p.params for p in self.platforms]))
        object.__setattr__(
            self, "grasp_params", np.hstack((offsets, rot.reshape(n, 9))).astype(np.float64)
        )

    @property
    def count(self) -> int:
        """Number of platforms N."""
        return len(self.platforms)


def platform_poses(
    system: CooperativeSystem, p_W: ArrayLike, R_WO: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Grasp offsets ``r_W`` (N, 3), platform positions ``p + r_i`` (N, 3), rotations (N, 3, 3)."""
    R = np.asarray(R_WO, dtype=np.float64)
    r_W = system.grasp_offsets_B @ R.T
    return (
        r_W,
        np.asarray(p_W, dtype=np.float64) + r_W,
        np.einsum("ij,njk->nik", R, system.grasp_rotations),
    )


def cooperative_accelerations(
    x: ArrayLike, u: ArrayLike, system: CooperativeSystem
) -> tuple[FloatArray, FloatArray]:
    """Object acceleration ``xdd`` (6,) and grasp wrenches ``F_e`` (6N,) for state ``x``.

    ``x = [p (3), R_WO row-major (9), v (3), w (3)]``, ``u`` (6N,) leg forces [N], platform i's
    six legs in ``u[6 i: 6 i + 6]``.
    """
    xs = np.asarray(x, dtype=np.float64)
    forces = np.asarray(u, dtype=np.float64)
    if xs.shape != (STATE_SIZE,):
        raise ModelError(f"x: shape {xs.shape} does not match required ({STATE_SIZE},)")
    if forces.shape != (6 * system.count,):
        raise ModelError(f"u: shape {forces.shape} does not match required ({6 * system.count},)")
    xdd = np.empty(6)
    F_e = np.empty(6 * system.count)
    work = np.empty((system.count, kn.PW_SIZE))
    if not kn.plant_step(
        system.platform_params,
        system.grasp_params,
        kn.arg(system.obj.params),
        kn.arg(system.gravity_W),
        kn.arg(xs),
        kn.arg(forces.reshape(-1, 6)),
        0.0,
        work,
        xdd,
        F_e,
        np.empty(STATE_SIZE),
    ):
        raise not_positive_definite()
    return xdd, F_e


def cooperative_rhs(t: float, x: ArrayLike, u: ArrayLike, params: CooperativeSystem) -> FloatArray:
    """State derivative ``[v, (hat(w) R) row-major, p_ddot, w_dot]`` (18,) of the plant.

    python-control signature ``f(t, x, u, params)``; ``t`` is unused (time-invariant plant).
    Use e.g. ``solve_ivp(lambda t, x: cooperative_rhs(t, x, u(t), system), ...)``.
    """
    xs = np.asarray(x, dtype=np.float64)
    xdd, _ = cooperative_accelerations(xs, u, params)
    R = xs[3:12].reshape(3, 3)
    w = xs[15:18]
    return np.concatenate((xs[12:15], (hat(w) @ R).reshape(9), xdd))
