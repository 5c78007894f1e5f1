"""The plant's share of one lockstep step, split exactly as the processes split it.

Step k (DESIGN.md "Lockstep on sim time"):

1. every :class:`PlatformPlant` takes the object state k and its leg forces of step k and returns
   its task-space contribution at the grasp (apparent inertia, bias wrench) plus its leg
   measurements;
2. :class:`ObjectWorld` gathers the N contributions, solves the constrained object acceleration,
   recovers the contact wrenches and integrates to state k+1.

Fault hooks (see :mod:`.faults`): :meth:`PlatformPlant.set_actuator_fault` makes one leg's
actuator stuck or weakened (the applied force then differs from the command, and
:class:`PlantOutput` reports both); :meth:`ObjectWorld.set_object` changes the true payload.

The embedded simulation and the ROS nodes call these same methods in the same order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .coupled import (
    PlatformContribution,
    contact_wrenches,
    platform_contribution,
    solve_object_acceleration,
)
from .errors import ModelError
from .faults import ActuatorFault
from .integrator import ObjectState, integrate_step
from .platform import (
    PlatformKinematics,
    PlatformModel,
    WorkspaceReport,
    inverse_kinematics,
    platform_dynamics,
    workspace_report,
)
from .rigid_object import ObjectModel

__all__ = [
    "GraspedPlatform",
    "ObjectStepResult",
    "ObjectWorld",
    "PlantOutput",
    "PlatformPlant",
    "platform_state_at_grasp",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class GraspedPlatform:
    """A platform model with its rigid grasp: ``r_i_b`` (object frame, m) and ``R_OG``."""

    model: PlatformModel
    grasp_O: FloatArray  # (3,) r_i_b, m
    R_OG: FloatArray  # (3,3) grasp (platform) frame in the object frame

    def __post_init__(self) -> None:
        g = np.asarray(self.grasp_O, dtype=np.float64)
        R = np.asarray(self.R_OG, dtype=np.float64)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ModelError(f"grasp_O: {g!r} must be a finite (3,) vector")
        if R.shape != (3, 3) or float(np.max(np.abs(R @ R.T - np.eye(3)))) > 1e-9:
            raise ModelError("R_OG: must be a (3,3) rotation matrix")
        object.__setattr__(self, "grasp_O", g)
        object.__setattr__(self, "R_OG", R)


def platform_state_at_grasp(
    gp: GraspedPlatform, state: ObjectState
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Pose and twist of the platform frame rigidly attached at the grasp.

    Returns ``(p_i, R_WP, r_i, t_i)``: ``p_i = p + R r_i_b``, ``R_WP = R R_OG``, ``r_i = R r_i_b``
    (world, m) and ``t_i = [v + w x r_i; w]`` (world).
    """
    r_i = state.R_WO @ gp.grasp_O
    p_i = state.p_W + r_i
    R_WP = state.R_WO @ gp.R_OG
    # v + w x r, written out (np.cross costs ~10 us on 3-vectors; same arithmetic).
    ax, ay, az = state.w_W.tolist()
    bx, by, bz = r_i.tolist()
    vx, vy, vz = state.v_W.tolist()
    t_i = np.array(
        [vx + (ay * bz - az * by), vy + (az * bx - ax * bz), vz + (ax * by - ay * bx), ax, ay, az]
    )
    return p_i, R_WP, r_i, t_i


@dataclass(frozen=True, eq=False)
class PlantOutput:
    """What one platform reports for step k."""

    contribution: PlatformContribution
    kinematics: PlatformKinematics
    leg_velocity: FloatArray  # (6,) m/s
    leg_force: FloatArray  # (6,) N, as applied over the step (after any actuator fault)
    cond_H: float
    stroke_margin_min_m: float
    workspace: WorkspaceReport  # stroke margins, joint cones, cond(H) at the step's pose
    leg_force_command: FloatArray  # (6,) N, as commanded (equals leg_force without a fault)


class PlatformPlant:
    """Plant of one Stewart platform rigidly holding the object at its grasp."""

    def __init__(self, gp: GraspedPlatform) -> None:
        self.gp = gp
        self.actuator_faults: dict[int, ActuatorFault] = {}
        self._stuck_N: dict[int, float] = {}
        self._last_applied: FloatArray | None = None

    def set_actuator_fault(self, fault: ActuatorFault) -> None:
        """From the next :meth:`step` on, leg ``fault.leg`` is stuck or weakened.

        ``stuck``: the leg keeps applying the force it applied at the last step before this
        call (the first command, if no step was made yet); ``weakened``: it applies
        ``fault.factor`` x its command. A later fault on the same leg replaces the earlier one.
        """
        j = fault.index
        self.actuator_faults[j] = fault
        self._stuck_N.pop(j, None)
        if fault.mode == "stuck" and self._last_applied is not None:
            self._stuck_N[j] = float(self._last_applied[j])

    def clear_actuator_faults(self) -> None:
        """All actuators healthy again."""
        self.actuator_faults.clear()
        self._stuck_N.clear()

    def applied_forces(self, command: FloatArray) -> FloatArray:
        """Leg forces the actuators produce for ``command`` (6,) under the current faults."""
        if not self.actuator_faults:
            return command
        F = command.copy()
        for j, fault in self.actuator_faults.items():
            if fault.mode == "weakened":
                F[j] = fault.factor * command[j]
            else:
                F[j] = self._stuck_N.setdefault(j, float(command[j]))
        return F

    def step(self, state: ObjectState, leg_forces: ArrayLike) -> PlantOutput:
        """Contribution at the grasp for the object state of step k and the step's leg forces.

        ``leg_forces`` (6,) [N] is the command; the actuators apply :meth:`applied_forces` of it.
        """
        F_cmd = np.asarray(leg_forces, dtype=np.float64)
        if F_cmd.shape != (6,) or not all(map(math.isfinite, F_cmd.tolist())):
            raise ModelError(
                f"{self.gp.model.name}: leg_forces must be 6 finite values, got {F_cmd!r}"
            )
        F = self.applied_forces(F_cmd)
        self._last_applied = F
        p_i, R_WP, r_i, t_i = platform_state_at_grasp(self.gp, state)
        kin = inverse_kinematics(self.gp.model, p_i, R_WP)
        J, eta = platform_dynamics(self.gp.model, kin, R_WP, t_i)
        # d/dt(G_i^T) xd = [w x (w x r_i); 0] = [w (w.r) - |w|^2 r; 0], written out.
        wx, wy, wz = state.w_W.tolist()
        x, y, z = r_i.tolist()
        rw = x * wx + y * wy + z * wz
        ww = wx * wx + wy * wy + wz * wz
        gdot_i = np.array([wx * rw - ww * x, wy * rw - ww * y, wz * rw - ww * z, 0.0, 0.0, 0.0])
        contrib = platform_contribution(J, eta, kin.H, F, gdot_i)
        rep = workspace_report(self.gp.model, kin, R_WP)
        return PlantOutput(
            contribution=contrib,
            kinematics=kin,
            leg_velocity=kin.H.T @ t_i,
            leg_force=F,
            cond_H=rep.cond_H,
            stroke_margin_min_m=rep.stroke_margin_min_m,
            workspace=rep,
            leg_force_command=F_cmd,
        )


@dataclass(frozen=True, eq=False)
class ObjectStepResult:
    """Result of solving step k: acceleration and contact wrenches at state k, state k+1."""

    xdd: FloatArray  # (6,) [p_ddot; w_dot] world
    F_e: FloatArray  # (6N,) wrenches by the platforms on the object, about each grasp, world
    next_state: ObjectState


class ObjectWorld:
    """Rigid object plus grasp constraints; owns the object state and the step counter."""

    def __init__(
        self,
        obj: ObjectModel,
        grasps_O: Sequence[ArrayLike],
        gravity_W: ArrayLike,
        dt: float,
        initial: ObjectState,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0.0):
            raise ModelError(f"dt: {dt} must be a finite value > 0")
        self.obj = obj
        self.grasps_O = np.asarray(grasps_O, dtype=np.float64).reshape(-1, 3)
        if self.grasps_O.shape[0] < 2:
            raise ModelError(f"grasps_O: {self.grasps_O.shape[0]} grasps, required >= 2")
        self.gravity_W = np.asarray(gravity_W, dtype=np.float64)
        self.dt = float(dt)
        self.state = initial
        self.step_index = 0

    def set_object(self, obj: ObjectModel) -> None:
        """Change the true object from the next :meth:`step` on (payload change fault)."""
        if not isinstance(obj, ObjectModel):
            raise ModelError(f"obj: {type(obj).__name__} given, required ObjectModel")
        self.obj = obj

    def grasp_positions(self, state: ObjectState | None = None) -> FloatArray:
        """``r_i = R r_i_b`` (N, 3), world, m."""
        s = self.state if state is None else state
        out: FloatArray = self.grasps_O @ s.R_WO.T
        return out

    def step(self, contributions: Sequence[PlatformContribution]) -> ObjectStepResult:
        """Solve step k from the N contributions and advance to k+1."""
        s = self.state
        r_W = self.grasp_positions(s)
        xdd = solve_object_acceleration(self.obj, s.R_WO, s.w_W, r_W, contributions, self.gravity_W)
        F_e = contact_wrenches(r_W, contributions, xdd)
        nxt = integrate_step(s, xdd, self.dt)
        self.state = nxt
        self.step_index += 1
        return ObjectStepResult(xdd=xdd, F_e=F_e, next_state=nxt)
