"""Adaptation: projection, gradient and RLS convergence, filtered regressor identity."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from coop_stewart_control.core import (
    AdaptationConfig,
    AdaptationState,
    ConfigError,
    FilteredRegressor,
    adaptation_step,
    adaptation_step_filtered,
    inertia_from_theta,
    is_physically_consistent,
    project_inertia,
    project_theta,
    regressor,
    regressor_gravity,
    regressor_momentum,
)
from coop_stewart_sim.model.trajectory import MultisineAxis, MultisinePath
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

GRAVITY_W = np.array([0.0, 0.0, -9.81])
#: The paper's true object (36): 200 kg, diag(38, 17, 54) kg m^2.
THETA_TRUE = np.array([200.0, 38.0, 0.0, 0.0, 17.0, 0.0, 54.0])
#: Principal moments of the paper's initial inertia estimate (37) (PHYSICS.md finding K).
PAPER_INITIAL_MOMENTS = np.array([14.79, 35.16, 56.05])


#: What these tests were written for (the settings they do not name): gains 1, a start at the
#: true parameters, loose mass bounds, a 1e-6 kg m^2 eigenvalue floor, no RLS forgetting.
_BASE = {
    "gains": (1.0,) * 7,
    "theta_initial": tuple(THETA_TRUE.tolist()),
    "mass_min_kg": 1e-3,
    "mass_max_kg": 1e6,
    "inertia_eps_kg_m2": 1e-6,
    "rls_forgetting": 1.0,
    "filter_rad_s": 10.0,
}


def _cfg(**changes: Any) -> AdaptationConfig:
    """An :class:`AdaptationConfig` of :data:`_BASE` with ``changes``."""
    return AdaptationConfig(**{**_BASE, **changes})


def _theta(m: float, inertia: np.ndarray) -> np.ndarray:
    return np.array(
        [m, inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1], inertia[1, 2],
         inertia[2, 2]]
    )  # fmt: skip


def _consistent_by_definition(theta: np.ndarray, eps: float, tol: float = 1e-9) -> bool:
    """Independent oracle: a rigid body's inertia is tr(S) I - S with S = second moment >= 0."""
    inertia = inertia_from_theta(theta)
    sigma = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    scale = max(1.0, float(np.max(np.abs(inertia))))
    return bool(
        theta[0] > 0
        and np.min(np.linalg.eigvalsh(sigma)) >= -tol * scale
        and np.min(np.linalg.eigvalsh(inertia)) >= eps - tol * scale
    )


def _excitation_path() -> MultisinePath:
    """Position plus 5-15 deg multisines on roll, pitch, yaw: persistently exciting."""
    return MultisinePath(
        x=MultisineAxis(amplitude=(0.2, 0.05), omega=(0.7, 2.3)),
        y=MultisineAxis(amplitude=(0.15,), omega=(1.1,), phase=(0.5,)),
        z=MultisineAxis(amplitude=(0.1, 0.05), omega=(0.9, 3.1)),
        alpha=MultisineAxis(amplitude=(0.25, 0.1), omega=(1.3, 3.7)),
        beta=MultisineAxis(amplitude=(0.2, 0.1), omega=(1.7, 2.9), phase=(0.3, 1.0)),
        gamma=MultisineAxis(amplitude=(0.25, 0.1), omega=(2.1, 4.3), phase=(-0.4, 0.2)),
    )


# ------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------


@pytest.mark.unit
@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"law": "lms"}, "law"),
        ({"regressor": "fancy"}, "regressor"),
        ({"gains": (1.0,) * 6}, "gains needs 7 entries"),
        ({"gains": (1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0)}, r"gains\.2\n"),
        ({"mass_min_kg": 0.0}, "mass_min_kg"),
        ({"mass_min_kg": 10.0, "mass_max_kg": 5.0}, "mass_max_kg"),
        ({"inertia_eps_kg_m2": -1.0}, "inertia_eps_kg_m2"),
        ({"dead_zone_N": float("nan")}, "dead_zone_N"),
        ({"rls_forgetting": 1.5}, "rls_forgetting"),
        ({"rls_forgetting": 0.0}, "rls_forgetting"),
        ({"rls_initial_cov": 0.0}, "rls_initial_cov"),
        ({"rls_cov_max_trace": -1.0}, "rls_cov_max_trace"),
        ({"filter_rad_s": 0.0}, "filter_rad_s"),
        ({"gain": 1.0}, r"gain\n  Extra inputs are not permitted"),
    ],
)
def test_config_rejects_bad_values_naming_the_key(kwargs: dict[str, object], needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        _cfg(**kwargs)


@pytest.mark.unit
def test_config_is_the_scenarios() -> None:
    """The core takes the scenario's control.adaptation as it is (one type, one set of names)."""
    from coop_stewart_sim.scenario import load_scenario

    from coop_stewart_control import build

    scn = load_scenario("paper")
    assert build.adaptation_config(scn) is scn.control.adaptation
    assert build.position_controller(scn).cfg is scn.control.adaptation
    data = {"law": "rls", "gains": (0.5,) * 7, "theta_initial": (1.0,) * 7, "mass_max_kg": 500.0}
    cfg = AdaptationConfig.model_validate(data)
    assert cfg.law == "rls" and cfg.gain_array.tolist() == [0.5] * 7
    assert np.array_equal(cfg.initial_cov, np.eye(7))


# ------------------------------------------------------------------------------------------
# Physical consistency and projection
# ------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_paper_initial_inertia_is_projected_to_a_realizable_one() -> None:
    rng = np.random.default_rng(20)
    cfg = _cfg(inertia_eps_kg_m2=1e-3)
    axes = Rotation.random(random_state=rng).as_matrix()
    raw = _theta(150.0, axes @ np.diag(PAPER_INITIAL_MOMENTS) @ axes.T)
    assert np.all(np.linalg.eigvalsh(inertia_from_theta(raw)) > 0)  # positive definite ...
    assert not is_physically_consistent(raw)  # ... but not realizable
    assert not _consistent_by_definition(raw, eps=0.0)
    proj = project_theta(raw, cfg)
    assert is_physically_consistent(proj, eps=cfg.inertia_eps_kg_m2)
    assert _consistent_by_definition(proj, eps=cfg.inertia_eps_kg_m2)
    # Closed form: only l3 <= l1 + l2 is violated, by d = 6.10; the projection onto that
    # half-space moves every moment by d/3 along its normal (-1, -1, 1).
    d = PAPER_INITIAL_MOMENTS[2] - PAPER_INITIAL_MOMENTS[0] - PAPER_INITIAL_MOMENTS[1]
    expected = PAPER_INITIAL_MOMENTS + d / 3.0 * np.array([1.0, 1.0, -1.0])
    projected_inertia = inertia_from_theta(proj)
    np.testing.assert_allclose(np.linalg.eigvalsh(projected_inertia), expected, atol=1e-10)
    # Same principal axes.
    in_axes = axes.T @ projected_inertia @ axes
    np.testing.assert_allclose(in_axes, np.diag(expected), atol=1e-10)
    assert proj[0] == 150.0


@pytest.mark.unit
def test_projection_clips_mass_and_floors_eigenvalues() -> None:
    cfg = _cfg(mass_min_kg=10.0, mass_max_kg=300.0, inertia_eps_kg_m2=0.5)
    th = project_theta(np.array([-5.0, 1.0, 0.0, 0.0, 1.0, 0.0, -2.0]), cfg)
    assert th[0] == 10.0
    assert _consistent_by_definition(th, eps=0.5)
    assert project_theta(np.array([900.0, 1.0, 0, 0, 1.0, 0, 1.0]), cfg)[0] == 300.0
    # An all-zero inertia becomes the smallest admissible sphere.
    th0 = project_theta(np.array([50.0, 0, 0, 0, 0, 0, 0]), cfg)
    np.testing.assert_allclose(inertia_from_theta(th0), 0.5 * np.eye(3), atol=1e-14)


@pytest.mark.unit
def test_consistent_parameters_are_left_unchanged() -> None:
    rng = np.random.default_rng(21)
    cfg = _cfg()
    for _ in range(50):
        A = rng.normal(size=(3, 3))
        sigma = A @ A.T + 0.01 * np.eye(3)
        th = _theta(float(rng.uniform(1, 100)), np.trace(sigma) * np.eye(3) - sigma)
        assert is_physically_consistent(th)
        np.testing.assert_array_equal(project_theta(th, cfg), th)
    np.testing.assert_array_equal(project_theta(THETA_TRUE, cfg), THETA_TRUE)


finite = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)


@pytest.mark.unit
@settings(max_examples=150, deadline=None)
@given(st.lists(finite, min_size=7, max_size=7), st.sampled_from([0.0, 1e-3, 1.0]))
def test_projection_properties(values: list[float], eps: float) -> None:
    cfg = _cfg(inertia_eps_kg_m2=eps, mass_min_kg=1e-3, mass_max_kg=1e3)
    th = np.array(values)
    proj = project_theta(th, cfg)
    assert is_physically_consistent(proj, eps=eps)
    assert _consistent_by_definition(proj, eps=eps)
    np.testing.assert_array_equal(project_theta(proj, cfg), proj)  # idempotent
    # Optimality (variational inequality of a convex projection, Frobenius inner product):
    # <X - P(X), Z - P(X)> <= 0 for every consistent Z.
    X, Pm = inertia_from_theta(th), inertia_from_theta(proj)
    rng = np.random.default_rng(abs(hash(tuple(values))) % 2**32)
    scale = max(1.0, float(np.max(np.abs(X))))
    for _ in range(20):
        A = rng.normal(size=(3, 3)) * rng.uniform(0.1, 10.0)
        sigma = A @ A.T
        Z = np.trace(sigma) * np.eye(3) - sigma + eps * np.eye(3)
        assert float(np.sum((X - Pm) * (Z - Pm))) <= 1e-8 * scale**2


@pytest.mark.unit
def test_project_inertia_returns_symmetric_part_when_consistent() -> None:
    M = np.diag([1.0, 2.0, 2.5])
    M[0, 1] = 0.1
    out = project_inertia(M)
    np.testing.assert_allclose(out, 0.5 * (M + M.T), atol=0.0)


# ------------------------------------------------------------------------------------------
# Update laws
# ------------------------------------------------------------------------------------------


def _run_ideal(cfg: AdaptationConfig, theta0: np.ndarray, steps: int, dt: float) -> np.ndarray:
    path = _excitation_path()
    state = AdaptationState.initial(theta0, cfg)
    for k in range(steps):
        s = path.sample(k * dt)
        Y = regressor(s.R, s.w, s.a, s.w_dot, GRAVITY_W)
        state, _ = adaptation_step(state, cfg, Y, Y @ THETA_TRUE, dt)
        assert is_physically_consistent(state.theta_hat, eps=cfg.inertia_eps_kg_m2)
    return np.asarray(state.theta_hat)


@pytest.mark.unit
def test_gradient_law_converges_with_persistent_excitation() -> None:
    cfg = _cfg(law="gradient", gains=(1e-2, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0))
    theta0 = np.array([150.0, 20.0, 0.0, 0.0, 20.0, 0.0, 30.0])
    theta = _run_ideal(cfg, theta0, steps=6000, dt=5e-3)
    np.testing.assert_allclose(theta, THETA_TRUE, rtol=0.0, atol=1e-3)


@pytest.mark.unit
def test_rls_converges() -> None:
    cfg = _cfg(law="rls", rls_initial_cov=1e4, rls_forgetting=0.999)
    theta0 = np.array([150.0, 20.0, 0.0, 0.0, 20.0, 0.0, 30.0])
    theta = _run_ideal(cfg, theta0, steps=2000, dt=5e-3)
    np.testing.assert_allclose(theta, THETA_TRUE, rtol=0.0, atol=1e-6)


@pytest.mark.unit
def test_rls_covariance_cap_limits_windup() -> None:
    cfg = _cfg(law="rls", rls_forgetting=0.9, rls_cov_max_trace=50.0)
    state = AdaptationState.initial(THETA_TRUE * 0.9, cfg)
    Y = regressor(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), GRAVITY_W)  # mass only
    for _ in range(200):
        state, _ = adaptation_step(state, cfg, Y, Y @ THETA_TRUE, 1e-3)
    assert np.trace(state.cov) <= 50.0 * (1 + 1e-12)
    assert abs(state.theta_hat[0] - THETA_TRUE[0]) < 1e-3  # from 20 kg off


@pytest.mark.unit
def test_mass_only_converges_without_rotation() -> None:
    """PHYSICS finding M: with R_d = I only the mass is identifiable; inertia stays put."""
    cfg = _cfg(gains=(5e-2, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0))
    theta0 = np.array([150.0, 20.0, 0.0, 0.0, 20.0, 0.0, 30.0])
    state = AdaptationState.initial(theta0, cfg)
    dt = 1e-3
    for k in range(3000):
        a = np.array([0.0, 0.0, 0.5 * math.sin(k * dt)])
        Y = regressor(np.eye(3), np.zeros(3), a, np.zeros(3), GRAVITY_W)
        state, _ = adaptation_step(state, cfg, Y, Y @ THETA_TRUE, dt)
    assert abs(state.theta_hat[0] - 200.0) < 1e-3
    np.testing.assert_array_equal(state.theta_hat[1:], theta0[1:])


@pytest.mark.unit
def test_dead_zone_and_frozen_law_do_not_update() -> None:
    Y = regressor(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), GRAVITY_W)
    theta0 = THETA_TRUE.copy()
    theta0[0] = 199.0  # E = 9.81 N
    for cfg in (_cfg(dead_zone_N=10.0), _cfg(law="none")):
        state = AdaptationState.initial(theta0, cfg)
        new, E = adaptation_step(state, cfg, Y, Y @ THETA_TRUE, 1e-3)
        assert new is state
        np.testing.assert_allclose(E, [0, 0, -9.81, 0, 0, 0], atol=1e-12)
    cfg = _cfg(dead_zone_N=9.0)
    new, _ = adaptation_step(AdaptationState.initial(theta0, cfg), cfg, Y, Y @ THETA_TRUE, 1e-3)
    assert new.theta_hat[0] > 199.0
    assert new.updates == 1


@pytest.mark.unit
def test_gradient_step_is_explicit_euler_then_projection() -> None:
    rng = np.random.default_rng(22)
    gains = rng.uniform(0.1, 1.0, 7)
    cfg = _cfg(gains=tuple(gains.tolist()))
    Y = rng.normal(size=(6, 7))
    F = rng.normal(size=6)
    state = AdaptationState.initial(THETA_TRUE, cfg)
    new, E = adaptation_step(state, cfg, Y, F, 1e-4)
    expected = THETA_TRUE - 1e-4 * gains * (Y.T @ (Y @ THETA_TRUE - F))
    np.testing.assert_allclose(E, Y @ THETA_TRUE - F, atol=1e-12)
    np.testing.assert_allclose(new.theta_hat, expected, atol=1e-12)  # consistent: no projection


# ------------------------------------------------------------------------------------------
# Filtered regressor
# ------------------------------------------------------------------------------------------


def _mean_wrench(path: MultisinePath, t0: float, dt: float) -> np.ndarray:
    """Exact Newton-Euler wrench averaged over [t0, t0 + dt] (Gauss-Legendre, 4 nodes)."""
    nodes, weights = np.polynomial.legendre.leggauss(4)
    inertia_b = inertia_from_theta(THETA_TRUE)
    m = THETA_TRUE[0]
    total = np.zeros(6)
    for x, wq in zip(nodes, weights, strict=True):
        s = path.sample(t0 + 0.5 * dt * (x + 1.0))
        I_w = s.R @ inertia_b @ s.R.T
        F = np.concatenate([m * (s.a - GRAVITY_W), I_w @ s.w_dot + np.cross(s.w, I_w @ s.w)])
        total += 0.5 * wq * F
    return total


@pytest.mark.unit
@pytest.mark.parametrize("bandwidth", [2.0, 20.0])
def test_filtered_pair_satisfies_identity_on_exact_trajectory(bandwidth: float) -> None:
    """Y_f theta = F_f along a path whose wrench is exact (held over each step as in ZOH)."""
    path = _excitation_path()
    dt = 2e-3
    Yg = regressor_gravity(GRAVITY_W)

    def sample(k: int) -> tuple[np.ndarray, np.ndarray]:
        s = path.sample(k * dt)
        return regressor_momentum(s.R, s.w, s.v), _mean_wrench(path, k * dt, dt)

    Y1, F = sample(0)
    flt = FilteredRegressor.start(bandwidth, Y1, Yg, F)
    worst = 0.0
    for k in range(1, 800):
        Y1, F = sample(k)
        flt = flt.step(Y1, Yg, F, dt)
        Y_f, F_f = flt.pair()
        worst = max(worst, float(np.max(np.abs(Y_f @ THETA_TRUE - F_f))))
    assert np.max(np.abs(F_f)) > 100.0  # the pair is not trivially small
    assert worst < 1e-9  # round-off on wrenches of ~2e3 N
    assert flt.elapsed == pytest.approx(799 * dt)


@pytest.mark.unit
def test_filtered_adaptation_converges() -> None:
    cfg = _cfg(law="rls", regressor="filtered", filter_rad_s=10.0, rls_initial_cov=1e4)
    path = _excitation_path()
    dt = 2e-3
    Yg = regressor_gravity(GRAVITY_W)
    state = AdaptationState.initial(np.array([150.0, 20.0, 0, 0, 20.0, 0, 30.0]), cfg)
    for k in range(1500):
        s = path.sample(k * dt)
        Y1 = regressor_momentum(s.R, s.w, s.v)
        state, _ = adaptation_step_filtered(state, cfg, Y1, Yg, _mean_wrench(path, k * dt, dt), dt)
    np.testing.assert_allclose(state.theta_hat, THETA_TRUE, rtol=0.0, atol=1e-4)
    with pytest.raises(ConfigError, match="regressor"):
        adaptation_step_filtered(state, _cfg(), Y1, Yg, np.zeros(6), dt)


# --------------------------------------------------------------------------------------------
# Fast per-step path
# --------------------------------------------------------------------------------------------


def _projection_reference(theta: np.ndarray, cfg: AdaptationConfig) -> np.ndarray:
    """project_theta as specified: mass clip, eigvalsh test, project_inertia if inconsistent."""
    th = np.array(theta, dtype=np.float64)
    th[0] = min(max(th[0], cfg.mass_min_kg), cfg.mass_max_kg)
    if not is_physically_consistent(th, eps=cfg.inertia_eps_kg_m2, mass_min=0.0):
        p = project_inertia(inertia_from_theta(th), cfg.inertia_eps_kg_m2)
        th[1:] = [p[0, 0], p[0, 1], p[0, 2], p[1, 1], p[1, 2], p[2, 2]]
    return th


@pytest.mark.unit
def test_compiled_consistency_test_only_skips_the_projection_where_it_changes_nothing() -> None:
    """project_theta equals the eigen-decomposition reference bit for bit, also at the boundary
    of the consistent set and far outside it; where the compiled test (the gradient update's)
    says consistent, the projection leaves the inertia unchanged."""
    from coop_stewart_control.core import _kernels as ck

    rng = np.random.default_rng(400)
    skipped = 0
    for k in range(3000):
        eps = (0.0, 1e-6, 1e-3, 0.5)[k % 4]
        cfg = _cfg(mass_min_kg=1.0, mass_max_kg=500.0, inertia_eps_kg_m2=eps)
        A = rng.normal(size=(3, 3))
        scale = 10.0 ** rng.uniform(-3.0, 3.0)
        S = A @ A.T
        kind = k % 4
        if kind == 0:  # second moment as inertia: often violates the triangle inequality
            inertia = S * scale
        elif kind == 1:  # consistent, a relative 1e-10 from a face
            inertia = (np.trace(S) * np.eye(3) - S) * scale
            inertia += rng.normal(scale=1e-10 * scale, size=(3, 3))
        elif kind == 2:  # projected: a hair inside a face, where the estimate usually sits
            inertia = inertia_from_theta(project_theta(_theta(100.0, S * scale), cfg))
            inertia += rng.normal(scale=1e-11 * scale, size=(3, 3))
        else:  # symmetric, indefinite
            inertia = (A + A.T) * scale
        theta = _theta(float(rng.uniform(-10.0, 600.0)), 0.5 * (inertia + inertia.T))
        expected = project_theta(theta, cfg)
        np.testing.assert_array_equal(expected, _projection_reference(theta, cfg))
        if ck.theta_consistent(theta.copy(), eps):
            skipped += 1
            assert is_physically_consistent(expected, eps=eps)
            np.testing.assert_array_equal(expected[1:], theta[1:])
    assert skipped > 500  # the test does decide most consistent cases


@pytest.mark.unit
@pytest.mark.parametrize("law", ["gradient", "rls", "none"])
def test_adaptation_step_shares_one_array_only_where_the_law_allows(law: str) -> None:
    cfg = _cfg(law=law, gains=(0.5,) * 7, rls_forgetting=0.99, mass_min_kg=1.0)
    rng = np.random.default_rng(401)
    state = AdaptationState.initial([150.0, 19.16, -6.08, 6.48, 35.03, 8.94, 51.81], cfg)
    for _ in range(50):
        Y = regressor(
            Rotation.random(random_state=rng).as_matrix(), *rng.normal(size=(3, 3)), GRAVITY_W
        )
        F = Y @ THETA_TRUE + rng.normal(scale=1.0, size=6)
        new, E = adaptation_step(state, cfg, Y, F, 1e-3)
        np.testing.assert_allclose(E, Y @ state.theta_hat - F, rtol=1e-14, atol=1e-10)
        for arr in (new.theta_hat, new.theta_raw, new.cov):
            assert not arr.flags.writeable
        assert is_physically_consistent(new.theta_hat, eps=cfg.inertia_eps_kg_m2)
        state = new
    assert state.updates == (0 if law == "none" else 50)


@pytest.mark.unit
@pytest.mark.parametrize("dead_zone", [0.0, 5.0])
def test_gradient_step_equals_the_formula(dead_zone: float) -> None:
    """adaptation_step's gradient law against (22) written in numpy: E = Y theta - F*,
    theta - dt Gamma Y^T E, then project_theta; no update while |E| <= dead_zone."""
    cfg = _cfg(gains=(0.02, 3.0, 1.0, 1.0, 3.0, 1.0, 3.0), mass_min_kg=10.0,
               dead_zone_N=dead_zone)  # fmt: skip
    rng = np.random.default_rng(402)
    state = AdaptationState.initial([150.0, 19.16, -6.08, 6.48, 35.03, 8.94, 51.81], cfg)
    gains = np.array(cfg.gains)
    updated = skipped = 0
    for _ in range(300):
        R = Rotation.random(random_state=rng).as_matrix()
        w = rng.normal(size=3)
        xdd = rng.normal(size=6)
        Y = regressor(R, w, xdd[:3], xdd[3:], GRAVITY_W)
        truth = state.theta_hat if rng.random() < 0.3 else THETA_TRUE  # sometimes |E| small
        F = Y @ truth + rng.normal(scale=0.1, size=6)
        E_want = Y @ state.theta_hat - F
        got, E = adaptation_step(state, cfg, Y, F, 2e-3)
        np.testing.assert_allclose(E, E_want, rtol=0, atol=1e-12 * np.abs(E_want).max())
        if np.linalg.norm(E_want) <= dead_zone:
            assert got is state
            skipped += 1
            continue
        want = project_theta(state.theta_hat - 2e-3 * gains * (Y.T @ E_want), cfg)
        np.testing.assert_allclose(got.theta_hat, want, rtol=1e-12, atol=1e-12)
        assert got.theta_raw is got.theta_hat and not got.theta_hat.flags.writeable
        assert got.updates == state.updates + 1
        updated += 1
        state = got
    assert updated > 50
    assert skipped > 10 if dead_zone > 0 else skipped == 0
