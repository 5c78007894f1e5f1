"""Object dynamics regressor, linear in the inertial parameters (PHYSICS.md section 3).

``theta = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]``: mass [kg] and the entries of the body-frame
inertia MATRIX about the CoM [kg m^2] (a classical product of inertia is the negative of an
off-diagonal entry). The object wrench (world frame, torque about the CoM) is

``F_o = M xdd + N xd + G_l = [m (p_ddot - g); I_w w_dot + w x (I_w w)] = Y theta``,

and in momentum form ``F_o = d/dt(Y1 theta) + Yg theta`` with ``Y1 theta = [m p_dot; I_w w]``.
"""

from __future__ import annotations

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from numpy.typing import ArrayLike, NDArray

from . import _kernels as ck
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
    a1, a2, a3 = as_finite_array("a", a, (3,)).tolist()
    out = np.empty((3, 6))
    ck.inertia_L(a1, a2, a3, out)
    return out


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
    Y = np.empty((6, N_PARAMS))
    ck.regressor(pk.arg(R_WB), pk.arg(w_W), np.concatenate((a_W, wd_W)), pk.arg(g_W), Y)
    return Y


def regressor_momentum(R: ArrayLike, w: ArrayLike, p_dot: ArrayLike) -> NDArray[np.float64]:
    """Momentum regressor ``Y1`` (6, 7): ``Y1 theta = [m p_dot; I_w w]`` (world, about the CoM).

    Args: ``R`` body->world (3, 3), ``w`` world angular velocity [rad/s] (3,), ``p_dot`` CoM
    velocity [m/s] (3,).
    """
    R_WB = as_finite_array("R", R, (3, 3))
    w_W = as_finite_array("w", w, (3,))
    v_W = as_finite_array("p_dot", p_dot, (3,))
    Y1 = np.empty((6, N_PARAMS))
    ck.regressor_momentum(pk.arg(R_WB), pk.arg(w_W), pk.arg(v_W), Y1)
    return Y1


def regressor_gravity(gravity_W: ArrayLike) -> NDArray[np.float64]:
    """Gravity regressor ``Yg`` (6, 7): ``Yg theta = [-m g; 0]``."""
    g_W = as_finite_array("gravity_W", gravity_W, (3,))
    Yg = np.zeros((6, N_PARAMS))
    Yg[:3, 0] = -g_W
    return Yg
