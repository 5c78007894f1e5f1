"""Rigid-grasp coupling, object model and integrator (PHYSICS.md section 6, checks 5 and 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from coop_stewart_sim.model.coupled import (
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
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.grasp import (
    grasp_map,
    grasp_velocity_bias,
    internal_projector,
    weighted_pinv,
)
from coop_stewart_sim.model.integrator import ObjectState, integrate_step
from coop_stewart_sim.model.platform import (
    inverse_kinematics,
    platform_dynamics,
    reference_hexapod,
)
from coop_stewart_sim.model.rigid_object import (
    ObjectModel,
    newton_euler_wrench,
    object_from_theta,
    object_terms,
    theta_from_object,
)
from coop_stewart_sim.model.so3 import exp_so3, hat, log_so3
from scipy.integrate import solve_ivp

pytestmark = pytest.mark.unit

SEED = 99
OBJECT = ObjectModel(mass=200.0, inertia_B=np.diag([38.0, 17.0, 54.0]))
GRASPS_B = np.array([[0.0, -1.10, -0.10], [0.0, 1.10, -0.10]])


def _system(leg_mass: bool = True) -> CooperativeSystem:
    platforms = (
        reference_hexapod("platform1", (0.0, -1.10, -1.39), leg_mass=leg_mass),
        reference_hexapod("platform2", (0.0, 1.10, -1.39), leg_mass=leg_mass),
    )
    return CooperativeSystem(obj=OBJECT, platforms=platforms, grasp_offsets_B=GRASPS_B)


def _random_state(rng: np.random.Generator, *, at_rest: bool = False) -> np.ndarray:
    p = np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.1, 0.1, 3)
    R = exp_so3(rng.uniform(-0.15, 0.15, 3))
    v, w = (np.zeros(3), np.zeros(3)) if at_rest else (rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3))
    return np.concatenate((p, R.reshape(9), v, w))


def _platform_terms(system: CooperativeSystem, x: np.ndarray):
    """Per platform: (kin, J, eta) at the platform pose and twist implied by the object state."""
    R = x[3:12].reshape(3, 3)
    v, w = x[12:15], x[15:18]
    r_W, p_i, R_i = platform_poses(system, x[:3], R)
    out = []
    for i, plat in enumerate(system.platforms):
        kin = inverse_kinematics(plat, p_i[i], R_i[i])
        J, eta = platform_dynamics(plat, kin, R_i[i], np.concatenate((v + np.cross(w, r_W[i]), w)))
        out.append((kin, J, eta))
    return r_W, out


def test_split_equals_reduced_model_and_object_newton_euler() -> None:
    """The two-process split solves M_c xdd + h_c = G H F and the object obeys M xdd + n = G F_e."""
    system = _system()
    rng = np.random.default_rng(SEED)
    for _ in range(10):
        x = _random_state(rng)
        u = rng.uniform(-2000, 2000, 12)
        xdd, F_e = cooperative_accelerations(x, u, system)
        R, w = x[3:12].reshape(3, 3), x[15:18]
        r_W, terms = _platform_terms(system, x)
        M_c, h_c = reduced_dynamics(
            OBJECT, R, w, r_W, [t[1] for t in terms], [t[2] for t in terms], system.gravity_W
        )
        assert np.linalg.eigvalsh(M_c)[0] > 0.0
        B = object_force_map(r_W, [t[0].H for t in terms])
        np.testing.assert_allclose(M_c @ xdd + h_c, B @ u, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            grasp_map(r_W) @ F_e,
            newton_euler_wrench(OBJECT, R, w, xdd, system.gravity_W),
            atol=1e-9,
        )
        # each platform obeys J t_dot + eta = H F - F_e with t_dot = G^T xdd + Gdot^T xd
        t_dot = grasp_map(r_W).T @ xdd + grasp_velocity_bias(r_W, w)
        for i, (kin, J, eta) in enumerate(terms):
            sl = slice(6 * i, 6 * i + 6)
            np.testing.assert_allclose(J @ t_dot[sl] + eta, kin.H @ u[sl] - F_e[sl], atol=1e-9)


@pytest.mark.parametrize("length", [1.0, 0.5])
def test_internal_leg_forces_change_only_the_internal_wrench(length: float) -> None:
    """Check 5: leg forces H^-1 P xi leave xdd unchanged and shift F_e by exactly P xi."""
    system = _system()
    rng = np.random.default_rng(SEED + 1)
    for _ in range(10):
        x = _random_state(rng)
        u = rng.uniform(-1500, 1500, 12)
        r_W, terms = _platform_terms(system, x)
        G = grasp_map(r_W)
        P = internal_projector(G, weighted_pinv(G, length))
        xi = rng.normal(size=12) * np.tile([300.0] * 3 + [100.0] * 3, 2)
        P_xi = P @ xi
        du = np.concatenate(
            [np.linalg.solve(t[0].H, P_xi[6 * i : 6 * i + 6]) for i, t in enumerate(terms)]
        )
        xdd_0, F_0 = cooperative_accelerations(x, u, system)
        xdd_1, F_1 = cooperative_accelerations(x, u + du, system)
        np.testing.assert_allclose(xdd_1, xdd_0, rtol=0, atol=1e-10)
        np.testing.assert_allclose(F_1 - F_0, P_xi, rtol=0, atol=1e-8)
        np.testing.assert_allclose(P @ (F_1 - F_0), P_xi, atol=1e-8)


def test_static_equilibrium_with_massless_legs() -> None:
    """Check 6: at rest, leg forces that hold the system still carry the total weight."""
    system = _system(leg_mass=False)
    rng = np.random.default_rng(SEED + 2)
    g = 9.81
    total_weight = (OBJECT.mass + sum(p.mass for p in system.platforms)) * g
    for _ in range(10):
        x = _random_state(rng, at_rest=True)
        R = x[3:12].reshape(3, 3)
        r_W, terms = _platform_terms(system, x)
        _, h_c = reduced_dynamics(
            OBJECT, R, np.zeros(3), r_W, [t[1] for t in terms], [t[2] for t in terms],
            system.gravity_W,
        )  # fmt: skip
        B = object_force_map(r_W, [t[0].H for t in terms])
        u = np.linalg.pinv(B) @ h_c  # any solution of B u = h_c holds the system at rest
        xdd, _ = cooperative_accelerations(x, u, system)
        np.testing.assert_allclose(xdd, 0.0, atol=1e-11)
        forces = np.concatenate(
            [u[6 * i : 6 * i + 6, None] * t[0].unit_W for i, t in enumerate(terms)]
        )
        np.testing.assert_allclose(forces.sum(axis=0), [0.0, 0.0, total_weight], rtol=0, atol=1e-8)
        # the moment of all leg forces about the world origin balances that of the weights
        points = np.concatenate(
            [t[0].rho_W + (x[:3] + r_W[i]) for i, t in enumerate(terms)]
        )  # leg top joints
        moment = np.cross(points, forces).sum(axis=0)
        coms = [x[:3]] + [x[:3] + r_W[i] + R @ p.com_P for i, p in enumerate(system.platforms)]
        masses = [OBJECT.mass] + [p.mass for p in system.platforms]
        weight_moment = sum(
            np.cross(c, [0.0, 0.0, -m * g]) for c, m in zip(coms, masses, strict=True)
        )
        np.testing.assert_allclose(moment + weight_moment, 0.0, atol=1e-8)


def test_contribution_api_matches_manual_split() -> None:
    system = _system()
    rng = np.random.default_rng(SEED + 3)
    x = _random_state(rng)
    u = rng.uniform(-1000, 1000, 12)
    R, w = x[3:12].reshape(3, 3), x[15:18]
    r_W, terms = _platform_terms(system, x)
    gdot = grasp_velocity_bias(r_W, w)
    contribs = [
        platform_contribution(J, eta, kin.H, u[6 * i : 6 * i + 6], gdot[6 * i : 6 * i + 6])
        for i, (kin, J, eta) in enumerate(terms)
    ]
    xdd = solve_object_acceleration(OBJECT, R, w, r_W, contribs, system.gravity_W)
    F_e = contact_wrenches(r_W, contribs, xdd)
    xdd_ref, F_ref = cooperative_accelerations(x, u, system)
    np.testing.assert_array_equal(xdd, xdd_ref)
    np.testing.assert_array_equal(F_e, F_ref)
    with pytest.raises(ModelError, match="one per grasp"):
        solve_object_acceleration(OBJECT, R, w, r_W, contribs[:1], system.gravity_W)


def test_cooperative_rhs_layout() -> None:
    system = _system()
    rng = np.random.default_rng(SEED + 4)
    x = _random_state(rng)
    u = rng.uniform(-1000, 1000, 12)
    xdot = cooperative_rhs(0.0, x, u, system)
    xdd, _ = cooperative_accelerations(x, u, system)
    R, v, w = x[3:12].reshape(3, 3), x[12:15], x[15:18]
    np.testing.assert_array_equal(xdot[:3], v)
    np.testing.assert_allclose(xdot[3:12].reshape(3, 3), hat(w) @ R, atol=1e-15)
    np.testing.assert_array_equal(xdot[12:], xdd)
    with pytest.raises(ModelError, match="u: shape"):
        cooperative_rhs(0.0, x, u[:6], system)


# ------------------------------------------------------------------------------ object
def test_object_terms_equal_rate_of_momentum() -> None:
    """n and M: d/dt of linear and angular momentum, by finite differences along a motion."""
    rng = np.random.default_rng(SEED + 5)
    theta = np.array([200.0, 38.0, 1.5, -2.0, 17.0, 0.7, 54.0])
    obj = object_from_theta(theta)
    np.testing.assert_array_equal(theta_from_object(obj), theta)
    g = np.array([0.0, 0.0, -9.81])
    h = 1e-6
    for _ in range(10):
        R0 = exp_so3(rng.normal(size=3))
        v0, w0, a0, alpha0 = rng.normal(size=(4, 3))

        def momentum(t: float, R0=R0, v0=v0, w0=w0, a0=a0, alpha0=alpha0) -> np.ndarray:
            R = exp_so3(w0 * t + 0.5 * alpha0 * t * t) @ R0
            w = w0 + alpha0 * t
            return np.concatenate((obj.mass * (v0 + a0 * t), R @ obj.inertia_B @ R.T @ w))

        dmom = (momentum(h) - momentum(-h)) / (2 * h)
        xdd = np.concatenate((a0, alpha0))
        wrench = newton_euler_wrench(obj, R0, w0, xdd, g)
        np.testing.assert_allclose(
            wrench, dmom - np.concatenate((obj.mass * g, np.zeros(3))), atol=1e-7
        )
        M, n = object_terms(obj, R0, w0, g)
        np.testing.assert_allclose(M, M.T, atol=1e-13)
        np.testing.assert_allclose(M @ xdd + n, wrench, rtol=1e-15, atol=1e-12)


def test_object_model_rejects_unphysical_inertia() -> None:
    # PHYSICS.md finding K: the paper's initial estimate violates the triangle inequality
    with pytest.raises(ModelError, match="triangle inequality"):
        ObjectModel(mass=150.0, inertia_B=np.diag([14.79, 35.16, 56.05]))
    with pytest.raises(ModelError, match="mass: value -1"):
        ObjectModel(mass=-1.0, inertia_B=np.eye(3))
    with pytest.raises(ModelError, match="asymmetry"):
        ObjectModel(mass=1.0, inertia_B=np.array([[1.0, 0.1, 0], [0, 1.0, 0], [0, 0, 1.0]]))
    with pytest.raises(ModelError, match="principal moment"):
        ObjectModel(mass=1.0, inertia_B=np.diag([1.0, 1.0, 0.0]))
    with pytest.raises(ModelError, match=r"theta: shape \(6,\)"):
        object_from_theta(np.ones(6))


# ------------------------------------------------------------------------------ integrator
def test_integrator_keeps_rotation_and_converges_first_order() -> None:
    rng = np.random.default_rng(SEED + 6)
    R0 = exp_so3(rng.normal(size=3))
    state0 = ObjectState(p_W=np.zeros(3), R_WO=R0, v_W=np.ones(3), w_W=np.array([0.3, -0.2, 0.5]))
    a = np.array([0.5, -1.0, 2.0])
    T = 1.0
    errors = []
    for steps in (100, 1000):
        state = state0
        for _ in range(steps):
            state = integrate_step(state, np.concatenate((a, np.zeros(3))), T / steps)
        # constant w: the rotation is exact; p is first order in dt
        assert np.linalg.norm(log_so3(state.R_WO @ (exp_so3(T * state0.w_W) @ R0).T)) < 1e-12
        errors.append(np.linalg.norm(state.p_W - (state0.v_W * T + 0.5 * a * T * T)))
        np.testing.assert_allclose(state.v_W, state0.v_W + a * T, atol=1e-12)
    assert errors[1] == pytest.approx(errors[0] / 10, rel=1e-2)
    assert errors[1] == pytest.approx(0.5 * np.linalg.norm(a) * T * T / 1000, rel=1e-9)


def test_integrator_stays_on_so3_and_tracks_solve_ivp() -> None:
    """Many steps with a varying w_dot: R stays orthonormal, result close to an accurate ODE."""
    w_dot = np.array([0.4, -0.7, 0.2])
    state = ObjectState(
        p_W=np.zeros(3), R_WO=np.eye(3), v_W=np.zeros(3), w_W=np.array([1.0, 2.0, 0.5])
    )
    dt, steps = 1e-3, 5000
    for _ in range(steps):
        state = integrate_step(state, np.concatenate((np.zeros(3), w_dot)), dt)
    np.testing.assert_allclose(state.R_WO @ state.R_WO.T, np.eye(3), atol=1e-12)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        w = np.array([1.0, 2.0, 0.5]) + w_dot * t
        return (hat(w) @ y.reshape(3, 3)).reshape(9)

    sol = solve_ivp(rhs, (0.0, steps * dt), np.eye(3).reshape(9), rtol=1e-11, atol=1e-12)
    R_ref = sol.y[:, -1].reshape(3, 3)
    assert np.linalg.norm(log_so3(state.R_WO @ R_ref.T)) < 5e-3


def test_object_state_validation_and_vector_roundtrip() -> None:
    with pytest.raises(ModelError, match="R_WO: orthonormality"):
        ObjectState(p_W=np.zeros(3), R_WO=2 * np.eye(3), v_W=np.zeros(3), w_W=np.zeros(3))
    with pytest.raises(ModelError, match="p_W: shape"):
        ObjectState(p_W=np.zeros(2), R_WO=np.eye(3), v_W=np.zeros(3), w_W=np.zeros(3))
    with pytest.raises(ModelError, match="dt: value"):
        integrate_step(
            ObjectState(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3)), np.zeros(6), 0.0
        )
    rng = np.random.default_rng(SEED + 7)
    x = _random_state(rng)
    state = ObjectState.from_vector(x)
    np.testing.assert_array_equal(state.as_vector(), x)
    assert math.isclose(float(np.linalg.det(state.R_WO)), 1.0, rel_tol=1e-12)


# ------------------------------------------------------------------------------ scalar kernels
def _dense_grasp_block(r: np.ndarray) -> np.ndarray:
    return np.block([[np.eye(3), np.zeros((3, 3))], [hat(r), np.eye(3)]])


@pytest.mark.parametrize("n", [2, 3, 4])
def test_object_solve_and_contact_wrenches_match_dense_formulas(n: int) -> None:
    """The unrolled congruence and Cholesky equal M + sum G_i Lambda_i G_i^T solved densely."""
    rng = np.random.default_rng(SEED + 8 + n)
    obj = object_from_theta(np.array([200.0, 38.0, 1.5, -2.0, 17.0, 0.7, 54.0]))
    g = np.array([0.0, 0.0, -9.81])
    for _ in range(10):
        R = exp_so3(rng.normal(size=3))
        w = rng.normal(size=3)
        r_W = rng.uniform(-1.5, 1.5, (n, 3))
        contribs = []
        for _ in range(n):
            X = rng.normal(size=(6, 6))
            contribs.append(
                PlatformContribution(
                    inertia=X @ X.T + 5.0 * np.eye(6), bias=rng.normal(size=6) * 300.0
                )
            )
        M, nn = object_terms(obj, R, w, g)
        A = M + sum(
            _dense_grasp_block(r) @ c.inertia @ _dense_grasp_block(r).T
            for r, c in zip(r_W, contribs, strict=True)
        )
        rhs = sum(_dense_grasp_block(r) @ c.bias for r, c in zip(r_W, contribs, strict=True)) - nn
        xdd = solve_object_acceleration(obj, R, w, r_W, contribs, g)
        np.testing.assert_allclose(xdd, np.linalg.solve(A, rhs), rtol=1e-12, atol=1e-12)
        F_e = contact_wrenches(r_W, contribs, xdd)
        F_ref = np.concatenate(
            [
                c.bias - c.inertia @ (_dense_grasp_block(r).T @ xdd)
                for r, c in zip(r_W, contribs, strict=True)
            ]
        )
        np.testing.assert_allclose(F_e, F_ref, rtol=1e-13, atol=1e-10)


def test_object_solve_rejects_an_indefinite_inertia() -> None:
    r_W = GRASPS_B.copy()
    bad = PlatformContribution(inertia=-1e6 * np.eye(6), bias=np.zeros(6))
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        solve_object_acceleration(OBJECT, np.eye(3), np.zeros(3), r_W, [bad, bad], [0, 0, -9.81])


def test_integrated_state_is_read_only_and_consistent() -> None:
    """integrate_step skips the validation, but its states behave like validated ones."""
    rng = np.random.default_rng(SEED + 13)
    x = _random_state(rng)
    state = integrate_step(ObjectState.from_vector(x), rng.normal(size=6), 0.01)
    for arr in (state.p_W, state.R_WO, state.v_W, state.w_W):
        assert not arr.flags.writeable
    again = ObjectState.from_vector(state.as_vector())  # validates: R is a rotation
    np.testing.assert_array_equal(again.as_vector(), state.as_vector())
    np.testing.assert_array_equal(state.xd, np.concatenate((state.v_W, state.w_W)))
    # the next step from the unchecked state equals the step from its validated copy
    a = rng.normal(size=6)
    np.testing.assert_array_equal(
        integrate_step(state, a, 0.01).as_vector(), integrate_step(again, a, 0.01).as_vector()
    )
    with pytest.raises(ModelError, match="xdd"):
        integrate_step(state, np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]), 0.01)
    with pytest.raises(ModelError, match="xdd"):
        integrate_step(state, np.zeros(5), 0.01)
    with pytest.raises(ModelError, match="dt: value"):
        integrate_step(state, np.zeros(6), math.inf)
