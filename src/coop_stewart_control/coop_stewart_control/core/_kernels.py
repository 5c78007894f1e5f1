"""Compiled kernels of the control laws (PHYSICS.md sections 2.4, 3 and 4), one per equation.

Private: the public functions of :mod:`.regressor`, :mod:`.laws`, :mod:`.adaptation` and
:mod:`.internal_force` check their inputs and call these; the controllers of
:mod:`.controllers` call :func:`position_step` and :func:`internal_step` once per step. The
controllers' model of the platforms is the plant's kernels (``coop_stewart_sim.model.
_kernels``) called with the controllers' parameter arrays.

This module's kernels inline the plant's; :func:`~coop_stewart_sim.kernel_cache.drop_stale`
(called below, before any kernel runs) recompiles them when either source changed.
"""

from __future__ import annotations

import math

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from numba import njit

from coop_stewart_sim import kernel_cache

__all__: list[str] = []

kernel_cache.drop_stale(__file__, [pk.__file__, __file__])

#: The one way kernels are compiled: cached on disk, IEEE results for x/0 (no exception), and
#: no GIL while they run.
kernel = njit(cache=True, error_model="numpy", nogil=True)

#: law codes of :func:`position_step`
LAW_PAPER = 0
LAW_DISTRIBUTED = 1
LAW_PAPER_LITERAL = 2
#: layout of a desired path sample (``model._kernels.path_sample``): p, v, a, R row-major, w,
#: w_dot
DS_SIZE = pk.DS_SIZE
#: Relative tolerance (times the inertia scale) of the consistency checks.
CONSISTENCY_RTOL = 1e-10
_TINY = float(np.finfo(np.float64).tiny)


# --------------------------------------------------------------------------------------------
# regressor (PHYSICS.md section 3)
# --------------------------------------------------------------------------------------------
@kernel
def inertia_L(a0: float, a1: float, a2: float, out: np.ndarray) -> None:
    """``out`` (3, 6) = ``L(a)`` with ``I_b a = L(a) [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]``."""
    out[:, :] = 0.0
    out[0, 0] = a0
    out[0, 1] = a1
    out[0, 2] = a2
    out[1, 1] = a0
    out[1, 3] = a1
    out[1, 4] = a2
    out[2, 2] = a0
    out[2, 4] = a1
    out[2, 5] = a2


@kernel
def regressor(R: np.ndarray, w: np.ndarray, xdd: np.ndarray, g: np.ndarray, Y: np.ndarray) -> None:
    """``Y`` (6, 7) with ``M xdd + N xd + G_l = Y theta``:
    ``Y = [[p_dd - g, 0], [0, R (L(a_b) + [w_b]x L(w_b))]]``, ``w_b = R^T w``,
    ``a_b = R^T w_dot``."""
    wb = np.empty(3)
    ab = np.empty(3)
    pk.matvec_t(R, w, wb)
    pk.matvec_t(R, xdd[3:6], ab)
    La = np.empty((3, 6))
    Lw = np.empty((3, 6))
    inertia_L(ab[0], ab[1], ab[2], La)
    inertia_L(wb[0], wb[1], wb[2], Lw)
    bracket = np.empty((3, 6))
    for c in range(6):
        bracket[0, c] = La[0, c] + (wb[1] * Lw[2, c] - wb[2] * Lw[1, c])
        bracket[1, c] = La[1, c] + (wb[2] * Lw[0, c] - wb[0] * Lw[2, c])
        bracket[2, c] = La[2, c] + (wb[0] * Lw[1, c] - wb[1] * Lw[0, c])
    Y[:, :] = 0.0
    for j in range(3):
        Y[j, 0] = xdd[j] - g[j]
    pk.matmul(R, bracket, Y[3:6, 1:7])


@kernel
def regressor_momentum(R: np.ndarray, w: np.ndarray, v: np.ndarray, Y1: np.ndarray) -> None:
    """``Y1`` (6, 7): ``Y1 theta = [m p_dot; I_w w]``, ``Y1 = [[p_dot, 0], [0, R L(R^T w)]]``."""
    wb = np.empty(3)
    pk.matvec_t(R, w, wb)
    L = np.empty((3, 6))
    inertia_L(wb[0], wb[1], wb[2], L)
    Y1[:, :] = 0.0
    for j in range(3):
        Y1[j, 0] = v[j]
    pk.matmul(R, L, Y1[3:6, 1:7])


# --------------------------------------------------------------------------------------------
# adaptation (PHYSICS.md section 3)
# --------------------------------------------------------------------------------------------
@kernel
def moments_consistent(l0: float, l1: float, l2: float, eps: float) -> bool:
    """Principal moments ``>= eps`` and ``2 l_i <= sum l`` (triangle), to a relative tolerance."""
    tol = CONSISTENCY_RTOL * max(abs(l0), abs(l1), abs(l2), eps, _TINY)
    floor = eps - tol
    top = (l0 + l1) + l2 + tol
    return (
        l0 >= floor
        and l1 >= floor
        and l2 >= floor
        and 2.0 * l0 <= top
        and 2.0 * l1 <= top
        and 2.0 * l2 <= top
    )


@kernel
def theta_consistent(theta: np.ndarray, eps: float) -> bool:
    """True if the inertia entries of ``theta`` (7,) are physically consistent under ``eps``."""
    inertia = np.empty((3, 3))
    inertia[0, 0] = theta[1]
    inertia[0, 1] = inertia[1, 0] = theta[2]
    inertia[0, 2] = inertia[2, 0] = theta[3]
    inertia[1, 1] = theta[4]
    inertia[1, 2] = inertia[2, 1] = theta[5]
    inertia[2, 2] = theta[6]
    m = np.linalg.eigvalsh(inertia)
    return moments_consistent(m[0], m[1], m[2], eps)


@kernel
def gradient_update(
    Y: np.ndarray,
    F_star: np.ndarray,
    theta: np.ndarray,
    gains: np.ndarray,
    dt: float,
    dead_zone: float,
    mass_min: float,
    mass_max: float,
    eps: float,
    theta_out: np.ndarray,
    E: np.ndarray,
) -> int:
    """The paper's (22) over ``dt``: ``E = Y theta - F*``, ``theta - dt Gamma Y^T E``, mass clipped.

    Returns 0 (no update: ``|E| <= dead_zone``; ``theta_out`` = theta), 1 (updated, inertia
    consistent) or 2 (updated, inertia needs the exact projection of :mod:`.adaptation`).
    """
    pk.matvec(Y, theta, E)
    ee = 0.0
    for j in range(6):
        E[j] -= F_star[j]
        ee += E[j] * E[j]
    theta_out[:] = theta
    if math.sqrt(ee) <= dead_zone:
        return 0
    YtE = np.empty(theta.shape[0])
    pk.matvec_t(Y, E, YtE)
    for j in range(theta.shape[0]):
        theta_out[j] = theta[j] - dt * gains[j] * YtE[j]
    theta_out[0] = min(max(theta_out[0], mass_min), mass_max)
    if not np.all(np.isfinite(theta_out)):
        return 2
    return 1 if theta_consistent(theta_out, eps) else 2


# --------------------------------------------------------------------------------------------
# tracking, laws (PHYSICS.md sections 2.4, 4)
# --------------------------------------------------------------------------------------------
@kernel
def tracking_acceleration(ds: np.ndarray, x: np.ndarray, lam: float, v_cmd: np.ndarray) -> None:
    """``v = [a_d - 2 lam (v - v_d) - lam^2 (p - p_d); w_dot_d - 2 lam (w - w_d) - lam^2 e_o]``
    with ``e_o = log(R R_d^T)^v``; ``ds`` the desired sample (DS_SIZE,), ``x`` the state."""
    R = x[3:12].reshape(3, 3)
    Rd = ds[9:18].reshape(3, 3)
    e_o = np.empty(3)
    RRd = np.empty((3, 3))
    pk.matmul_nt(R, Rd, RRd)
    pk.log_so3(RRd, e_o)
    k1 = 2.0 * lam
    k2 = lam * lam
    for j in range(3):
        v_cmd[j] = ds[6 + j] - k1 * (x[12 + j] - ds[3 + j]) - k2 * (x[j] - ds[j])
        v_cmd[3 + j] = ds[21 + j] - k1 * (x[15 + j] - ds[18 + j]) - k2 * e_o[j]


@kernel
def min_norm_leg_forces(G: np.ndarray, H: np.ndarray, rhs: np.ndarray, F: np.ndarray) -> bool:
    """Minimum-norm ``F`` (6N,) with ``G blkdiag(H) F = rhs`` (``pinv(G H) rhs``): one Cholesky
    solve of ``B B^T`` (6, 6), least squares if it is singular; False if that fails too."""
    n = H.shape[0]
    B = np.zeros((6, 6 * n))
    for i in range(n):
        for j in range(6):
            for k in range(6):
                for a in range(6):
                    B[j, 6 * i + k] += G[j, 6 * i + a] * H[i, a, k]
    try:
        BBt = np.empty((6, 6))
        pk.matmul_nt(B, B, BBt)
        L = np.linalg.cholesky(BBt)
    except Exception:
        sol = np.linalg.lstsq(B, rhs)[0]
        F[:] = sol
        return bool(np.all(np.isfinite(sol)))
    z = np.empty(6)
    pk.cholesky_solve(L, rhs, z)
    pk.matvec_t(B, z, F)
    return True


@kernel
def solve_blocks(H: np.ndarray, x: np.ndarray, F: np.ndarray) -> bool:
    """``F_i = H_i^-1 x_i`` for the blocks H (N, 6, 6) and x (6N,); False if a block is singular."""
    for i in range(H.shape[0]):
        try:
            F[6 * i : 6 * i + 6] = np.linalg.solve(H[i], x[6 * i : 6 * i + 6])
        except Exception:
            return False
    return True


@kernel
def platform_wrenches(
    J: np.ndarray,
    eta: np.ndarray,
    G: np.ndarray,
    xdd: np.ndarray,
    gdot: np.ndarray,
    out: np.ndarray,
) -> None:
    """``J_i t_dot_i + eta_i`` (6N,) with ``t_dot = G^T xdd + gdot``: the platforms' share of
    ``M_c v + h_c = Y(v) theta + G (J (G^T v + gdot) + eta)``."""
    td = np.empty(G.shape[1])
    pk.matvec_t(G, xdd, td)
    for c in range(td.shape[0]):
        td[c] += gdot[c]
    for i in range(J.shape[0]):
        pk.matvec(J[i], td[6 * i : 6 * i + 6], out[6 * i : 6 * i + 6])
        for j in range(6):
            out[6 * i + j] += eta[i, j]


@kernel
def motion_law(
    law: int,
    G: np.ndarray,
    G_pinv: np.ndarray,
    H: np.ndarray,
    J: np.ndarray,
    eta: np.ndarray,
    gdot: np.ndarray,
    v_cmd: np.ndarray,
    wrench: np.ndarray,
    extra: np.ndarray,
    F: np.ndarray,
) -> bool:
    """Motion leg forces ``F`` (6N,) for the object wrench ``wrench = Y(v_cmd) theta_hat``:

    * paper (15), sign-corrected: ``F = pinv(G H) (wrench + G (J t_dot_d + eta))``;
    * paper_literal: the same with ``-wrench`` (the paper's sign error, finding B);
    * distributed: ``F_i = H_i^-1 (J_i t_dot_d_i + eta_i + (G_W^+ wrench + extra)_i)``
      (``G_pinv`` = ``G_W^+``; ``extra``: an internal term already projected, or zeros);

    with ``t_dot_d = G^T v_cmd + gdot``. False if a force map is singular (or, for the paper
    law, the minimum-norm forces are not finite)."""
    n6 = G.shape[1]
    pw = np.empty(n6)
    platform_wrenches(J, eta, G, v_cmd, gdot, pw)
    if law == LAW_DISTRIBUTED:
        rhs = np.empty(n6)
        pk.matvec(G_pinv, wrench, rhs)
        for c in range(n6):
            rhs[c] += pw[c] + extra[c]
        return solve_blocks(H, rhs, F)
    sign = -1.0 if law == LAW_PAPER_LITERAL else 1.0
    rhs6 = np.empty(6)
    pk.matvec(G, pw, rhs6)
    for j in range(6):
        rhs6[j] += sign * wrench[j]
    return min_norm_leg_forces(G, H, rhs6, F)


@kernel
def platform_models(
    pp: np.ndarray,
    gr: np.ndarray,
    x: np.ndarray,
    r: np.ndarray,
    H: np.ndarray,
    J: np.ndarray,
    eta: np.ndarray,
) -> None:
    """The controllers' model of every platform at state ``x``: grasp offsets ``r`` (N, 3),
    force maps ``H`` (N, 6, 6), ``J`` (N, 6, 6), ``eta`` (N, 6) (the plant's kernels)."""
    p_i = np.empty(3)
    R_WP = np.empty((3, 3))
    t_i = np.empty(6)
    lengths = np.empty(6)
    rho = np.empty((6, 3))
    for i in range(pp.shape[0]):
        pk.grasp_state(gr[i], x, p_i, R_WP, r[i], t_i)
        pk.inverse_kinematics(pp[i], p_i, R_WP, H[i], lengths, rho)
        pk.platform_dynamics(pp[i], lengths, H[i], rho, R_WP, t_i, J[i], eta[i])


@kernel
def position_step(
    pp: np.ndarray,
    gr: np.ndarray,
    x: np.ndarray,
    ds: np.ndarray,
    theta: np.ndarray,
    g: np.ndarray,
    lam: float,
    law: int,
    length_scale_m: float,
    F: np.ndarray,
    v_cmd: np.ndarray,
    wrench: np.ndarray,
) -> bool:
    """Motion leg forces ``F`` (6N,) for state ``x`` and desired sample ``ds``: ``v_cmd``, the
    object wrench ``Y(v_cmd) theta`` and the law (paper (15): min-norm ``pinv(G H)``;
    distributed: ``H_i^-1 (J_i t_dot_d_i + eta_i + (G_W^+ F_o_d)_i)``; paper_literal: (15) with
    the paper's sign error). False if a force map is singular."""
    n = pp.shape[0]
    r = np.empty((n, 3))
    H = np.empty((n, 6, 6))
    J = np.empty((n, 6, 6))
    eta = np.empty((n, 6))
    platform_models(pp, gr, x, r, H, J, eta)
    tracking_acceleration(ds, x, lam, v_cmd)
    R = x[3:12].reshape(3, 3)
    Y = np.empty((6, 7))
    regressor(R, x[15:18], v_cmd, g, Y)
    pk.matvec(Y, theta, wrench)
    gdot = np.empty(6 * n)
    pk.velocity_bias(r, x[15:18], gdot)
    G = np.empty((6, 6 * n))
    pk.grasp_map(r, G)
    Gp = np.empty((6 * n, 6))
    if law == LAW_DISTRIBUTED:
        pk.weighted_pinv(G, length_scale_m, Gp)
    return motion_law(law, G, Gp, H, J, eta, gdot, v_cmd, wrench, np.zeros(6 * n), F)


@kernel
def rotate_grasp_wrenches(R: np.ndarray, X: np.ndarray, out: np.ndarray) -> None:
    """``out = blkdiag(R, R, ...) X`` for a stack of grasp wrenches X (6N,)."""
    for b in range(X.shape[0] // 3):
        for j in range(3):
            out[3 * b + j] = R[j, 0] * X[3 * b] + R[j, 1] * X[3 * b + 1] + R[j, 2] * X[3 * b + 2]


@kernel
def internal_update(
    P: np.ndarray,
    R: np.ndarray,
    y_O: np.ndarray,
    setpoint_O: np.ndarray,
    gains: np.ndarray,
    F_meas: np.ndarray,
    dt: float,
    y_next: np.ndarray,
    e_W: np.ndarray,
    out_W: np.ndarray,
) -> None:
    """Integral loop in null(G), explicit Euler: ``e = P (F_meas - Rot(R) F_int_d_O)``,
    ``y_O += dt Rot(R)^T e``, output ``P Rot(R) (F_int_d_O - K_f y_O)`` (world)."""
    n6 = y_O.shape[0]
    fd = np.empty(n6)
    rotate_grasp_wrenches(R, setpoint_O, fd)
    pk.matvec(P, F_meas - fd, e_W)
    back = np.empty(n6)
    rotate_grasp_wrenches(R.T.copy(), e_W, back)
    y_next[:] = y_O + dt * back
    rotate_grasp_wrenches(R, setpoint_O - gains * y_next, fd)
    pk.matvec(P, fd, out_W)


@kernel
def internal_step(
    pp: np.ndarray,
    gr: np.ndarray,
    x: np.ndarray,
    length_scale_m: float,
    setpoint_O: np.ndarray,
    gains: np.ndarray,
    y_O: np.ndarray,
    F_e: np.ndarray,
    measured: bool,
    dt: float,
    P: np.ndarray,
    y_next: np.ndarray,
    e_W: np.ndarray,
    ref_W: np.ndarray,
    meas_W: np.ndarray,
    out_W: np.ndarray,
    F: np.ndarray,
) -> bool:
    """The internal-force controller's step: ``P`` at state ``x``, reference ``P Rot(R)
    F_int_d_O``, measurement ``P F_e`` (zero and no integration if not ``measured``), the
    integral update and the leg forces ``H_i^-1 out_i``. False if a force map is singular."""
    n = pp.shape[0]
    r = np.empty((n, 3))
    H = np.empty((n, 6, 6))
    p_i = np.empty(3)
    R_WP = np.empty((3, 3))
    t_i = np.empty(6)
    lengths = np.empty(6)
    rho = np.empty((6, 3))
    for i in range(n):
        pk.grasp_state(gr[i], x, p_i, R_WP, r[i], t_i)
        pk.inverse_kinematics(pp[i], p_i, R_WP, H[i], lengths, rho)
    G = np.empty((6, 6 * n))
    pk.grasp_map(r, G)
    Gp = np.empty((6 * n, 6))
    pk.weighted_pinv(G, length_scale_m, Gp)
    pk.internal_projector(G, Gp, P)
    R = x[3:12].reshape(3, 3)
    fd = np.empty(6 * n)
    rotate_grasp_wrenches(R, setpoint_O, fd)
    pk.matvec(P, fd, ref_W)
    if measured:
        pk.matvec(P, F_e, meas_W)
        internal_update(P, R, y_O, setpoint_O, gains, meas_W, dt, y_next, e_W, out_W)
    else:
        meas_W[:] = 0.0
        e_W[:] = 0.0
        y_next[:] = y_O
        rotate_grasp_wrenches(R, setpoint_O - gains * y_O, fd)
        pk.matvec(P, fd, out_W)
    return solve_blocks(H, out_W, F)


# --------------------------------------------------------------------------------------------
# the position controller's adaptation from the previous step (paper (22), PHYSICS.md 3)
# --------------------------------------------------------------------------------------------
@kernel
def object_wrench_measured(gr: np.ndarray, R: np.ndarray, F_e: np.ndarray, out: np.ndarray) -> None:
    """``F* = G F_e`` (6,): the object wrench of the measured contact wrenches (6N,) with the
    grasp map at orientation ``R`` (about the CoM, world)."""
    n = gr.shape[0]
    r = np.empty((n, 3))
    pk.grasp_points(gr, R, r)
    G = np.empty((6, 6 * n))
    pk.grasp_map(r, G)
    for j in range(6):
        acc = 0.0
        for c in range(6 * n):
            acc += G[j, c] * F_e[c]
        out[j] = acc


@kernel
def adapt_gradient(
    gr: np.ndarray,
    x_prev: np.ndarray,
    xdd_prev: np.ndarray,
    F_e_prev: np.ndarray,
    g: np.ndarray,
    theta: np.ndarray,
    gains: np.ndarray,
    dt: float,
    dead_zone: float,
    mass_min: float,
    mass_max: float,
    eps: float,
    theta_out: np.ndarray,
    E: np.ndarray,
) -> int:
    """The gradient law's step from step k-1 (state ``x_prev``, measured acceleration and
    contact wrenches): ``F* = G F_e``, ``Y`` at the measured acceleration, then
    :func:`gradient_update` (its return code)."""
    R = x_prev[3:12].reshape(3, 3)
    F_star = np.empty(6)
    object_wrench_measured(gr, R, F_e_prev, F_star)
    Y = np.empty((6, 7))
    regressor(R, x_prev[15:18], xdd_prev, g, Y)
    return gradient_update(
        Y, F_star, theta, gains, dt, dead_zone, mass_min, mass_max, eps, theta_out, E
    )


# --------------------------------------------------------------------------------------------
# coordinator: sum and actuator limits
# --------------------------------------------------------------------------------------------
@kernel
def coordinate(
    F_motion: np.ndarray, F_internal: np.ndarray, limits: np.ndarray, F: np.ndarray, sat: np.ndarray
) -> None:
    """``F = clip(F_motion + F_internal, -limits, limits)`` (6N,), ``sat`` where it clipped;
    no limits if ``limits`` is empty."""
    for j in range(F.shape[0]):
        f = F_motion[j] + F_internal[j]
        if limits.shape[0] and abs(f) > limits[j]:
            sat[j] = True
            f = limits[j] if f > 0.0 else -limits[j]
        else:
            sat[j] = False
        F[j] = f
