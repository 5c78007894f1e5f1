"""Reduced cooperative model against an independent closed-chain multibody solve (check 4).

The oracle is a Pinocchio model of the whole mechanism, built from the platform geometry and
mass data only: the object and every platform are free-flyers; each of the 6N legs is an
RX-RY-PZ chain from its base point (cylinder inertia on the RY link, rod inertia on the PZ link,
axial inertia zero); the actuator force is the PZ joint torque. Constraints: each platform is
welded (6D) to the object at its grasp and each rod tip is tied (3D) to its platform joint.

Two independent solves are used:

* an explicit KKT system ``[[M, -Jc^T], [Jc, 0]] [qdd; lam] = [tau - b; -gamma]`` assembled
  from Pinocchio's CRBA, nonlinear effects, frame Jacobians and classical frame accelerations
  (works for massless legs, whose joint-space inertia is singular);
* ``pinocchio.constraintDynamics`` with ``RigidConstraintModel`` CONTACT_6D / CONTACT_3D (needs
  a positive-definite joint-space inertia, so legs with mass only).

The weld multipliers are the grasp wrenches on the object, ``[f; tau about the grasp]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
from coop_stewart_sim.model.coupled import (
    CooperativeSystem,
    cooperative_accelerations,
    platform_poses,
)
from coop_stewart_sim.model.platform import (
    PlatformModel,
    check_workspace,
    inverse_kinematics,
    platform_dynamics,
    reference_hexapod,
)
from coop_stewart_sim.model.rigid_object import ObjectModel
from coop_stewart_sim.model.so3 import exp_so3

pytestmark = pytest.mark.unit

SEED = 2718
ACC_TOL = 1e-8  # object acceleration [m/s^2, rad/s^2]
WRENCH_TOL = 1e-4  # grasp wrenches [N, N m]
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
OBJECT = ObjectModel(
    mass=200.0, inertia_B=np.array([[38.0, 1.2, -0.4], [1.2, 17.0, 0.9], [-0.4, 0.9, 54.0]])
)


def _rz(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _system(n: int, leg_mass: bool) -> CooperativeSystem:
    bases = [(0.0, -1.10, -1.39), (0.0, 1.10, -1.39), (1.30, 0.0, -1.39)]
    grasps = [(0.0, -1.10, -0.10), (0.0, 1.10, -0.10), (1.30, 0.0, -0.10)]
    rotations = [np.eye(3), np.eye(3), _rz(6.0)]  # platform 3 frame turned 6 deg in the object
    return CooperativeSystem(
        obj=OBJECT,
        platforms=tuple(
            reference_hexapod(f"platform{i + 1}", bases[i], leg_mass=leg_mass) for i in range(n)
        ),
        grasp_offsets_B=np.array(grasps[:n]),
        grasp_rotations=np.array(rotations[:n]),
    )


@dataclass
class _Leg:
    joints: tuple[int, int, int]  # RX, RY, PZ joint ids
    tip: int  # frame at the rod tip (S joint, rod side)
    attach: int  # frame at the platform joint (platform side)


@dataclass
class _Platform:
    joint: int
    grasp: int  # frame on the object at the grasp
    frame: int  # platform reference frame
    legs: list[_Leg]


class ClosedChainOracle:
    """Pinocchio closed-chain model of an object held by N platforms (or one free platform)."""

    def __init__(
        self,
        platforms: tuple[PlatformModel, ...],
        gravity_W: np.ndarray,
        obj: ObjectModel | None = None,
        grasp_offsets_B: np.ndarray | None = None,
        grasp_rotations: np.ndarray | None = None,
    ) -> None:
        model = pin.Model()
        model.gravity = pin.Motion(np.concatenate((gravity_W, np.zeros(3))))
        self.obj_joint = 0
        self.obj_frame = -1
        if obj is not None:
            self.obj_joint = model.addJoint(
                0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "object"
            )
            model.appendBodyToJoint(
                self.obj_joint,
                pin.Inertia(obj.mass, np.zeros(3), obj.inertia_B),
                pin.SE3.Identity(),
            )
            self.obj_frame = model.addFrame(
                pin.Frame("object", self.obj_joint, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
            )
        self.platforms: list[_Platform] = []
        for i, plat in enumerate(platforms):
            grasp = -1
            if obj is not None:
                assert grasp_offsets_B is not None and grasp_rotations is not None
                placement = pin.SE3(grasp_rotations[i], grasp_offsets_B[i])
                grasp = model.addFrame(
                    pin.Frame(f"grasp{i}", self.obj_joint, placement, pin.FrameType.OP_FRAME)
                )
            pj = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), f"platform{i}")
            model.appendBodyToJoint(
                pj, pin.Inertia(plat.mass, plat.com_P, plat.inertia_com_P), pin.SE3.Identity()
            )
            frame = model.addFrame(
                pin.Frame(f"platform{i}", pj, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
            )
            legs = []
            for k in range(6):
                jx = model.addJoint(
                    0, pin.JointModelRX(), pin.SE3(np.eye(3), plat.base_joints_W[k]), f"p{i}l{k}rx"
                )
                jy = model.addJoint(jx, pin.JointModelRY(), pin.SE3.Identity(), f"p{i}l{k}ry")
                cyl = pin.Inertia(
                    plat.cylinder_mass,
                    np.array([0.0, 0.0, plat.cylinder_com_offset]),
                    np.diag([plat.cylinder_inertia, plat.cylinder_inertia, 0.0]),
                )
                model.appendBodyToJoint(jy, cyl, pin.SE3.Identity())
                jz = model.addJoint(jy, pin.JointModelPZ(), pin.SE3.Identity(), f"p{i}l{k}pz")
                rod = pin.Inertia(
                    plat.rod_mass,
                    np.array([0.0, 0.0, -plat.rod_com_offset]),
                    np.diag([plat.rod_inertia, plat.rod_inertia, 0.0]),
                )
                model.appendBodyToJoint(jz, rod, pin.SE3.Identity())
                tip = model.addFrame(
                    pin.Frame(f"p{i}l{k}tip", jz, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
                )
                attach = model.addFrame(
                    pin.Frame(
                        f"p{i}a{k}",
                        pj,
                        pin.SE3(np.eye(3), plat.platform_joints_P[k]),
                        pin.FrameType.OP_FRAME,
                    )
                )
                legs.append(_Leg((jx, jy, jz), tip, attach))
            self.platforms.append(_Platform(pj, grasp, frame, legs))
        self.model = model
        self.data = model.createData()
        self.plat_models = platforms
        self.grasp_offsets_B = grasp_offsets_B
        self.grasp_rotations = grasp_rotations

    # -------------------------------------------------------------------------- state
    def _qv(self, joint: int) -> tuple[int, int]:
        return self.model.joints[joint].idx_q, self.model.joints[joint].idx_v

    def _fk(self, q: np.ndarray, v: np.ndarray, a: np.ndarray | None = None) -> None:
        if a is None:
            pin.forwardKinematics(self.model, self.data, q, v)
        else:
            pin.forwardKinematics(self.model, self.data, q, v, a)
        pin.updateFramePlacements(self.model, self.data)

    def state(
        self,
        poses: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        obj_state: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Consistent (q, v): object from obj_state, platforms welded or given, legs assembled.

        ``poses[i] = (p, R, twist_W)`` is used for platform i when there is no object.
        """
        model, data = self.model, self.data
        q = pin.neutral(model)
        v = np.zeros(model.nv)
        if obj_state is not None:
            p, R = obj_state[:3], obj_state[3:12].reshape(3, 3)
            iq, iv = self._qv(self.obj_joint)
            q[iq : iq + 7] = pin.SE3ToXYZQUAT(pin.SE3(R, p))
            v[iv : iv + 6] = np.concatenate((R.T @ obj_state[12:15], R.T @ obj_state[15:18]))
            self._fk(q, v)
            for plat in self.platforms:  # the platform frame coincides with the grasp frame
                iq, iv = self._qv(plat.joint)
                q[iq : iq + 7] = pin.SE3ToXYZQUAT(data.oMf[plat.grasp])
                v[iv : iv + 6] = pin.getFrameVelocity(model, data, plat.grasp, pin.LOCAL).vector
        else:
            for plat, (p, R, twist) in zip(self.platforms, poses, strict=True):
                iq, iv = self._qv(plat.joint)
                q[iq : iq + 7] = pin.SE3ToXYZQUAT(pin.SE3(R, p))
                # free-flyer velocity is the local twist of its origin
                v[iv : iv + 6] = np.concatenate((R.T @ twist[:3], R.T @ twist[3:]))
        self._fk(q, v)
        for plat, pm in zip(self.platforms, self.plat_models, strict=True):
            for k, leg in enumerate(plat.legs):
                d = data.oMf[leg.attach].translation - pm.base_joints_W[k]
                length = np.linalg.norm(d)
                s = d / length
                q[model.joints[leg.joints[0]].idx_q] = np.arctan2(-s[1], s[2])
                q[model.joints[leg.joints[1]].idx_q] = np.arcsin(s[0])
                q[model.joints[leg.joints[2]].idx_q] = length
        self._fk(q, v)
        pin.computeJointJacobians(model, data, q)
        for plat in self.platforms:
            for leg in plat.legs:
                idx = [model.joints[j].idx_v for j in leg.joints]
                v_attach = pin.getFrameVelocity(model, data, leg.attach, LWA).linear
                J_tip = pin.getFrameJacobian(model, data, leg.tip, LWA)[:3, idx]
                v[idx] = np.linalg.solve(J_tip, v_attach)
        self._fk(q, v)
        return q, v

    def tau(
        self, leg_forces: np.ndarray, external: list[np.ndarray] | None = None, q=None
    ) -> np.ndarray:
        """Joint torques: actuator forces on the PZ joints (+ external wrenches on platforms)."""
        tau = np.zeros(self.model.nv)
        for i, plat in enumerate(self.platforms):
            for k, leg in enumerate(plat.legs):
                tau[self.model.joints[leg.joints[2]].idx_v] = leg_forces[6 * i + k]
            if external is not None:
                pin.computeJointJacobians(self.model, self.data, q)
                J = pin.getFrameJacobian(self.model, self.data, plat.frame, LWA)
                tau += J.T @ external[i]
        return tau

    # -------------------------------------------------------------------------- solves
    def constraint_residuals(self, q: np.ndarray, v: np.ndarray) -> tuple[float, float]:
        self._fk(q, v)
        data = self.data
        pos = vel = 0.0
        for plat in self.platforms:
            pairs = [(leg.tip, leg.attach, 3) for leg in plat.legs]
            if plat.grasp >= 0:
                pairs.append((plat.grasp, plat.frame, 6))
            for a, b, n in pairs:
                pos = max(
                    pos, float(np.max(np.abs(data.oMf[a].translation - data.oMf[b].translation)))
                )
                if n == 6:
                    pos = max(
                        pos, float(np.max(np.abs(data.oMf[a].rotation - data.oMf[b].rotation)))
                    )
                dv = (
                    pin.getFrameVelocity(self.model, data, a, LWA).vector
                    - pin.getFrameVelocity(self.model, data, b, LWA).vector
                )
                vel = max(vel, float(np.max(np.abs(dv[:n]))))
        return pos, vel

    def kkt(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(qdd, weld multipliers (6N,)) from the explicit KKT system."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        self._fk(q, v, np.zeros(model.nv))
        rows, drift = [], []

        def add(a: int, b: int, n: int) -> None:
            Ja = pin.getFrameJacobian(model, data, a, LWA)
            Jb = pin.getFrameJacobian(model, data, b, LWA)
            aa = pin.getFrameClassicalAcceleration(model, data, a, LWA).vector
            ab = pin.getFrameClassicalAcceleration(model, data, b, LWA).vector
            rows.append((Ja - Jb)[:n])
            drift.append((aa - ab)[:n])

        for plat in self.platforms:
            if plat.grasp >= 0:
                add(plat.grasp, plat.frame, 6)
        for plat in self.platforms:
            for leg in plat.legs:
                add(leg.tip, leg.attach, 3)
        Jc = np.vstack(rows)
        gamma = np.concatenate(drift)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        b = pin.nonLinearEffects(model, data, q, v)
        nv, nc = model.nv, Jc.shape[0]
        K = np.block([[M, -Jc.T], [Jc, np.zeros((nc, nc))]])
        sol = np.linalg.solve(K, np.concatenate((tau - b, -gamma)))
        n_weld = 6 * sum(1 for p in self.platforms if p.grasp >= 0)
        return sol[:nv], sol[nv : nv + n_weld]

    def constraint_dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(qdd, grasp wrenches in world (6N,)) from pinocchio.constraintDynamics."""
        model, data = self.model, self.data
        cmodels = pin.StdVec_RigidConstraintModel()
        for i, plat in enumerate(self.platforms):
            placement = pin.SE3(self.grasp_rotations[i], self.grasp_offsets_B[i])
            cmodels.append(
                pin.RigidConstraintModel(
                    pin.ContactType.CONTACT_6D, model, self.obj_joint, placement, plat.joint,
                    pin.SE3.Identity(), pin.ReferenceFrame.LOCAL,
                )
            )  # fmt: skip
        for plat, pm in zip(self.platforms, self.plat_models, strict=True):
            for k, leg in enumerate(plat.legs):
                cmodels.append(
                    pin.RigidConstraintModel(
                        pin.ContactType.CONTACT_3D, model, leg.joints[2], pin.SE3.Identity(),
                        plat.joint, pin.SE3(np.eye(3), pm.platform_joints_P[k]), LWA,
                    )
                )  # fmt: skip
        cdatas = pin.StdVec_RigidConstraintData()
        for cm in cmodels:
            cdatas.append(cm.createData())
        pin.initConstraintDynamics(model, data, cmodels, cdatas)
        prox = pin.ProximalSettings(1e-14, 1e-12, 100)
        qdd = pin.constraintDynamics(model, data, q, v, tau, cmodels, cdatas, prox)
        self._fk(q, v)
        wrenches = []
        for plat, cd in zip(self.platforms, cdatas, strict=False):
            R = self.data.oMf[plat.grasp].rotation  # CONTACT_6D LOCAL: force in the grasp frame
            f = cd.contact_force
            wrenches.append(np.concatenate((R @ f.linear, R @ f.angular)))
        return qdd, np.concatenate(wrenches)

    def object_acceleration(self, q: np.ndarray, v: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        self._fk(q, v, qdd)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.obj_frame, LWA)
        return np.concatenate((acc.linear, acc.angular))

    def platform_acceleration(
        self, i: int, q: np.ndarray, v: np.ndarray, qdd: np.ndarray
    ) -> np.ndarray:
        self._fk(q, v, qdd)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.platforms[i].frame, LWA)
        return np.concatenate((acc.linear, acc.angular))


def _random_object_state(rng: np.random.Generator) -> np.ndarray:
    p = np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.1, 0.1, 3)
    R = exp_so3(rng.uniform(-0.15, 0.15, 3))
    return np.concatenate((p, R.reshape(9), rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)))


def _assert_feasible(system: CooperativeSystem, x: np.ndarray) -> None:
    R = x[3:12].reshape(3, 3)
    _, p_i, R_i = platform_poses(system, x[:3], R)
    for i, plat in enumerate(system.platforms):
        check_workspace(plat, inverse_kinematics(plat, p_i[i], R_i[i]), R_i[i])


def _compare(n: int, leg_mass: bool, trials: int, use_constraint_dynamics: bool) -> None:
    system = _system(n, leg_mass)
    oracle = ClosedChainOracle(
        system.platforms,
        system.gravity_W,
        system.obj,
        system.grasp_offsets_B,
        system.grasp_rotations,
    )
    rng = np.random.default_rng(SEED + 10 * n + int(leg_mass))
    for _ in range(trials):
        x = _random_object_state(rng)
        _assert_feasible(system, x)
        u = rng.uniform(-2000.0, 2000.0, 6 * n)
        q, v = oracle.state([], x)
        pos, vel = oracle.constraint_residuals(q, v)
        assert pos < 1e-12 and vel < 1e-12
        xdd, F_e = cooperative_accelerations(x, u, system)
        tau = oracle.tau(u)
        qdd, lam = oracle.kkt(q, v, tau)
        np.testing.assert_allclose(oracle.object_acceleration(q, v, qdd), xdd, rtol=0, atol=ACC_TOL)
        np.testing.assert_allclose(lam, F_e, rtol=0, atol=WRENCH_TOL)
        if use_constraint_dynamics:
            qdd_cd, F_cd = oracle.constraint_dynamics(q, v, tau)
            np.testing.assert_allclose(
                oracle.object_acceleration(q, v, qdd_cd), xdd, rtol=0, atol=ACC_TOL
            )
            np.testing.assert_allclose(F_cd, F_e, rtol=0, atol=WRENCH_TOL)


def test_two_platforms_with_leg_mass() -> None:
    _compare(2, leg_mass=True, trials=8, use_constraint_dynamics=True)


def test_two_platforms_without_leg_mass() -> None:
    _compare(2, leg_mass=False, trials=8, use_constraint_dynamics=False)


def test_three_platforms_with_leg_mass() -> None:
    _compare(3, leg_mass=True, trials=4, use_constraint_dynamics=True)


def test_three_platforms_without_leg_mass() -> None:
    _compare(3, leg_mass=False, trials=4, use_constraint_dynamics=False)


def test_single_platform_dynamics_with_external_wrench() -> None:
    """One free platform with its legs: J t_dot + eta = H F - F_e for a wrench F_e it applies."""
    plat = reference_hexapod("platform1", (0.0, -1.10, -1.39))
    oracle = ClosedChainOracle((plat,), plat.gravity_W)
    rng = np.random.default_rng(SEED + 1)
    for _ in range(8):
        R = exp_so3(rng.uniform(-0.15, 0.15, 3))
        p = np.array([0.0, -1.10, 0.90]) + rng.uniform(-0.1, 0.1, 3)
        twist = np.concatenate((rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)))
        F = rng.uniform(-2000.0, 2000.0, 6)
        F_e = rng.normal(size=6) * 300.0  # applied BY the platform, so -F_e acts ON it
        q, v = oracle.state([(p, R, twist)])
        qdd, _ = oracle.kkt(q, v, oracle.tau(F, [-F_e], q))
        t_dot = oracle.platform_acceleration(0, q, v, qdd)
        kin = inverse_kinematics(plat, p, R)
        J, eta = platform_dynamics(plat, kin, R, twist)
        np.testing.assert_allclose(J @ t_dot + eta, kin.H @ F - F_e, rtol=0, atol=1e-8)
