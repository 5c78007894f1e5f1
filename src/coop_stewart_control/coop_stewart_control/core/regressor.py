"""Object dynamics regressor, linear in the inertial parameters (PHYSICS.md section 3).

``theta = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]``: mass [kg] and the entries of the body-frame
inertia MATRIX about the CoM [kg m^2] (a classical product of inertia is the negative of an
off-diagonal entry). The object wrench (world frame, torque about the CoM) is

``F_o = M xdd + N xd + G_l = [m (p_ddot - g); I_w w_dot + w x (I_w w)] = Y theta``,

and in momentum form ``F_o = d/dt(Y1 theta) + Yg theta`` with ``Y1 theta = [m p_dot; I_w w]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import as_finite_array

__all__ = [
    "N_PARAMS",
    "inertia_L",
    "inertia_from_theta",
    "regressor",
    "regressor_gravity",
    "regressor_momentum",
    "theta_from_inertia",
]

#: Number of inertial parameters in theta.
N_PARAMS = 7


def inertia_L(a: ArrayLike) -> NDArray[np.float64]:
    """``L(a)`` (3, 6) with ``I_b a = L(a) [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]``."""
    a1, a2, a3 = as_finite_array("a", a, (3,))
    return np.array(
        [
            [a1, a2, a3, 0.0, 0.0, 0.0],
            [0.0, a1, 0.0, a2, a3, 0.0],
            [0.0, 0.0, a1, 0.0, a2, a3],
        ]
    )


def inertia_from_theta(theta: ArrayLike) -> NDArray[np.float64]:
    """Body-frame inertia matrix (3, 3) [kg m^2] from ``theta`` (7,)."""
    th = as_finite_array("theta", theta, (N_PARAMS,))
    _, ixx, ixy, ixz, iyy, iyz, izz = th
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def theta_from_inertia(mass: float, inertia_b: ArrayLike) -> NDArray[np.float64]:
    """``theta`` (7,) from the mass [kg] and a body-frame inertia matrix (symmetrised)."""
    i_b = as_finite_array("inertia_b", inertia_b, (3, 3))
    s = 0.5 * (i_b + i_b.T)
    return np.array([float(mass), s[0, 0], s[0, 1], s[0, 2], s[1, 1], s[1, 2], s[2, 2]])


def regressor(
    R: ArrayLike,
    w: ArrayLike,
    p_ddot: ArrayLike,
    w_dot: ArrayLike,
    gravity_W: ArrayLike,
) -> NDArray[np.float64]:
    """Regressor ``Y`` (6, 7) with ``M xdd + N xd + G_l = Y theta``.

    Args: ``R`` body->world rotation (3, 3); ``w`` world angular velocity [rad/s] (3,);
    ``p_ddot`` CoM acceleration [m/s^2] (3,); ``w_dot`` world angular acceleration [rad/s^2]
    (3,); ``gravity_W`` gravity acceleration in the world [m/s^2] (3,), e.g. ``[0, 0, -9.81]``.
    Pass a commanded acceleration ``v = [p_ddot; w_dot]`` to get ``M v + N xd + G_l``.
    """
    R_WB = as_finite_array("R", R, (3, 3))
    w_W = as_finite_array("w", w, (3,))
    a_W = as_finite_array("p_ddot", p_ddot, (3,))
    wd_W = as_finite_array("w_dot", w_dot, (3,))
    g_W = as_finite_array("gravity_W", gravity_W, (3,))
    return _regressor_unchecked(R_WB, w_W, a_W, wd_W, g_W)


def _inertia_L_unchecked(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a1, a2, a3 = a.tolist()
    return np.array(
        [
            [a1, a2, a3, 0.0, 0.0, 0.0],
            [0.0, a1, 0.0, a2, a3, 0.0],
            [0.0, 0.0, a1, 0.0, a2, a3],
        ]
    )


def _regressor_unchecked(
    R_WB: NDArray[np.float64],
    w_W: NDArray[np.float64],
    a_W: NDArray[np.float64],
    wd_W: NDArray[np.float64],
    g_W: NDArray[np.float64],
) -> NDArray[np.float64]:
    """:func:`regressor` on float64 arrays of the right shapes (not checked: hot path).

    ``Y[3:, 1:] = R (L(w_dot_B) + [w_B]x L(w_B))`` with the (3, 6) bracket written out.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_WB.tolist()
    wx, wy, wz = w_W.tolist()
    dx, dy, dz = wd_W.tolist()
    # body-frame rates R^T w, R^T w_dot
    a1 = r00 * wx + r10 * wy + r20 * wz
    a2 = r01 * wx + r11 * wy + r21 * wz
    a3 = r02 * wx + r12 * wy + r22 * wz
    d1 = r00 * dx + r10 * dy + r20 * dz
    d2 = r01 * dx + r11 * dy + r21 * dz
    d3 = r02 * dx + r12 * dy + r22 * dz
    bracket = np.array(
        [
            [d1, d2 - a3 * a1, d3 + a2 * a1, -a3 * a2, a2 * a2 - a3 * a3, a2 * a3],
            [a3 * a1, d1 + a3 * a2, a3 * a3 - a1 * a1, d2, d3 - a1 * a2, -a1 * a3],
            [-a2 * a1, a1 * a1 - a2 * a2, d1 - a2 * a3, a1 * a2, d2 + a1 * a3, d3],
        ]
    )
    Y = np.zeros((6, N_PARAMS))
    Y[:3, 0] = a_W - g_W
    Y[3:, 1:] = R_WB @ bracket
    return Y


def _object_wrench_theta(
    theta: NDArray[np.float64],
    R_WB: NDArray[np.float64],
    w_W: NDArray[np.float64],
    xdd: NDArray[np.float64],
    g_W: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``Y(R, w, xdd) theta = [m (a - g); R (I_b w_dot_B + w_B x I_b w_B)]`` (6,) directly."""
    m, ixx, ixy, ixz, iyy, iyz, izz = theta.tolist()
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_WB.tolist()
    wx, wy, wz = w_W.tolist()
    ax, ay, az, dx, dy, dz = xdd.tolist()
    gx, gy, gz = g_W.tolist()
    a1 = r00 * wx + r10 * wy + r20 * wz
    a2 = r01 * wx + r11 * wy + r21 * wz
    a3 = r02 * wx + r12 * wy + r22 * wz
    d1 = r00 * dx + r10 * dy + r20 * dz
    d2 = r01 * dx + r11 * dy + r21 * dz
    d3 = r02 * dx + r12 * dy + r22 * dz
    h1 = ixx * a1 + ixy * a2 + ixz * a3  # I_b w_B
    h2 = ixy * a1 + iyy * a2 + iyz * a3
    h3 = ixz * a1 + iyz * a2 + izz * a3
    t1 = ixx * d1 + ixy * d2 + ixz * d3 + (a2 * h3 - a3 * h2)
    t2 = ixy * d1 + iyy * d2 + iyz * d3 + (a3 * h1 - a1 * h3)
    t3 = ixz * d1 + iyz * d2 + izz * d3 + (a1 * h2 - a2 * h1)
    return np.array(
        [
            m * (ax - gx),
            m * (ay - gy),
            m * (az - gz),
            r00 * t1 + r01 * t2 + r02 * t3,
            r10 * t1 + r11 * t2 + r12 * t3,
            r20 * t1 + r21 * t2 + r22 * t3,
        ]
    )


def regressor_momentum(R: ArrayLike, w: ArrayLike, p_dot: ArrayLike) -> NDArray[np.float64]:
    """Momentum regressor ``Y1`` (6, 7): ``Y1 theta = [m p_dot; I_w w]`` (world, about the CoM).

    Args: ``R`` body->world (3, 3), ``w`` world angular velocity [rad/s] (3,), ``p_dot`` CoM
    velocity [m/s] (3,).
    """
    R_WB = as_finite_array("R", R, (3, 3))
    w_W = as_finite_array("w", w, (3,))
    v_W = as_finite_array("p_dot", p_dot, (3,))
    return _regressor_momentum_unchecked(R_WB, w_W, v_W)


def _regressor_momentum_unchecked(
    R_WB: NDArray[np.float64], w_W: NDArray[np.float64], v_W: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`regressor_momentum` on float64 arrays of the right shapes (not checked)."""
    Y1 = np.zeros((6, N_PARAMS))
    Y1[:3, 0] = v_W
    Y1[3:, 1:] = R_WB @ _inertia_L_unchecked(R_WB.T @ w_W)
    return Y1


def regressor_gravity(gravity_W: ArrayLike) -> NDArray[np.float64]:
    """Gravity regressor ``Yg`` (6, 7): ``Yg theta = [-m g; 0]``."""
    g_W = as_finite_array("gravity_W", gravity_W, (3,))
    return _regressor_gravity_unchecked(g_W)


def _regressor_gravity_unchecked(g_W: NDArray[np.float64]) -> NDArray[np.float64]:
    Yg = np.zeros((6, N_PARAMS))
    Yg[:3, 0] = -g_W
    return Yg
