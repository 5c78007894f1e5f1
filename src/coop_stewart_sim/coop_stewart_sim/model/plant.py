"""The plant's share of one lockstep step, split exactly as the processes split it.

Step k (DESIGN.md "Lockstep on sim time"):

1. every :class:`PlatformPlant` takes the object state k and its leg forces of step k and returns
   its task-space contribution at the grasp (apparent inertia, bias wrench) plus its leg
   measurements;
2. :class:`ObjectWorld` gathers the N contributions, solves the constrained object acceleration,
   recovers the contact wrenches and integrates to state k+1.

:class:`Plant` is both in one process (the embedded simulation): one call of the kernel that
runs exactly the two kernels beneath :meth:`PlatformPlant.step` and :meth:`ObjectWorld.step`.

Fault hooks (see :mod:`coop_stewart_sim.runtime.faults`):
:meth:`PlatformPlant.set_actuator_fault` makes one leg's actuator stuck or weakened (the
applied force then differs from the command, and :class:`PlantOutput` reports both);
:meth:`ObjectWorld.set_object` changes the true payload.

The embedded simulation and the ROS nodes call these same methods in the same order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels as kn
from .checks import all_finite
from .coupled import PlatformContribution, not_positive_definite
from .errors import ModelError
from .integrator import ObjectState
from .platform import (
    PlatformKinematics,
    PlatformModel,
    WorkspaceReport,
    _degenerate_leg,
    report_from,
)
from .rigid_object import ObjectModel

if TYPE_CHECKING:  # the fault hook's argument type; model/ imports no runtime module
    from ..runtime.faults import ActuatorFault

__all__ = [
    "GraspedPlatform",
    "ObjectStepResult",
    "ObjectWorld",
    "Plant",
    "PlantOutput",
    "PlatformPlant",
    "platform_state_at_grasp",
]

FloatArray = NDArray[np.float64]

#: Object at the origin, axes aligned, at rest: the state the kernels are loaded with.
_IDENTITY_STATE = np.concatenate((np.zeros(3), np.eye(3).reshape(9), np.zeros(6)))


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
        params = np.concatenate((g, R.reshape(9)))
        params.setflags(write=False)
        object.__setattr__(self, "params", params)

    #: ``[grasp_O, R_OG row-major]`` (``_kernels.GR_*`` layout), read-only
    params: FloatArray = field(init=False, repr=False)


def platform_state_at_grasp(
    gp: GraspedPlatform, state: ObjectState
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Pose and twist of the platform frame rigidly attached at the grasp.

    Returns ``(p_i, R_WP, r_i, t_i)``: ``p_i = p + R r_i_b``, ``R_WP = R R_OG``, ``r_i = R r_i_b``
    (world, m) and ``t_i = [v + w x r_i; w]`` (world).
    """
    p_i, R_WP, r_i, t_i = np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(6)
    kn.grasp_state(kn.arg(gp.params), kn.arg(state.x), p_i, R_WP, r_i, t_i)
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
        #: kernel parameters (writable copies of the model's and the grasp's)
        self.params = kn.arg(gp.model.params.copy())
        self.grasp_params = kn.arg(gp.params.copy())
        # load the compiled step now (from the cache), not at the first step of a run
        kn.platform_step(self.params, self.grasp_params, _IDENTITY_STATE.copy(), np.zeros(6),
                         np.empty(kn.PW_SIZE))  # fmt: skip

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

    def actuate(self, leg_forces: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(applied, command)`` (6,) [N] for the command ``leg_forces`` of this step.

        Raises:
            ModelError: unless ``leg_forces`` are 6 finite values.
        """
        F_cmd = np.asarray(leg_forces, dtype=np.float64)
        if F_cmd.shape != (6,) or not all_finite(F_cmd):
            raise ModelError(
                f"{self.gp.model.name}: leg_forces must be 6 finite values, got {F_cmd!r}"
            )
        F = self.applied_forces(F_cmd)
        self._last_applied = F
        return F, F_cmd

    def step(self, state: ObjectState, leg_forces: ArrayLike) -> PlantOutput:
        """Contribution at the grasp for the object state of step k and the step's leg forces.

        ``leg_forces`` (6,) [N] is the command; the actuators apply :meth:`applied_forces` of it.

        Raises:
            ModelError: unless ``leg_forces`` are 6 finite values; for a degenerate leg.
        """
        F, F_cmd = self.actuate(leg_forces)
        work = np.empty(kn.PW_SIZE)
        kn.platform_step(self.params, self.grasp_params, kn.arg(state.x), kn.arg(F), work)
        return output_from(work, F, F_cmd, self.gp.model)


def output_from(
    work: FloatArray, applied: FloatArray, command: FloatArray, model: PlatformModel
) -> PlantOutput:
    """:class:`PlantOutput` from one platform's work buffer of the ``platform_step`` kernel
    (``work`` becomes the read-only storage of its arrays).

    Raises:
        ModelError: if a leg is degenerate (zero or non-finite length or direction).
    """
    work.flags.writeable = False
    H = work[kn.PW_H : kn.PW_H + 36].reshape(6, 6)
    kin = PlatformKinematics(
        lengths=work[kn.PW_LEN : kn.PW_LEN + 6],
        unit_W=H[:3].T,
        rho_W=work[kn.PW_RHO : kn.PW_RHO + 18].reshape(6, 3),
        H=H,
    )
    cond = float(work[kn.PW_COND])
    if cond != cond:
        _degenerate_leg(kin)
    rep = report_from(work[kn.PW_WS : kn.PW_WS + 18], cond)
    return PlantOutput(
        contribution=PlatformContribution(
            inertia=work[kn.PW_J : kn.PW_J + 36].reshape(6, 6),
            bias=work[kn.PW_BIAS : kn.PW_BIAS + 6],
        ),
        kinematics=kin,
        leg_velocity=work[kn.PW_LDOT : kn.PW_LDOT + 6],
        leg_force=applied,
        cond_H=cond,
        stroke_margin_min_m=rep.stroke_margin_min_m,
        workspace=rep,
        leg_force_command=command,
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
        self.gravity_W = kn.arg(gravity_W)
        self.dt = float(dt)
        self.state = initial
        self.step_index = 0
        self.object_params = kn.arg(obj.params.copy())
        # the object needs only the grasp offsets (rotation entries unused: identity)
        self.grasp_params = np.hstack(
            (self.grasps_O, np.tile(np.eye(3).reshape(9), (self.grasps_O.shape[0], 1)))
        )
        # load the compiled step now (from the cache), not at the first step of a run
        n = self.grasps_O.shape[0]
        kn.object_step(
            self.object_params, self.grasp_params, self.gravity_W, _IDENTITY_STATE.copy(),
            np.tile(np.eye(6), (n, 1, 1)), np.zeros((n, 6)), self.dt, np.empty(6),
            np.empty(6 * n), np.empty(kn.X_SIZE),
        )  # fmt: skip

    def set_object(self, obj: ObjectModel) -> None:
        """Change the true object from the next :meth:`step` on (payload change fault)."""
        if not isinstance(obj, ObjectModel):
            raise ModelError(f"obj: {type(obj).__name__} given, required ObjectModel")
        self.obj = obj
        self.object_params = kn.arg(obj.params.copy())

    def grasp_positions(self, state: ObjectState | None = None) -> FloatArray:
        """``r_i = R r_i_b`` (N, 3), world, m."""
        s = self.state if state is None else state
        out: FloatArray = self.grasps_O @ s.R_WO.T
        return out

    def step(self, contributions: Sequence[PlatformContribution]) -> ObjectStepResult:
        """Solve step k from the N contributions and advance to k+1.

        Raises:
            ModelError: if the number of contributions differs from the number of grasps.
            numpy.linalg.LinAlgError: if the combined inertia is not positive definite.
        """
        n = self.grasps_O.shape[0]
        if len(contributions) != n:
            raise ModelError(f"contributions: {len(contributions)} entries, required {n}")
        lam = np.array([c.inertia for c in contributions], dtype=np.float64)
        bias = np.array([c.bias for c in contributions], dtype=np.float64)
        xdd, F_e, x_next = np.empty(6), np.empty(6 * n), np.empty(kn.X_SIZE)
        if not kn.object_step(
            self.object_params,
            self.grasp_params,
            self.gravity_W,
            kn.arg(self.state.x),
            lam,
            bias,
            self.dt,
            xdd,
            F_e,
            x_next,
        ):
            raise not_positive_definite()
        return self._advance(xdd, F_e, x_next)

    def _advance(self, xdd: FloatArray, F_e: FloatArray, x_next: FloatArray) -> ObjectStepResult:
        nxt = ObjectState.trusted(x_next)
        self.state = nxt
        self.step_index += 1
        return ObjectStepResult(xdd=xdd, F_e=F_e, next_state=nxt)


@dataclass(frozen=True, eq=False)
class PlantStepResult:
    """One step of the whole plant: every platform's output, then the object's result."""

    outputs: list[PlantOutput]
    object: ObjectStepResult


class Plant:
    """Every :class:`PlatformPlant` and the :class:`ObjectWorld` of one process, stepped by one
    kernel call (the embedded simulation). The platforms keep their own actuator faults."""

    def __init__(self, platforms: Sequence[PlatformPlant], world: ObjectWorld) -> None:
        if len(platforms) != world.grasps_O.shape[0]:
            raise ModelError(
                f"platforms: {len(platforms)} given, required one per grasp "
                f"({world.grasps_O.shape[0]})"
            )
        self.platforms = list(platforms)
        self.world = world
        self.params = np.array([p.params for p in self.platforms])
        self.grasp_params = np.array([p.grasp_params for p in self.platforms])
        self._forces = np.empty((len(self.platforms), 6))
        self.work = np.empty((len(self.platforms), kn.PW_SIZE))
        self._object = (np.empty(6), np.empty(6 * len(self.platforms)), np.empty(kn.X_SIZE))

    def step(self, commands: Sequence[ArrayLike]) -> PlantStepResult:
        """Every platform's :meth:`PlatformPlant.step` with its command (6,) [N], then
        :meth:`ObjectWorld.step` on their contributions: the world advances to k+1.

        Raises:
            ModelError: on a command that is not 6 finite values or a degenerate leg.
            numpy.linalg.LinAlgError: if the combined inertia is not positive definite.
        """
        n = len(self.platforms)
        if len(commands) != n:
            raise ModelError(f"commands: {len(commands)} given, required {n}")
        applied = [pl.actuate(cmd) for pl, cmd in zip(self.platforms, commands, strict=True)]
        for i, (F, _) in enumerate(applied):
            self._forces[i] = F
        ok = self._run(self._forces)
        outputs = [
            output_from(self.work[i], F, F_cmd, pl.gp.model)
            for i, (pl, (F, F_cmd)) in enumerate(zip(self.platforms, applied, strict=True))
        ]
        if not ok:
            raise not_positive_definite()
        return PlantStepResult(outputs=outputs, object=self.world._advance(*self._object))

    def advance(self, forces: FloatArray) -> ObjectStepResult:
        """The plant step for APPLIED leg forces ``forces`` (N, 6) [N] without per-platform
        output objects (faults are the caller's): one kernel call; every platform's kernel
        results stay in :attr:`work` (N, ``_kernels.PW_SIZE``) until the next call.

        Raises:
            ModelError: unless ``forces`` is a finite (N, 6) array.
            numpy.linalg.LinAlgError: if the combined inertia is not positive definite.
        """
        F = kn.arg(forces)
        if F.shape != self._forces.shape or not all_finite(F):
            raise ModelError(f"forces: {F!r} must be a finite {self._forces.shape} array")
        if not self._run(F):
            raise not_positive_definite()
        return self.world._advance(*self._object)

    def _run(self, forces: FloatArray) -> bool:
        w = self.world
        n = len(self.platforms)
        self.work = np.empty((n, kn.PW_SIZE))
        xdd, F_e, x_next = np.empty(6), np.empty(6 * n), np.empty(kn.X_SIZE)
        self._object = (xdd, F_e, x_next)
        return bool(
            kn.plant_step(
                self.params,
                self.grasp_params,
                w.object_params,
                w.gravity_W,
                kn.arg(w.state.x),
                forces,
                w.dt,
                self.work,
                xdd,
                F_e,
                x_next,
            )
        )
