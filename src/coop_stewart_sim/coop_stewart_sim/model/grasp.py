"""Grasp map of N >= 2 rigid grasps, its weighted inverse and the internal-wrench subspace.

Conventions (PHYSICS.md sections 1-2): ``r_W[i]`` is the vector from the object CoM to grasp i in
world coordinates (``r_i = R r_i_b``). ``F_e = [f_1; tau_1; ...; f_N; tau_N]`` stacks the wrenches
applied BY the platforms ON the object, each about its grasp point, world axes.
``G = [[I3, 0, I3, 0, ...], [[r_1]x, I3, [r_2]x, I3, ...]]`` maps them to the total wrench about
the CoM, and ``G^T xd`` stacks the grasp twists ``t_i = [p_dot + w x r_i; w]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels as kn
from .errors import ModelError

if TYPE_CHECKING:
    from .plant import GraspedPlatform

__all__ = [
    "GraspGeometry",
    "InternalWrenchComponents",
    "grasp_geometry",
    "grasp_map",
    "grasp_velocity_bias",
    "internal_projector",
    "internal_wrench",
    "internal_wrench_components",
    "weighted_pinv",
]

FloatArray = NDArray[np.float64]


def _grasp_points(r_W: ArrayLike) -> FloatArray:
    """``r_W`` as a float64 array, checked to be a finite (N >= 2, 3) array."""
    try:
        r = kn.arg(r_W)
    except (TypeError, ValueError) as exc:
        raise ModelError(
            f"r_W: value {r_W!r} is not convertible to a float array ({exc})"
        ) from None
    if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 2:
        raise ModelError(f"r_W: shape {r.shape} does not match required shape (N >= 2, 3)")
    if not np.all(np.isfinite(r)):
        raise ModelError(f"r_W: value {r.tolist()} is not finite (limit: all entries finite)")
    return r


def grasp_map(r_W: ArrayLike) -> FloatArray:
    """Grasp map ``G`` (6 x 6N) for grasp offsets ``r_W`` (N, 3) [m], world coordinates.

    Raises:
        ModelError: if ``r_W`` is not a finite array of shape (N, 3) with N >= 2.
    """
    r = _grasp_points(r_W)
    G = np.empty((6, 6 * r.shape[0]))
    kn.grasp_map(r, G)
    return G


def grasp_velocity_bias(r_W: ArrayLike, w_W: ArrayLike) -> FloatArray:
    """``d/dt(G^T) xd`` (6N,): stacked ``[w x (w x r_i); 0]``, so ``t_dot = G^T xdd + this``.

    Raises:
        ModelError: if ``r_W`` is not a finite (N >= 2, 3) array or ``w_W`` not (3,).
    """
    r = _grasp_points(r_W)
    w = kn.arg(w_W).reshape(-1)
    if w.shape != (3,):
        raise ModelError(f"w_W: shape {w.shape} does not match required shape (3,)")
    out = np.empty(6 * r.shape[0])
    kn.velocity_bias(r, w, out)
    return out


def weighted_pinv(G: ArrayLike, length_scale_m: float = 1.0) -> FloatArray:
    """Weighted right inverse ``G_W^+ = W^-1 G^T (G W^-1 G^T)^-1`` (6N x 6).

    ``W = blkdiag(I3, I3 / l^2, I3, I3 / l^2, ...)`` with ``l = length_scale_m``, which makes the
    motion/internal split independent of the length unit (PHYSICS.md finding F). ``l = 1 m``
    gives the Moore-Penrose inverse in SI units (the paper's choice). ``G G_W^+ = I6``.

    Raises:
        ModelError: on a wrong shape of ``G`` or a non-positive length scale.
    """
    g = kn.arg(G)
    if g.ndim != 2 or g.shape[0] != 6 or g.shape[1] % 6 or g.shape[1] < 12:
        raise ModelError(f"G: shape {g.shape} does not match required shape (6, 6N), N >= 2")
    if not length_scale_m > 0.0:
        raise ModelError(f"length_scale_m: value {length_scale_m} violates limit > 0")
    out = np.empty((g.shape[1], 6))
    kn.weighted_pinv(g, float(length_scale_m), out)
    return out


def internal_projector(G: ArrayLike, G_pinv: ArrayLike) -> FloatArray:
    """Projector ``P = I - G_pinv G`` (6N x 6N) onto the internal wrenches (``G P = 0``)."""
    g = kn.arg(G)
    gp = kn.arg(G_pinv)
    if g.ndim != 2 or gp.shape != (g.shape[1], g.shape[0]):
        raise ModelError(f"G_pinv: shape {gp.shape} does not match G's transpose {g.shape[::-1]}")
    out = np.empty((g.shape[1], g.shape[1]))
    kn.internal_projector(g, gp, out)
    return out


@dataclass(frozen=True, eq=False)
class GraspGeometry:
    """Grasp map and its internal projector at one object pose (world)."""

    r_W: FloatArray  # (N,3)
    G: FloatArray  # (6,6N)
    G_pinv: FloatArray  # (6N,6) weighted inverse G_W^+
    P: FloatArray  # (6N,6N) internal projector I - G_W^+ G


def grasp_geometry(
    platforms: Sequence[GraspedPlatform], R_WO: FloatArray, length_scale_m: float
) -> GraspGeometry:
    """``r_W``, ``G``, ``G_W^+`` and ``P`` of the grasps of ``platforms`` at orientation ``R_WO``.

    The plant (the internal wrench it reports) and the controllers (their own grasp models)
    both use this one function.

    Raises:
        ModelError: as :func:`grasp_map` and :func:`weighted_pinv`.
    """
    r_W = np.stack([R_WO @ gp.grasp_O for gp in platforms])
    G = grasp_map(r_W)
    Gp = weighted_pinv(G, length_scale_m)
    return GraspGeometry(r_W=r_W, G=G, G_pinv=Gp, P=internal_projector(G, Gp))


def internal_wrench(
    platforms: Sequence[GraspedPlatform],
    R_WO: FloatArray,
    F_e_W: ArrayLike,
    length_scale_m: float,
) -> FloatArray:
    """``P F_e`` (6N,): the internal part of the stacked contact wrenches at orientation ``R_WO``
    (world axes, moments about each grasp point), what ``/<p>/internal_wrench`` reports.

    The plant's live topic and the recorder's bag both take it from here.

    Raises:
        ModelError: as :func:`grasp_geometry`, or ``F_e_W`` is not (6N,).
    """
    F = np.asarray(F_e_W, dtype=np.float64).reshape(-1)
    if F.shape != (6 * len(platforms),):
        raise ModelError(f"F_e_W: shape {F.shape}, required ({6 * len(platforms)},)")
    out: FloatArray = grasp_geometry(platforms, R_WO, length_scale_m).P @ F
    return out


class InternalWrenchComponents(NamedTuple):
    """Physical components of an internal wrench at grasp 1 along the grasp line.

    Attributes:
        squeeze: ``e . f_1`` [N]; for an internal wrench, positive = compression (platform 1
            pushes the object towards grasp 2), negative = tension.
        shear: ``(I - e e^T) f_1`` (3,) [N].
        torsion: ``e . tau_1`` [N m].
        bending: ``(I - e e^T) tau_1`` (3,) [N m].
    """

    squeeze: float
    shear: FloatArray
    torsion: float
    bending: FloatArray


def internal_wrench_components(
    f_1: ArrayLike, tau_1: ArrayLike, r_1: ArrayLike, r_2: ArrayLike
) -> InternalWrenchComponents:
    """Squeeze, shear, torsion and bending of ``(f_1, tau_1)`` w.r.t. ``e = (r_2 - r_1)/|.|``.

    ``f_1, tau_1`` are the internal force and moment applied on the object at grasp 1 and
    ``r_1, r_2`` the two grasp points, all in one frame (world or object).

    Raises:
        ModelError: if the two grasp points coincide.
    """
    f = np.asarray(f_1, dtype=np.float64).reshape(3)
    tau = np.asarray(tau_1, dtype=np.float64).reshape(3)
    d = np.asarray(r_2, dtype=np.float64).reshape(3) - np.asarray(r_1, dtype=np.float64).reshape(3)
    dist = float(np.linalg.norm(d))
    if not dist > 0.0:
        raise ModelError(f"grasp distance |r_2 - r_1| = {dist} violates limit > 0")
    e = d / dist
    squeeze = float(e @ f)
    torsion = float(e @ tau)
    return InternalWrenchComponents(
        squeeze=squeeze, shear=f - squeeze * e, torsion=torsion, bending=tau - torsion * e
    )
