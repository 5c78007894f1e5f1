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

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError
from .so3 import _exp_rows

__all__ = ["ObjectState", "integrate_step"]

FloatArray = NDArray[np.float64]

#: Max ``|R R^T - I|`` and ``|det R - 1|`` accepted for a rotation matrix.
ROTATION_TOL = 1e-9


def _vector(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape:
        raise ModelError(f"{name}: shape {arr.shape} does not match required shape {shape}")
    if not all(map(math.isfinite, arr.reshape(-1).tolist())):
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

    All four arrays are read-only.

    Raises:
        ModelError: on wrong shapes, non-finite entries, or ``R_WO`` not a rotation within
            ``ROTATION_TOL``.
    """

    p_W: FloatArray
    R_WO: FloatArray
    v_W: FloatArray
    w_W: FloatArray
    #: ``as_vector()`` as python floats, kept by the unchecked constructor of integrate_step
    _x: tuple[float, ...] | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_W", _vector("p_W", self.p_W, (3,)))
        R = _vector("R_WO", self.R_WO, (3, 3))
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
        # max |R R^T - I| over its entries (symmetric, so the upper triangle) and det R
        ortho = max(
            abs(r00 * r00 + r01 * r01 + r02 * r02 - 1.0),
            abs(r10 * r10 + r11 * r11 + r12 * r12 - 1.0),
            abs(r20 * r20 + r21 * r21 + r22 * r22 - 1.0),
            abs(r00 * r10 + r01 * r11 + r02 * r12),
            abs(r00 * r20 + r01 * r21 + r02 * r22),
            abs(r10 * r20 + r11 * r21 + r12 * r22),
        )
        det = (
            r00 * (r11 * r22 - r12 * r21)
            - r01 * (r10 * r22 - r12 * r20)
            + r02 * (r10 * r21 - r11 * r20)
        )
        if ortho > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
            raise ModelError(
                f"R_WO: orthonormality error {ortho:.3e}, det {det:.12g} violate limit "
                f"{ROTATION_TOL:.1e}"
            )
        object.__setattr__(self, "R_WO", R)
        object.__setattr__(self, "v_W", _vector("v_W", self.v_W, (3,)))
        object.__setattr__(self, "w_W", _vector("w_W", self.w_W, (3,)))

    @classmethod
    def _unchecked(cls, x: tuple[float, ...]) -> ObjectState:
        """State from ``x = [p, R row-major, v, w]`` (18 python floats) without validation.

        For results that are valid by construction (:func:`integrate_step`).
        """
        buf = np.array(x)
        buf.flags.writeable = False
        state = object.__new__(cls)
        state.__dict__.update(
            p_W=buf[:3], R_WO=buf[3:12].reshape(3, 3), v_W=buf[12:15], w_W=buf[15:], _x=x
        )
        return state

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

    Semi-implicit Euler on SO(3), see the module docstring. The new rotation is an exact
    rotation times ``R_k``, so the result skips the validation of :class:`ObjectState`.

    Raises:
        ModelError: if ``dt`` is not positive and finite or ``xdd`` not a finite (6,) array.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ModelError(f"dt: value {dt} violates limit > 0 (finite)")
    a = np.asarray(xdd, dtype=np.float64)
    acc: list[float] = a.tolist()
    if a.shape != (6,) or not all(map(math.isfinite, acc)):
        raise ModelError(f"xdd: shape {a.shape} / value {acc} is not a finite (6,) array")
    x = state._x
    if x is None:
        x = tuple(state.as_vector().tolist())
    p0, p1, p2, r00, r01, r02, r10, r11, r12, r20, r21, r22, v0, v1, v2, w0, w1, w2 = x
    ax, ay, az, bx, by, bz = acc
    v0 += dt * ax
    v1 += dt * ay
    v2 += dt * az
    w0 += dt * bx
    w1 += dt * by
    w2 += dt * bz
    (e00, e01, e02), (e10, e11, e12), (e20, e21, e22) = _exp_rows(dt * w0, dt * w1, dt * w2)
    return ObjectState._unchecked(
        (
            p0 + dt * v0,
            p1 + dt * v1,
            p2 + dt * v2,
            e00 * r00 + e01 * r10 + e02 * r20,  # exp(dt [w]x) R
            e00 * r01 + e01 * r11 + e02 * r21,
            e00 * r02 + e01 * r12 + e02 * r22,
            e10 * r00 + e11 * r10 + e12 * r20,
            e10 * r01 + e11 * r11 + e12 * r21,
            e10 * r02 + e11 * r12 + e12 * r22,
            e20 * r00 + e21 * r10 + e22 * r20,
            e20 * r01 + e21 * r11 + e22 * r21,
            e20 * r02 + e21 * r12 + e22 * r22,
            v0,
            v1,
            v2,
            w0,
            w1,
            w2,
        )
    )
