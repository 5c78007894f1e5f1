"""The controllers' model of N grasped Stewart platforms, vectorised over the platforms.

Private to the control core. Same physics and formulas as the model's
``inverse_kinematics`` and ``platform_dynamics`` (PHYSICS.md section 5; see
``coop_stewart_sim.model.platform``), evaluated for all N platforms with one numpy call per
quantity instead of N (a few dozen calls per step instead of a few dozen per platform), and
returning what the control laws need: the force maps ``H_i`` and the platform wrenches
``J_i t_dot_i + eta_i`` for a desired grasp acceleration, without forming ``J_i``.

The results equal the model's to round-off; ``tests/unit/test_laws.py`` checks the two against
each other on random poses and twists, so a change of the model shows up there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesv as _dgesv

FloatArray = NDArray[np.float64]


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product over the last axis of broadcastable (..., 3) arrays (no ``np.cross``)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


#: Row-major positions, inside one grasp's (6, 6) block of G, of the skew entries of [r]x
#: (rows 3..5, columns 0..2), the component of r each one takes and its sign.
_SKEW_ROW = np.array([3, 3, 4, 4, 5, 5])
_SKEW_COL = np.array([1, 2, 0, 2, 0, 1])
_SKEW_COMPONENT = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


class PlatformBatch:
    """Constants of N grasped platforms, stacked, and the per-step grasp geometry, kinematics
    and dynamics (the inputs are trusted: float64, right shapes, finite)."""

    def __init__(self, platforms: Sequence[GraspedPlatform], length_scale_m: float) -> None:
        models = [gp.model for gp in platforms]
        n = len(platforms)
        self.n = n
        self.length_scale_m = length_scale_m
        # grasp map template, flat positions of the [r_i]x entries, W^-1 diagonal, identity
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
        self.joints_P = np.array([m.platform_joints_P for m in models])  # (N, 6, 3)
        self.base_W = np.array([m.base_joints_W for m in models])  # (N, 6, 3)
        self.gravity = np.array([m.gravity_W for m in models])  # (N, 3)

        def col(values: list[float]) -> FloatArray:
            return np.array(values, dtype=np.float64)[:, None]  # (N, 1), broadcasts over legs

        m2 = [m.rod_mass for m in models]
        m1e1 = [m.cylinder_mass * m.cylinder_com_offset for m in models]
        m2e2 = [r * m.rod_com_offset for r, m in zip(m2, models, strict=True)]
        # leg constants: mu - m2 = (b1 + b2/l)/l, kappa - m2 = b3/l
        self.m2 = col(m2)
        self.m2e2 = col(m2e2)
        self.b1 = col([-2.0 * x for x in m2e2])
        self.b2 = col(
            [
                a * m.cylinder_com_offset
                + m.cylinder_inertia
                + m.rod_inertia
                + e * m.rod_com_offset
                for a, e, m in zip(m1e1, m2e2, models, strict=True)
            ]
        )
        self.b3 = col([a - e for a, e in zip(m1e1, m2e2, strict=True)])
        # platform body: mass, CoM and inertia about the reference point o (parallel axes)
        self.mass = np.array([m.mass for m in models])  # (N,)
        self.com_P = np.array([m.com_P for m in models])  # (N, 3)
        self.inertia_ref_P = np.array(
            [
                m.inertia_com_P
                + m.mass * (float(m.com_P @ m.com_P) * np.eye(3) - np.outer(m.com_P, m.com_P))
                for m in models
            ]
        )  # (N, 3, 3)
        radius_sq = np.einsum("nkj,nkj->nk", self.joints_P, self.joints_P)  # |rho_k|^2
        self.ones_rsq = np.stack((np.ones_like(radius_sq), radius_sq), axis=2)  # (N, 6, 2)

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
        gw = G * self.w_inv  # G W^-1
        _, _, x, info = _dgesv(gw @ G.T, gw)
        if info != 0:  # pragma: no cover - G W^-1 G^T is SPD for every grasp map
            raise np.linalg.LinAlgError("Singular matrix")
        out: FloatArray = x.T
        return out

    def projector(self, G: FloatArray, G_pinv: FloatArray) -> FloatArray:
        """``P = I - G_W^+ G`` (6N, 6N)."""
        out: FloatArray = self.eye - G_pinv @ G
        return out

    @staticmethod
    def grasp_accelerations(state: ObjectState, r_W: FloatArray, xdd: FloatArray) -> FloatArray:
        """``t_dot_i = [a + alpha x r_i + w x (w x r_i); alpha]`` (N, 6): ``G^T xdd + gdot``."""
        w = state.w_W
        a, alpha = xdd[:3], xdd[3:]
        cen = w * (r_W @ w)[:, None] - float(w @ w) * r_W  # w x (w x r)
        lin = a + _cross(alpha, r_W) + cen
        return np.concatenate((lin, np.broadcast_to(alpha, lin.shape)), axis=1)

    def kinematics(
        self, state: ObjectState, r_W: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Inverse kinematics of every platform at the grasp for the object ``state``.

        Returns ``(R_WP (N,3,3), rho (N,6,3), unit (N,6,3), lengths (N,6), H (N,6,6))``.
        """
        R_WP = np.matmul(state.R_WO, self.R_OG)
        rho = np.matmul(self.joints_P, R_WP.transpose(0, 2, 1))
        legs = rho + ((state.p_W + r_W)[:, None, :] - self.base_W)
        lengths = np.sqrt((legs * legs).sum(axis=2))
        unit = legs / lengths[:, :, None]
        H_T = np.concatenate((unit, _cross(rho, unit)), axis=2)  # one row per leg
        return R_WP, rho, unit, lengths, H_T.transpose(0, 2, 1)

    def wrenches(
        self,
        state: ObjectState,
        r_W: FloatArray,
        kin: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
        t_dot: FloatArray,
    ) -> FloatArray:
        """``J_i t_dot_i + eta_i`` (N, 6) at the grasp twists ``[v + w x r_i; w]``.

        ``kin`` is :meth:`kinematics` at ``state``; ``t_dot`` (N, 6) the grasp accelerations.
        Term by term the formulas of ``platform_dynamics`` (body plus six massive legs).
        """
        R_WP, rho, s, lengths, H = kin
        w = state.w_W
        wx, wy, wz = w.tolist()
        ww = wx * wx + wy * wy + wz * wz
        v = state.v_W + _cross(w, r_W)  # (N, 3) grasp point velocities
        g = self.gravity
        tw = np.concatenate((v, np.broadcast_to(w, v.shape)), axis=1)  # (N, 6)

        inv_l = 1.0 / lengths
        inv_l2 = inv_l * inv_l
        l_dot = np.matmul(tw[:, None, :], H)[:, 0, :]  # H^T t, (N, 6)
        w_hat_T = np.array([[0.0, wz, -wy], [-wz, 0.0, wx], [wy, -wx, 0.0]])
        v_a = rho @ w_hat_T + v[:, None, :]  # v + w x rho
        perp_sq = (v_a * v_a).sum(axis=2) - l_dot * l_dot
        sw = s @ w
        sg = np.matmul(s, g[:, :, None])[:, :, 0]
        rw = rho @ w
        s_cen = sw * rw - ww * (s * rho).sum(axis=2)  # s . (w x (w x rho))
        mu_m2 = (self.b1 + self.b2 * inv_l) * inv_l
        mu = mu_m2 + self.m2
        kappa_m2 = self.b3 * inv_l
        c_va = -(self.b1 + 2.0 * self.b2 * inv_l) * l_dot * inv_l2
        a_s = self.m2e2 * perp_sq * inv_l2 + kappa_m2 * sg - mu_m2 * s_cen - c_va * l_dot
        weights = np.stack((mu, c_va, kappa_m2 + self.m2, mu * rw, c_va * rw), axis=1)
        sums_rho = np.matmul(weights, rho)  # (N, 5, 3)
        h_mu, h_c, h_k, s_mu_w, s_c_w = (sums_rho[:, j] for j in range(5))
        sums = np.matmul(weights[:, :3], self.ones_rsq)  # (N, 3, 2)
        mu_sum, mu_rsq = sums[:, 0, 0:1], sums[:, 0, 1:2]
        c_sum, c_rsq = sums[:, 1, 0:1], sums[:, 1, 1:2]
        kappa_sum = sums[:, 2, 0:1]

        m = self.mass[:, None]
        c = np.matmul(R_WP, self.com_P[:, :, None])[:, :, 0]  # (N, 3) body CoM offset
        i_ref = np.matmul(np.matmul(R_WP, self.inertia_ref_P), R_WP.transpose(0, 2, 1))
        wc = c @ w
        cc = (c * c).sum(axis=1)
        # I_c w - S_mu w, with I_c w = I_ref w - m (|c|^2 w - c (c.w))
        i_w = (i_ref @ w) - m * (cc[:, None] * w - c * wc[:, None]) - s_mu_w
        f = m * c + h_mu
        wf = f @ w
        force = wf[:, None] * w - ww * f + _cross(w, h_c) + c_sum * v - (m + kappa_sum) * g
        torque = (
            _cross(w, i_w)
            + c_rsq * w
            - s_c_w
            + _cross(h_c, v)
            - _cross(h_k, g)
            + m * (wc[:, None] * _cross(c, w) - _cross(c, g))
        )
        eta = np.matmul(H, a_s[:, :, None])[:, :, 0] + np.concatenate((force, torque), axis=1)

        # J t_dot = block t_dot - H (mu_m2 * H^T t_dot), block = body plus point masses mu_k
        a, alpha = t_dot[:, :3], t_dot[:, 3:]
        mt = m + mu_sum
        ht = np.matmul(t_dot[:, None, :], H)[:, 0, :]  # H^T t_dot
        rho_alpha = np.matmul(rho, alpha[:, :, None])[:, :, 0]  # (N, 6)
        inertia_alpha = (
            np.matmul(i_ref, alpha[:, :, None])[:, :, 0]
            - np.matmul((mu * rho_alpha)[:, None, :], rho)[:, 0, :]
            + mu_rsq * alpha
        )
        block = np.concatenate((mt * a + _cross(alpha, f), _cross(f, a) + inertia_alpha), axis=1)
        J_t = block - np.matmul(H, (mu_m2 * ht)[:, :, None])[:, :, 0]
        out: FloatArray = J_t + eta
        return out
