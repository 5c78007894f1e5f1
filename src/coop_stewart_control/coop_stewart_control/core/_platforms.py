"""The controllers' model of N grasped Stewart platforms, vectorised over the platforms.

Private to the control core. Same physics as the model's grasp map (``coop_stewart_sim.model.
grasp``), ``inverse_kinematics`` and ``platform_dynamics`` (PHYSICS.md sections 2 and 5), with
differences that only change round-off:

* the per-leg quantities of all N platforms (6N legs) are flat arrays, one numpy call each,
  where the model makes a few dozen small numpy calls per platform; the per-platform sums
  (body, totals) are scalar arithmetic;
* the control laws need the platform wrench ``J_i t_dot_i + eta_i`` for one grasp acceleration,
  so :meth:`PlatformBatch.wrenches` applies ``J_i`` to ``t_dot_i`` without forming it;
* terms that cancel exactly are left out (the body's ``m (w.c) (w x c)`` in ``w x I_c w``
  against ``m (w.c) (c x w)``), and ``|v + w x rho|^2 = |v|^2 + 2 rho.(v x w) + |w|^2 |rho|^2
  - (w.rho)^2``.

``tests/unit/test_laws.py`` checks the results against the model's functions on random poses,
twists and platforms, so a change of the model shows up there.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesv as _dgesv

FloatArray = NDArray[np.float64]

_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])
_ONES3 = np.ones(3)

#: Positions in one grasp's (6, 6) block of G of the entries of [r]x (rows 3..5, columns
#: 0..2), the component of r each one takes and its sign.
_SKEW_ROW = np.array([3, 3, 4, 4, 5, 5])
_SKEW_COL = np.array([1, 2, 0, 2, 0, 1])
_SKEW_COMPONENT = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product over the last axis of two arrays of the same (..., 3) shape."""
    out: FloatArray = a.take(_I1, axis=-1) * b.take(_I2, axis=-1) - a.take(_I2, axis=-1) * b.take(
        _I1, axis=-1
    )
    return out


class Kinematics(NamedTuple):
    """:meth:`PlatformBatch.kinematics` of N platforms (world)."""

    R_WP: FloatArray  # (N, 3, 3) platform rotations
    s_rho: FloatArray  # (2, N, 6, 3): leg unit vectors s_k, then rho_k = R_WP p_k
    lengths: FloatArray  # (N, 6) leg lengths
    H: FloatArray  # (N, 6, 6) force maps, column k = [s_k; rho_k x s_k]

    @property
    def unit(self) -> FloatArray:
        """(N, 6, 3) leg unit vectors ``s_k``."""
        out: FloatArray = self.s_rho[0]
        return out

    @property
    def rho(self) -> FloatArray:
        """(N, 6, 3) ``rho_k = R_WP p_k``, reference point to platform joint k."""
        out: FloatArray = self.s_rho[1]
        return out


class PlatformBatch:
    """Constants of N grasped platforms, stacked, and the per-step grasp geometry, kinematics
    and dynamics (inputs are trusted: float64, right shapes, finite)."""

    def __init__(self, platforms: Sequence[GraspedPlatform], length_scale_m: float) -> None:
        models = [gp.model for gp in platforms]
        n = len(platforms)
        self.n = n
        self.length_scale_m = length_scale_m
        # ---- grasps: template of G, flat positions of the [r_i]x entries, W^-1, identity
        G0 = np.zeros((6, 6 * n))
        for i in range(n):
            G0[:, 6 * i : 6 * i + 6] = np.eye(6)
        self.G0 = G0
        flat = _SKEW_ROW * (6 * n) + _SKEW_COL
        self.skew_flat = (flat[None, :] + 6 * np.arange(n)[:, None]).reshape(-1)
        self.w_inv = np.tile(np.repeat([1.0, length_scale_m**2], 3), n)
        self.eye = np.eye(6 * n)
        self.grasp_O = np.array([gp.grasp_O for gp in platforms])  # (N, 3)
        self.R_OG = np.array([gp.R_OG for gp in platforms])  # (N, 3, 3)
        # ---- platforms
        self.joints_P = np.array([m.platform_joints_P for m in models])  # (N, 6, 3)
        self.base_W = np.array([m.base_joints_W for m in models])  # (N, 6, 3)
        gravity = np.array([m.gravity_W for m in models])  # (N, 3)

        def legs(values: list[float]) -> FloatArray:
            """One value per platform, repeated for its six legs: (6N,)."""
            return np.repeat(np.array(values, dtype=np.float64), 6)

        # leg constants: mu - m2 = (b1 + b2/l)/l, kappa - m2 = b3/l, gam = -(b1 + 2 b2/l) l_dot/l
        m2 = [m.rod_mass for m in models]
        m1e1 = [m.cylinder_mass * m.cylinder_com_offset for m in models]
        m2e2 = [r * m.rod_com_offset for r, m in zip(m2, models, strict=True)]
        b2 = [
            a * m.cylinder_com_offset + m.cylinder_inertia + m.rod_inertia + e * m.rod_com_offset
            for a, e, m in zip(m1e1, m2e2, models, strict=True)
        ]
        self.m2 = legs(m2)
        self.m2e2 = legs(m2e2)
        self.b1 = legs([-2.0 * e for e in m2e2])
        self.b2 = legs(b2)
        self.b3 = legs([a - e for a, e in zip(m1e1, m2e2, strict=True)])
        self.neg_b1 = -self.b1
        self.neg_2b2 = -2.0 * self.b2
        # body: CoM and inertia about the reference point o (parallel axes)
        self.com_P = np.array([m.com_P for m in models])[:, :, None]  # (N, 3, 1)
        self.inertia_ref_P = np.array(
            [
                m.inertia_com_P
                + m.mass * (float(m.com_P @ m.com_P) * np.eye(3) - np.outer(m.com_P, m.com_P))
                for m in models
            ]
        )  # (N, 3, 3)
        radius_sq = np.einsum("nkj,nkj->nk", self.joints_P, self.joints_P)  # |rho_k|^2
        self.ones_rsq = np.stack((np.ones_like(radius_sq), radius_sq), axis=2)  # (N, 6, 2)
        self.radius_sq = radius_sq.reshape(6 * n)
        # scalars of the per-platform sums
        self.gravity_list = [tuple(float(x) for x in g) for g in gravity]
        self.mass_list = [float(m.mass) for m in models]

    # ---- grasp geometry (as coop_stewart_sim.model.grasp) ----
    def grasp_points(self, R: FloatArray) -> FloatArray:
        """``r_i = R r_i_b`` (N, 3), world."""
        out: FloatArray = self.grasp_O @ R.T
        return out

    def grasp_map(self, r_W: FloatArray) -> FloatArray:
        """``G`` (6, 6N) for the grasp offsets ``r_W`` (N, 3)."""
        G = self.G0.copy()
        G.reshape(-1)[self.skew_flat] = (r_W[:, _SKEW_COMPONENT] * _SKEW_SIGN).reshape(-1)
        return G

    def weighted_pinv(self, G: FloatArray) -> FloatArray:
        """``G_W^+ = W^-1 G^T (G W^-1 G^T)^-1`` (6N, 6): one 6x6 LU solve."""
        gw = G if self.length_scale_m == 1.0 else G * self.w_inv  # G W^-1
        _, _, x, info = _dgesv(gw @ G.T, gw)
        if info != 0:  # pragma: no cover - G W^-1 G^T is SPD for every grasp map
            raise np.linalg.LinAlgError("Singular matrix")
        out: FloatArray = x.T
        return out

    def projector(self, G: FloatArray, G_pinv: FloatArray) -> FloatArray:
        """``P = I - G_W^+ G`` (6N, 6N)."""
        out: FloatArray = self.eye - G_pinv @ G
        return out

    # ---- platforms (as coop_stewart_sim.model.platform) ----
    def kinematics(self, state: ObjectState, r_W: FloatArray) -> Kinematics:
        """Inverse kinematics of every platform at its grasp ``r_W`` (N, 3) for ``state``."""
        n = self.n
        R_WP = np.matmul(state.R_WO, self.R_OG)
        s_rho = np.empty((2, n, 6, 3))
        unit, rho = s_rho[0], s_rho[1]
        np.matmul(self.joints_P, R_WP.transpose(0, 2, 1), out=rho)  # rho_k = R_WP p_k
        legs = rho + ((state.p_W + r_W)[:, None, :] - self.base_W)
        lengths = np.sqrt((legs * legs) @ _ONES3)
        np.divide(legs, lengths[:, :, None], out=unit)
        H = np.empty((n, 6, 6))
        H[:, :3] = unit.transpose(0, 2, 1)
        H[:, 3:] = _cross(rho, unit).transpose(0, 2, 1)
        return Kinematics(R_WP, s_rho, lengths, H)

    def wrenches(
        self, state: ObjectState, r_W: FloatArray, kin: Kinematics, xdd: FloatArray
    ) -> FloatArray:
        """``J_i t_dot_i + eta_i`` (N, 6) for the object acceleration ``xdd = [a; alpha]`` (6,).

        Grasp twists ``t_i = [v + w x r_i; w]``, grasp accelerations ``t_dot_i = G_i^T xdd +
        [w x (w x r_i); 0]``; ``kin`` is :meth:`kinematics` at ``state``. ``J t_dot + eta =
        H (a_s - (mu - m2) H^T t_dot) + body and point-mass terms``, the terms of
        ``platform_dynamics`` (body plus six legs). The per-leg part is vectorised over all 6N
        legs (flat arrays); the per-platform sums are scalar arithmetic.
        """
        n = self.n
        L = 6 * n
        R_WP, s_rho, lengths, H = kin
        s, rho = s_rho[0], s_rho[1]
        wx, wy, wz = state.w_W.tolist()
        vx, vy, vz = state.v_W.tolist()
        ax, ay, az, bx, by, bz = xdd.tolist()
        ww = wx * wx + wy * wy + wz * wz

        # ---- grasp points: velocity v_i, acceleration acc_i, u_i = v_i x w (scalars) ----
        twists: list[float] = []  # [v_i, w] for all i, then [acc_i, alpha] for all i
        columns: list[float] = []  # per platform, rows x, y, z of [w, alpha, u_i, -g_i]
        vel: list[tuple[float, ...]] = []
        vv: list[float] = []
        for i, (rx, ry, rz) in enumerate(r_W.tolist()):
            px = vx + (wy * rz - wz * ry)
            py = vy + (wz * rx - wx * rz)
            pz = vz + (wx * ry - wy * rx)
            wr = wx * rx + wy * ry + wz * rz
            qx = ax + (by * rz - bz * ry) + wx * wr - ww * rx
            qy = ay + (bz * rx - bx * rz) + wy * wr - ww * ry
            qz = az + (bx * ry - by * rx) + wz * wr - ww * rz
            gx, gy, gz = self.gravity_list[i]
            twists += (px, py, pz, wx, wy, wz)
            vel.append((px, py, pz, qx, qy, qz))
            columns += (
                wx, bx, py * wz - pz * wy, -gx,
                wy, by, pz * wx - px * wz, -gy,
                wz, bz, px * wy - py * wx, -gz,
            )  # fmt: skip
            vv.append(px * px + py * py + pz * pz)
        for _, _, _, qx, qy, qz in vel:
            twists += (qx, qy, qz, bx, by, bz)
        packed = np.array(twists + columns + [x for x in vv for _ in range(6)])
        t_rows = packed[: 12 * n].reshape(2, n, 1, 6)
        cols = packed[12 * n : 24 * n].reshape(n, 3, 4)
        vv_legs = packed[24 * n :]

        # ---- per leg, flat (6N,) ----
        lh = np.matmul(t_rows, H).reshape(2, L)  # H^T t, H^T t_dot
        l_dot, ht = lh[0], lh[1]
        # s_k, rho_k . [w, alpha, u, -g] as (4, 2, 6N): [column, s or rho, leg]
        dots = np.matmul(s_rho, cols).transpose(3, 0, 1, 2).reshape(4, 2, L)
        rw = dots[0, 1]
        inv_l = 1.0 / lengths.reshape(L)
        inv_l2 = inv_l * inv_l
        # l^2 |w_L|^2 = |v + w x rho|^2 - l_dot^2, |w x rho|^2 = |w|^2 |rho|^2 - (w.rho)^2
        perp_sq = vv_legs + 2.0 * dots[2, 1] + ww * self.radius_sq - rw * rw - l_dot * l_dot
        s_cen = dots[0, 0] * rw - ww * ((s * rho) @ _ONES3).reshape(L)  # s . (w x (w x rho))
        mu_m2 = (self.b1 + self.b2 * inv_l) * inv_l
        mu = mu_m2 + self.m2
        kappa_m2 = self.b3 * inv_l
        c_va = (self.neg_b1 + self.neg_2b2 * inv_l) * l_dot * inv_l2
        a_s = self.m2e2 * perp_sq * inv_l2 - kappa_m2 * dots[3, 0] - mu_m2 * s_cen - c_va * l_dot
        legs_sum = np.matmul(H, (a_s - mu_m2 * ht).reshape(n, 6, 1))
        weights = np.concatenate(
            (c_va, mu, kappa_m2 + self.m2, mu * rw, c_va * rw + mu * dots[1, 1])
        ).reshape(5, n, 6)
        # per platform: sum c rho, mu rho, kappa rho, S_mu w, S_c w + sum mu (rho.alpha) rho;
        # [sum c, mu, kappa] x [1, |rho|^2]
        h_all = np.matmul(weights.transpose(1, 0, 2), rho).tolist()
        sums_all = np.matmul(weights[:3].transpose(1, 0, 2), self.ones_rsq).tolist()

        # ---- body: CoM offset c = R c_P, [I_ref w, I_ref alpha] with I_ref = R I_P R^T ----
        body = np.matmul(R_WP, self.com_P)  # (N, 3, 1)
        i_ref = np.matmul(np.matmul(R_WP, self.inertia_ref_P), R_WP.transpose(0, 2, 1))
        i_wa = np.matmul(i_ref, cols[:, :, :2])  # (N, 3, 2)

        # ---- per platform: totals (scalars) ----
        out: list[float] = []
        for i, (h, sums, c, iwa, (px, py, pz, qx, qy, qz)) in enumerate(
            zip(h_all, sums_all, body.tolist(), i_wa.tolist(), vel, strict=True)
        ):
            (hcx, hcy, hcz), (hmx, hmy, hmz), (hkx, hky, hkz), (smx, smy, smz), (scx, scy, scz) = h
            (c_sum, c_rsq), (mu_sum, mu_rsq), (kappa_sum, _) = sums
            m = self.mass_list[i]
            gx, gy, gz = self.gravity_list[i]
            (cx,), (cy,), (cz,) = c
            iw, ia = (iwa[0][0], iwa[1][0], iwa[2][0]), (iwa[0][1], iwa[1][1], iwa[2][1])
            mcx, mcy, mcz = m * cx, m * cy, m * cz
            fx, fy, fz = mcx + hmx, mcy + hmy, mcz + hmz
            # q1 = w x f + h_c, q2 = I_ref w - S_mu w; the totals take w x q1, w x q2
            ax1 = wy * fz - wz * fy + hcx
            ay1 = wz * fx - wx * fz + hcy
            az1 = wx * fy - wy * fx + hcz
            ax2, ay2, az2 = iw[0] - smx, iw[1] - smy, iw[2] - smz
            mt, mg = m + mu_sum, m + kappa_sum
            kx, ky, kz = mcx + hkx, mcy + hky, mcz + hkz  # m c + h_kappa
            # force  = w x q1 + (sum c) v + (m + sum mu) acc - (m + sum kappa) g + alpha x f
            # torque = w x q2 + (sum c |rho|^2) w + (sum mu |rho|^2) alpha + h_c x v + f x acc
            #          - (m c + h_kappa) x g + I_ref alpha - (S_c w + sum mu (rho.alpha) rho)
            out += (
                wy * az1 - wz * ay1 + c_sum * px + mt * qx - mg * gx + (by * fz - bz * fy),
                wz * ax1 - wx * az1 + c_sum * py + mt * qy - mg * gy + (bz * fx - bx * fz),
                wx * ay1 - wy * ax1 + c_sum * pz + mt * qz - mg * gz + (bx * fy - by * fx),
                wy * az2 - wz * ay2 + c_rsq * wx + mu_rsq * bx + (hcy * pz - hcz * py)
                + (fy * qz - fz * qy) - (ky * gz - kz * gy) + ia[0] - scx,
                wz * ax2 - wx * az2 + c_rsq * wy + mu_rsq * by + (hcz * px - hcx * pz)
                + (fz * qx - fx * qz) - (kz * gx - kx * gz) + ia[1] - scy,
                wx * ay2 - wy * ax2 + c_rsq * wz + mu_rsq * bz + (hcx * py - hcy * px)
                + (fx * qy - fy * qx) - (kx * gy - ky * gx) + ia[2] - scz,
            )  # fmt: skip
        result: FloatArray = np.array(out).reshape(n, 6) + legs_sum.reshape(n, 6)
        return result
