"""The grasped rigid object: mass properties, parameter vector and Newton-Euler terms.

Object state: CoM position ``p`` and rotation ``R`` (body to world), ``xd = [p_dot; w]``,
``xdd = [p_ddot; w_dot]``, world coordinates. Equations (PHYSICS.md section 1):
``M xdd + n = G F_e`` with ``M = blkdiag(m I3, I_w)``, ``I_w = R I_b R^T`` and
``n = N xd + G_l = [-m g; w x (I_w w)]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels as kn
from .errors import ModelError

__all__ = [
    "ObjectModel",
    "newton_euler_wrench",
    "object_from_theta",
    "object_terms",
    "theta_from_object",
]

FloatArray = NDArray[np.float64]

#: Relative tolerance (w.r.t. the largest inertia entry) of symmetry and triangle checks.
_INERTIA_RTOL = 1e-9


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """Immutable mass properties of the object.

    Attributes:
        mass: [kg], > 0.
        inertia_B: (3, 3) inertia MATRIX about the CoM in body axes [kg m^2]: symmetric,
            positive definite, principal moments obey the triangle inequality.

    Raises:
        ModelError: if any of the above fails (message names field, value and limit).
    """

    mass: float
    inertia_B: FloatArray
    #: ``[mass, inertia_B row-major]`` (``_kernels.OP_*`` layout), the kernels' parameters
    params: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            if isinstance(self.mass, (str, bytes)):
                raise TypeError("text is not a number")
            mass = float(self.mass)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"mass: value {self.mass!r} is not a number") from exc
        if not (math.isfinite(mass) and mass > 0.0):
            raise ModelError(f"mass: value {mass} violates limit > 0 (finite)")
        try:
            if np.asarray(self.inertia_B).dtype.kind in "USV":
                raise TypeError("text is not a number")
            inertia = np.array(self.inertia_B, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ModelError(
                f"inertia_B: value {self.inertia_B!r} is not convertible to a float array ({exc})"
            ) from None
        if inertia.shape != (3, 3):
            raise ModelError(f"inertia_B: shape {inertia.shape} does not match required (3, 3)")
        if not np.all(np.isfinite(inertia)):
            raise ModelError(f"inertia_B: value {inertia.tolist()} is not finite")
        scale = max(float(np.max(np.abs(inertia))), np.finfo(float).tiny)
        asym = float(np.max(np.abs(inertia - inertia.T)))
        if asym > _INERTIA_RTOL * scale:
            raise ModelError(
                f"inertia_B: asymmetry {asym:.3e} violates limit {_INERTIA_RTOL * scale:.3e}"
            )
        inertia = 0.5 * (inertia + inertia.T)
        moments = np.linalg.eigvalsh(inertia)
        if moments[0] <= 0.0:
            raise ModelError(f"inertia_B: smallest principal moment {moments[0]:.6g} violates > 0")
        slack = float(moments[0] + moments[1] - moments[2])
        if slack < -_INERTIA_RTOL * scale:
            raise ModelError(
                f"inertia_B: principal moments {moments.tolist()} violate the triangle inequality "
                f"({moments[0]:.6g} + {moments[1]:.6g} < {moments[2]:.6g})"
            )
        inertia.setflags(write=False)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "inertia_B", inertia)
        params = np.concatenate(((mass,), inertia.reshape(9)))
        params.setflags(write=False)
        object.__setattr__(self, "params", params)


def theta_from_object(model: ObjectModel) -> FloatArray:
    """Parameter vector ``[m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`` (inertia MATRIX entries)."""
    i = model.inertia_B
    return np.array([model.mass, i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2]])


def object_from_theta(theta: ArrayLike) -> ObjectModel:
    """Inverse of :func:`theta_from_object`.

    Raises:
        ModelError: if ``theta`` is not (7,) or is not physically consistent.
    """
    th = np.asarray(theta, dtype=np.float64)
    if th.shape != (7,):
        raise ModelError(f"theta: shape {th.shape} does not match required shape (7,)")
    m, ixx, ixy, ixz, iyy, iyz, izz = th.tolist()
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return ObjectModel(mass=m, inertia_B=inertia)


def object_terms(
    model: ObjectModel, R_WO: ArrayLike, w_W: ArrayLike, gravity_W: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Object inertia ``M`` (6x6) and bias ``n = [-m g; w x (I_w w)]`` (6,), world, about the CoM.

    ``M xdd + n = G F_e``.

    Raises:
        ModelError: if ``R_WO`` is not (3, 3) or ``w_W``, ``gravity_W`` not (3,).
    """
    R = kn.arg(R_WO)
    w = kn.arg(w_W)
    g = kn.arg(gravity_W)
    if R.shape != (3, 3) or w.shape != (3,) or g.shape != (3,):
        raise ModelError(
            f"object_terms: shapes R_WO {R.shape}, w_W {w.shape}, gravity_W {g.shape} do not "
            "match required (3, 3), (3,), (3,)"
        )
    M = np.empty((6, 6))
    n = np.empty(6)
    kn.object_terms(kn.arg(model.params), R, w, g, M, n)
    return M, n


def newton_euler_wrench(
    model: ObjectModel, R_WO: ArrayLike, w_W: ArrayLike, xdd: ArrayLike, gravity_W: ArrayLike
) -> FloatArray:
    """Total wrench ``[f; tau about the CoM]`` (world) that the grasps must apply: ``M xdd + n``."""
    M, n = object_terms(model, R_WO, w_W, gravity_W)
    result: FloatArray = M @ np.asarray(xdd, dtype=np.float64) + n
    return result
