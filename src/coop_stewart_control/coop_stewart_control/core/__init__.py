"""Numeric core of the cooperative controller: pure numpy/scipy, no rclpy.

Object regressor (:mod:`.regressor`), adaptation (:mod:`.adaptation`), control laws
(:mod:`.laws`), internal-force loop (:mod:`.internal_force`) and actuator limits
(:mod:`.limits`). Time enters as floats ``t`` and ``dt`` [s]. The desired path the controllers
track is :mod:`coop_stewart_sim.model.trajectory` (the plant starts on it, and its feasibility
is checked against the plant's workspace).
"""

from .adaptation import (
    AdaptationConfig,
    AdaptationState,
    FilteredRegressor,
    adaptation_step,
    adaptation_step_filtered,
    is_physically_consistent,
    project_inertia,
    project_theta,
)
from .errors import ConfigError, ControlError
from .internal_force import (
    InternalForceConfig,
    InternalForceState,
    internal_force_step,
    rotate_grasp_wrenches,
)
from .laws import (
    block_diag_6,
    distributed_law,
    grasp_wrench_demand,
    internal_force_command,
    object_wrench_demand,
    paper_law,
    paper_law_literal_uncorrected,
    platform_inverse_dynamics,
    tracking_acceleration,
)
from .limits import saturate_leg_forces
from .regressor import (
    N_PARAMS,
    inertia_from_theta,
    inertia_L,
    regressor,
    regressor_gravity,
    regressor_momentum,
    theta_from_inertia,
)

__all__ = [
    "N_PARAMS",
    "AdaptationConfig",
    "AdaptationState",
    "ConfigError",
    "ControlError",
    "FilteredRegressor",
    "InternalForceConfig",
    "InternalForceState",
    "adaptation_step",
    "adaptation_step_filtered",
    "block_diag_6",
    "distributed_law",
    "grasp_wrench_demand",
    "inertia_L",
    "inertia_from_theta",
    "internal_force_command",
    "internal_force_step",
    "is_physically_consistent",
    "object_wrench_demand",
    "paper_law",
    "paper_law_literal_uncorrected",
    "platform_inverse_dynamics",
    "project_inertia",
    "project_theta",
    "regressor",
    "regressor_gravity",
    "regressor_momentum",
    "rotate_grasp_wrenches",
    "saturate_leg_forces",
    "theta_from_inertia",
    "tracking_acceleration",
]
