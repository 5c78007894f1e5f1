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

Per-step cost: the inputs that come from outside (the previous step's measurements, ``t``,
``dt``) are checked once at the top of each step; everything below runs on trusted arrays
(``_..._unchecked`` kernels of the core modules and :class:`._platforms.PlatformBatch`, which
evaluates the grasp geometry, kinematics and dynamics of all platforms at once). The
controllers read the constants of their grasps and platform models when they are built and
again whenever ``platforms`` (or ``length_scale_m``) is reassigned, as a ``grasp_offset`` fault
does; replace those objects rather than modifying their arrays in place.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from coop_stewart_sim.model.grasp import grasp_map, internal_projector, weighted_pinv
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform
from numpy.typing import ArrayLike, NDArray

from ._platforms import PlatformBatch
from .adaptation import (
    AdaptationConfig,
    AdaptationState,
    _adaptation_step_filtered_unchecked,
    _adaptation_step_unchecked,
    _gradient_step_ideal,
)
from .errors import ConfigError, ControlError, as_finite_array, as_finite_scalar
from .internal_force import (
    InternalForceConfig,
    InternalForceState,
    _internal_force_step_unchecked,
    _rotate_unchecked,
)
from .laws import (
    _paper_law_unchecked,
    _solve_blocks,
    _solve_each,
    _tracking_acceleration_unchecked,
)
from .limits import saturate_leg_forces
from .regressor import (
    _object_wrench_theta,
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
# Per-step path. What enters from outside (previous measurements, t, dt) is checked once at
# the top of each step; the object state is an ObjectState (validated when it was built) and
# the models were validated when the controllers were built. Below that, the kernels of the
# core modules (``_..._unchecked``, ``PlatformBatch``) trust their inputs.
# --------------------------------------------------------------------------------------------


class _Models:
    """A controller's :class:`PlatformBatch`, rebuilt if ``platforms``/``length_scale_m`` are
    reassigned on the controller."""

    def __init__(self, platforms: list[GraspedPlatform], length_scale_m: float) -> None:
        self.platforms = platforms
        self.length_scale_m = length_scale_m
        self.batch = PlatformBatch(platforms, length_scale_m)

    def get(self, platforms: list[GraspedPlatform], length_scale_m: float) -> PlatformBatch:
        if platforms is not self.platforms or length_scale_m != self.length_scale_m:
            self.platforms, self.length_scale_m = platforms, length_scale_m
            self.batch = PlatformBatch(platforms, length_scale_m)
        return self.batch


def _finite_vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    """``value`` as a float64 (n,) array; ControlError naming ``name`` unless finite, (n,)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ControlError(f"{name}: shape {arr.shape} given, expected ({n},)")
    if not math.isfinite(float(arr.dot(arr))):  # NaN or inf (or a harmless overflow)
        arr = as_finite_array(name, arr, (n,))  # raises naming the entry (or passes)
    return arr


def _check_construction(n_platforms: int, length_scale_m: float) -> None:
    if n_platforms < 2:
        raise ConfigError(f"platforms: {n_platforms} given, at least 2 required")
    if not (np.isfinite(length_scale_m) and length_scale_m > 0):
        raise ConfigError(f"length_scale_m: {length_scale_m} must be a finite value > 0")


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
        _check_construction(len(platforms), length_scale_m)
        self.platforms = list(platforms)
        self.path = path
        self.law: Law = law
        self.lam = float(lam)
        self.gravity_W = as_finite_array("gravity_W", gravity_W, (3,), error=ConfigError)
        self.cfg = adaptation
        self.length_scale_m = float(length_scale_m)
        self.adapt = AdaptationState.initial(theta_initial, adaptation)
        self._models = _Models(self.platforms, self.length_scale_m)
        self._gains_cfg: AdaptationConfig | None = None
        self._gains = np.zeros(0)
        # grasp map at the last state seen by step(): adapt_from at the next step reuses it
        self._last_state: ObjectState | None = None
        self._last_batch: PlatformBatch | None = None
        self._last_G = np.zeros((6, 0))

    def _gains_of(self, cfg: AdaptationConfig) -> FloatArray:
        if cfg is not self._gains_cfg:
            self._gains = np.asarray(cfg.gains, dtype=np.float64)
            self._gains_cfg = cfg
        return self._gains

    def _grasp_map_at(self, state: ObjectState) -> FloatArray:
        b = self._models.get(self.platforms, self.length_scale_m)
        if state is self._last_state and b is self._last_batch:
            return self._last_G
        return b.grasp_map(b.grasp_points(state.R_WO))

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
        dt = as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)
        if cfg.law == "gradient":
            done = _gradient_step_ideal(
                self.adapt, cfg, cfg.gains, prev.R_WO, prev.w_W, a, self.gravity_W, F_star, dt
            )
            if done is not None:
                self.adapt, E = done
                return E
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
        if previous is None:
            E = np.zeros(6)
        else:
            E = self.adapt_from(previous[0], previous[1], previous[2], dt)
        theta = np.asarray(self.adapt.theta_hat, dtype=np.float64)
        des = self.path.sample(t)
        R, w = state.R_WO, state.w_W
        v_cmd = _tracking_acceleration_unchecked(des, state.p_W, R, state.v_W, w, self.lam)
        b = self._models.get(self.platforms, self.length_scale_m)
        r_W = b.grasp_points(R)
        G = b.grasp_map(r_W)
        kin = b.kinematics(state, r_W)
        H_b = kin.H
        # J t_dot_d + eta of every platform, t_dot_d = G^T v_cmd + Gdot^T xd
        platform_wrench = b.wrenches(state, r_W, kin, v_cmd).reshape(-1)
        wrench = _object_wrench_theta(theta, R, w, v_cmd, self.gravity_W)  # Y(v_cmd) theta
        if self.law == "paper":
            F = _paper_law_unchecked(wrench, G, H_b, platform_wrench)
        elif self.law == "distributed":
            F = _solve_blocks(H_b, platform_wrench + b.weighted_pinv(G) @ wrench)
        else:
            F = _paper_law_unchecked(-wrench, G, H_b, platform_wrench)
        self._last_state, self._last_batch, self._last_G = state, b, G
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
        _check_construction(len(platforms), length_scale_m)
        self.platforms = list(platforms)
        self.cfg = cfg
        self.length_scale_m = float(length_scale_m)
        self.state = InternalForceState.zeros(cfg.n_grasps)
        self._models = _Models(self.platforms, self.length_scale_m)
        self._cfg_cached: InternalForceConfig | None = None
        self._cfg_arrays = (np.zeros(0), np.zeros(0))

    def _setpoint_and_gains(self, cfg: InternalForceConfig) -> tuple[FloatArray, FloatArray]:
        if cfg is not self._cfg_cached:
            self._cfg_cached, self._cfg_arrays = cfg, (cfg.setpoint_O, cfg.gains)
        return self._cfg_arrays

    def step(self, state: ObjectState, F_e_prev: ArrayLike | None, dt: float) -> InternalOutput:
        b = self._models.get(self.platforms, self.length_scale_m)
        cfg = self.cfg
        setpoint_O, gains = self._setpoint_and_gains(cfg)
        R = state.R_WO
        r_W = b.grasp_points(R)
        G = b.grasp_map(r_W)
        P = b.projector(G, b.weighted_pinv(G))
        Fd_W = _rotate_unchecked(R, setpoint_O)
        ref = P @ Fd_W
        if F_e_prev is None:
            meas = np.zeros_like(ref)
            out = P @ _rotate_unchecked(R, setpoint_O - gains * self.state.y_O)
        else:
            meas = P @ _finite_vector("F_e_prev", F_e_prev, 6 * b.n)
            dt = as_finite_scalar("dt", dt, minimum=0.0)
            y_O = np.asarray(self.state.y_O, dtype=np.float64)
            self.state, out = _internal_force_step_unchecked(
                y_O, setpoint_O, gains, meas, R, P, Fd_W, dt
            )
        F = _solve_each(b.kinematics(state, r_W).H, out)  # H_i^-1 out_i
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
        if self.limits is not None:
            self.limits.flags.writeable = False  # replace it to change it (checked once each)
        self._checked_limits: FloatArray | None = None
        self._neg_limits = np.zeros(0)

    def _valid_limits(self, lim: FloatArray) -> bool:
        """True if ``lim`` (the current ``self.limits``) is a finite (6N,) > 0 (cached)."""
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
        elif self._valid_limits(lim) and math.isfinite(float(F.dot(F))):
            sat = np.abs(F) > lim
            F = np.minimum(np.maximum(F, self._neg_limits), lim)
        else:  # invalid limits or non-finite forces: the checked path raises
            F, sat = saturate_leg_forces(F, lim)
        return CoordinatorOutput(
            F_command=F, saturated=sat, per_platform=[F[6 * i : 6 * i + 6] for i in range(self.n)]
        )
