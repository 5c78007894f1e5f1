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

from . import _kernels as kn
from .errors import ModelError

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
    #: ``as_vector()`` (18,), read-only; the arrays above are views of it
    x: FloatArray = field(init=False, repr=False)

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
        x = np.concatenate(
            (self.p_W, R.reshape(9), _vector("v_W", self.v_W, (3,)), _vector("w_W", self.w_W, (3,)))
        )
        _share(self, x)

    @classmethod
    def trusted(cls, x: FloatArray) -> ObjectState:
        """State from ``x = [p, R row-major, v, w]`` (18,) that is valid by construction (the
        integrator's result: ``R`` is an exact rotation times a rotation); not validated. ``x``
        becomes the state's (read-only) buffer: the caller must not keep writing to it."""
        state = object.__new__(cls)
        _share(state, x)
        return state

    def __reduce__(self) -> tuple[object, tuple[FloatArray]]:
        return (ObjectState.from_vector, (self.x.copy(),))

    @property
    def xd(self) -> FloatArray:
        """``[v_W; w_W]`` (6,)."""
        return np.concatenate((self.v_W, self.w_W))

    def as_vector(self) -> FloatArray:
        """``x = [p (3), R row-major (9), v (3), w (3)]`` as used by ``cooperative_rhs``."""
        return self.x.copy()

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
    a = kn.arg(xdd)
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        raise ModelError(f"xdd: shape {a.shape} / value {a.tolist()} is not a finite (6,) array")
    x_next = np.empty(kn.X_SIZE)
    kn.integrate(kn.arg(state.x), a, float(dt), x_next)
    return ObjectState.trusted(x_next)


def _share(state: ObjectState, x: FloatArray) -> None:
    """Make ``x`` (18,) the read-only buffer of ``state`` and its four arrays views of it."""
    x.flags.writeable = False
    state.__dict__.update(p_W=x[:3], R_WO=x[3:12].reshape(3, 3), v_W=x[12:15], w_W=x[15:], x=x)
