"""Object state and the fixed-step integrator of the lockstep simulation.

One step is one derivative evaluation: across processes each step is one message round (the
platforms report their contributions for the leg forces of step k, the object node solves for
``xdd`` and advances). The leg forces, and hence the contributions, are therefore held constant
over the step (zero-order hold), and the step is semi-implicit (symplectic) Euler on SO(3):

    v_{k+1} = v_k + dt a_k,     p_{k+1} = p_k + dt v_{k+1},
    w_{k+1} = w_k + dt w_dot_k, R_{k+1} = exp(dt [w_{k+1}]x) R_k.

R stays on SO(3) to round-off because it is only ever multiplied by exact rotations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError
from .so3 import exp_so3

__all__ = ["ObjectState", "integrate_step"]

FloatArray = NDArray[np.float64]

#: Max ``|R R^T - I|`` and ``|det R - 1|`` accepted for a rotation matrix.
ROTATION_TOL = 1e-9


def _vector(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape:
        raise ModelError(f"{name}: shape {arr.shape} does not match required shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name}: value {arr.tolist()} is not finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class ObjectState:
    """Object CoM pose and velocity, world frame.

    Attributes:
        p_W: (3,) CoM position [m].
        R_WO: (3, 3) rotation object to world.
        v_W: (3,) CoM velocity [m/s].
        w_W: (3,) angular velocity [rad/s].

    Raises:
        ModelError: on wrong shapes, non-finite entries, or ``R_WO`` not a rotation within
            ``ROTATION_TOL``.
    """

    p_W: FloatArray
    R_WO: FloatArray
    v_W: FloatArray
    w_W: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_W", _vector("p_W", self.p_W, (3,)))
        R = _vector("R_WO", self.R_WO, (3, 3))
        ortho = float(np.max(np.abs(R @ R.T - np.eye(3))))
        det = float(np.linalg.det(R))
        if ortho > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
            raise ModelError(
                f"R_WO: orthonormality error {ortho:.3e}, det {det:.12g} violate limit "
                f"{ROTATION_TOL:.1e}"
            )
        object.__setattr__(self, "R_WO", R)
        object.__setattr__(self, "v_W", _vector("v_W", self.v_W, (3,)))
        object.__setattr__(self, "w_W", _vector("w_W", self.w_W, (3,)))

    @property
    def xd(self) -> FloatArray:
        """``[v_W; w_W]`` (6,)."""
        return np.concatenate((self.v_W, self.w_W))

    def as_vector(self) -> FloatArray:
        """``x = [p (3), R row-major (9), v (3), w (3)]`` as used by ``cooperative_rhs``."""
        return np.concatenate((self.p_W, self.R_WO.reshape(9), self.v_W, self.w_W))

    @classmethod
    def from_vector(cls, x: ArrayLike) -> ObjectState:
        """Inverse of :meth:`as_vector` (validates)."""
        xs = _vector("x", x, (18,))
        return cls(p_W=xs[:3], R_WO=xs[3:12].reshape(3, 3), v_W=xs[12:15], w_W=xs[15:18])


def integrate_step(state: ObjectState, xdd: ArrayLike, dt: float) -> ObjectState:
    """Advance ``state`` by ``dt`` [s] with the acceleration ``xdd = [p_ddot; w_dot]`` (world).

    Semi-implicit Euler on SO(3), see the module docstring.

    Raises:
        ModelError: if ``dt`` is not positive and finite or ``xdd`` not a finite (6,) array.
    """
    if not (np.isfinite(dt) and dt > 0.0):
        raise ModelError(f"dt: value {dt} violates limit > 0 (finite)")
    a = np.asarray(xdd, dtype=np.float64)
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        raise ModelError(f"xdd: shape {a.shape} / value {a.tolist()} is not a finite (6,) array")
    v = state.v_W + dt * a[:3]
    w = state.w_W + dt * a[3:]
    return ObjectState(p_W=state.p_W + dt * v, R_WO=exp_so3(dt * w) @ state.R_WO, v_W=v, w_W=w)
