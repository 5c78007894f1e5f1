"""The controllers' model of N grasped Stewart platforms, vectorised over the platforms.

Private to the control core. Same physics as the model's grasp map (``coop_stewart_sim.model.
grasp``), ``inverse_kinematics`` and ``platform_dynamics`` (PHYSICS.md sections 2 and 5), with
three differences that only change round-off:

* every quantity is computed for all N platforms (all 6N legs) with one numpy call, where the
  model makes one call per platform: the per-step cost is a few dozen small numpy calls, not a
  few dozen per platform;
* the control laws need the platform wrench ``J_i t_dot_i + eta_i`` for one grasp acceleration,
  so :meth:`PlatformBatch.wrenches` applies ``J_i`` to ``t_dot_i`` without forming it;
* terms that cancel exactly are left out (the body's ``m (w.c) (w x c)`` in ``w x I_c w``
  against ``m (w.c) (c x w)``).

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

#: ``(x @ _HAT_MAP).reshape(..., 3, 3)`` is ``hat(x)`` for rows ``x`` (3,).
_HAT_MAP = np.zeros((3, 9))
for _j, _k, _i, _sign in ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0), (1, 2, 0, -1.0),
                          (2, 0, 1, -1.0), (2, 1, 0, 1.0)):  # fmt: skip
    _HAT_MAP[_i, 3 * _j + _k] = _sign
#: ``(concat(a, b, c) @ _HAT_TRIPLE).reshape(..., 3, 9)`` is ``[hat(a) | hat(b) | hat(c)]``.
_HAT_TRIPLE = np.zeros((9, 27))
for _r in range(3):
    for _q in range(3):
        _HAT_TRIPLE[3 * _q : 3 * _q + 3, 9 * _r + 3 * _q : 9 * _r + 3 * _q + 3] = _HAT_MAP[
            :, 3 * _r : 3 * _r + 3
        ]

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
        self.gravity = gravity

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
        # body: mass, CoM, inertia about the reference point o (parallel axes)
        self.mass = np.array([m.mass for m in models])[:, None]  # (N, 1)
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
        self.mass_0mm = np.concatenate((np.zeros((n, 1)), self.mass, self.mass), axis=1)
        # per-step work arrays of wrenches() with -g_i in place: columns [w, alpha, v, acc, -g]
        # and one row [v, acc, -g] per platform
        self.columns = np.zeros((n, 3, 5))
        self.columns[:, :, 4] = -gravity
        self.row = np.zeros((n, 9))
        self.row[:, 6:] = -gravity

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
        ``platform_dynamics`` (body plus six legs). Per-leg quantities are flat (6N,) arrays.
        """
        n = self.n
        L = 6 * n
        R_WP, s_rho, lengths, H = kin
        s, rho = s_rho[0], s_rho[1]
        w, alpha = state.w_W, xdd[3:]
        wx, wy, wz = w.tolist()
        ax, ay, az, bx, by, bz = xdd.tolist()
        vx, vy, vz = state.v_W.tolist()
        ww = wx * wx + wy * wy + wz * wz
        # u @ maps[:, :3] = w x u; r @ maps[:, 3:6] = alpha x r + w (w.r) - |w|^2 r;
        # u @ maps[:, 6:] = alpha x u
        maps = np.array(
            [
                [0.0, wz, -wy, wx * wx - ww, bz + wx * wy, wx * wz - by, 0.0, bz, -by],
                [-wz, 0.0, wx, wy * wx - bz, wy * wy - ww, bx + wy * wz, -bz, 0.0, bx],
                [wy, -wx, 0.0, by + wz * wx, wz * wy - bx, wz * wz - ww, by, -bx, 0.0],
            ]
        )
        WT = maps[:, :3]
        # vectors of each platform as columns [w, alpha, v_i, acc_i, -g_i] (N, 3, 5) and as one
        # row [v_i, acc_i, -g_i] (N, 9); v_i, acc_i: velocity, acceleration of the grasp point
        cols, row = self.columns, self.row
        row[:, :6] = r_W @ maps[:, :6] + np.array([vx, vy, vz, ax, ay, az])
        cols[:, :, 0] = w
        cols[:, :, 1] = alpha
        cols[:, :, 2:4] = row[:, :6].reshape(n, 2, 3).transpose(0, 2, 1)
        v = row[:, :3]

        # ---- per leg, flat (6N,) ----
        # s_k, rho_k . [w, alpha, v, acc, -g] as (5, 2, 6N): [column, s or rho, leg]
        dots = np.matmul(s_rho, cols).transpose(3, 0, 1, 2).reshape(5, 2, L)
        moment_rows = H[:, 3:]  # (rho_k x s_k) components
        l_dot = dots[2, 0] + (w @ moment_rows).reshape(L)  # H^T t = s.v + (rho x s).w
        ht = dots[3, 0] + (alpha @ moment_rows).reshape(L)  # H^T t_dot
        inv_l = 1.0 / lengths.reshape(L)
        inv_l2 = inv_l * inv_l
        v_a = rho @ WT + v[:, None, :]  # v + w x rho_k
        perp_sq = ((v_a * v_a) @ _ONES3).reshape(L) - l_dot * l_dot  # l^2 |w_L|^2
        rw = dots[0, 1]
        s_cen = dots[0, 0] * rw - ww * ((s * rho) @ _ONES3).reshape(L)  # s . (w x (w x rho))
        mu_m2 = (self.b1 + self.b2 * inv_l) * inv_l
        mu = mu_m2 + self.m2
        kappa_m2 = self.b3 * inv_l
        c_va = (self.neg_b1 + self.neg_2b2 * inv_l) * l_dot * inv_l2
        a_s = self.m2e2 * perp_sq * inv_l2 - kappa_m2 * dots[4, 0] - mu_m2 * s_cen - c_va * l_dot
        legs_sum = np.matmul(H, (a_s - mu_m2 * ht).reshape(n, 6, 1)).reshape(n, 6)
        weights = (
            np.concatenate((c_va, mu, kappa_m2 + self.m2, mu * rw, c_va * rw + mu * dots[1, 1]))
            .reshape(5, n, 6)
            .transpose(1, 0, 2)
        )
        # sum c rho, mu rho, kappa rho, S_mu w, S_c w + sum mu (rho.alpha) rho
        h = np.matmul(weights, rho)
        sums = np.matmul(weights[:, :3], self.ones_rsq)  # [sum c, mu, kappa] x [1, |rho|^2]

        # ---- body and totals (N, 3) ----
        c = np.matmul(R_WP, self.com_P)[:, :, 0]
        i_ref = np.matmul(np.matmul(R_WP, self.inertia_ref_P), R_WP.transpose(0, 2, 1))
        i_wa = np.matmul(i_ref, cols[:, :, :2])  # [I_ref w, I_ref alpha]
        mc = self.mass * c
        f = mc + h[:, 1]
        # [w x (w x f + h_c), w x (I_ref w - S_mu w)]
        q = np.concatenate((f @ WT + h[:, 0], i_wa[:, :, 0] - h[:, 3]), axis=1)
        w_cross = (q.reshape(n, 2, 3) @ WT).reshape(n, 6)
        # [hat(h_c) | hat(f) | hat(m c + h_kappa)] [v; acc; -g]
        hats = (np.concatenate((h[:, 0], f, mc + h[:, 2]), axis=1) @ _HAT_TRIPLE).reshape(n, 3, 9)
        # force: c v + (m + mu) acc - (m + kappa) g + alpha x f (+ w_cross, legs_sum)
        force = np.matmul(cols[:, :, 2:], (sums[:, :, 0] + self.mass_0mm)[:, :, None])[:, :, 0]
        force += f @ maps[:, 6:]
        # torque: (sum c |rho|^2) w + (sum mu |rho|^2) alpha + h_c x v + f x acc
        # - (m c + h_kappa) x g + I_ref alpha - S_c w - sum mu (rho.alpha) rho (+ w_cross, ...)
        torque = np.matmul(cols[:, :, :2], sums[:, :2, 1:2])[:, :, 0]
        torque += np.matmul(hats, row[:, :, None])[:, :, 0] + i_wa[:, :, 1] - h[:, 4]
        out: FloatArray = w_cross + np.concatenate((force, torque), axis=1) + legs_sum
        return out
