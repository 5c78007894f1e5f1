"""The controllers' configuration: the ``control:`` schema of a scenario, used as is by the core.

One type per concept, validated by the scenario loader (:class:`coop_stewart_sim.scenario.
Scenario` validates ``control:`` straight into :class:`ControlConfig`) and used by the control
core (``coop_stewart_control.core.adaptation`` takes :class:`AdaptationConfig`): one set of
names, SI units in the names. It lives in the sim package because the scenario schema does
(imports run ``coop_stewart_control -> coop_stewart_sim``); no numerics here beyond the arrays
the compiled kernels take, derived on demand.

Frozen, keyword-constructed pydantic models: unknown keys, wrong types and values outside the
bounds raise :class:`pydantic.ValidationError` (a :class:`ValueError`) naming the field, the
value and the bound.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from .schema import ParamEntry, StrictModel, Vec6

__all__ = ["N_PARAMS", "AdaptationConfig", "ControlConfig"]

#: Entries of the inertial parameter vector ``theta = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]``.
N_PARAMS = 7


class AdaptationConfig(StrictModel):
    """How the position controller estimates the object's parameters (PHYSICS.md section 3).

    Attributes:
        law: ``"gradient"`` (the paper's (22)), ``"rls"`` or ``"none"`` (estimate frozen).
        regressor: ``"ideal"`` (regressor at the measured acceleration) or ``"filtered"``.
        gains: ``Gamma`` diagonal, one gain >= 0 per parameter of
            ``[m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]``, units ``[theta_j] / (s N^2)``; with explicit
            Euler keep ``dt gain |Y|^2 < 2``.
        theta_initial: the initial estimate (projected onto consistent parameters at start).
        mass_min_kg, mass_max_kg: bounds on the mass estimate, ``mass_min_kg < mass_max_kg``.
        inertia_eps_kg_m2: floor of the inertia eigenvalues of the estimate (0: none).
        dead_zone_N: no update while ``|E| <= dead_zone_N`` [N, mixed with N m].
        rls_forgetting: RLS forgetting factor per update, in ``(0, 1]`` (1 = no forgetting).
        rls_initial_cov: initial RLS covariance, the same on each parameter's diagonal entry.
        rls_cov_max_trace: if ``trace(P)`` exceeds it, P is scaled down to it (anti wind-up
            under forgetting without excitation); None: no cap.
        filter_rad_s: ``a`` of the ``a/(s + a)`` regressor filter ("filtered").
    """

    law: Literal["gradient", "rls", "none"] = "gradient"
    regressor: Literal["ideal", "filtered"] = "ideal"
    gains: tuple[Annotated[float, Field(ge=0.0, le=1e6)], ...] = Field(
        description="per-parameter gradient gains for [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]"
    )
    theta_initial: tuple[
        ParamEntry, ParamEntry, ParamEntry, ParamEntry, ParamEntry, ParamEntry, ParamEntry
    ]
    mass_min_kg: Annotated[float, Field(gt=0.0, le=1e5)] = 1.0
    mass_max_kg: Annotated[float, Field(gt=0.0, le=1e6)] = 1e4
    inertia_eps_kg_m2: Annotated[float, Field(ge=0.0, le=1e3)] = 1e-3
    dead_zone_N: Annotated[float, Field(ge=0.0, le=1e6)] = 0.0
    rls_forgetting: Annotated[float, Field(gt=0.0, le=1.0)] = 0.999
    rls_initial_cov: Annotated[float, Field(gt=0.0, le=1e9)] = 1.0
    rls_cov_max_trace: Annotated[float, Field(gt=0.0, le=1e12)] | None = None
    filter_rad_s: Annotated[float, Field(gt=0.0, le=1e4)] = 20.0

    @model_validator(mode="after")
    def _check(self) -> AdaptationConfig:
        if len(self.gains) != N_PARAMS:
            raise ValueError(
                f"gains needs 7 entries [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz], got {len(self.gains)}"
            )
        if self.mass_min_kg >= self.mass_max_kg:
            raise ValueError(
                f"mass_min_kg={self.mass_min_kg} must be < mass_max_kg={self.mass_max_kg}"
            )
        return self

    @property
    def gain_array(self) -> NDArray[np.float64]:
        """``gains`` as a new float64 (7,) array (what the compiled update takes)."""
        return np.array(self.gains, dtype=np.float64)

    @property
    def initial_cov(self) -> NDArray[np.float64]:
        """The initial RLS covariance, a new (7, 7) diagonal array."""
        return np.diag(np.full(N_PARAMS, self.rls_initial_cov, dtype=np.float64))


class ControlConfig(StrictModel):
    """The controllers of a run (scenario key ``control:``)."""

    law: Literal["paper", "distributed"] = "paper"
    rate_hz: Annotated[float, Field(gt=0.0, le=1e5)] = 1000.0
    lambda_rad_s: Annotated[float, Field(gt=0.0, le=1e4)]
    internal_gain_K_f: Annotated[float, Field(ge=0.0, le=1e5)]
    internal_setpoint_O: tuple[Vec6, ...] = Field(
        default=(),
        description="set-point of the internal wrench at each grasp, object frame "
        "[f (N); tau about the grasp (N m)]; empty = zero",
    )
    weighted_pinv_length_m: Annotated[float, Field(gt=0.0, le=1e3)] = 1.0
    force_limit: Literal["peak", "continuous", "none"] = "peak"
    adaptation: AdaptationConfig
