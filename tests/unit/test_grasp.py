"""Grasp map, weighted inverse and internal subspace (PHYSICS.md section 6, checks 1 and 2)."""

from __future__ import annotations

import numpy as np
import pytest
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.grasp import (
    grasp_map,
    grasp_velocity_bias,
    internal_projector,
    internal_wrench_components,
    weighted_pinv,
)
from coop_stewart_sim.model.so3 import exp_so3

pytestmark = pytest.mark.unit

SEED = 777


def _random_grasps(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(-1.5, 1.5, size=(n, 3))


def _twists_by_definition(r_W: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.concatenate([np.concatenate((v + np.cross(w, r), w)) for r in r_W])


@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize("length", [1.0, 0.25, 3.0])
def test_weighted_inverse_and_projector(n: int, length: float) -> None:
    rng = np.random.default_rng(SEED + n)
    r_W = _random_grasps(rng, n)
    G = grasp_map(r_W)
    assert G.shape == (6, 6 * n)
    G_pinv = weighted_pinv(G, length)
    np.testing.assert_allclose(G @ G_pinv, np.eye(6), rtol=0, atol=1e-12)
    P = internal_projector(G, G_pinv)
    assert np.linalg.matrix_rank(P, tol=1e-9) == 6 * n - 6
    np.testing.assert_allclose(G @ P, 0.0, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)


def test_unit_weight_is_moore_penrose() -> None:
    rng = np.random.default_rng(SEED)
    G = grasp_map(_random_grasps(rng, 2))
    np.testing.assert_allclose(weighted_pinv(G), np.linalg.pinv(G), atol=1e-13)


def test_weighted_split_is_unit_independent() -> None:
    """Finding F: with l scaled with the unit, the internal part is the same physical wrench."""
    rng = np.random.default_rng(SEED + 10)
    r_m = _random_grasps(rng, 3)
    F_si = rng.normal(size=18) * np.tile([100.0, 100.0, 100.0, 30.0, 30.0, 30.0], 3)
    to_mm = np.tile([1.0, 1.0, 1.0, 1000.0, 1000.0, 1000.0], 3)  # N stays N, N m -> N mm
    G_si = grasp_map(r_m)
    G_mm = grasp_map(1000.0 * r_m)
    for length in (0.5, 2.0):
        P_si = internal_projector(G_si, weighted_pinv(G_si, length))
        P_mm = internal_projector(G_mm, weighted_pinv(G_mm, 1000.0 * length))
        np.testing.assert_allclose(P_mm @ (to_mm * F_si), to_mm * (P_si @ F_si), rtol=1e-10)
    # the Moore-Penrose split (l = 1 in either unit) is not unit independent
    P_si = internal_projector(G_si, weighted_pinv(G_si))
    P_mm = internal_projector(G_mm, weighted_pinv(G_mm))
    assert np.max(np.abs(P_mm @ (to_mm * F_si) - to_mm * (P_si @ F_si))) > 1e-3


@pytest.mark.parametrize("n", [2, 3])
def test_grasp_map_kinematics_and_power_duality(n: int) -> None:
    rng = np.random.default_rng(SEED + 20 + n)
    for _ in range(10):
        r_W = _random_grasps(rng, n)
        v, w = rng.normal(size=(2, 3))
        xd = np.concatenate((v, w))
        G = grasp_map(r_W)
        np.testing.assert_allclose(G.T @ xd, _twists_by_definition(r_W, v, w), atol=1e-14)
        F_e = rng.normal(size=6 * n) * 100.0
        # total wrench about the CoM, by definition
        f_tot = sum(F_e[6 * i : 6 * i + 3] for i in range(n))
        t_tot = sum(
            F_e[6 * i + 3 : 6 * i + 6] + np.cross(r_W[i], F_e[6 * i : 6 * i + 3]) for i in range(n)
        )
        np.testing.assert_allclose(G @ F_e, np.concatenate((f_tot, t_tot)), atol=1e-11)
        assert xd @ (G @ F_e) == pytest.approx((G.T @ xd) @ F_e, rel=1e-13, abs=1e-10)


def test_twist_derivative_by_finite_differences() -> None:
    """Check 2: t_dot = G^T xdd + Gdot^T xd, with r_i = R(t) r_i_b."""
    rng = np.random.default_rng(SEED + 30)
    h = 1e-5
    for n in (2, 3):
        r_b = _random_grasps(rng, n)
        R0 = exp_so3(rng.normal(size=3))
        v0, w0, a0, alpha0 = rng.normal(size=(4, 3))

        def twists(t: float, r_b=r_b, R0=R0, v0=v0, w0=w0, a0=a0, alpha0=alpha0) -> np.ndarray:
            # second-order accurate rotation for constant angular acceleration
            R = exp_so3(w0 * t + 0.5 * alpha0 * t * t) @ R0
            return grasp_map(r_b @ R.T).T @ np.concatenate((v0 + a0 * t, w0 + alpha0 * t))

        t_dot_fd = (twists(h) - twists(-h)) / (2 * h)
        r_W = r_b @ R0.T
        xdd = np.concatenate((a0, alpha0))
        t_dot = grasp_map(r_W).T @ xdd + grasp_velocity_bias(r_W, w0)
        np.testing.assert_allclose(t_dot, t_dot_fd, atol=1e-7)


def test_internal_wrench_components() -> None:
    rng = np.random.default_rng(SEED + 40)
    r_1, r_2 = _random_grasps(rng, 2)
    e = (r_2 - r_1) / np.linalg.norm(r_2 - r_1)
    f_1, tau_1 = rng.normal(size=(2, 3))
    comp = internal_wrench_components(f_1, tau_1, r_1, r_2)
    np.testing.assert_allclose(comp.squeeze * e + comp.shear, f_1, atol=1e-15)
    np.testing.assert_allclose(comp.torsion * e + comp.bending, tau_1, atol=1e-15)
    assert abs(comp.shear @ e) < 1e-15
    assert abs(comp.bending @ e) < 1e-15
    # a pure squeeze that is internal (G F = 0) has no shear or bending
    G = grasp_map(np.array([r_1, r_2]))
    F = np.concatenate((150.0 * e, np.zeros(3), -150.0 * e, np.zeros(3)))
    np.testing.assert_allclose(G @ F, 0.0, atol=1e-12)
    pure = internal_wrench_components(F[:3], F[3:6], r_1, r_2)
    assert pure.squeeze == pytest.approx(150.0, rel=1e-14)
    np.testing.assert_allclose(pure.shear, 0.0, atol=1e-12)


def test_bad_inputs_raise_model_error() -> None:
    with pytest.raises(ModelError, match="N >= 2"):
        grasp_map(np.zeros((1, 3)))
    with pytest.raises(ModelError, match="violates limit > 0"):
        weighted_pinv(grasp_map(np.eye(3)[:2]), 0.0)
    with pytest.raises(ModelError, match="grasp distance"):
        internal_wrench_components(np.ones(3), np.ones(3), np.ones(3), np.ones(3))
