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

Each controller holds its platform and grasp models as the kernels' parameter arrays (rebuilt
when ``platforms`` is reassigned, as a ``grasp_offset`` fault does) and makes one compiled call
per step (:func:`._kernels.position_step`, :func:`._kernels.internal_step`), which runs the
plant's platform kernels with these parameters; what enters from outside (the previous step's
measurements, ``t``, ``dt``) is checked once at the top of each step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform
from coop_stewart_sim.model.trajectory import MultisinePath, PathSample
from numpy.typing import ArrayLike, NDArray

from . import _kernels as ck
from .adaptation import (
    AdaptationConfig,
    AdaptationState,
    adaptation_step,
    adaptation_step_filtered,
    gradient_result,
)
from .errors import ConfigError, ControlError, as_finite_array, as_finite_scalar
from .internal_force import InternalForceConfig, InternalForceState
from .limits import saturate_leg_forces
from .regressor import regressor_gravity, regressor_momentum

__all__ = [
    "Coordinator",
    "CoordinatorOutput",
    "InternalForceController",
    "InternalKernelArgs",
    "InternalOutput",
    "Law",
    "PositionController",
    "PositionKernelArgs",
    "PositionOutput",
]

FloatArray = NDArray[np.float64]
Law = Literal["paper", "distributed", "paper_literal"]


class _Models:
    """The kernels' parameters of a list of grasped platforms: ``pp`` (N, PP_SIZE) platform
    models and ``gr`` (N, GR_SIZE) grasps."""

    def __init__(self, platforms: Sequence[GraspedPlatform]) -> None:
        self.pp = np.array([gp.model.params for gp in platforms], dtype=np.float64)
        self.gr = np.array([gp.params for gp in platforms], dtype=np.float64)
        self.n = len(platforms)


def _finite_vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    """``value`` as a float64 (n,) array; ControlError naming ``name`` unless finite, (n,)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ControlError(f"{name}: shape {arr.shape} given, expected ({n},)")
    if not math.isfinite(float(arr.dot(arr))):  # NaN or inf (or a harmless overflow)
        arr = as_finite_array(name, arr, (n,))  # raises naming the entry (or passes)
    return pk.arg(arr)  # the kernels' one array type (a read-only one would compile anew)


def _check_construction(n_platforms: int, length_scale_m: float) -> None:
    if n_platforms < 2:
        raise ConfigError(f"platforms: {n_platforms} given, at least 2 required")
    if not (np.isfinite(length_scale_m) and length_scale_m > 0):
        raise ConfigError(f"length_scale_m: {length_scale_m} must be a finite value > 0")


class PositionKernelArgs(NamedTuple):
    """What :meth:`PositionController.kernel_args` hands to a compiled loop (the first part of
    ``ctl`` of :func:`coop_stewart_control.core._loop.run_steps`, in this order)."""

    pp: FloatArray  #: (N, PP_SIZE) platform models
    gr: FloatArray  #: (N, GR_SIZE) grasps
    gravity_W: FloatArray  #: (3,) m/s^2
    lam: float  #: lambda [rad/s]
    law_code: int  #: ``_kernels.LAW_*`` of the law
    length_scale_m: float  #: of the weighted pseudo-inverse
    path: tuple[FloatArray, ...]  #: the desired path's arrays (``MultisinePath.kernel_arrays``)
    adapt: bool  #: the update is the compiled gradient law alone (:attr:`fast_gradient`)
    gains: FloatArray  #: (7,) gradient gains
    dead_zone_N: float
    mass_min_kg: float
    mass_max_kg: float
    inertia_eps_kg_m2: float


class InternalKernelArgs(NamedTuple):
    """What :meth:`InternalForceController.kernel_args` hands to a compiled loop (the part of
    ``ctl`` of :func:`coop_stewart_control.core._loop.run_steps` after the position
    controller's, in this order)."""

    pp: FloatArray  #: (N, PP_SIZE) platform models
    gr: FloatArray  #: (N, GR_SIZE) grasps
    length_scale_m: float  #: of the weighted pseudo-inverse
    setpoint_O: FloatArray  #: (6N,) internal wrench set-point, object frame
    gains: FloatArray  #: (6N,) K_f


@dataclass(frozen=True, eq=False)
class PositionOutput:
    F_motion: FloatArray  # (6N,) motion part of the leg forces, N
    theta_hat: FloatArray  # (7,) estimate used for this step
    v_cmd: FloatArray  # (6,) commanded object acceleration
    wrench_cmd: FloatArray  # (6,) object wrench Y(v_cmd) theta_hat about the CoM, world
    desired: PathSample
    E: FloatArray  # (6,) prediction error of the adaptation update (zeros when none)


class _PlatformModels:
    """A controller's model of the grasped platforms and their kernel parameters."""

    _platforms: list[GraspedPlatform]
    _models: _Models

    @property
    def platforms(self) -> list[GraspedPlatform]:
        """The controller's model of the grasped platforms (assign a new list to change it)."""
        return self._platforms

    @platforms.setter
    def platforms(self, platforms: Sequence[GraspedPlatform]) -> None:
        self._platforms = list(platforms)
        self._models = _Models(self._platforms)


class PositionController(_PlatformModels):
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
        self.gravity_W = pk.arg(as_finite_array("gravity_W", gravity_W, (3,), error=ConfigError))
        self.cfg = adaptation
        self.length_scale_m = float(length_scale_m)
        self.adapt = AdaptationState.initial(adaptation.theta_initial, adaptation)
        self._law_code = {
            "paper": ck.LAW_PAPER,
            "distributed": ck.LAW_DISTRIBUTED,
            "paper_literal": ck.LAW_PAPER_LITERAL,
        }[law]
        # load the compiled step now (from the cache), not at the first step of a run
        des = path.sample(0.0)
        x0 = np.concatenate((des.p, des.R.reshape(9), des.v, des.w))
        m = self._models
        n6 = 6 * m.n
        ck.position_step(
            m.pp, m.gr, x0, _packed(des), np.array(self.adapt.theta_hat), self.gravity_W,
            self.lam, self._law_code, self.length_scale_m, np.empty(n6), np.empty(6), np.empty(6),
        )  # fmt: skip
        cfg = adaptation
        ck.adapt_gradient(
            m.gr, x0, np.zeros(6), np.zeros(n6), self.gravity_W, np.array(self.adapt.theta_hat),
            pk.arg(cfg.gain_array), 1e-3, cfg.dead_zone_N, cfg.mass_min_kg, cfg.mass_max_kg,
            cfg.inertia_eps_kg_m2, np.empty(7), np.empty(6),
        )  # fmt: skip
        ck.object_wrench_measured(m.gr, pk.arg(des.R), np.zeros(n6), np.empty(6))
        # and the checked step's gradient law (adapt_from without fast_gradient), either regressor
        ck.regressor(pk.arg(des.R), np.zeros(3), np.zeros(6), self.gravity_W, np.empty((6, 7)))
        ck.regressor_momentum(pk.arg(des.R), np.zeros(3), np.zeros(3), np.empty((6, 7)))
        ck.gradient_update(
            np.zeros((6, 7)), np.zeros(6), np.array(self.adapt.theta_hat, dtype=np.float64),
            cfg.gain_array, 1e-3, cfg.dead_zone_N, cfg.mass_min_kg, cfg.mass_max_kg,
            cfg.inertia_eps_kg_m2, np.empty(7), np.empty(6),
        )  # fmt: skip

    def adapt_from(
        self, prev: ObjectState, xdd_prev: ArrayLike, F_e_prev: ArrayLike, dt: float
    ) -> FloatArray:
        """Update ``theta_hat`` from step k-1's regressor and measured object wrench; returns E.

        ``F* = G F_e`` with the grasp map at state k-1 (the paper's (22) with the measured
        wrench); the regressor at the measured acceleration ("ideal") or the filtered pair.

        Raises:
            ControlError: on a non-finite or wrongly shaped input.
        """
        m = self._models
        F_e = _finite_vector("F_e_prev", F_e_prev, 6 * m.n)
        cfg = self.cfg
        if cfg.regressor == "filtered":
            F_star = np.empty(6)
            ck.object_wrench_measured(m.gr, pk.arg(prev.R_WO), F_e, F_star)
            Y1 = regressor_momentum(prev.R_WO, prev.w_W, prev.v_W)
            Yg = regressor_gravity(self.gravity_W)
            self.adapt, E = adaptation_step_filtered(self.adapt, cfg, Y1, Yg, F_star, dt)
            return E
        a = _finite_vector("xdd_prev", xdd_prev, 6)
        dt = as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)
        if self.fast_gradient:
            theta = np.array(self.adapt.theta_hat, dtype=np.float64)
            theta_new, E = np.empty(7), np.empty(6)
            code = ck.adapt_gradient(
                m.gr, pk.arg(prev.x), a, F_e, self.gravity_W, theta, cfg.gain_array, dt,
                cfg.dead_zone_N, cfg.mass_min_kg, cfg.mass_max_kg, cfg.inertia_eps_kg_m2,
                theta_new, E,
            )  # fmt: skip
            self.adapt = gradient_result(self.adapt, cfg, code, theta_new)
            return E
        F_star = np.empty(6)
        ck.object_wrench_measured(m.gr, pk.arg(prev.R_WO), F_e, F_star)
        Y = np.empty((6, 7))
        ck.regressor(pk.arg(prev.R_WO), pk.arg(prev.w_W), a, self.gravity_W, Y)
        self.adapt, E = adaptation_step(self.adapt, cfg, Y, F_star, dt)
        return E

    def kernel_args(self) -> PositionKernelArgs:
        """The controller's models, law and adaptation parameters as the compiled loop takes
        them (the arrays are the controller's own: read, do not modify). Call it again after
        ``platforms`` or the estimate changes (:attr:`fast_gradient` depends on both)."""
        cfg = self.cfg
        return PositionKernelArgs(
            self._models.pp, self._models.gr, self.gravity_W, self.lam, self._law_code,
            self.length_scale_m, self.path.kernel_arrays, self.fast_gradient,
            pk.arg(cfg.gain_array), cfg.dead_zone_N, cfg.mass_min_kg, cfg.mass_max_kg,
            cfg.inertia_eps_kg_m2,
        )  # fmt: skip

    @property
    def fast_gradient(self) -> bool:
        """True if the next update is the compiled gradient law alone (:func:`._kernels.
        adapt_gradient`): gradient law, regressor at the measured acceleration, and an
        estimate that is its own unprojected value."""
        cfg = self.cfg
        return (
            cfg.law == "gradient"
            and cfg.regressor != "filtered"
            and self.adapt.theta_raw is self.adapt.theta_hat
        )

    def step(
        self,
        t: float,
        state: ObjectState,
        *,
        previous: tuple[ObjectState, ArrayLike, ArrayLike] | None,
        dt: float,
    ) -> PositionOutput:
        """Motion leg forces for state k; ``previous`` = (state k-1, xdd k-1, F_e k-1) or None.

        Raises:
            ControlError: on a non-finite ``t`` or input, or a singular platform force map.
        """
        if not math.isfinite(t):
            raise ControlError(f"t: {t} must be finite")
        if previous is None:
            E = np.zeros(6)
        else:
            E = self.adapt_from(previous[0], previous[1], previous[2], dt)
        theta = np.array(self.adapt.theta_hat, dtype=np.float64)
        des = self.path.sample(t)
        m = self._models
        F, v_cmd, wrench = np.empty(6 * m.n), np.empty(6), np.empty(6)
        if not ck.position_step(
            m.pp,
            m.gr,
            pk.arg(state.x),
            _packed(des),
            theta,
            self.gravity_W,
            self.lam,
            self._law_code,
            self.length_scale_m,
            F,
            v_cmd,
            wrench,
        ):
            raise ControlError("H: a platform force map is singular")
        return PositionOutput(
            F_motion=F, theta_hat=theta, v_cmd=v_cmd, wrench_cmd=wrench, desired=des, E=E
        )


def _packed(des: PathSample) -> FloatArray:
    """The sample as the kernels take it: ``[p, v, a, R row-major, w, w_dot]`` (24,), a
    writable copy of :attr:`PathSample.packed` (a read-only array would compile anew)."""
    return np.array(des.packed)


@dataclass(frozen=True, eq=False)
class InternalOutput:
    F_internal: FloatArray  # (6N,) internal part of the leg forces H^-1 P (F_int_d - K_f y), N
    reference_W: FloatArray  # (6N,) P F_int_d in world coordinates
    measured_W: FloatArray  # (6N,) P F_e (one step old; zeros at step 0)
    output_W: FloatArray  # (6N,) P (F_int_d - K_f y), world
    P: FloatArray  # (6N,6N) internal projector at state k


class InternalForceController(_PlatformModels):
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
        # load the compiled step now (from the cache), not at the first step of a run
        m = self._models
        n6 = 6 * m.n
        x0 = np.concatenate((np.zeros(3), np.eye(3).reshape(9), np.zeros(6)))
        ck.internal_step(
            m.pp, m.gr, x0, self.length_scale_m, pk.arg(cfg.setpoint_O), pk.arg(cfg.gains),
            np.zeros(n6), np.zeros(n6), True, 1e-3, np.empty((n6, n6)),
            *(np.empty(n6) for _ in range(6)),
        )  # fmt: skip

    def kernel_args(self) -> InternalKernelArgs:
        """The controller's models and loop parameters as the compiled loop takes them (the
        arrays are the controller's own: read, do not modify; call it again after
        ``platforms`` changes)."""
        cfg = self.cfg
        return InternalKernelArgs(
            self._models.pp, self._models.gr, self.length_scale_m, pk.arg(cfg.setpoint_O),
            pk.arg(cfg.gains),
        )  # fmt: skip

    def step(self, state: ObjectState, F_e_prev: ArrayLike | None, dt: float) -> InternalOutput:
        """Internal part of the leg forces for state k from the wrenches measured at k-1.

        Raises:
            ControlError: on a non-finite ``F_e_prev`` or ``dt``, or a singular force map.
        """
        m = self._models
        n6 = 6 * m.n
        cfg = self.cfg
        measured = F_e_prev is not None
        if F_e_prev is not None:
            F_e = _finite_vector("F_e_prev", F_e_prev, n6)
            dt = as_finite_scalar("dt", dt, minimum=0.0)
        else:
            F_e = np.zeros(n6)
        P = np.empty((n6, n6))
        y_next, e_W, ref, meas, out, F = (np.empty(n6) for _ in range(6))
        if not ck.internal_step(
            m.pp,
            m.gr,
            pk.arg(state.x),
            self.length_scale_m,
            pk.arg(cfg.setpoint_O),
            pk.arg(cfg.gains),
            pk.arg(self.state.y_O),
            F_e,
            measured,
            float(dt),
            P,
            y_next,
            e_W,
            ref,
            meas,
            out,
            F,
        ):
            raise ControlError("H: a platform force map is singular")
        if measured:
            y_next.flags.writeable = False
            e_W.flags.writeable = False
            self.state = InternalForceState(y_O=y_next, e_f_W=e_W)
        return InternalOutput(F_internal=F, reference_W=ref, measured_W=meas, output_W=out, P=P)


_NO_LIMITS = np.zeros(0)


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
        self._kernel_limits = _NO_LIMITS
        # load the compiled kernel now (from the cache), not at the first step of a run
        z = np.zeros(6 * self.n)
        ck.coordinate(z, z, _NO_LIMITS, np.empty(6 * self.n), np.empty(6 * self.n, np.bool_))

    def _valid_limits(self, lim: FloatArray) -> bool:
        """True if ``lim`` (the current ``self.limits``) is a finite (6N,) > 0 (cached)."""
        if lim is self._checked_limits:
            return True
        if lim.shape == (6 * self.n,) and bool(np.all(np.isfinite(lim)) and np.all(lim > 0.0)):
            self._checked_limits, self._kernel_limits = lim, pk.arg(lim)
            return True
        return False

    @property
    def kernel_limits(self) -> FloatArray:
        """The limits as :func:`._kernels.coordinate` takes them ((6N,), empty for none);
        ControlError unless they are finite and > 0."""
        lim = self.limits
        if lim is None:
            return _NO_LIMITS
        if not self._valid_limits(lim):
            saturate_leg_forces(np.zeros(lim.shape), lim)  # raises naming the entry
            raise ConfigError(f"limits_N: shape {lim.shape}, required ({6 * self.n},)")
        return self._kernel_limits

    def step(self, F_motion: ArrayLike, F_internal: ArrayLike) -> CoordinatorOutput:
        """Leg force command ``clip(F_motion + F_internal)`` (6N,) and what was clipped.

        Raises:
            ConfigError: on wrongly shaped forces; ControlError: on non-finite forces when
                there are limits, or invalid limits.
        """
        F_m = pk.arg(F_motion)
        F_i = pk.arg(F_internal)
        if F_m.shape != (6 * self.n,) or F_i.shape != F_m.shape:
            raise ConfigError(
                f"leg forces: shapes {F_m.shape}, {F_i.shape}, required ({6 * self.n},)"
            )
        lim = self.kernel_limits
        if lim.shape[0] and not math.isfinite(float(F_m.dot(F_m) + F_i.dot(F_i))):
            saturate_leg_forces(F_m + F_i, lim)  # raises naming the entry
        F = np.empty(6 * self.n)
        sat = np.empty(6 * self.n, dtype=np.bool_)
        ck.coordinate(F_m, F_i, lim, F, sat)
        return CoordinatorOutput(
            F_command=F, saturated=sat, per_platform=[F[6 * i : 6 * i + 6] for i in range(self.n)]
        )
