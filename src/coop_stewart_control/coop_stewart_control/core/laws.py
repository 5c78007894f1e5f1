"""Object-level control laws (PHYSICS.md section 2.4).

All vectors are in world coordinates. ``N`` platforms; stacked quantities have ``6N`` rows,
grasp by grasp: twists ``t = [t_1; ...; t_N]`` with ``t_i = [p_dot + w x r_i; w]``, wrenches
``[f_i; tau_i]``, leg forces ``F = [F_1 (6 legs); ...; F_N]`` [N]. Platform data enter as plain
arrays, as the plant model computes them:

- ``G`` grasp map (6, 6N); ``G_W_pinv`` its (weighted) right inverse (6N, 6); ``P`` internal
  projector ``I - G_W_pinv G`` (6N, 6N);
- ``H`` per-platform force maps, (N, 6, 6) or a sequence of N (6, 6) (platform wrench = H_i F_i);
- ``J`` per-platform task-space inertias (N, 6, 6); ``eta`` stacked bias wrenches (6N,);
- ``gdot`` = ``Gdot^T xd`` (6N,), stacked ``[w x (w x r_i); 0]``.

The reduced dynamics the laws invert are ``M_c xdd + h_c = G H F`` with
``M_c = M + G J G^T`` and ``h_c = N xd + G_l + G J Gdot^T xd + G eta``, so
``M_c v + h_c = Y(v) theta + G (J (G^T v + gdot) + eta)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from coop_stewart_sim.model.trajectory import PathSample
from numpy.typing import ArrayLike, NDArray

from . import _kernels as ck
from .errors import ControlError, as_finite_array, as_finite_scalar
from .regressor import N_PARAMS, regressor

__all__ = [
    "block_diag_6",
    "distributed_law",
    "grasp_wrench_demand",
    "internal_force_command",
    "object_wrench_demand",
    "paper_law",
    "paper_law_literal_uncorrected",
    "platform_inverse_dynamics",
    "tracking_acceleration",
]

BlockStack = ArrayLike | Sequence[ArrayLike]


def _blocks(name: str, blocks: BlockStack, n: int | None = None) -> NDArray[np.float64]:
    """Return per-platform 6x6 blocks as (N, 6, 6), checking shape and finiteness."""
    arr = as_finite_array(name, np.asarray(blocks, dtype=np.float64), (n, 6, 6))
    if arr.shape[0] < 1:
        raise ControlError(f"{name}: no platform blocks given, expected at least 1")
    return arr


def _n_grasps(G: NDArray[np.float64]) -> int:
    if G.ndim != 2 or G.shape[0] != 6 or G.shape[1] % 6 != 0 or G.shape[1] == 0:
        raise ControlError(f"G: shape {G.shape} given, expected (6, 6N)")
    return int(G.shape[1]) // 6


def block_diag_6(blocks: BlockStack) -> NDArray[np.float64]:
    """Block-diagonal (6N, 6N) matrix from N (6, 6) blocks."""
    arr = _blocks("blocks", blocks)
    n = arr.shape[0]
    out = np.zeros((6 * n, 6 * n))
    for i in range(n):
        out[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = arr[i]
    return out


def _apply_blocks(blocks: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = np.einsum("nij,nj->ni", blocks, x.reshape(-1, 6)).reshape(-1)
    return out


def _solve_blocks(blocks: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``blkdiag(blocks)^-1 x`` for (N, 6, 6) blocks and x (6N,); ControlError if singular."""
    out = np.empty(x.shape[0])
    if not ck.solve_blocks(pk.arg(blocks), pk.arg(x), out):
        raise ControlError("H: a platform force map is singular")
    return out


def tracking_acceleration(
    sample: PathSample,
    p: ArrayLike,
    R: ArrayLike,
    v: ArrayLike,
    w: ArrayLike,
    lam: float,
) -> NDArray[np.float64]:
    """Commanded object acceleration ``v_cmd`` (6,) of the feedback-linearising law.

    ``[a_d - 2 lam (v - v_d) - lam^2 (p - p_d); w_dot_d - 2 lam (w - w_d) - lam^2 e_o]`` with
    the rotation-vector error ``e_o = log(R R_d^T)^v`` (world). ``p`` [m], ``R`` body->world,
    ``v`` [m/s], ``w`` [rad/s] are the measured object state; ``lam`` [1/s] >= 0 places both
    error poles of each axis at ``-lam`` (critically damped).
    """
    p_W = as_finite_array("p", p, (3,))
    R_WB = as_finite_array("R", R, (3, 3))
    v_W = as_finite_array("v", v, (3,))
    w_W = as_finite_array("w", w, (3,))
    lam = as_finite_scalar("lam", lam, minimum=0.0)
    x = np.concatenate((p_W, R_WB.reshape(9), v_W, w_W))
    ds = np.concatenate((sample.p, sample.v, sample.a, sample.R.reshape(9), sample.w, sample.w_dot))
    v_cmd = np.empty(6)
    ck.tracking_acceleration(ds, x, float(lam), v_cmd)
    return v_cmd


def object_wrench_demand(
    theta_hat: ArrayLike,
    R: ArrayLike,
    w: ArrayLike,
    v_cmd: ArrayLike,
    gravity_W: ArrayLike,
) -> NDArray[np.float64]:
    """Object wrench ``F_o_d = Y(v_cmd) theta_hat = M_hat v_cmd + N_hat xd + G_l_hat`` (6,).

    World frame, torque about the CoM [N, N m].
    """
    th = as_finite_array("theta_hat", theta_hat, (N_PARAMS,))
    vc = as_finite_array("v_cmd", v_cmd, (6,))
    return regressor(R, w, vc[:3], vc[3:], gravity_W) @ th


def _motion_law(
    law: int,
    F_o_d: NDArray[np.float64],
    G: ArrayLike,
    G_W_pinv: NDArray[np.float64] | None,
    H: BlockStack,
    J: BlockStack,
    eta: ArrayLike,
    gdot: ArrayLike,
    v_cmd: ArrayLike,
    extra: NDArray[np.float64] | None,
) -> NDArray[np.float64]:
    """Check the platform data, then :func:`._kernels.motion_law` (the controllers' kernel)."""
    G_arr = as_finite_array("G", G, (6, None))
    n = _n_grasps(G_arr)
    H_b = _blocks("H", H, n)
    J_b = _blocks("J", J, n)
    eta_arr = as_finite_array("eta", np.asarray(eta, dtype=np.float64).reshape(-1), (6 * n,))
    gdot_arr = as_finite_array("gdot", gdot, (6 * n,))
    vc = as_finite_array("v_cmd", v_cmd, (6,))
    Gp = np.zeros((6 * n, 6)) if G_W_pinv is None else G_W_pinv
    ex = np.zeros(6 * n) if extra is None else extra
    F = np.empty(6 * n)
    if not ck.motion_law(
        law, pk.arg(G_arr), pk.arg(Gp), pk.arg(H_b), pk.arg(J_b), pk.arg(eta_arr.reshape(n, 6)),
        pk.arg(gdot_arr), pk.arg(vc), pk.arg(F_o_d), pk.arg(ex), F,
    ):  # fmt: skip
        if law == ck.LAW_DISTRIBUTED:
            raise ControlError("H: a platform force map is singular")
        raise ControlError("G H: the minimum-norm leg forces are not finite")
    return F


def paper_law(
    theta_hat: ArrayLike,
    R: ArrayLike,
    w: ArrayLike,
    v_cmd: ArrayLike,
    gravity_W: ArrayLike,
    *,
    G: ArrayLike,
    H: BlockStack,
    J: BlockStack,
    eta: ArrayLike,
    gdot: ArrayLike,
) -> NDArray[np.float64]:
    """Paper's motion law (15), sign-corrected: ``F_m = pinv(G H) (M_c_hat v + h_c_hat)`` (6N,).

    ``M_c_hat v + h_c_hat = Y(v) theta_hat + G (J (G^T v + gdot) + eta)``. The minimum-norm leg
    forces produce internal wrenches even with exact parameters (finding G); add
    :func:`internal_force_command` for the internal loop.
    """
    F_o_d = object_wrench_demand(theta_hat, R, w, v_cmd, gravity_W)
    return _motion_law(ck.LAW_PAPER, F_o_d, G, None, H, J, eta, gdot, v_cmd, None)


def paper_law_literal_uncorrected(
    theta_hat: ArrayLike,
    R: ArrayLike,
    w: ArrayLike,
    v_cmd: ArrayLike,
    gravity_W: ArrayLike,
    *,
    G: ArrayLike,
    H: BlockStack,
    J: BlockStack,
    eta: ArrayLike,
    gdot: ArrayLike,
) -> NDArray[np.float64]:
    """WRONG ON PURPOSE: the paper's (10)/(15) as printed, with its sign error (finding B).

    The paper adds ``+F_e`` to the platform dynamics, which yields the combined inertia
    ``M_c_bad = G J G^T - M`` and gravity ``G eta - G_l``: the object's inertia, Coriolis and
    weight are subtracted, ``G H F = -Y(v) theta_hat + G (J (G^T v + gdot) + eta)``. On the
    physical plant the object falls. It exists only so a regression test can show that; never
    use it to control anything.
    """
    F_o_d = object_wrench_demand(theta_hat, R, w, v_cmd, gravity_W)
    return _motion_law(ck.LAW_PAPER_LITERAL, F_o_d, G, None, H, J, eta, gdot, v_cmd, None)


def grasp_wrench_demand(
    F_o_d: ArrayLike,
    G_W_pinv: ArrayLike,
    P: ArrayLike,
    internal_W: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Desired grasp wrenches ``F_e_d = G_W^+ F_o_d + P internal_W`` (6N,), world.

    ``internal_W`` is the internal set-point term ``F_int_d - K_f y`` (6N,) (zero if None); it
    is projected with ``P`` here, so a term already in null(G) passes unchanged.
    """
    F_o = as_finite_array("F_o_d", F_o_d, (6,))
    Gp = as_finite_array("G_W_pinv", G_W_pinv, (None, 6))
    n6 = Gp.shape[0]
    P_arr = as_finite_array("P", P, (n6, n6))
    F_e_d = Gp @ F_o
    if internal_W is not None:
        F_e_d = F_e_d + P_arr @ as_finite_array("internal_W", internal_W, (n6,))
    return F_e_d


def platform_inverse_dynamics(
    H: BlockStack, J: BlockStack, eta: ArrayLike, t_dot: ArrayLike, F_e: ArrayLike
) -> NDArray[np.float64]:
    """Leg forces (6N,) with ``H_i F_i = J_i t_dot_i + eta_i + F_ei`` for every platform."""
    H_b = _blocks("H", H)
    n = H_b.shape[0]
    J_b = _blocks("J", J, n)
    eta_arr = as_finite_array("eta", np.asarray(eta, dtype=np.float64).reshape(-1), (6 * n,))
    td = as_finite_array("t_dot", t_dot, (6 * n,))
    fe = as_finite_array("F_e", F_e, (6 * n,))
    return _solve_blocks(H_b, _apply_blocks(J_b, td) + eta_arr + fe)


def distributed_law(
    theta_hat: ArrayLike,
    R: ArrayLike,
    w: ArrayLike,
    v_cmd: ArrayLike,
    gravity_W: ArrayLike,
    *,
    G: ArrayLike,
    G_W_pinv: ArrayLike,
    P: ArrayLike,
    H: BlockStack,
    J: BlockStack,
    eta: ArrayLike,
    gdot: ArrayLike,
    internal_W: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Distributed law: object wrench -> grasp wrenches -> per-platform inverse dynamics (6N,).

    ``F_o_d = Y(v) theta_hat``; ``F_e_d = G_W^+ F_o_d + P internal_W``;
    ``F_i = H_i^-1 (J_i t_dot_d_i + eta_i + F_ei_d)`` with ``t_dot_d = G^T v + gdot``. Gives the
    same motion as :func:`paper_law` (``G H F = M_c_hat v + h_c_hat``) and, with an exact model,
    grasp wrenches ``F_e = F_e_d``: no internal error by construction.
    """
    F_o_d = object_wrench_demand(theta_hat, R, w, v_cmd, gravity_W)
    n6 = as_finite_array("G", G, (6, None)).shape[1]
    Gp = as_finite_array("G_W_pinv", G_W_pinv, (None, 6))
    if Gp.shape[0] != n6:
        raise ControlError(f"G_W_pinv: {Gp.shape[0]} rows given, expected {n6}")
    P_arr = as_finite_array("P", P, (n6, n6))
    extra = np.zeros(n6)
    if internal_W is not None:
        extra = P_arr @ as_finite_array("internal_W", internal_W, (n6,))
    return _motion_law(ck.LAW_DISTRIBUTED, F_o_d, G, Gp, H, J, eta, gdot, v_cmd, extra)


def internal_force_command(
    H: BlockStack,
    P: ArrayLike,
    F_int_d: ArrayLike,
    K_f: float | ArrayLike,
    y: ArrayLike,
) -> NDArray[np.float64]:
    """Paper's internal part (32), corrected: ``F_f = H^-1 P (F_int_d - K_f y)`` (6N,).

    ``F_int_d`` internal wrench set-point and ``y`` the integral of ``e_f = F_int - F_int_d``,
    both world (6N,); ``K_f`` [1/s] scalar or (6N,), elementwise. Leg forces ``H^-1 P xi`` shift
    the grasp wrenches by exactly ``P xi`` and leave the object motion unchanged.
    """
    H_b = _blocks("H", H)
    n6 = 6 * H_b.shape[0]
    P_arr = as_finite_array("P", P, (n6, n6))
    Fd = as_finite_array("F_int_d", F_int_d, (n6,))
    y_arr = as_finite_array("y", y, (n6,))
    K = np.asarray(K_f, dtype=np.float64)
    K = as_finite_array("K_f", K, ()) if K.ndim == 0 else as_finite_array("K_f", K, (n6,))
    return _solve_blocks(H_b, P_arr @ (Fd - K * y_arr))
