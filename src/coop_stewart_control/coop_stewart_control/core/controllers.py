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

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from coop_stewart_sim.model.grasp import (
    grasp_map,
    grasp_velocity_bias,
    internal_projector,
    weighted_pinv,
)
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform, platform_state_at_grasp
from coop_stewart_sim.model.platform import inverse_kinematics, platform_dynamics
from numpy.typing import ArrayLike, NDArray

from .adaptation import (
    AdaptationConfig,
    AdaptationState,
    adaptation_step,
    adaptation_step_filtered,
)
from .errors import ConfigError
from .internal_force import (
    InternalForceConfig,
    InternalForceState,
    internal_force_step,
    rotate_grasp_wrenches,
)
from .laws import (
    distributed_law,
    object_wrench_demand,
    paper_law,
    paper_law_literal_uncorrected,
    tracking_acceleration,
)
from .limits import saturate_leg_forces
from .regressor import regressor, regressor_gravity, regressor_momentum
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


def _force_maps(platforms: Sequence[GraspedPlatform], state: ObjectState) -> list[FloatArray]:
    out = []
    for gp in platforms:
        p_i, R_WP, _, _ = platform_state_at_grasp(gp, state)
        out.append(inverse_kinematics(gp.model, p_i, R_WP).H)
    return out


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
        self.platforms = list(platforms)
        self.path = path
        self.law: Law = law
        self.lam = float(lam)
        self.gravity_W = np.asarray(gravity_W, dtype=np.float64)
        self.cfg = adaptation
        self.length_scale_m = float(length_scale_m)
        self.adapt = AdaptationState.initial(theta_initial, adaptation)

    def adapt_from(
        self, prev: ObjectState, xdd_prev: ArrayLike, F_e_prev: ArrayLike, dt: float
    ) -> FloatArray:
        """Update ``theta_hat`` from step k-1's regressor and measured object wrench; returns E."""
        geo = grasp_geometry(self.platforms, prev.R_WO, self.length_scale_m)
        F_star = geo.G @ np.asarray(F_e_prev, dtype=np.float64)
        if self.cfg.regressor == "filtered":
            Y1 = regressor_momentum(prev.R_WO, prev.w_W, prev.v_W)
            Yg = regressor_gravity(self.gravity_W)
            self.adapt, E = adaptation_step_filtered(self.adapt, self.cfg, Y1, Yg, F_star, dt)
            return E
        a = np.asarray(xdd_prev, dtype=np.float64)
        Y = regressor(prev.R_WO, prev.w_W, a[:3], a[3:], self.gravity_W)
        self.adapt, E = adaptation_step(self.adapt, self.cfg, Y, F_star, dt)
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
        E = np.zeros(6)
        if previous is not None:
            E = self.adapt_from(previous[0], previous[1], previous[2], dt)
        theta = np.asarray(self.adapt.theta_hat, dtype=np.float64)
        des = self.path.sample(t)
        v_cmd = tracking_acceleration(des, state.p_W, state.R_WO, state.v_W, state.w_W, self.lam)
        geo = grasp_geometry(self.platforms, state.R_WO, self.length_scale_m)
        H_list, J_list, eta_list = [], [], []
        for gp in self.platforms:
            p_i, R_WP, _, t_i = platform_state_at_grasp(gp, state)
            kin = inverse_kinematics(gp.model, p_i, R_WP)
            J, eta = platform_dynamics(gp.model, kin, R_WP, t_i)
            H_list.append(kin.H)
            J_list.append(J)
            eta_list.append(eta)
        eta = np.concatenate(eta_list)
        gdot = grasp_velocity_bias(geo.r_W, state.w_W)
        th, R, w, g = theta, state.R_WO, state.w_W, self.gravity_W
        if self.law == "paper":
            F = paper_law(th, R, w, v_cmd, g, G=geo.G, H=H_list, J=J_list, eta=eta, gdot=gdot)
        elif self.law == "distributed":
            F = distributed_law(
                th, R, w, v_cmd, g,
                G=geo.G, G_W_pinv=geo.G_pinv, P=geo.P, H=H_list, J=J_list, eta=eta, gdot=gdot,
            )  # fmt: skip
        else:
            F = paper_law_literal_uncorrected(
                th, R, w, v_cmd, g, G=geo.G, H=H_list, J=J_list, eta=eta, gdot=gdot
            )
        wrench = object_wrench_demand(theta, state.R_WO, state.w_W, v_cmd, self.gravity_W)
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
        self.platforms = list(platforms)
        self.cfg = cfg
        self.length_scale_m = float(length_scale_m)
        self.state = InternalForceState.zeros(cfg.n_grasps)

    def step(self, state: ObjectState, F_e_prev: ArrayLike | None, dt: float) -> InternalOutput:
        geo = grasp_geometry(self.platforms, state.R_WO, self.length_scale_m)
        ref = geo.P @ rotate_grasp_wrenches(state.R_WO, self.cfg.setpoint_O)
        if F_e_prev is None:
            meas = np.zeros_like(ref)
            out = geo.P @ rotate_grasp_wrenches(
                state.R_WO, self.cfg.setpoint_O - self.cfg.gains * self.state.y_O
            )
        else:
            meas = geo.P @ np.asarray(F_e_prev, dtype=np.float64)
            self.state, out = internal_force_step(self.state, self.cfg, meas, state.R_WO, geo.P, dt)
        H_list = _force_maps(self.platforms, state)
        F = np.concatenate(
            [np.linalg.solve(H, out[6 * i : 6 * i + 6]) for i, H in enumerate(H_list)]
        )
        return InternalOutput(F_internal=F, reference_W=ref, measured_W=meas, output_W=out, P=geo.P)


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

    def step(self, F_motion: ArrayLike, F_internal: ArrayLike) -> CoordinatorOutput:
        F = np.asarray(F_motion, dtype=np.float64) + np.asarray(F_internal, dtype=np.float64)
        if F.shape != (6 * self.n,):
            raise ConfigError(f"leg forces: shape {F.shape}, required ({6 * self.n},)")
        if self.limits is None:
            sat = np.zeros(F.shape, dtype=np.bool_)
        else:
            F, sat = saturate_leg_forces(F, self.limits)
        return CoordinatorOutput(
            F_command=F, saturated=sat, per_platform=[F[6 * i : 6 * i + 6] for i in range(self.n)]
        )
