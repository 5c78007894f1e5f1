"""The controllers' share of one lockstep step, split exactly as the processes split it.

Step k, after the object state k is known (DESIGN.md "Lockstep on sim time"):

* :class:`PositionController` first adapts ``theta_hat`` from the previous step's pair
  (regressor at state k-1 and acceleration k-1, object wrench ``G F_e`` measured at k-1), then
  computes the motion part of the leg forces for state k with the chosen law;
* :class:`InternalForceController` integrates the internal-force error from the contact wrenches
  measured at step k-1 (one sample of sensor delay) and computes the internal part
  ``H^-1 P (F_int_d - K_f y)``;
* :class:`Coordinator` sums both parts, applies the actuator limits and splits the result into
  one command per platform.

Each controller holds its own model of the (known) platforms and of the grasps; the object's
inertial parameters are what the position controller estimates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from coop_stewart_sim.model.grasp import (
    grasp_map,
    internal_projector,
    weighted_pinv,
)
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform
from coop_stewart_sim.model.platform import inverse_kinematics, platform_dynamics
from numpy.typing import ArrayLike, NDArray

from .adaptation import (
    AdaptationConfig,
    AdaptationState,
    _adaptation_step_filtered_unchecked,
    _adaptation_step_unchecked,
)
from .errors import ConfigError, ControlError, as_finite_array, as_finite_scalar
from .internal_force import (
    InternalForceConfig,
    InternalForceState,
    _internal_force_step_unchecked,
    _rotate_unchecked,
)
from .laws import (
    _distributed_law_unchecked,
    _object_wrench_unchecked,
    _paper_law_unchecked,
    _tracking_acceleration_unchecked,
)
from .limits import saturate_leg_forces
from .regressor import (
    _regressor_gravity_unchecked,
    _regressor_momentum_unchecked,
    _regressor_unchecked,
)
from .trajectory import MultisinePath, PathSample

__all__ = [
    "Coordinator",
    "CoordinatorOutput",
    "GraspGeometry",
    "InternalForceController",
    "InternalOutput",
    "Law",
    "PositionController",
    "PositionOutput",
    "grasp_geometry",
]

FloatArray = NDArray[np.float64]
Law = Literal["paper", "distributed", "paper_literal"]


@dataclass(frozen=True, eq=False)
class GraspGeometry:
    """Grasp map and its internal projector at one object pose (world)."""

    r_W: FloatArray  # (N,3)
    G: FloatArray  # (6,6N)
    G_pinv: FloatArray  # (6N,6) weighted inverse G_W^+
    P: FloatArray  # (6N,6N) internal projector I - G_W^+ G


def grasp_geometry(
    platforms: Sequence[GraspedPlatform], R_WO: FloatArray, length_scale_m: float
) -> GraspGeometry:
    r_W = np.stack([R_WO @ gp.grasp_O for gp in platforms])
    G = grasp_map(r_W)
    Gp = weighted_pinv(G, length_scale_m)
    return GraspGeometry(r_W=r_W, G=G, G_pinv=Gp, P=internal_projector(G, Gp))


# --------------------------------------------------------------------------------------------
# Per-step kernels (trusted inputs: the controllers check what enters from outside once)
# --------------------------------------------------------------------------------------------

#: Row-major positions, inside one grasp's (6, 6) block of G, of the skew entries of [r]x
#: (rows 3..5, columns 0..2), the component of r each takes and its sign.
_SKEW_POS = np.array([3 * 0 + 1, 3 * 0 + 2, 3 * 1 + 0, 3 * 1 + 2, 3 * 2 + 0, 3 * 2 + 1])
_SKEW_COMPONENT = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


class _Grasps:
    """Constant data of one controller's grasps and the per-step grasp geometry.

    Every kernel performs the same floating-point operations as the public functions of the
    model (:func:`grasp_map`, :func:`weighted_pinv`, :func:`internal_projector`,
    :func:`grasp_velocity_bias`, ``platform_state_at_grasp``), so the results are identical;
    only the validation and the rebuilding of constant arrays are left out.
    """

    def __init__(self, platforms: list[GraspedPlatform], length_scale_m: float) -> None:
        n = len(platforms)
        self.source = platforms
        self.n = n
        self.grasp_O = [gp.grasp_O for gp in platforms]
        self.R_OG = [gp.R_OG for gp in platforms]
        self.models = [gp.model for gp in platforms]
        G0 = np.zeros((6, 6 * n))
        for i in range(n):
            G0[:, 6 * i : 6 * i + 6] = np.eye(6)
        self.G0 = G0
        rows = 3 + _SKEW_POS // 3
        cols = _SKEW_POS % 3
        offsets = 6 * np.arange(n)
        self.skew_flat = (rows[None, :] * (6 * n) + cols[None, :] + offsets[:, None]).reshape(-1)
        self.w_inv = np.tile(np.repeat([1.0, length_scale_m**2], 3), n)  # diagonal of W^-1
        self.eye = np.eye(6 * n)

    def points(self, R: FloatArray) -> tuple[list[FloatArray], FloatArray]:
        """``r_i = R r_i_b`` as a list and stacked (N, 3)."""
        r_list = [R @ g for g in self.grasp_O]
        return r_list, np.array(r_list)

    def grasp_map(self, r_W: FloatArray) -> FloatArray:
        G = self.G0.copy()
        G.reshape(-1)[self.skew_flat] = (r_W[:, _SKEW_COMPONENT] * _SKEW_SIGN).reshape(-1)
        return G

    def weighted_pinv(self, G: FloatArray) -> FloatArray:
        gw = G * self.w_inv  # G W^-1
        out: FloatArray = np.linalg.solve(gw @ G.T, gw).T
        return out

    def projector(self, G: FloatArray, G_pinv: FloatArray) -> FloatArray:
        out: FloatArray = self.eye - G_pinv @ G
        return out

    @staticmethod
    def velocity_bias(r_W: FloatArray, w: FloatArray) -> FloatArray:
        cen = w * (r_W @ w)[:, None] - float(w @ w) * r_W  # w x (w x r)
        out = np.zeros((r_W.shape[0], 6))
        out[:, :3] = cen
        result: FloatArray = out.reshape(-1)
        return result

    def platform_pose(
        self, i: int, state: ObjectState, r_i: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(p_i, R_WP)`` of platform i at the grasp (``r_i`` = ``R r_i_b``)."""
        return state.p_W + r_i, state.R_WO @ self.R_OG[i]

    @staticmethod
    def grasp_twist(state: ObjectState, r_i: FloatArray) -> FloatArray:
        """``t_i = [v + w x r_i; w]`` (same arithmetic as ``np.cross``)."""
        ax, ay, az = state.w_W.tolist()
        bx, by, bz = r_i.tolist()
        vx, vy, vz = state.v_W.tolist()
        return np.array(
            [
                vx + (ay * bz - az * by),
                vy + (az * bx - ax * bz),
                vz + (ax * by - ay * bx),
                ax,
                ay,
                az,
            ]
        )


def _finite_vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    """``value`` as a float64 (n,) array; ControlError naming ``name`` unless finite, (n,)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ControlError(f"{name}: shape {arr.shape} given, expected ({n},)")
    if not math.isfinite(float(arr.sum())):
        arr = as_finite_array(name, arr, (n,))  # raises naming the entry (or passes on overflow)
    return arr


def _positive_dt(dt: float) -> float:
    return as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)


@dataclass(frozen=True, eq=False)
class PositionOutput:
    F_motion: FloatArray  # (6N,) motion part of the leg forces, N
    theta_hat: FloatArray  # (7,) estimate used for this step
    v_cmd: FloatArray  # (6,) commanded object acceleration
    wrench_cmd: FloatArray  # (6,) object wrench Y(v_cmd) theta_hat about the CoM, world
    desired: PathSample
    E: FloatArray  # (6,) prediction error of the adaptation update (zeros when none)


class PositionController:
    """Adaptive feedback-linearising object controller (paper eq. 15-16, 22; PHYSICS 2.4, 3)."""

    def __init__(
        self,
        platforms: Sequence[GraspedPlatform],
        path: MultisinePath,
        *,
        law: Law,
        lam: float,
        gravity_W: ArrayLike,
        adaptation: AdaptationConfig,
        theta_initial: ArrayLike,
        length_scale_m: float = 1.0,
    ) -> None:
        if law not in ("paper", "distributed", "paper_literal"):
            raise ConfigError(f"law: {law!r} must be 'paper' or 'distributed'")
        if not (np.isfinite(lam) and lam > 0):
            raise ConfigError(f"lambda: {lam} must be a finite value > 0")
        if len(platforms) < 2:
            raise ConfigError(f"platforms: {len(platforms)} given, at least 2 required")
        if not (np.isfinite(length_scale_m) and length_scale_m > 0):
            raise ConfigError(f"length_scale_m: {length_scale_m} must be a finite value > 0")
        self.platforms = list(platforms)
        self.path = path
        self.law: Law = law
        self.lam = float(lam)
        self.gravity_W = as_finite_array("gravity_W", gravity_W, (3,), error=ConfigError)
        self.cfg = adaptation
        self.length_scale_m = float(length_scale_m)
        self.adapt = AdaptationState.initial(theta_initial, adaptation)
        self._grasps = _Grasps(self.platforms, self.length_scale_m)
        self._gains_cfg: AdaptationConfig | None = None
        self._gains = np.zeros(0)
        # grasp map of the last state seen by step(): adapt_from at the next step reuses it
        self._last_state: ObjectState | None = None
        self._last_G = np.zeros((6, 0))

    def _kernels(self) -> _Grasps:
        g = self._grasps
        if g.source is not self.platforms or g.w_inv[3] != self.length_scale_m**2:
            g = self._grasps = _Grasps(self.platforms, self.length_scale_m)
        return g

    def _gains_of(self, cfg: AdaptationConfig) -> FloatArray:
        if cfg is not self._gains_cfg:
            self._gains = np.asarray(cfg.gains)
            self._gains_cfg = cfg
        return self._gains

    def _grasp_map_at(self, state: ObjectState) -> FloatArray:
        if state is self._last_state:
            return self._last_G
        k = self._kernels()
        return k.grasp_map(k.points(state.R_WO)[1])

    def adapt_from(
        self, prev: ObjectState, xdd_prev: ArrayLike, F_e_prev: ArrayLike, dt: float
    ) -> FloatArray:
        """Update ``theta_hat`` from step k-1's regressor and measured object wrench; returns E."""
        G = self._grasp_map_at(prev)
        F_star = G @ _finite_vector("F_e_prev", F_e_prev, G.shape[1])
        cfg = self.cfg
        gains = self._gains_of(cfg)
        if cfg.regressor == "filtered":
            Y1 = _regressor_momentum_unchecked(prev.R_WO, prev.w_W, prev.v_W)
            Yg = _regressor_gravity_unchecked(self.gravity_W)
            self.adapt, E = _adaptation_step_filtered_unchecked(
                self.adapt, cfg, Y1, Yg, F_star, dt, gains
            )
            return E
        a = _finite_vector("xdd_prev", xdd_prev, 6)
        dt = _positive_dt(dt)
        Y = _regressor_unchecked(prev.R_WO, prev.w_W, a[:3], a[3:], self.gravity_W)
        self.adapt, E = _adaptation_step_unchecked(self.adapt, cfg, Y, F_star, dt, gains)
        return E

    def step(
        self,
        t: float,
        state: ObjectState,
        *,
        previous: tuple[ObjectState, ArrayLike, ArrayLike] | None,
        dt: float,
    ) -> PositionOutput:
        """Motion leg forces for state k; ``previous`` = (state k-1, xdd k-1, F_e k-1) or None."""
        if not math.isfinite(t):
            raise ControlError(f"t: {t} must be finite")
        E = np.zeros(6)
        if previous is not None:
            E = self.adapt_from(previous[0], previous[1], previous[2], dt)
        theta = np.asarray(self.adapt.theta_hat, dtype=np.float64)
        des = self.path.sample(t)
        R, w, g = state.R_WO, state.w_W, self.gravity_W
        v_cmd = _tracking_acceleration_unchecked(des, state.p_W, R, state.v_W, w, self.lam)
        k = self._kernels()
        r_list, r_W = k.points(R)
        G = k.grasp_map(r_W)
        H_list, J_list, eta_list = [], [], []
        for i, model in enumerate(k.models):
            r_i = r_list[i]
            p_i, R_WP = k.platform_pose(i, state, r_i)
            kin = inverse_kinematics(model, p_i, R_WP)
            J, eta_i = platform_dynamics(model, kin, R_WP, k.grasp_twist(state, r_i))
            H_list.append(kin.H)
            J_list.append(J)
            eta_list.append(eta_i)
        H_b = np.array(H_list)
        J_b = np.array(J_list)
        eta = np.concatenate(eta_list)
        t_dot_d = G.T @ v_cmd + k.velocity_bias(r_W, w)
        wrench = _object_wrench_unchecked(theta, R, w, v_cmd, g)
        if self.law == "paper":
            F = _paper_law_unchecked(wrench, G, H_b, J_b, eta, t_dot_d)
        elif self.law == "distributed":
            F = _distributed_law_unchecked(k.weighted_pinv(G) @ wrench, H_b, J_b, eta, t_dot_d)
        else:
            F = _paper_law_unchecked(-wrench, G, H_b, J_b, eta, t_dot_d)
        self._last_state, self._last_G = state, G
        return PositionOutput(
            F_motion=F, theta_hat=theta.copy(), v_cmd=v_cmd, wrench_cmd=wrench, desired=des, E=E
        )


@dataclass(frozen=True, eq=False)
class InternalOutput:
    F_internal: FloatArray  # (6N,) internal part of the leg forces H^-1 P (F_int_d - K_f y), N
    reference_W: FloatArray  # (6N,) P F_int_d in world coordinates
    measured_W: FloatArray  # (6N,) P F_e (one step old; zeros at step 0)
    output_W: FloatArray  # (6N,) P (F_int_d - K_f y), world
    P: FloatArray  # (6N,6N) internal projector at state k


class InternalForceController:
    """Integral internal-force control in null(G) (paper eq. 32, corrected: finding H)."""

    def __init__(
        self,
        platforms: Sequence[GraspedPlatform],
        cfg: InternalForceConfig,
        *,
        length_scale_m: float = 1.0,
    ) -> None:
        if cfg.n_grasps != len(platforms):
            raise ConfigError(f"n_grasps: {cfg.n_grasps} != number of platforms {len(platforms)}")
        if not (np.isfinite(length_scale_m) and length_scale_m > 0):
            raise ConfigError(f"length_scale_m: {length_scale_m} must be a finite value > 0")
        self.platforms = list(platforms)
        self.cfg = cfg
        self.length_scale_m = float(length_scale_m)
        self.state = InternalForceState.zeros(cfg.n_grasps)
        self._grasps = _Grasps(self.platforms, self.length_scale_m)

    def _kernels(self) -> _Grasps:
        g = self._grasps
        if g.source is not self.platforms or g.w_inv[3] != self.length_scale_m**2:
            g = self._grasps = _Grasps(self.platforms, self.length_scale_m)
        return g

    def step(self, state: ObjectState, F_e_prev: ArrayLike | None, dt: float) -> InternalOutput:
        k = self._kernels()
        cfg = self.cfg
        R = state.R_WO
        r_list, r_W = k.points(R)
        G = k.grasp_map(r_W)
        P = k.projector(G, k.weighted_pinv(G))
        Fd_W = _rotate_unchecked(R, cfg.setpoint_O)
        ref = P @ Fd_W
        if F_e_prev is None:
            meas = np.zeros_like(ref)
            out = P @ _rotate_unchecked(R, cfg.setpoint_O - cfg.gains * self.state.y_O)
        else:
            meas = P @ _finite_vector("F_e_prev", F_e_prev, 6 * k.n)
            dt = as_finite_scalar("dt", dt, minimum=0.0)
            y_O = np.asarray(self.state.y_O, dtype=np.float64)
            self.state, out = _internal_force_step_unchecked(y_O, cfg, meas, R, P, Fd_W, dt)
        H_list = []
        for i, model in enumerate(k.models):
            p_i, R_WP = k.platform_pose(i, state, r_list[i])
            H_list.append(inverse_kinematics(model, p_i, R_WP).H)
        F = np.linalg.solve(np.array(H_list), out.reshape(-1, 6, 1)).reshape(-1)
        return InternalOutput(F_internal=F, reference_W=ref, measured_W=meas, output_W=out, P=P)


@dataclass(frozen=True, eq=False)
class CoordinatorOutput:
    F_command: FloatArray  # (6N,) applied leg forces after limits, N
    saturated: NDArray[np.bool_]  # (6N,)
    per_platform: list[FloatArray]  # N arrays of (6,)


class Coordinator:
    """Sum of motion and internal parts, actuator limits, one command per platform."""

    def __init__(self, limits_N: Sequence[float] | None, n_platforms: int) -> None:
        self.n = int(n_platforms)
        self.limits = None if limits_N is None else np.repeat(np.asarray(limits_N, float), 6)
        if self.limits is not None and self.limits.shape != (6 * self.n,):
            raise ConfigError(f"limits_N: {len(limits_N or [])} values for {self.n} platforms")
        self._checked_limits: FloatArray | None = None
        self._neg_limits = np.zeros(0)

    def _valid_limits(self, lim: FloatArray) -> bool:
        """True if ``lim`` (the current ``self.limits``) is finite and > 0 (cached)."""
        if lim is self._checked_limits:
            return True
        if lim.shape == (6 * self.n,) and bool(np.all(np.isfinite(lim)) and np.all(lim > 0.0)):
            self._checked_limits, self._neg_limits = lim, -lim
            return True
        return False

    def step(self, F_motion: ArrayLike, F_internal: ArrayLike) -> CoordinatorOutput:
        F = np.asarray(F_motion, dtype=np.float64) + np.asarray(F_internal, dtype=np.float64)
        if F.shape != (6 * self.n,):
            raise ConfigError(f"leg forces: shape {F.shape}, required ({6 * self.n},)")
        lim = self.limits
        if lim is None:
            sat = np.zeros(F.shape, dtype=np.bool_)
        elif self._valid_limits(lim) and math.isfinite(float(F.sum())):
            sat = np.abs(F) > lim
            F = np.minimum(np.maximum(F, self._neg_limits), lim)
        else:  # invalid limits or non-finite forces: the checked path raises (or clips)
            F, sat = saturate_leg_forces(F, lim)
        return CoordinatorOutput(
            F_command=F, saturated=sat, per_platform=[F[6 * i : 6 * i + 6] for i in range(self.n)]
        )
