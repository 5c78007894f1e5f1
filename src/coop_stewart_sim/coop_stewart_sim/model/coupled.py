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

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError
from .grasp import grasp_map, grasp_velocity_bias
from .platform import GRAVITY_W, PlatformModel, inverse_kinematics, platform_dynamics
from .rigid_object import ObjectModel, _object_terms_scalars, object_terms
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


def _grasp_block(r: FloatArray) -> FloatArray:
    """``G_i = [[I3, 0], [[r_i]x, I3]]`` (6x6)."""
    x, y, z = r.tolist()
    return np.array(
        [
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, -z, y, 1.0, 0.0, 0.0],
            [z, 0.0, -x, 0.0, 1.0, 0.0],
            [-y, x, 0.0, 0.0, 0.0, 1.0],
        ]
    )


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
    """
    j = np.asarray(J, dtype=np.float64)
    bias = (
        np.asarray(H, dtype=np.float64) @ np.asarray(leg_forces, dtype=np.float64)
        - np.asarray(eta, dtype=np.float64)
        - j @ np.asarray(gdot_i, dtype=np.float64)
    )
    return PlatformContribution(inertia=j, bias=bias)


def _not_positive_definite(pivot: float) -> np.linalg.LinAlgError:
    return np.linalg.LinAlgError(
        f"combined object inertia is not positive definite (Cholesky pivot {pivot:.6g})"
    )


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
    inertia is SPD). Each ``Lambda_i`` must be symmetric (as from
    :func:`~.platform.platform_dynamics`); only its lower triangle is read.

    Raises:
        ModelError: if the number of contributions differs from the number of grasps.
        numpy.linalg.LinAlgError: if the combined inertia is not positive definite (not for
            valid models).
    """
    r = np.asarray(r_W, dtype=np.float64)
    _check_count(r, len(contributions), "contributions")
    m, (a33, a43, a53, a44, a54, a55), n = _object_terms_scalars(obj, R_WO, w_W, gravity_W)
    # lower triangle a_ij (i >= j) of A = M + sum G_i Lambda_i G_i^T, and c = sum G_i b_i - n
    a00 = a11 = a22 = m
    a10 = a20 = a21 = a30 = a31 = a32 = a40 = a41 = a42 = a50 = a51 = a52 = 0.0
    c0, c1, c2, c3, c4, c5 = (-v for v in n)
    for (x, y, z), contrib in zip(r.tolist(), contributions, strict=True):
        # Lambda = [[P, B^T], [B, S]]; G = [[I3, 0], [X, I3]] with X = [r]x:
        # G Lambda G^T = [[P, .], [U, U X^T + (B X^T)^T + S]] with U = X P + B
        (
            (p00, *_),
            (p10, p11, *_),
            (p20, p21, p22, *_),
            (b00, b01, b02, s00, *_),
            (b10, b11, b12, s10, s11, _),
            (b20, b21, b22, s20, s21, s22),
        ) = np.asarray(contrib.inertia, dtype=np.float64).tolist()
        u00 = b00 - z * p10 + y * p20
        u01 = b01 - z * p11 + y * p21
        u02 = b02 - z * p21 + y * p22
        u10 = b10 + z * p00 - x * p20
        u11 = b11 + z * p10 - x * p21
        u12 = b12 + z * p20 - x * p22
        u20 = b20 - y * p00 + x * p10
        u21 = b21 - y * p10 + x * p11
        u22 = b22 - y * p20 + x * p21
        a00 += p00
        a10 += p10
        a11 += p11
        a20 += p20
        a21 += p21
        a22 += p22
        a30 += u00
        a31 += u01
        a32 += u02
        a40 += u10
        a41 += u11
        a42 += u12
        a50 += u20
        a51 += u21
        a52 += u22
        a33 += s00 + (y * u02 - z * u01) + (y * b02 - z * b01)
        a43 += s10 + (y * u12 - z * u11) + (z * b00 - x * b02)
        a44 += s11 + (z * u10 - x * u12) + (z * b10 - x * b12)
        a53 += s20 + (y * u22 - z * u21) + (x * b01 - y * b00)
        a54 += s21 + (z * u20 - x * u22) + (x * b11 - y * b10)
        a55 += s22 + (x * u21 - y * u20) + (x * b21 - y * b20)
        f0, f1, f2, t0, t1, t2 = np.asarray(contrib.bias, dtype=np.float64).tolist()
        c0 += f0
        c1 += f1
        c2 += f2
        c3 += t0 + (y * f2 - z * f1)
        c4 += t1 + (z * f0 - x * f2)
        c5 += t2 + (x * f1 - y * f0)

    # ---- Cholesky A = L L^T (a nan pivot passes and gives a nan result) ----
    sqrt = math.sqrt
    if a00 <= 0.0:
        raise _not_positive_definite(a00)
    l00 = sqrt(a00)
    l10 = a10 / l00
    l20 = a20 / l00
    l30 = a30 / l00
    l40 = a40 / l00
    l50 = a50 / l00
    d = a11 - l10 * l10
    if d <= 0.0:
        raise _not_positive_definite(d)
    l11 = sqrt(d)
    l21 = (a21 - l20 * l10) / l11
    l31 = (a31 - l30 * l10) / l11
    l41 = (a41 - l40 * l10) / l11
    l51 = (a51 - l50 * l10) / l11
    d = a22 - l20 * l20 - l21 * l21
    if d <= 0.0:
        raise _not_positive_definite(d)
    l22 = sqrt(d)
    l32 = (a32 - l30 * l20 - l31 * l21) / l22
    l42 = (a42 - l40 * l20 - l41 * l21) / l22
    l52 = (a52 - l50 * l20 - l51 * l21) / l22
    d = a33 - l30 * l30 - l31 * l31 - l32 * l32
    if d <= 0.0:
        raise _not_positive_definite(d)
    l33 = sqrt(d)
    l43 = (a43 - l40 * l30 - l41 * l31 - l42 * l32) / l33
    l53 = (a53 - l50 * l30 - l51 * l31 - l52 * l32) / l33
    d = a44 - l40 * l40 - l41 * l41 - l42 * l42 - l43 * l43
    if d <= 0.0:
        raise _not_positive_definite(d)
    l44 = sqrt(d)
    l54 = (a54 - l50 * l40 - l51 * l41 - l52 * l42 - l53 * l43) / l44
    d = a55 - l50 * l50 - l51 * l51 - l52 * l52 - l53 * l53 - l54 * l54
    if d <= 0.0:
        raise _not_positive_definite(d)
    l55 = sqrt(d)
    # ---- L y = c, L^T xdd = y ----
    y0 = c0 / l00
    y1 = (c1 - l10 * y0) / l11
    y2 = (c2 - l20 * y0 - l21 * y1) / l22
    y3 = (c3 - l30 * y0 - l31 * y1 - l32 * y2) / l33
    y4 = (c4 - l40 * y0 - l41 * y1 - l42 * y2 - l43 * y3) / l44
    y5 = (c5 - l50 * y0 - l51 * y1 - l52 * y2 - l53 * y3 - l54 * y4) / l55
    x5 = y5 / l55
    x4 = (y4 - l54 * x5) / l44
    x3 = (y3 - l43 * x4 - l53 * x5) / l33
    x2 = (y2 - l32 * x3 - l42 * x4 - l52 * x5) / l22
    x1 = (y1 - l21 * x2 - l31 * x3 - l41 * x4 - l51 * x5) / l11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3 - l40 * x4 - l50 * x5) / l00
    return np.array([x0, x1, x2, x3, x4, x5])


def contact_wrenches(
    r_W: ArrayLike, contributions: Sequence[PlatformContribution], xdd: ArrayLike
) -> FloatArray:
    """Stacked grasp wrenches ``F_e`` (6N,) ON the object: ``F_e,i = b_i - Lambda_i G_i^T xdd``."""
    r = np.asarray(r_W, dtype=np.float64)
    _check_count(r, len(contributions), "contributions")
    a0, a1, a2, b0, b1, b2 = np.asarray(xdd, dtype=np.float64).tolist()
    out: list[float] = []
    for (x, y, z), contrib in zip(r.tolist(), contributions, strict=True):
        # t_dot_i = G_i^T xdd = [a + alpha x r_i; alpha]
        t0 = a0 + (b1 * z - b2 * y)
        t1 = a1 + (b2 * x - b0 * z)
        t2 = a2 + (b0 * y - b1 * x)
        inertia: list[list[float]] = np.asarray(contrib.inertia, dtype=np.float64).tolist()
        bias_i: list[float] = np.asarray(contrib.bias, dtype=np.float64).tolist()
        for (l0, l1, l2, l3, l4, l5), bias in zip(inertia, bias_i, strict=True):
            out.append(bias - (l0 * t0 + l1 * t1 + l2 * t2 + l3 * b0 + l4 * b1 + l5 * b2))
    return np.array(out)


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
    gdot = grasp_velocity_bias(r, w_W)
    for i, (r_i, j_i, eta_i) in enumerate(zip(r, J_list, eta_list, strict=True)):
        g_i = _grasp_block(r_i)
        j = np.asarray(j_i, dtype=np.float64)
        M_c = M_c + g_i @ j @ g_i.T
        h_c = h_c + g_i @ (j @ gdot[6 * i : 6 * i + 6] + np.asarray(eta_i, dtype=np.float64))
    return M_c, h_c


def object_force_map(r_W: ArrayLike, H_list: Sequence[ArrayLike]) -> FloatArray:
    """``B = G blkdiag(H_1, ..., H_N)`` (6 x 6N): total leg-force wrench about the CoM.

    Leg forces in ``null(B)`` change only the internal wrench (PHYSICS.md section 1).
    """
    r = np.asarray(r_W, dtype=np.float64)
    _check_count(r, len(H_list), "H_list")
    G = grasp_map(r)
    return np.hstack(
        [G[:, 6 * i : 6 * i + 6] @ np.asarray(h, dtype=np.float64) for i, h in enumerate(H_list)]
    )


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
    R = xs[3:12].reshape(3, 3)
    v = xs[12:15]
    w = xs[15:18]
    r_W, p_i, R_i = platform_poses(system, xs[:3], R)
    gdot = grasp_velocity_bias(r_W, w)
    w_hat = hat(w)
    contributions = []
    for i, plat in enumerate(system.platforms):
        twist = np.concatenate((v + w_hat @ r_W[i], w))
        kin = inverse_kinematics(plat, p_i[i], R_i[i])
        J, eta = platform_dynamics(plat, kin, R_i[i], twist)
        contributions.append(
            platform_contribution(J, eta, kin.H, forces[6 * i : 6 * i + 6], gdot[6 * i : 6 * i + 6])
        )
    xdd = solve_object_acceleration(system.obj, R, w, r_W, contributions, system.gravity_W)
    return xdd, contact_wrenches(r_W, contributions, xdd)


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
