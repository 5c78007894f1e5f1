"""SO(3) helpers against scipy.spatial.transform.Rotation and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from coop_stewart_sim.model.so3 import (
    euler_rate_matrix_zyx,
    euler_rate_matrix_zyx_dot,
    exp_so3,
    hat,
    log_so3,
    rot_zyx,
    vee,
    zyx_from_rot,
)
from scipy.spatial.transform import Rotation

pytestmark = pytest.mark.unit

SEED = 20261213


def _random_axis(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


def test_hat_vee_cross() -> None:
    rng = np.random.default_rng(SEED)
    for _ in range(50):
        a, b = rng.normal(size=(2, 3))
        np.testing.assert_allclose(hat(a) @ b, np.cross(a, b), rtol=0, atol=1e-14)
        np.testing.assert_array_equal(vee(hat(a)), a)
        assert np.array_equal(hat(a), -hat(a).T)


def test_exp_matches_scipy_over_all_angles() -> None:
    rng = np.random.default_rng(SEED + 1)
    angles = np.concatenate(
        ([0.0, 1e-12, 1e-9, 1e-7, 1e-6, 1.0001e-6, 1e-5, 1e-3], rng.uniform(0, math.pi, 40))
    )
    for angle in angles:
        phi = angle * _random_axis(rng)
        expected = Rotation.from_rotvec(phi).as_matrix()
        np.testing.assert_allclose(exp_so3(phi), expected, rtol=0, atol=2e-15)


def test_log_matches_scipy_and_inverts_exp() -> None:
    rng = np.random.default_rng(SEED + 2)
    for _ in range(200):
        phi = rng.uniform(0, math.pi - 1e-6) * _random_axis(rng)
        R = Rotation.from_rotvec(phi).as_matrix()
        np.testing.assert_allclose(log_so3(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-12)
        np.testing.assert_allclose(log_so3(R), phi, atol=1e-9)


@pytest.mark.parametrize("angle", [0.0, 1e-14, 1e-11, 1e-9, 1e-8, 1e-6, 1e-4])
def test_log_near_identity(angle: float) -> None:
    rng = np.random.default_rng(SEED + 3)
    for _ in range(10):
        phi = angle * _random_axis(rng)
        R = Rotation.from_rotvec(phi).as_matrix()
        np.testing.assert_allclose(log_so3(R), phi, rtol=0, atol=1e-15 + 1e-12 * angle)


@pytest.mark.parametrize("gap", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_log_near_pi(gap: float) -> None:
    rng = np.random.default_rng(SEED + 4)
    for _ in range(10):
        axis = _random_axis(rng)
        phi = (math.pi - gap) * axis
        R = Rotation.from_rotvec(phi).as_matrix()
        got = log_so3(R)
        assert np.linalg.norm(got) <= math.pi + 1e-12
        np.testing.assert_allclose(Rotation.from_rotvec(got).as_matrix(), R, atol=1e-13)
        if gap == 0.0:  # sign is arbitrary at exactly pi
            assert min(np.linalg.norm(got - phi), np.linalg.norm(got + phi)) < 1e-7
        else:
            np.testing.assert_allclose(got, phi, atol=1e-7)


def test_rot_zyx_matches_scipy_intrinsic_zyx() -> None:
    rng = np.random.default_rng(SEED + 5)
    for _ in range(50):
        alpha, gamma = rng.uniform(-math.pi, math.pi, 2)
        beta = rng.uniform(-math.pi / 2, math.pi / 2)
        expected = Rotation.from_euler("ZYX", [alpha, beta, gamma]).as_matrix()
        R = rot_zyx(alpha, beta, gamma)
        np.testing.assert_allclose(R, expected, atol=1e-15)
        np.testing.assert_allclose(zyx_from_rot(R), (alpha, beta, gamma), atol=1e-12)


def test_zyx_gimbal_lock_reconstructs_rotation() -> None:
    for beta in (math.pi / 2, -math.pi / 2):
        R = rot_zyx(0.4, beta, -0.3)
        a, b, g = zyx_from_rot(R)
        assert g == 0.0
        np.testing.assert_allclose(rot_zyx(a, b, g), R, atol=1e-12)


def _angular_velocity_fd(phi_of_t, t: float, h: float = 1e-6) -> np.ndarray:
    """World angular velocity vee(R_dot R^T) by central differences of R(t)."""
    r_plus = rot_zyx(*phi_of_t(t + h))
    r_minus = rot_zyx(*phi_of_t(t - h))
    r_dot = (r_plus - r_minus) / (2 * h)
    return vee(r_dot @ rot_zyx(*phi_of_t(t)).T)


def test_euler_rate_matrix_against_finite_differences() -> None:
    rng = np.random.default_rng(SEED + 6)
    for _ in range(20):
        a0, b0, g0 = rng.uniform(-1.2, 1.2, 3)
        ad, bd, gd = rng.normal(size=3)

        def phi(t: float, a0=a0, b0=b0, g0=g0, ad=ad, bd=bd, gd=gd) -> tuple[float, ...]:
            return (a0 + ad * t, b0 + bd * t, g0 + gd * t)

        w_fd = _angular_velocity_fd(phi, 0.0)
        w = euler_rate_matrix_zyx(a0, b0) @ np.array([gd, bd, ad])
        np.testing.assert_allclose(w, w_fd, atol=1e-8)
        h = 1e-6
        t_dot_fd = (
            euler_rate_matrix_zyx(a0 + ad * h, b0 + bd * h)
            - euler_rate_matrix_zyx(a0 - ad * h, b0 - bd * h)
        ) / (2 * h)
        np.testing.assert_allclose(euler_rate_matrix_zyx_dot(a0, b0, ad, bd), t_dot_fd, atol=1e-8)
