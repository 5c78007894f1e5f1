"""Regressor Y: Newton-Euler identity, momentum form by finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from coop_stewart_control.core import (
    ControlError,
    inertia_from_theta,
    inertia_L,
    regressor,
    regressor_gravity,
    regressor_momentum,
    theta_from_inertia,
)
from coop_stewart_sim.model.trajectory import MultisineAxis, MultisinePath
from scipy.spatial.transform import Rotation

GRAVITY_W = np.array([0.0, 0.0, -9.81])


def _random_body(rng: np.random.Generator) -> tuple[float, np.ndarray, np.ndarray]:
    """Random mass, full (non-diagonal) consistent inertia, and theta built by hand."""
    m = float(rng.uniform(1.0, 300.0))
    A = rng.normal(size=(3, 3))
    sigma = A @ A.T  # second moment of mass, PSD
    inertia = np.trace(sigma) * np.eye(3) - sigma
    theta = np.array(
        [m, inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1], inertia[1, 2],
         inertia[2, 2]]
    )  # fmt: skip
    return m, inertia, theta


def _newton_euler(m, inertia_b, R, w, p_dd, w_dot):  # type: ignore[no-untyped-def]
    I_w = R @ inertia_b @ R.T
    return np.concatenate([m * (p_dd - GRAVITY_W), I_w @ w_dot + np.cross(w, I_w @ w)])


@pytest.mark.unit
def test_inertia_L_reproduces_matrix_vector_product() -> None:
    rng = np.random.default_rng(10)
    for _ in range(20):
        _, inertia, theta = _random_body(rng)
        a = rng.normal(size=3)
        np.testing.assert_allclose(inertia_L(a) @ theta[1:], inertia @ a, rtol=1e-14, atol=1e-13)
        np.testing.assert_array_equal(inertia_from_theta(theta), inertia)
        np.testing.assert_array_equal(theta_from_inertia(theta[0], inertia), theta)


@pytest.mark.unit
def test_regressor_equals_newton_euler() -> None:
    rng = np.random.default_rng(11)
    for _ in range(200):
        m, inertia, theta = _random_body(rng)
        R = Rotation.random(random_state=rng).as_matrix()
        w, p_dd, w_dot = rng.normal(scale=2.0, size=(3, 3))
        Y = regressor(R, w, p_dd, w_dot, GRAVITY_W)
        assert Y.shape == (6, 7)
        expected = _newton_euler(m, inertia, R, w, p_dd, w_dot)
        scale = max(1.0, float(np.max(np.abs(expected))))
        np.testing.assert_allclose(Y @ theta, expected, rtol=0.0, atol=1e-12 * scale)


@pytest.mark.unit
def test_regressor_structure() -> None:
    rng = np.random.default_rng(12)
    R = Rotation.random(random_state=rng).as_matrix()
    Y = regressor(R, rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), GRAVITY_W)
    np.testing.assert_array_equal(Y[:3, 1:], 0.0)
    np.testing.assert_array_equal(Y[3:, 0], 0.0)
    # At rest the object only needs its weight: F_o = [m * 9.81 e_z; 0].
    Y0 = regressor(R, np.zeros(3), np.zeros(3), np.zeros(3), GRAVITY_W)
    theta = np.array([2.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(Y0 @ theta, [0, 0, 2 * 9.81, 0, 0, 0], atol=1e-15)


@pytest.mark.unit
def test_momentum_regressor_is_momentum() -> None:
    rng = np.random.default_rng(13)
    for _ in range(20):
        m, inertia, theta = _random_body(rng)
        R = Rotation.random(random_state=rng).as_matrix()
        w, v = rng.normal(size=(2, 3))
        expected = np.concatenate([m * v, R @ inertia @ R.T @ w])
        np.testing.assert_allclose(regressor_momentum(R, w, v) @ theta, expected, atol=1e-12)
    np.testing.assert_allclose(
        regressor_gravity(GRAVITY_W) @ theta, np.concatenate([-m * GRAVITY_W, np.zeros(3)])
    )


@pytest.mark.unit
def test_momentum_form_equals_time_derivative_of_momentum() -> None:
    """F_o = d/dt(Y1 theta) + Yg theta, with d/dt by central differences along a smooth path."""
    rng = np.random.default_rng(14)
    path = MultisinePath(
        x=MultisineAxis(amplitude=(0.3,), omega=(0.9,)),
        z=MultisineAxis(amplitude=(0.2,), omega=(1.4,), phase=(0.3,)),
        alpha=MultisineAxis(amplitude=(0.5, 0.1), omega=(1.3, 2.9)),
        beta=MultisineAxis(amplitude=(0.4,), omega=(1.7,), phase=(1.0,)),
        gamma=MultisineAxis(amplitude=(0.6,), omega=(2.1,), phase=(-0.4,)),
    )
    h = 1e-5
    for _ in range(5):
        _, _, theta = _random_body(rng)
        for t in rng.uniform(0.0, 10.0, 5):
            sm, s0, sp = path.sample(t - h), path.sample(t), path.sample(t + h)
            d_momentum = (
                (regressor_momentum(sp.R, sp.w, sp.v) - regressor_momentum(sm.R, sm.w, sm.v))
                @ theta
                / (2 * h)
            )
            lhs = d_momentum + regressor_gravity(GRAVITY_W) @ theta
            rhs = regressor(s0.R, s0.w, s0.a, s0.w_dot, GRAVITY_W) @ theta
            np.testing.assert_allclose(lhs, rhs, rtol=0.0, atol=1e-6 * np.max(np.abs(rhs)))


@pytest.mark.unit
def test_bad_inputs_raise_control_error_naming_argument() -> None:
    with pytest.raises(ControlError, match="w_dot"):
        regressor(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(2), GRAVITY_W)
    with pytest.raises(ControlError, match="p_ddot"):
        regressor(np.eye(3), np.zeros(3), [np.nan, 0, 0], np.zeros(3), GRAVITY_W)
    with pytest.raises(ControlError, match="theta"):
        inertia_from_theta(np.zeros(6))
