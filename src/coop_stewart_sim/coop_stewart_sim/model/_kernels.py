"""Compiled kernels of the plant physics (PHYSICS.md sections 1, 2 and 5), one per equation.

Private: the public functions of :mod:`.platform`, :mod:`.grasp`, :mod:`.rigid_object`,
:mod:`.coupled`, :mod:`.integrator` and :mod:`.so3` check their inputs once and call these; the
plant (:mod:`.plant`) and the controllers (``coop_stewart_control.core``) call the same kernels,
the controllers with their own parameter arrays. Every kernel works on plain float64 arrays and
writes into arrays the caller preallocated (``out`` arguments), so a step allocates nothing.

Parameter layouts (flat float64):

* platform ``pp`` (:data:`PP_SIZE`): platform joints ``p_k`` (P frame, 6x3 row-major), base
  joints ``b_k`` (world, 6x3), leg constants ``(m2, m2 e2, b1, b2, b3)``, body mass, body CoM
  (P frame), body inertia about the reference point (P axes, 3x3), gravity (world), base cone
  axis (world), ``l_min``, ``l_max``, ``radius_m`` and ``|p_k|^2`` per leg;
* grasp ``gr`` (:data:`GR_SIZE`): ``r_i_b`` (object frame) and ``R_OG`` (3x3 row-major);
* object ``op`` (:data:`OP_SIZE`): mass, body inertia about the CoM (3x3 row-major);
* object state ``x`` (18): ``[p (3), R_WO row-major (9), v (3), w (3)]`` (world).

Compiled with numba (``cache=True``): ``scripts/coop setup`` compiles them once per machine;
:mod:`coop_stewart_sim.kernel_cache` drops stale caches of callers in other modules.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import kernel_cache

__all__: list[str] = []

# numba names cache files by function and line: drop this module's old files when it changed
kernel_cache.drop_stale(__file__, [__file__])

# ---- platform parameter layout ----
PP_JOINTS = 0
PP_BASE = 18
PP_LEG = 36
PP_MASS = 41
PP_COM = 42
PP_IREF = 45
PP_GRAVITY = 54
PP_NORMAL = 57
PP_LMIN = 60
PP_LMAX = 61
PP_RADIUS = 62
PP_RSQ = 63
PP_SIZE = 69
# ---- grasp parameter layout ----
GR_OFFSET = 0
GR_ROT = 3
GR_SIZE = 12
# ---- object parameter layout ----
OP_MASS = 0
OP_INERTIA = 1
OP_SIZE = 10
#: Size of the object state vector.
X_SIZE = 18
#: Size of a desired path sample (:func:`path_sample`): p, v, a, R row-major, w, w_dot.
DS_SIZE = 24
#: Below this rotation angle [rad] the exponential map uses its Taylor series.
SMALL_ANGLE_RAD = 1e-6
#: Below this quaternion vector norm the logarithm uses its first-order series.
SMALL_QUAT_VEC = 1e-9

#: The one way kernels are compiled: cached on disk, IEEE results for x/0 (no exception), and
#: no GIL while they run.
kernel = njit(cache=True, error_model="numpy", nogil=True)


_F64 = np.dtype(np.float64)


def arg(x: object) -> np.ndarray:
    """``x`` as the kernels take arrays: writable, C-contiguous float64 (copied if needed).

    Each distinct array type (read-only, strided, other dtype) would compile a kernel of its
    own; passing only this type keeps one compiled signature per kernel.
    """
    # ``flags.carray``: C-contiguous, aligned and writeable in one look; numpy's float64 dtype
    # is one object, so ``is`` (any other, byte-swapped, say, takes the copy): 175 ns a call
    # here, against 285 for ``==`` and two flag looks
    if type(x) is np.ndarray and x.dtype is _F64 and x.flags.carray:
        return x
    return np.array(x, dtype=np.float64, order="C")


# --------------------------------------------------------------------------------------------
# small products (loops: at these sizes a BLAS call costs more than the arithmetic)
# --------------------------------------------------------------------------------------------
@kernel
def matvec(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out = A x``."""
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * x[j]
        out[i] = acc


@kernel
def matvec_t(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out = A^T x``."""
    for j in range(A.shape[1]):
        out[j] = 0.0
    for i in range(A.shape[0]):
        xi = x[i]
        for j in range(A.shape[1]):
            out[j] += A[i, j] * xi


@kernel
def matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A B``."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * B[k, j]
            out[i, j] = acc


@kernel
def matmul_nt(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A B^T``."""
    for i in range(A.shape[0]):
        for j in range(B.shape[0]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * B[j, k]
            out[i, j] = acc


# --------------------------------------------------------------------------------------------
# SO(3)
# --------------------------------------------------------------------------------------------
@kernel
def exp_so3(x: float, y: float, z: float, out: np.ndarray) -> None:
    """``out`` (3, 3) = ``exp([phi]x)``, Rodrigues: ``I + a K + b K^2``."""
    t2 = x * x + y * y + z * z
    if t2 < SMALL_ANGLE_RAD * SMALL_ANGLE_RAD:
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        h = math.sin(0.5 * t)
        b = 2.0 * h * h / t2
    out[0, 0] = 1.0 + b * (x * x - t2)
    out[0, 1] = b * x * y - a * z
    out[0, 2] = b * x * z + a * y
    out[1, 0] = b * x * y + a * z
    out[1, 1] = 1.0 + b * (y * y - t2)
    out[1, 2] = b * y * z - a * x
    out[2, 0] = b * x * z - a * y
    out[2, 1] = b * y * z + a * x
    out[2, 2] = 1.0 + b * (z * z - t2)


@kernel
def log_so3(R: np.ndarray, out: np.ndarray) -> None:
    """``out`` (3,) = rotation vector of ``R`` (``|phi| <= pi``), via the unit quaternion
    (Shepperd's method), accurate near the identity and near a half turn."""
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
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
    if n < SMALL_QUAT_VEC:
        k = 2.0 / qw
    else:
        k = 2.0 * math.atan2(n, qw) / n
    out[0] = k * qx
    out[1] = k * qy
    out[2] = k * qz


@kernel
def pose_errors(x: np.ndarray, p_d: np.ndarray, R_d: np.ndarray, out: np.ndarray) -> None:
    """``out`` (18,) = ``[p_d, log(R_d), p, log(R), p - p_d, log(R R_d^T)]`` for the object
    state ``x`` (``p``, ``R`` row-major first) and the desired pose ``(p_d, R_d)``: the
    reference, feedback and error of a pose as [position (m); rotation vector (rad)]."""
    R = x[3:12].reshape(3, 3)
    E = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            E[i, j] = R[i, 0] * R_d[j, 0] + R[i, 1] * R_d[j, 1] + R[i, 2] * R_d[j, 2]
        out[i] = p_d[i]
        out[6 + i] = x[i]
        out[12 + i] = x[i] - p_d[i]
    log_so3(R_d, out[3:6])
    log_so3(R, out[9:12])
    log_so3(E, out[15:18])


@kernel
def rotated_inertia(R: np.ndarray, A: np.ndarray, out: np.ndarray) -> None:
    """``out`` (3, 3) = ``R A R^T`` for a symmetric ``A`` (symmetric result)."""
    for i in range(3):
        for j in range(i, 3):
            s = 0.0
            for a in range(3):
                t = R[i, 0] * A[0, a] + R[i, 1] * A[1, a] + R[i, 2] * A[2, a]
                s += t * R[j, a]
            out[i, j] = s
            out[j, i] = s


# --------------------------------------------------------------------------------------------
# Stewart platform (PHYSICS.md section 5)
# --------------------------------------------------------------------------------------------
@kernel
def inverse_kinematics(
    pp: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    H: np.ndarray,
    lengths: np.ndarray,
    rho: np.ndarray,
) -> None:
    """Leg lengths ``l_k``, ``rho_k = R p_k`` and ``H = [s_k; rho_k x s_k]`` at pose (p, R)."""
    for k in range(6):
        x = pp[PP_JOINTS + 3 * k]
        y = pp[PP_JOINTS + 3 * k + 1]
        z = pp[PP_JOINTS + 3 * k + 2]
        rx = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
        ry = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
        rz = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z
        lx = rx + (p[0] - pp[PP_BASE + 3 * k])
        ly = ry + (p[1] - pp[PP_BASE + 3 * k + 1])
        lz = rz + (p[2] - pp[PP_BASE + 3 * k + 2])
        length = math.sqrt(lx * lx + ly * ly + lz * lz)
        sx = lx / length
        sy = ly / length
        sz = lz / length
        H[0, k] = sx
        H[1, k] = sy
        H[2, k] = sz
        H[3, k] = ry * sz - rz * sy
        H[4, k] = rz * sx - rx * sz
        H[5, k] = rx * sy - ry * sx
        lengths[k] = length
        rho[k, 0] = rx
        rho[k, 1] = ry
        rho[k, 2] = rz


@kernel
def platform_dynamics(
    pp: np.ndarray,
    lengths: np.ndarray,
    H: np.ndarray,
    rho: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    J: np.ndarray,
    eta: np.ndarray,
) -> None:
    """Task-space inertia ``J`` (6, 6) and bias ``eta`` (6,) of body plus legs at the grasp.

    ``J t_dot + eta = H F - F_e``; PHYSICS.md section 5: ``Q_k = M_ak a_a + q_k``,
    ``J = J_p + sum J_ak^T M_ak J_ak``, ``eta = eta_p + sum J_ak^T (M_ak (w x (w x rho_k)) +
    q_k)``, ``J_ak = [I3, -[rho_k]x]``, with ``M_ak = mu_k I + nu_k s s^T``,
    ``mu_k = (m1 e1^2 + m2 (l - e2)^2 + It1 + It2) / l^2``, ``nu_k = m2 - mu_k``: so
    ``sum J_ak^T M_ak J_ak = H diag(nu) H^T`` plus point masses ``mu_k`` at ``rho_k``, and
    ``sum J_ak^T z_k = H a`` plus weighted moments (see ``platform_dynamics`` in
    :mod:`.platform` for the derivation).
    """
    vx, vy, vz, wx, wy, wz = t[0], t[1], t[2], t[3], t[4], t[5]
    ww = wx * wx + wy * wy + wz * wz
    gx, gy, gz = pp[PP_GRAVITY], pp[PP_GRAVITY + 1], pp[PP_GRAVITY + 2]
    m2, m2e2, b1, b2, b3 = (
        pp[PP_LEG],
        pp[PP_LEG + 1],
        pp[PP_LEG + 2],
        pp[PP_LEG + 3],
        pp[PP_LEG + 4],
    )
    # weighted moments h_mu = sum mu rho, h_c = sum c rho, h_k = sum kappa rho; S_mu w, S_c w
    hm = np.zeros(3)
    hc = np.zeros(3)
    hk = np.zeros(3)
    sm = np.zeros(3)
    sc = np.zeros(3)
    q = np.zeros((3, 3))  # sum mu rho rho^T
    e = np.zeros(6)  # H a
    jl = np.zeros((6, 6))  # sum mu_m2 h h^T
    mu_sum = 0.0
    mu_rsq = 0.0
    c_sum = 0.0
    c_rsq = 0.0
    kappa_sum = 0.0
    for k in range(6):
        length = lengths[k]
        sx, sy, sz = H[0, k], H[1, k], H[2, k]
        rx, ry, rz = rho[k, 0], rho[k, 1], rho[k, 2]
        rsq = pp[PP_RSQ + k]
        inv_l = 1.0 / length
        inv_l2 = inv_l * inv_l
        l_dot = 0.0
        for j in range(6):
            l_dot += H[j, k] * t[j]  # H^T t
        vax = vx + (wy * rz - wz * ry)  # v_a = v + w x rho
        vay = vy + (wz * rx - wx * rz)
        vaz = vz + (wx * ry - wy * rx)
        perp_sq = vax * vax + vay * vay + vaz * vaz - l_dot * l_dot  # l^2 |w_L|^2
        sw = sx * wx + sy * wy + sz * wz
        sg = sx * gx + sy * gy + sz * gz
        rw = rx * wx + ry * wy + rz * wz
        s_cen = sw * rw - ww * (sx * rx + sy * ry + sz * rz)  # s . (w x (w x rho))
        mu_m2 = (b1 + b2 * inv_l) * inv_l
        mu = mu_m2 + m2
        kappa_m2 = b3 * inv_l
        kappa = kappa_m2 + m2
        c_va = -(b1 + 2.0 * b2 * inv_l) * l_dot * inv_l2
        # z_k = M_ak (w x (w x rho_k)) + q_k = mu cen_k + a_k s_k + c_k v_a,k - kappa_k g
        a_s = m2e2 * perp_sq * inv_l2 + kappa_m2 * sg - mu_m2 * s_cen - c_va * l_dot
        for j in range(6):
            e[j] += a_s * H[j, k]
            for i in range(j, 6):
                jl[j, i] += mu_m2 * H[j, k] * H[i, k]
        r3 = (rx, ry, rz)
        for j in range(3):
            hm[j] += mu * r3[j]
            hc[j] += c_va * r3[j]
            hk[j] += kappa * r3[j]
            sm[j] += mu * rw * r3[j]
            sc[j] += c_va * rw * r3[j]
            for i in range(j, 3):
                q[j, i] += mu * r3[j] * r3[i]
        mu_sum += mu
        mu_rsq += mu * rsq
        c_sum += c_va
        c_rsq += c_va * rsq
        kappa_sum += kappa

    # ---- platform body: CoM offset c = R com_P, inertia about o: i_ref = R I_ref R^T ----
    m = pp[PP_MASS]
    cpx, cpy, cpz = pp[PP_COM], pp[PP_COM + 1], pp[PP_COM + 2]
    cx = R[0, 0] * cpx + R[0, 1] * cpy + R[0, 2] * cpz
    cy = R[1, 0] * cpx + R[1, 1] * cpy + R[1, 2] * cpz
    cz = R[2, 0] * cpx + R[2, 1] * cpy + R[2, 2] * cpz
    iref = np.empty((3, 3))
    rotated_inertia(R, pp[PP_IREF : PP_IREF + 9].reshape(3, 3), iref)
    ix = iref[0, 0] * wx + iref[0, 1] * wy + iref[0, 2] * wz
    iy = iref[1, 0] * wx + iref[1, 1] * wy + iref[1, 2] * wz
    iz = iref[2, 0] * wx + iref[2, 1] * wy + iref[2, 2] * wz
    wc = wx * cx + wy * cy + wz * cz
    cc = cx * cx + cy * cy + cz * cz
    # I_c w = I_ref w - m (|c|^2 w - c (c.w)), minus S_mu w
    ix -= m * (cc * wx - cx * wc) + sm[0]
    iy -= m * (cc * wy - cy * wc) + sm[1]
    iz -= m * (cc * wz - cz * wc) + sm[2]

    # ---- eta = H a + moment terms + platform body ----
    # force : w x (w x (m c + h_mu)) + w x h_c + (sum c) v - (m + sum kappa) g
    # torque: w x (I_c w - S_mu w) + (sum c |rho|^2) w - S_c w + h_c x v - h_k x g
    #         + m c x (w x (w x c) - g),  c x (w x (w x c)) = (w.c) c x w
    fx, fy, fz = m * cx + hm[0], m * cy + hm[1], m * cz + hm[2]
    wf = wx * fx + wy * fy + wz * fz
    mg = m + kappa_sum
    tx = wy * iz - wz * iy + c_rsq * wx - sc[0]
    ty = wz * ix - wx * iz + c_rsq * wy - sc[1]
    tz = wx * iy - wy * ix + c_rsq * wz - sc[2]
    tx += hc[1] * vz - hc[2] * vy - (hk[1] * gz - hk[2] * gy)
    ty += hc[2] * vx - hc[0] * vz - (hk[2] * gx - hk[0] * gz)
    tz += hc[0] * vy - hc[1] * vx - (hk[0] * gy - hk[1] * gx)
    tx += m * (wc * (cy * wz - cz * wy) - (cy * gz - cz * gy))
    ty += m * (wc * (cz * wx - cx * wz) - (cz * gx - cx * gz))
    tz += m * (wc * (cx * wy - cy * wx) - (cx * gy - cy * gx))
    eta[0] = e[0] + (wx * wf - ww * fx + wy * hc[2] - wz * hc[1] + c_sum * vx - mg * gx)
    eta[1] = e[1] + (wy * wf - ww * fy + wz * hc[0] - wx * hc[2] + c_sum * vy - mg * gy)
    eta[2] = e[2] + (wz * wf - ww * fz + wx * hc[1] - wy * hc[0] + c_sum * vz - mg * gz)
    eta[3] = e[3] + tx
    eta[4] = e[4] + ty
    eta[5] = e[5] + tz

    # ---- J = H diag(nu) H^T + point masses mu_k at rho_k + platform body, nu = -mu_m2 ----
    mt = m + mu_sum
    for i in range(3):
        J[i, i] = mt - jl[i, i]
        J[3 + i, 3 + i] = iref[i, i] - q[i, i] + mu_rsq - jl[3 + i, 3 + i]
    J[0, 1] = -jl[0, 1]
    J[0, 2] = -jl[0, 2]
    J[1, 2] = -jl[1, 2]
    J[0, 3] = -jl[0, 3]
    J[0, 4] = fz - jl[0, 4]
    J[0, 5] = -fy - jl[0, 5]
    J[1, 3] = -fz - jl[1, 3]
    J[1, 4] = -jl[1, 4]
    J[1, 5] = fx - jl[1, 5]
    J[2, 3] = fy - jl[2, 3]
    J[2, 4] = -fx - jl[2, 4]
    J[2, 5] = -jl[2, 5]
    J[3, 4] = iref[0, 1] - q[0, 1] - jl[3, 4]
    J[3, 5] = iref[0, 2] - q[0, 2] - jl[3, 5]
    J[4, 5] = iref[1, 2] - q[1, 2] - jl[4, 5]
    for i in range(6):
        for j in range(i + 1, 6):
            J[j, i] = J[i, j]


@kernel
def sym_tridiagonal(A: np.ndarray, d: np.ndarray, e: np.ndarray) -> None:
    """Householder reduction of the symmetric ``A`` (n, n) to tridiagonal form (Golub and
    Van Loan, Algorithm 8.3.1): diagonal ``d`` (n,), sub-diagonal ``e[1:]`` (``e[0] = 0``); the
    eigenvalues are those of ``A``. ``A`` is not modified."""
    n = A.shape[0]
    a = A.copy()
    v = np.empty(n)
    p = np.empty(n)
    e[0] = 0.0
    for k in range(n - 2):
        alpha2 = 0.0
        for i in range(k + 1, n):
            alpha2 += a[i, k] * a[i, k]
        if alpha2 == 0.0:
            e[k + 1] = 0.0
            continue
        alpha = -math.copysign(math.sqrt(alpha2), a[k + 1, k])
        v[k + 1] = a[k + 1, k] - alpha  # v = x - alpha e_1, no cancellation
        for i in range(k + 2, n):
            v[i] = a[i, k]
        vn2 = 0.0
        for i in range(k + 1, n):
            vn2 += v[i] * v[i]
        beta = 2.0 / vn2
        for i in range(k + 1, n):  # p = beta A v, then w = p - (beta p.v / 2) v
            acc = 0.0
            for j in range(k + 1, n):
                acc += a[i, j] * v[j]
            p[i] = beta * acc
        pv = 0.0
        for i in range(k + 1, n):
            pv += p[i] * v[i]
        half = 0.5 * beta * pv
        for i in range(k + 1, n):
            p[i] -= half * v[i]
        for i in range(k + 1, n):  # A <- A - v w^T - w v^T on the trailing block
            for j in range(i, n):
                a[i, j] -= v[i] * p[j] + p[i] * v[j]
                a[j, i] = a[i, j]
        e[k + 1] = alpha
    if n > 1:
        e[n - 1] = a[n - 1, n - 2]
    for i in range(n):
        d[i] = a[i, i]


@kernel
def tridiagonal_eigenvalues(d: np.ndarray, e: np.ndarray) -> bool:
    """Eigenvalues of the symmetric tridiagonal matrix (diagonal ``d``, sub-diagonal ``e[1:]``)
    by the implicit QL method (EISPACK ``tql1``), into ``d`` (unordered); ``e`` is destroyed.
    False if an eigenvalue needed more than 60 iterations. Entries must be far from overflow
    when squared (scale the matrix first; :func:`workspace` scales it to a largest entry of 1).

    For the 6x6 matrices of cond(H) this is about twice as fast as ``np.linalg.eigvalsh``
    inside a kernel (LAPACK's call and workspace cost more than the arithmetic)."""
    n = d.shape[0]
    for i in range(1, n):
        e[i - 1] = e[i]
    e[n - 1] = 0.0
    for low in range(n):
        iterations = 0
        while True:
            m = low
            while m < n - 1 and abs(e[m]) > 2.220446049250313e-16 * (abs(d[m]) + abs(d[m + 1])):
                m += 1
            if m == low:
                break
            iterations += 1
            if iterations > 60:
                return False
            g = (d[low + 1] - d[low]) / (2.0 * e[low])
            r = math.sqrt(g * g + 1.0)
            g = d[m] - d[low] + e[low] / (g + math.copysign(r, g))
            s = c = 1.0
            p = 0.0
            i = m - 1
            deflated = False
            while i >= low:
                f = s * e[i]
                b = c * e[i]
                r = math.sqrt(f * f + g * g)  # no hypot: the caller scales T to O(1)
                e[i + 1] = r
                if r == 0.0:  # underflow: deflate and restart this eigenvalue
                    d[i + 1] -= p
                    e[m] = 0.0
                    deflated = True
                    break
                s = f / r
                c = g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                i -= 1
            if not deflated:
                d[low] -= p
                e[low] = g
                e[m] = 0.0
    return True


@kernel
def workspace(
    pp: np.ndarray, lengths: np.ndarray, H: np.ndarray, R: np.ndarray, out: np.ndarray
) -> float:
    """Stroke margins ``out[0:6]``, base cone angles ``out[6:12]``, top cone angles
    ``out[12:18]`` [m, rad]; returns cond(H) with the moment rows divided by ``radius_m``
    (``sqrt`` of the eigenvalue ratio of ``Hs Hs^T``), nan if H is not finite."""
    l_min, l_max = pp[PP_LMIN], pp[PP_LMAX]
    nx, ny, nz = pp[PP_NORMAL], pp[PP_NORMAL + 1], pp[PP_NORMAL + 2]
    zx, zy, zz = R[0, 2], R[1, 2], R[2, 2]  # platform normal R e_z
    finite = True
    for k in range(6):
        length = lengths[k]
        out[k] = min(length - l_min, l_max - length)
        sx, sy, sz = H[0, k], H[1, k], H[2, k]
        cb = max(-1.0, min(1.0, sx * nx + sy * ny + sz * nz))
        ct = max(-1.0, min(1.0, sx * zx + sy * zy + sz * zz))
        out[6 + k] = math.acos(cb)
        out[12 + k] = math.acos(ct)
        for j in range(6):
            if not math.isfinite(H[j, k]):
                finite = False
    if not finite or not (lengths.min() > 0.0):
        return math.nan
    inv_r = 1.0 / pp[PP_RADIUS]
    gram = np.empty((6, 6))  # Hs Hs^T, Hs = H with its moment rows / radius_m (loops: BLAS
    for i in range(6):  # costs more than the product at 6x6)
        fi = 1.0 if i < 3 else inv_r
        for j in range(i, 6):
            acc = 0.0
            for k in range(6):
                acc += H[i, k] * H[j, k]
            acc *= fi * (1.0 if j < 3 else inv_r)
            gram[i, j] = acc
            gram[j, i] = acc
    big = 0.0
    for i in range(6):
        big = max(big, gram[i, i])  # the largest entry of a Gram matrix is on its diagonal
    if big > 0.0:
        gram *= 1.0 / big  # the ratio is scale-free; entries O(1) for the QL iteration
    d = np.empty(6)
    e = np.empty(6)
    sym_tridiagonal(gram, d, e)
    if tridiagonal_eigenvalues(d, e):
        lo, hi = d.min(), d.max()
        if lo > 1e-20 * hi:
            return math.sqrt(hi / lo)
    # (nearly) singular: squaring lost s_min, take the singular values themselves
    hs = H.copy()
    hs[3:] *= inv_r
    sv = np.linalg.svd(hs)[1]
    return sv[0] / sv[5] if sv[5] > 0.0 else math.inf


@kernel
def leg_velocities(H: np.ndarray, t: np.ndarray, out: np.ndarray) -> None:
    """``out`` (6,) = ``H^T t`` [m/s]."""
    for k in range(6):
        s = 0.0
        for j in range(6):
            s += H[j, k] * t[j]
        out[k] = s


# --------------------------------------------------------------------------------------------
# Grasps (PHYSICS.md sections 1-2)
# --------------------------------------------------------------------------------------------
@kernel
def grasp_points(gr: np.ndarray, R: np.ndarray, r: np.ndarray) -> None:
    """``r[i] = R r_i_b`` (N, 3) for the grasps ``gr`` (N, GR_SIZE)."""
    for i in range(gr.shape[0]):
        for j in range(3):
            r[i, j] = R[j, 0] * gr[i, 0] + R[j, 1] * gr[i, 1] + R[j, 2] * gr[i, 2]


@kernel
def grasp_state(
    gr: np.ndarray,
    x: np.ndarray,
    p_i: np.ndarray,
    R_WP: np.ndarray,
    r_i: np.ndarray,
    t_i: np.ndarray,
) -> None:
    """Pose and twist of one grasp frame: ``r_i = R r_i_b``, ``p_i = p + r_i``,
    ``R_WP = R R_OG``, ``t_i = [v + w x r_i; w]`` (world)."""
    for j in range(3):
        s = 0.0
        for a in range(3):
            s += x[3 + 3 * j + a] * gr[GR_OFFSET + a]
        r_i[j] = s
        p_i[j] = x[j] + s
        for c in range(3):
            s = 0.0
            for a in range(3):
                s += x[3 + 3 * j + a] * gr[GR_ROT + 3 * a + c]
            R_WP[j, c] = s
    wx, wy, wz = x[15], x[16], x[17]
    t_i[0] = x[12] + (wy * r_i[2] - wz * r_i[1])
    t_i[1] = x[13] + (wz * r_i[0] - wx * r_i[2])
    t_i[2] = x[14] + (wx * r_i[1] - wy * r_i[0])
    t_i[3] = wx
    t_i[4] = wy
    t_i[5] = wz


@kernel
def grasp_map(r: np.ndarray, G: np.ndarray) -> None:
    """``G = [[I3, 0, ...], [[r_1]x, I3, ...]]`` (6, 6N) for grasp offsets ``r`` (N, 3)."""
    G[:, :] = 0.0
    for i in range(r.shape[0]):
        c = 6 * i
        for j in range(6):
            G[j, c + j] = 1.0
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        G[3, c + 1] = -z
        G[3, c + 2] = y
        G[4, c + 0] = z
        G[4, c + 2] = -x
        G[5, c + 0] = -y
        G[5, c + 1] = x


@kernel
def velocity_bias(r: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """``d/dt(G^T) xd`` (6N,): stacked ``[w x (w x r_i); 0] = [w (w.r) - |w|^2 r; 0]``."""
    wx, wy, wz = w[0], w[1], w[2]
    ww = wx * wx + wy * wy + wz * wz
    for i in range(r.shape[0]):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        rw = x * wx + y * wy + z * wz
        out[6 * i] = wx * rw - ww * x
        out[6 * i + 1] = wy * rw - ww * y
        out[6 * i + 2] = wz * rw - ww * z
        out[6 * i + 3] = 0.0
        out[6 * i + 4] = 0.0
        out[6 * i + 5] = 0.0


@kernel
def weighted_pinv(G: np.ndarray, length_scale_m: float, out: np.ndarray) -> None:
    """``out`` (6N, 6) = ``W^-1 G^T (G W^-1 G^T)^-1``, ``W = blkdiag(I3, I3 / l^2, ...)``."""
    n6 = G.shape[1]
    gw = np.empty((6, n6))
    l2 = length_scale_m * length_scale_m
    for c in range(n6):
        f = 1.0 if (c % 6) < 3 else l2
        for j in range(6):
            gw[j, c] = G[j, c] * f
    A = np.empty((6, 6))
    matmul_nt(gw, G, A)
    sol = np.linalg.solve(A, gw)
    out[:, :] = sol.T


@kernel
def internal_projector(G: np.ndarray, G_pinv: np.ndarray, out: np.ndarray) -> None:
    """``out`` (6N, 6N) = ``I - G_pinv G``."""
    matmul(G_pinv, G, out)
    for i in range(G.shape[1]):
        for j in range(G.shape[1]):
            out[i, j] = -out[i, j]
        out[i, i] += 1.0


# --------------------------------------------------------------------------------------------
# Object, coupling, integration (PHYSICS.md section 1)
# --------------------------------------------------------------------------------------------
@kernel
def object_terms(
    op: np.ndarray, R: np.ndarray, w: np.ndarray, g: np.ndarray, M: np.ndarray, n: np.ndarray
) -> None:
    """``M = blkdiag(m I3, R I_b R^T)`` (6, 6) and ``n = [-m g; w x (I_w w)]`` (6,)."""
    m = op[OP_MASS]
    M[:, :] = 0.0
    iw = np.empty((3, 3))
    rotated_inertia(R, op[OP_INERTIA : OP_INERTIA + 9].reshape(3, 3), iw)
    for j in range(3):
        M[j, j] = m
        for c in range(3):
            M[3 + j, 3 + c] = iw[j, c]
    ix = iw[0, 0] * w[0] + iw[0, 1] * w[1] + iw[0, 2] * w[2]
    iy = iw[1, 0] * w[0] + iw[1, 1] * w[1] + iw[1, 2] * w[2]
    iz = iw[2, 0] * w[0] + iw[2, 1] * w[1] + iw[2, 2] * w[2]
    n[0] = -m * g[0]
    n[1] = -m * g[1]
    n[2] = -m * g[2]
    n[3] = w[1] * iz - w[2] * iy
    n[4] = w[2] * ix - w[0] * iz
    n[5] = w[0] * iy - w[1] * ix


@kernel
def platform_contribution(
    J: np.ndarray, eta: np.ndarray, H: np.ndarray, F: np.ndarray, gdot: np.ndarray, bias: np.ndarray
) -> None:
    """Bias wrench ``b_i = H_i F_i - eta_i - J_i gdot_i`` (6,) with ``gdot_i`` the grasp's block
    of :func:`velocity_bias` (the apparent inertia is ``Lambda_i = J_i`` itself)."""
    for j in range(6):
        s = 0.0
        for k in range(6):
            s += H[j, k] * F[k]
        jg = 0.0
        for k in range(6):
            jg += J[j, k] * gdot[k]
        bias[j] = s - eta[j] - jg


@kernel
def grasp_block_sum(
    r: np.ndarray, Lam: np.ndarray, bias: np.ndarray, A: np.ndarray, c: np.ndarray
) -> None:
    """``A += sum G_i Lambda_i G_i^T`` (6, 6) and ``c += sum G_i b_i`` (6,),
    ``G_i = [[I3, 0], [[r_i]x, I3]]``."""
    Gi = np.zeros((6, 6))
    T = np.empty((6, 6))
    for j in range(6):
        Gi[j, j] = 1.0
    for i in range(r.shape[0]):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        Gi[3, 1] = -z
        Gi[3, 2] = y
        Gi[4, 0] = z
        Gi[4, 2] = -x
        Gi[5, 0] = -y
        Gi[5, 1] = x
        # T = G_i Lambda_i, A += T G_i^T, c += G_i b_i (loops: cheaper than BLAS at 6x6)
        for j in range(6):
            for k in range(6):
                acc = 0.0
                for a in range(6):
                    acc += Gi[j, a] * Lam[i, a, k]
                T[j, k] = acc
        for j in range(6):
            for k in range(6):
                acc = 0.0
                for a in range(6):
                    acc += T[j, a] * Gi[k, a]
                A[j, k] += acc
            acc = 0.0
            for a in range(6):
                acc += Gi[j, a] * bias[i, a]
            c[j] += acc


@kernel
def solve_object_acceleration(
    op: np.ndarray,
    g: np.ndarray,
    R: np.ndarray,
    w: np.ndarray,
    r: np.ndarray,
    Lam: np.ndarray,
    bias: np.ndarray,
    xdd: np.ndarray,
) -> bool:
    """``(M + sum G_i Lambda_i G_i^T) xdd = sum G_i b_i - n`` by Cholesky; False (xdd
    untouched) if the combined inertia is not positive definite."""
    A = np.empty((6, 6))
    n = np.empty(6)
    object_terms(op, R, w, g, A, n)
    c = -n
    grasp_block_sum(r, Lam, bias, A, c)
    try:
        L = np.linalg.cholesky(A)
    except Exception:
        return False
    cholesky_solve(L, c, xdd)
    return True


@kernel
def cholesky_solve(L: np.ndarray, c: np.ndarray, out: np.ndarray) -> None:
    """``out`` with ``L L^T out = c`` for the lower-triangular Cholesky factor ``L``: forward,
    then back substitution (numba has no triangular solve)."""
    n = L.shape[0]
    y = np.empty(n)
    for i in range(n):
        s = c[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@kernel
def contact_wrenches(
    r: np.ndarray, Lam: np.ndarray, bias: np.ndarray, xdd: np.ndarray, F_e: np.ndarray
) -> None:
    """``F_e,i = b_i - Lambda_i G_i^T xdd`` (6N,), ``G_i^T xdd = [a + alpha x r_i; alpha]``."""
    a0, a1, a2, b0, b1, b2 = xdd[0], xdd[1], xdd[2], xdd[3], xdd[4], xdd[5]
    td = np.empty(6)
    for i in range(r.shape[0]):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        td[0] = a0 + (b1 * z - b2 * y)
        td[1] = a1 + (b2 * x - b0 * z)
        td[2] = a2 + (b0 * y - b1 * x)
        td[3] = b0
        td[4] = b1
        td[5] = b2
        for j in range(6):
            s = 0.0
            for k in range(6):
                s += Lam[i, j, k] * td[k]
            F_e[6 * i + j] = bias[i, j] - s


@kernel
def integrate(x: np.ndarray, xdd: np.ndarray, dt: float, out: np.ndarray) -> None:
    """Semi-implicit Euler on SO(3): ``v += dt a``, ``p += dt v``, ``w += dt w_dot``,
    ``R = exp(dt [w]x) R`` (``out`` may not alias ``x``)."""
    for j in range(3):
        out[12 + j] = x[12 + j] + dt * xdd[j]
        out[15 + j] = x[15 + j] + dt * xdd[3 + j]
        out[j] = x[j] + dt * out[12 + j]
    E = np.empty((3, 3))
    exp_so3(dt * out[15], dt * out[16], dt * out[17], E)
    for i in range(3):
        for j in range(3):
            out[3 + 3 * i + j] = E[i, 0] * x[3 + j] + E[i, 1] * x[6 + j] + E[i, 2] * x[9 + j]


# --------------------------------------------------------------------------------------------
# One platform's share of a step, one object step, the whole plant step
# --------------------------------------------------------------------------------------------
#: Offsets in a platform's work buffer (:func:`platform_step`).
PW_H = 0  # (6, 6) force map
PW_LEN = 36  # (6,) leg lengths
PW_RHO = 42  # (6, 3) rho_k
PW_J = 60  # (6, 6) apparent inertia Lambda_i = J_i
PW_ETA = 96  # (6,) eta_i
PW_BIAS = 102  # (6,) bias wrench b_i
PW_LDOT = 108  # (6,) leg velocities
PW_WS = 114  # (18,) stroke margins, base cones, top cones
PW_COND = 132  # cond(H)
PW_P = 133  # (3,) grasp point p_i
PW_R = 136  # (3, 3) R_WP
PW_RI = 145  # (3,) r_i
PW_T = 148  # (6,) twist t_i
PW_SIZE = 154


@kernel
def platform_step(
    pp: np.ndarray, gr: np.ndarray, x: np.ndarray, F: np.ndarray, work: np.ndarray
) -> None:
    """One platform for object state ``x`` and applied leg forces ``F`` (6,): grasp pose and
    twist, IK, dynamics, contribution, leg velocities and workspace into ``work`` (PW_SIZE,)."""
    H = work[PW_H : PW_H + 36].reshape(6, 6)
    lengths = work[PW_LEN : PW_LEN + 6]
    rho = work[PW_RHO : PW_RHO + 18].reshape(6, 3)
    J = work[PW_J : PW_J + 36].reshape(6, 6)
    eta = work[PW_ETA : PW_ETA + 6]
    R_WP = work[PW_R : PW_R + 9].reshape(3, 3)
    r_i = work[PW_RI : PW_RI + 3]
    t_i = work[PW_T : PW_T + 6]
    grasp_state(gr, x, work[PW_P : PW_P + 3], R_WP, r_i, t_i)
    inverse_kinematics(pp, work[PW_P : PW_P + 3], R_WP, H, lengths, rho)
    platform_dynamics(pp, lengths, H, rho, R_WP, t_i, J, eta)
    gdot = np.empty(6)
    velocity_bias(r_i.reshape(1, 3), x[15:18], gdot)
    platform_contribution(J, eta, H, F, gdot, work[PW_BIAS : PW_BIAS + 6])
    leg_velocities(H, t_i, work[PW_LDOT : PW_LDOT + 6])
    work[PW_COND] = workspace(pp, lengths, H, R_WP, work[PW_WS : PW_WS + 18])


@kernel
def object_step(
    op: np.ndarray,
    gr: np.ndarray,
    g: np.ndarray,
    x: np.ndarray,
    Lam: np.ndarray,
    bias: np.ndarray,
    dt: float,
    xdd: np.ndarray,
    F_e: np.ndarray,
    x_next: np.ndarray,
) -> bool:
    """Object acceleration, contact wrenches and (``dt > 0``) the next state from the N
    contributions ``Lam`` (N, 6, 6), ``bias`` (N, 6); False if the combined inertia is not
    positive definite."""
    r = np.empty((gr.shape[0], 3))
    R = x[3:12].reshape(3, 3)
    grasp_points(gr, R, r)
    if not solve_object_acceleration(op, g, R, x[15:18], r, Lam, bias, xdd):
        return False
    contact_wrenches(r, Lam, bias, xdd, F_e)
    if dt > 0.0:
        integrate(x, xdd, dt, x_next)
    return True


@kernel
def plant_step(
    pp: np.ndarray,
    gr: np.ndarray,
    op: np.ndarray,
    g: np.ndarray,
    x: np.ndarray,
    F: np.ndarray,
    dt: float,
    work: np.ndarray,
    xdd: np.ndarray,
    F_e: np.ndarray,
    x_next: np.ndarray,
) -> bool:
    """The whole plant step: :func:`platform_step` for every platform (``pp`` (N, PP_SIZE),
    ``gr`` (N, GR_SIZE), ``F`` (N, 6), ``work`` (N, PW_SIZE)), then :func:`object_step`
    (``dt = 0``: accelerations and wrenches only)."""
    n = pp.shape[0]
    Lam = np.empty((n, 6, 6))
    bias = np.empty((n, 6))
    for i in range(n):
        platform_step(pp[i], gr[i], x, F[i], work[i])
        Lam[i] = work[i, PW_J : PW_J + 36].reshape(6, 6)
        bias[i] = work[i, PW_BIAS : PW_BIAS + 6]
    return object_step(op, gr, g, x, Lam, bias, dt, xdd, F_e, x_next)


@kernel
def object_force_map(r: np.ndarray, H: np.ndarray, B: np.ndarray) -> None:
    """``B = G blkdiag(H_1, ..., H_N)`` (6, 6N): ``B_i = [[H_f], [[r_i]x H_f + H_t]]``."""
    for i in range(r.shape[0]):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        for k in range(6):
            f0, f1, f2 = H[i, 0, k], H[i, 1, k], H[i, 2, k]
            c = 6 * i + k
            B[0, c] = f0
            B[1, c] = f1
            B[2, c] = f2
            B[3, c] = H[i, 3, k] + (y * f2 - z * f1)
            B[4, c] = H[i, 4, k] + (z * f0 - x * f2)
            B[5, c] = H[i, 5, k] + (x * f1 - y * f0)


@kernel
def add_grasp_wrenches(F: np.ndarray, R_WG: np.ndarray, e_G: np.ndarray, out: np.ndarray) -> None:
    """``out = F + blkdiag(R_WG_1, R_WG_1, ..., R_WG_N, R_WG_N) e_G``: wrenches ``e_G`` (N, 6)
    given in the grasp frames (``[f; tau]``), added to the world wrenches ``F`` (6N,)."""
    for i in range(R_WG.shape[0]):
        for b in range(2):
            for j in range(3):
                out[6 * i + 3 * b + j] = F[6 * i + 3 * b + j] + (
                    R_WG[i, j, 0] * e_G[i, 3 * b]
                    + R_WG[i, j, 1] * e_G[i, 3 * b + 1]
                    + R_WG[i, j, 2] * e_G[i, 3 * b + 2]
                )


# --------------------------------------------------------------------------------------------
# desired path (PHYSICS.md section 4)
# --------------------------------------------------------------------------------------------
@kernel
def path_sample(
    offset: np.ndarray,
    amp: np.ndarray,
    omega: np.ndarray,
    phase: np.ndarray,
    amp_omega: np.ndarray,
    amp_omega2: np.ndarray,
    t: float,
    out: np.ndarray,
) -> None:
    """The multisine path at ``t`` as ``[p, v, a, R row-major, w, w_dot]`` (DS_SIZE,).

    Axis ``i`` (x, y, z, alpha, beta, gamma) is ``offset_i + sum_j amp_ij sin(omega_ij t +
    phase_ij)`` with exact derivatives (``amp_omega = amp omega``, ``amp_omega2 = amp
    omega^2``); ``R = Rz(alpha) Ry(beta) Rx(gamma)``,
    ``w = T [gamma_dot, beta_dot, alpha_dot]``, ``w_dot = T [gamma_ddot, ...] + T_dot [...]``
    with ``T = [[ca cb, -sa, 0], [sa cb, ca, 0], [-sb, 0, 1]]``.
    """
    q = np.empty(6)
    qd = np.empty(6)
    qdd = np.empty(6)
    for i in range(6):
        x = 0.0
        dx = 0.0
        ddx = 0.0
        for j in range(amp.shape[1]):
            a = omega[i, j] * t + phase[i, j]
            s = math.sin(a)
            x += amp[i, j] * s
            dx += amp_omega[i, j] * math.cos(a)
            ddx += amp_omega2[i, j] * s
        q[i] = offset[i] + x
        qd[i] = dx
        qdd[i] = -ddx
    for j in range(3):
        out[j] = q[j]
        out[3 + j] = qd[j]
        out[6 + j] = qdd[j]
    alpha, beta, gamma = q[3], q[4], q[5]
    ad, bd, gd = qd[3], qd[4], qd[5]
    add, bdd, gdd = qdd[3], qdd[4], qdd[5]
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    cg, sg = math.cos(gamma), math.sin(gamma)
    out[9] = ca * cb
    out[10] = ca * sb * sg - sa * cg
    out[11] = ca * sb * cg + sa * sg
    out[12] = sa * cb
    out[13] = sa * sb * sg + ca * cg
    out[14] = sa * sb * cg - ca * sg
    out[15] = -sb
    out[16] = cb * sg
    out[17] = cb * cg
    out[18] = ca * cb * gd - sa * bd
    out[19] = sa * cb * gd + ca * bd
    out[20] = -sb * gd + ad
    out[21] = ca * cb * gdd - sa * bdd + (-sa * cb * ad - ca * sb * bd) * gd - ca * ad * bd
    out[22] = sa * cb * gdd + ca * bdd + (ca * cb * ad - sa * sb * bd) * gd - sa * ad * bd
    out[23] = -sb * gdd + add - cb * bd * gd
