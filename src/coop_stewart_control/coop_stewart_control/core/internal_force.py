"""Integral internal-force loop kept in null(G) (PHYSICS.md sections 2 and finding H).

``e_f = F_int - F_int_d`` with ``F_int = P F_e`` the measured internal part of the wrenches the
platforms apply to the object; ``y = integral(e_f)``; the loop's output is the internal wrench
term ``P (F_int_d - K_f y)`` (world, 6N,) that :func:`~.laws.distributed_law` adds to the grasp
wrenches or :func:`~.laws.internal_force_command` turns into leg forces.

null(G) rotates with the object (``G(R) = Rot(R) G_B Rot(R)^T`` with ``Rot`` = blkdiag(R) per
3-vector), so ``y`` is stored in OBJECT-frame coordinates, grasp by grasp: a constant squeeze
set-point stays a squeeze while the object turns. Each increment is projected with ``P`` before
it is stored and the output is projected again, so the output lies in null(G) exactly (to
round-off) whatever the measurement.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from numpy.typing import ArrayLike, NDArray

from . import _kernels as ck
from .errors import ConfigError, ControlError, as_finite_array, as_finite_scalar

__all__ = [
    "InternalForceConfig",
    "InternalForceState",
    "internal_force_step",
    "rotate_grasp_wrenches",
]


def _readonly(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.array(arr, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def rotate_grasp_wrenches(R: ArrayLike, X: ArrayLike) -> NDArray[np.float64]:
    """Apply ``blkdiag(R, R)`` to every grasp's 6-vector of the stack ``X`` (6N,).

    With ``R`` body->world this maps object-frame wrenches to world (use ``R.T`` for the
    inverse). Forces and torques both rotate; the reference point stays the grasp point.
    """
    R_arr = as_finite_array("R", R, (3, 3))
    x = np.asarray(X, dtype=np.float64)
    if x.ndim != 1 or x.shape[0] % 6 != 0:
        raise ControlError(f"X: shape {x.shape} given, expected (6N,)")
    x = as_finite_array("X", x, (x.shape[0],))
    out = np.empty(x.shape[0])
    ck.rotate_grasp_wrenches(pk.arg(R_arr), pk.arg(x), out)
    return out


@dataclass(frozen=True, eq=False)
class InternalForceConfig:
    """Internal-force loop settings, validated (ConfigError names the key).

    Attributes:
        n_grasps: number of grasps N (>= 2).
        K_f: integral gain [1/s], scalar or (6N,) per object-frame component, each >= 0.
        F_int_d_O: internal wrench set-point per grasp in OBJECT-frame coordinates (6N,)
            [N, N m], ``[f_1; tau_1; ...]``; None means zero. Only its null(G) part acts.
    """

    n_grasps: int
    K_f: float | NDArray[np.float64] = 0.0
    F_int_d_O: NDArray[np.float64] | None = field(default=None)

    def __post_init__(self) -> None:
        if isinstance(self.n_grasps, bool) or not isinstance(self.n_grasps, (int, np.integer)):
            raise ConfigError(f"n_grasps: {self.n_grasps!r} must be an integer")
        if self.n_grasps < 2:
            raise ConfigError(f"n_grasps: {self.n_grasps} must be >= 2")
        n6 = 6 * int(self.n_grasps)
        object.__setattr__(self, "n_grasps", int(self.n_grasps))
        if isinstance(self.K_f, (str, bytes)):
            raise ConfigError(f"K_f: {self.K_f!r} must be a number or a ({n6},) array of numbers")
        try:
            K = np.asarray(self.K_f, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(
                f"K_f: {self.K_f!r} must be a number or a ({n6},) array of numbers"
            ) from None
        if K.ndim == 0:
            k = as_finite_scalar("K_f", float(K), minimum=0.0, error=ConfigError)
            K = np.full(n6, k)
        K = as_finite_array("K_f", K, (n6,), error=ConfigError)
        if np.any(K < 0.0):
            j = int(np.argmax(K < 0.0))
            raise ConfigError(f"K_f[{j}]: {K[j]} must be >= 0")
        object.__setattr__(self, "K_f", _readonly(K))
        Fd = np.zeros(n6) if self.F_int_d_O is None else self.F_int_d_O
        Fd = as_finite_array("F_int_d_O", Fd, (n6,), error=ConfigError)
        object.__setattr__(self, "F_int_d_O", _readonly(Fd))

    @property
    def gains(self) -> NDArray[np.float64]:
        """``K_f`` as a (6N,) array."""
        return np.asarray(self.K_f, dtype=np.float64)

    @property
    def setpoint_O(self) -> NDArray[np.float64]:
        """``F_int_d`` in object-frame coordinates (6N,)."""
        return np.asarray(self.F_int_d_O, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class InternalForceState:
    """``y_O`` integral of the internal-force error, object-frame coordinates (6N,) [N s];
    ``e_f_W`` the last projected error ``P (F_int - F_int_d)`` (world, 6N,) for reporting."""

    y_O: NDArray[np.float64]
    e_f_W: NDArray[np.float64]

    @classmethod
    def zeros(cls, n_grasps: int) -> InternalForceState:
        """Start with an empty integrator for ``n_grasps`` grasps."""
        n6 = 6 * int(n_grasps)
        return cls(y_O=_readonly(np.zeros(n6)), e_f_W=_readonly(np.zeros(n6)))

    def y_W(self, R: ArrayLike) -> NDArray[np.float64]:
        """The integral in world coordinates for object rotation ``R`` (body->world)."""
        return rotate_grasp_wrenches(R, self.y_O)


def internal_force_step(
    state: InternalForceState,
    cfg: InternalForceConfig,
    F_int_meas_W: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    dt: float,
) -> tuple[InternalForceState, NDArray[np.float64]]:
    """Integrate the internal-force error over ``dt`` [s]; return ``(state, P (F_int_d - K_f y))``.

    ``F_int_meas_W`` measured internal wrench (world, 6N,) on the object; ``R`` object rotation
    body->world; ``P`` the internal projector at this configuration (6N, 6N). Explicit Euler:
    ``y_O <- y_O + dt Rot(R)^T P (F_int_meas - Rot(R) F_int_d_O)``, then the output uses the
    updated ``y``: ``P Rot(R) (F_int_d_O - K_f y_O)`` (world, in null(G)).
    """
    n6 = 6 * cfg.n_grasps
    F_meas = as_finite_array("F_int_meas_W", F_int_meas_W, (n6,))
    P_arr = as_finite_array("P", P, (n6, n6))
    R_arr = as_finite_array("R", R, (3, 3))
    dt = as_finite_scalar("dt", dt, minimum=0.0)
    y_O = as_finite_array("state.y_O", state.y_O, (n6,))
    y_next, e_W, out_W = np.empty(n6), np.empty(n6), np.empty(n6)
    ck.internal_update(
        pk.arg(P_arr),
        pk.arg(R_arr),
        pk.arg(y_O),
        pk.arg(cfg.setpoint_O),
        pk.arg(cfg.gains),
        pk.arg(F_meas),
        float(dt),
        y_next,
        e_W,
        out_W,
    )
    y_next.flags.writeable = False
    e_W.flags.writeable = False
    return InternalForceState(y_O=y_next, e_f_W=e_W), out_W
