"""Rotation helpers on SO(3): hat/vee, exponential and logarithm maps, Z-Y-X Euler angles.

Conventions (PHYSICS.md sections 1 and 4): rotation matrices map body to world, angular
velocities are world-frame (``R_dot = hat(w) @ R``), Euler angles are Z-Y-X,
``R = Rz(alpha) @ Ry(beta) @ Rx(gamma)``, and ``w = T(alpha, beta) @ [gamma_dot, beta_dot,
alpha_dot]``. Euler angles are for path input and plots only; orientation is integrated with
:func:`exp_so3` and errors are taken with :func:`log_so3`.

These names are shared with ``coop_stewart_control``; keep them stable.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels as kn

__all__ = [
    "euler_rate_matrix_zyx",
    "euler_rate_matrix_zyx_dot",
    "exp_so3",
    "hat",
    "log_so3",
    "rot_zyx",
    "vee",
    "zyx_from_rot",
]

FloatArray = NDArray[np.float64]

#: |cos(beta)| below which Z-Y-X angles are at gimbal lock (gamma is then set to zero).
_GIMBAL_COS = 1e-12


def hat(v: ArrayLike) -> FloatArray:
    """Skew-symmetric matrix ``[v]x`` of a 3-vector, so that ``hat(a) @ b == cross(a, b)``."""
    x, y, z = np.asarray(v, dtype=np.float64).reshape(3).tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(S: ArrayLike) -> FloatArray:
    """Inverse of :func:`hat`: the 3-vector of the skew part ``(S - S^T)/2`` of a 3x3 matrix."""
    m = np.asarray(S, dtype=np.float64).reshape(3, 3)
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def exp_so3(phi: ArrayLike) -> FloatArray:
    """Rotation matrix ``exp([phi]x)`` of a rotation vector ``phi`` [rad] (Rodrigues' formula)."""
    x, y, z = np.asarray(phi, dtype=np.float64).reshape(3).tolist()
    out = np.empty((3, 3))
    kn.exp_so3(x, y, z, out)
    return out


def log_so3(R: ArrayLike) -> FloatArray:
    """Rotation vector ``phi`` with ``exp_so3(phi) == R`` and ``|phi| <= pi``.

    Goes through the unit quaternion (Shepperd's method), which is accurate near the identity
    and near a half turn alike. At exactly pi the sign of ``phi`` is arbitrary.
    """
    out = np.empty(3)
    kn.log_so3(kn.arg(R).reshape(3, 3), out)
    return out


def rot_zyx(alpha: float, beta: float, gamma: float) -> FloatArray:
    """``Rz(alpha) @ Ry(beta) @ Rx(gamma)`` (yaw alpha, pitch beta, roll gamma) [rad]."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    cg, sg = math.cos(gamma), math.sin(gamma)
    return np.array(
        [
            [ca * cb, ca * sb * sg - sa * cg, ca * sb * cg + sa * sg],
            [sa * cb, sa * sb * sg + ca * cg, sa * sb * cg - ca * sg],
            [-sb, cb * sg, cb * cg],
        ]
    )


def zyx_from_rot(R: ArrayLike) -> tuple[float, float, float]:
    """Z-Y-X angles ``(alpha, beta, gamma)`` of ``R``, ``beta`` in [-pi/2, pi/2].

    At gimbal lock (``cos(beta) == 0``) only ``alpha -/+ gamma`` is defined; ``gamma`` is then
    returned as zero.
    """
    m = np.asarray(R, dtype=np.float64).reshape(3, 3)
    cb = math.hypot(float(m[0, 0]), float(m[1, 0]))
    beta = math.atan2(-float(m[2, 0]), cb)
    if cb > _GIMBAL_COS:
        alpha = math.atan2(float(m[1, 0]), float(m[0, 0]))
        gamma = math.atan2(float(m[2, 1]), float(m[2, 2]))
    else:
        alpha = math.atan2(-float(m[0, 1]), float(m[1, 1]))
        gamma = 0.0
    return alpha, beta, gamma


def euler_rate_matrix_zyx(alpha: float, beta: float) -> FloatArray:
    """``T`` with ``w = T @ [gamma_dot, beta_dot, alpha_dot]`` (world angular velocity)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    return np.array([[ca * cb, -sa, 0.0], [sa * cb, ca, 0.0], [-sb, 0.0, 1.0]])


def euler_rate_matrix_zyx_dot(
    alpha: float, beta: float, alpha_dot: float, beta_dot: float
) -> FloatArray:
    """Time derivative of :func:`euler_rate_matrix_zyx`, so ``w_dot = T phi_dd + T_dot phi_d``."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    return np.array(
        [
            [-sa * cb * alpha_dot - ca * sb * beta_dot, -ca * alpha_dot, 0.0],
            [ca * cb * alpha_dot - sa * sb * beta_dot, -sa * alpha_dot, 0.0],
            [-cb * beta_dot, 0.0, 0.0],
        ]
    )
