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

#: Below this rotation angle [rad] the exponential map uses its Taylor series.
_SMALL_ANGLE_RAD = 1e-6
#: Below this quaternion vector norm the logarithm uses its first-order series.
_SMALL_QUAT_VEC = 1e-9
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


def _exp_rows(
    x: float, y: float, z: float
) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
    """Rows of ``exp([phi]x)`` for ``phi = (x, y, z)`` as python floats (see :func:`exp_so3`)."""
    t2 = x * x + y * y + z * z
    if t2 < _SMALL_ANGLE_RAD * _SMALL_ANGLE_RAD:
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        h = math.sin(0.5 * t)
        b = 2.0 * h * h / t2
    # R = I + a K + b K^2 with K = hat(phi), K^2 = phi phi^T - t2 I
    return (
        (1.0 + b * (x * x - t2), b * x * y - a * z, b * x * z + a * y),
        (b * x * y + a * z, 1.0 + b * (y * y - t2), b * y * z - a * x),
        (b * x * z - a * y, b * y * z + a * x, 1.0 + b * (z * z - t2)),
    )


def exp_so3(phi: ArrayLike) -> FloatArray:
    """Rotation matrix ``exp([phi]x)`` of a rotation vector ``phi`` [rad] (Rodrigues' formula)."""
    x, y, z = np.asarray(phi, dtype=np.float64).reshape(3).tolist()
    return np.array(_exp_rows(x, y, z))


def log_so3(R: ArrayLike) -> FloatArray:
    """Rotation vector ``phi`` with ``exp_so3(phi) == R`` and ``|phi| <= pi``.

    Goes through the unit quaternion (Shepperd's method), which is accurate near the identity
    and near a half turn alike. At exactly pi the sign of ``phi`` is arbitrary.
    """
    m = np.asarray(R, dtype=np.float64).reshape(3, 3).tolist()
    r00, r01, r02 = m[0]
    r10, r11, r12 = m[1]
    r20, r21, r22 = m[2]
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        qw = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        f = 0.25 / qw
        qx, qy, qz = (r21 - r12) * f, (r02 - r20) * f, (r10 - r01) * f
    elif r00 >= r11 and r00 >= r22:
        qx = 0.5 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        f = 0.25 / qx
        qw, qy, qz = (r21 - r12) * f, (r01 + r10) * f, (r02 + r20) * f
    elif r11 >= r22:
        qy = 0.5 * math.sqrt(max(1.0 - r00 + r11 - r22, 0.0))
        f = 0.25 / qy
        qw, qx, qz = (r02 - r20) * f, (r01 + r10) * f, (r12 + r21) * f
    else:
        qz = 0.5 * math.sqrt(max(1.0 - r00 - r11 + r22, 0.0))
        f = 0.25 / qz
        qw, qx, qy = (r10 - r01) * f, (r02 + r20) * f, (r12 + r21) * f
    if qw < 0.0:
        qw, qx, qy, qz = -qw, -qx, -qy, -qz
    n = math.sqrt(qx * qx + qy * qy + qz * qz)
    if n < _SMALL_QUAT_VEC:
        k = 2.0 / qw
    else:
        k = 2.0 * math.atan2(n, qw) / n
    return np.array([k * qx, k * qy, k * qz])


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


def _rotated_inertia(
    r00: float,
    r01: float,
    r02: float,
    r10: float,
    r11: float,
    r12: float,
    r20: float,
    r21: float,
    r22: float,
    a00: float,
    a01: float,
    a02: float,
    a10: float,
    a11: float,
    a12: float,
    a20: float,
    a21: float,
    a22: float,
    wx: float,
    wy: float,
    wz: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """``I = R A R^T`` (upper triangle xx, xy, xz, yy, yz, zz) and ``I w``, in python floats.

    Written out for the per-step paths (platform body, rigid object), where numpy's call
    overhead on 3x3 arrays dominates. ``A`` must be symmetric; the result is then symmetric.
    """  # fmt: skip
    t00 = r00 * a00 + r01 * a10 + r02 * a20  # T = R A
    t01 = r00 * a01 + r01 * a11 + r02 * a21
    t02 = r00 * a02 + r01 * a12 + r02 * a22
    t10 = r10 * a00 + r11 * a10 + r12 * a20
    t11 = r10 * a01 + r11 * a11 + r12 * a21
    t12 = r10 * a02 + r11 * a12 + r12 * a22
    t20 = r20 * a00 + r21 * a10 + r22 * a20
    t21 = r20 * a01 + r21 * a11 + r22 * a21
    t22 = r20 * a02 + r21 * a12 + r22 * a22
    i00 = t00 * r00 + t01 * r01 + t02 * r02  # I = T R^T (symmetric)
    i01 = t00 * r10 + t01 * r11 + t02 * r12
    i02 = t00 * r20 + t01 * r21 + t02 * r22
    i11 = t10 * r10 + t11 * r11 + t12 * r12
    i12 = t10 * r20 + t11 * r21 + t12 * r22
    i22 = t20 * r20 + t21 * r21 + t22 * r22
    ix = i00 * wx + i01 * wy + i02 * wz
    iy = i01 * wx + i11 * wy + i12 * wz
    iz = i02 * wx + i12 * wy + i22 * wz
    return i00, i01, i02, i11, i12, i22, ix, iy, iz
