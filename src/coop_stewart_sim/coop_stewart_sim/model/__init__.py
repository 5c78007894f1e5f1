"""Plant-side numeric core: Stewart platforms, rigid object, grasp map, exact coupling,
and the desired object path (:mod:`.trajectory`).

numpy plus the compiled kernels of :mod:`._kernels` (numba; no rclpy). Units SI; world frame
z up; wrenches ``[f; tau]`` about a named point in world coordinates; ``F_e`` is the wrench
each platform applies ON the object (PHYSICS.md).
"""

from __future__ import annotations

from .coupled import (
    STATE_SIZE,
    CooperativeSystem,
    PlatformContribution,
    contact_wrenches,
    cooperative_accelerations,
    cooperative_rhs,
    object_force_map,
    platform_contribution,
    platform_poses,
    reduced_dynamics,
    solve_object_acceleration,
)
from .errors import ForwardKinematicsError, InfeasiblePoseError, ModelError, PathError
from .grasp import (
    GraspGeometry,
    InternalWrenchComponents,
    grasp_geometry,
    grasp_map,
    grasp_velocity_bias,
    internal_projector,
    internal_wrench_components,
    weighted_pinv,
)
from .integrator import ObjectState, integrate_step
from .platform import (
    GRAVITY_W,
    PlatformKinematics,
    PlatformModel,
    WorkspaceReport,
    check_workspace,
    forward_kinematics,
    hexapod,
    inverse_kinematics,
    leg_velocities,
    massless_legs,
    platform_dynamics,
    reference_hexapod,
    workspace_report,
)
from .rigid_object import (
    ObjectModel,
    newton_euler_wrench,
    object_from_theta,
    object_terms,
    theta_from_object,
)
from .so3 import (
    euler_rate_matrix_zyx,
    euler_rate_matrix_zyx_dot,
    exp_so3,
    hat,
    log_so3,
    rot_zyx,
    vee,
    zyx_from_rot,
)
from .trajectory import AXIS_NAMES, MultisineAxis, MultisinePath, PathSample

__all__ = [
    "AXIS_NAMES",
    "GRAVITY_W",
    "STATE_SIZE",
    "CooperativeSystem",
    "ForwardKinematicsError",
    "GraspGeometry",
    "InfeasiblePoseError",
    "InternalWrenchComponents",
    "ModelError",
    "MultisineAxis",
    "MultisinePath",
    "ObjectModel",
    "ObjectState",
    "PathError",
    "PathSample",
    "PlatformContribution",
    "PlatformKinematics",
    "PlatformModel",
    "WorkspaceReport",
    "check_workspace",
    "contact_wrenches",
    "cooperative_accelerations",
    "cooperative_rhs",
    "euler_rate_matrix_zyx",
    "euler_rate_matrix_zyx_dot",
    "exp_so3",
    "forward_kinematics",
    "grasp_geometry",
    "grasp_map",
    "grasp_velocity_bias",
    "hat",
    "hexapod",
    "integrate_step",
    "internal_projector",
    "internal_wrench_components",
    "inverse_kinematics",
    "leg_velocities",
    "log_so3",
    "massless_legs",
    "newton_euler_wrench",
    "object_force_map",
    "object_from_theta",
    "object_terms",
    "platform_contribution",
    "platform_dynamics",
    "platform_poses",
    "reduced_dynamics",
    "reference_hexapod",
    "rot_zyx",
    "solve_object_acceleration",
    "theta_from_object",
    "vee",
    "weighted_pinv",
    "workspace_report",
    "zyx_from_rot",
]
