"""Internal-force integrator: output always in null(G) while the object rotates."""

from __future__ import annotations

import numpy as np
import pytest
from coop_stewart_control.core import (
    ConfigError,
    InternalForceConfig,
    InternalForceState,
    internal_force_step,
    rotate_grasp_wrenches,
)
from scipy.spatial.transform import Rotation


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def grasp_map(r_W: list[np.ndarray]) -> np.ndarray:
    cols = [np.block([[np.eye(3), np.zeros((3, 3))], [skew(r), np.eye(3)]]) for r in r_W]
    return np.hstack(cols)


def projector(G: np.ndarray, length: float) -> np.ndarray:
    n = G.shape[1] // 6
    w_inv = np.diag(np.tile([1.0, 1.0, 1.0, length**2, length**2, length**2], n))
    G_pinv = w_inv @ G.T @ np.linalg.inv(G @ w_inv @ G.T)
    return np.eye(6 * n) - G_pinv @ G


def rot6(R: np.ndarray, n: int) -> np.ndarray:
    return np.kron(np.eye(2 * n), R)


def rotation_at(t: float) -> np.ndarray:
    """A tumbling object: large rotation about a moving axis."""
    return Rotation.from_rotvec([0.9 * np.sin(0.7 * t), 1.3 * t, 0.4 * np.cos(1.1 * t)]).as_matrix()


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize("length", [1.0, 0.3])
def test_output_stays_in_null_of_G_while_rotating(n: int, length: float) -> None:
    rng = np.random.default_rng(100 + n)
    r_b = [rng.uniform(-1.2, 1.2, 3) for _ in range(n)]
    cfg = InternalForceConfig(
        n_grasps=n,
        K_f=rng.uniform(0.5, 5.0, 6 * n),
        F_int_d_O=rng.normal(scale=200.0, size=6 * n),  # deliberately not in null(G)
    )
    state = InternalForceState.zeros(n)
    dt = 2e-3
    for k in range(400):
        R = rotation_at(k * dt)
        G = grasp_map([R @ r for r in r_b])
        P = projector(G, length)
        F_meas = rng.normal(scale=300.0, size=6 * n)  # raw, also not projected
        state, out = internal_force_step(state, cfg, F_meas, R, P, dt)
        scale = max(1.0, float(np.max(np.abs(out))))
        np.testing.assert_allclose(G @ out, 0.0, atol=1e-9 * scale)
        np.testing.assert_allclose(
            G @ state.y_W(R), 0.0, atol=1e-9 * max(1.0, np.abs(state.y_O).max())
        )
        np.testing.assert_allclose(G @ state.e_f_W, 0.0, atol=1e-9 * 1e3)
    assert np.linalg.norm(state.y_O) > 1.0  # it did integrate something


@pytest.mark.unit
def test_integrator_is_exact_in_object_coordinates() -> None:
    """A constant object-frame error integrates linearly although the world view rotates."""
    rng = np.random.default_rng(110)
    n = 3
    r_b = [rng.uniform(-1.0, 1.0, 3) for _ in range(n)]
    G_b = grasp_map(r_b)
    P_b = projector(G_b, 1.0)
    F_d_O = P_b @ rng.normal(scale=100.0, size=6 * n)
    c_O = P_b @ rng.normal(scale=10.0, size=6 * n)  # constant internal error, object frame
    K_f = 0.7
    cfg = InternalForceConfig(n_grasps=n, K_f=K_f, F_int_d_O=F_d_O)
    state = InternalForceState.zeros(n)
    dt, steps = 1e-3, 500
    for k in range(steps):
        R = rotation_at(k * dt)
        P = rot6(R, n) @ P_b @ rot6(R, n).T  # projector at the rotated configuration
        F_meas_W = rot6(R, n) @ (F_d_O + c_O)
        state, out = internal_force_step(state, cfg, F_meas_W, R, P, dt)
    np.testing.assert_allclose(state.y_O, steps * dt * c_O, atol=1e-10)
    expected_W = rot6(R, n) @ (F_d_O - K_f * steps * dt * c_O)
    np.testing.assert_allclose(out, expected_W, atol=1e-9)


@pytest.mark.unit
def test_zero_gain_returns_the_setpoint_rotated_with_the_object() -> None:
    rng = np.random.default_rng(111)
    n = 2
    r_b = [np.array([0.0, -1.1, -0.1]), np.array([0.0, 1.1, -0.1])]
    P_b = projector(grasp_map(r_b), 1.0)
    squeeze_O = P_b @ np.array([0, 100.0, 0, 0, 0, 0, 0, -100.0, 0, 0, 0, 0])
    np.testing.assert_allclose(squeeze_O, [0, 100.0, 0, 0, 0, 0, 0, -100.0, 0, 0, 0, 0], atol=1e-12)
    cfg = InternalForceConfig(n_grasps=n, F_int_d_O=squeeze_O)
    R = Rotation.random(random_state=rng).as_matrix()
    P = rot6(R, n) @ P_b @ rot6(R, n).T
    _, out = internal_force_step(InternalForceState.zeros(n), cfg, rng.normal(size=12), R, P, 1e-3)
    np.testing.assert_allclose(out, rot6(R, n) @ squeeze_O, atol=1e-12)


@pytest.mark.unit
def test_rotate_grasp_wrenches_is_blockwise() -> None:
    rng = np.random.default_rng(112)
    R = Rotation.random(random_state=rng).as_matrix()
    X = rng.normal(size=18)
    np.testing.assert_allclose(rotate_grasp_wrenches(R, X), rot6(R, 3) @ X, atol=1e-14)
    np.testing.assert_allclose(
        rotate_grasp_wrenches(R.T, rotate_grasp_wrenches(R, X)), X, atol=1e-14
    )


@pytest.mark.unit
@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"n_grasps": 1}, "n_grasps"),
        ({"n_grasps": 2, "K_f": -1.0}, "K_f"),
        ({"n_grasps": 2, "K_f": np.ones(6)}, "K_f"),
        ({"n_grasps": 2, "K_f": np.r_[np.ones(11), -1.0]}, r"K_f\[11\]"),
        ({"n_grasps": 2, "F_int_d_O": np.zeros(18)}, "F_int_d_O"),
        ({"n_grasps": 2, "F_int_d_O": np.full(12, np.inf)}, "F_int_d_O"),
    ],
)
def test_config_validation_names_the_key(kwargs: dict[str, object], needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        InternalForceConfig(**kwargs)  # type: ignore[arg-type]


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3])
def test_internal_force_controller_equals_the_public_functions(n: int) -> None:
    """The controller's per-step fast path against its step composed of the public functions."""
    import dataclasses

    from coop_stewart_control.core.controllers import InternalForceController
    from coop_stewart_sim.model.grasp import grasp_geometry
    from coop_stewart_sim.model.integrator import ObjectState
    from coop_stewart_sim.model.plant import GraspedPlatform, platform_state_at_grasp
    from coop_stewart_sim.model.platform import inverse_kinematics, reference_hexapod

    rng = np.random.default_rng(300 + n)
    gps = []
    for i in range(n):
        angle = 2.0 * np.pi * i / n
        radial = 1.1 * np.array([np.sin(angle), -np.cos(angle), 0.0])
        model = reference_hexapod(f"p{i}", radial + np.array([0.0, 0.0, -1.39]))
        grasp = radial + np.array([0.0, 0.0, -0.1])
        gps.append(GraspedPlatform(model=model, grasp_O=grasp, R_OG=np.eye(3)))
    cfg = InternalForceConfig(
        n_grasps=n, K_f=rng.uniform(0.0, 30.0, 6 * n), F_int_d_O=rng.normal(scale=200, size=6 * n)
    )
    ctrl = InternalForceController(gps, cfg, length_scale_m=0.7)
    ref_state = InternalForceState.zeros(n)
    dt = 1e-3
    F_e = None
    for k in range(30):
        if k == 15:  # a grasp_offset fault reassigns the controller's grasps
            moved = dataclasses.replace(gps[0], grasp_O=gps[0].grasp_O + np.array([0.01, 0, 0]))
            ctrl.platforms = [moved, *ctrl.platforms[1:]]
        R = Rotation.from_rotvec(rng.normal(scale=0.1, size=3)).as_matrix()
        state = ObjectState(
            np.array([0.0, 0.0, 1.0]) + rng.normal(scale=0.02, size=3), R, rng.normal(size=3),
            rng.normal(size=3),
        )  # fmt: skip
        # reference: the previous implementation, public functions only
        geo = grasp_geometry(ctrl.platforms, R, 0.7)
        ref = geo.P @ rotate_grasp_wrenches(R, cfg.setpoint_O)
        if F_e is None:
            meas = np.zeros(6 * n)
            out = geo.P @ rotate_grasp_wrenches(R, cfg.setpoint_O - cfg.gains * ref_state.y_O)
        else:
            meas = geo.P @ F_e
            ref_state, out = internal_force_step(ref_state, cfg, meas, R, geo.P, dt)
        H = []
        for gp in ctrl.platforms:
            p_i, R_WP, _, _ = platform_state_at_grasp(gp, state)
            H.append(inverse_kinematics(gp.model, p_i, R_WP).H)
        F = np.concatenate(
            [np.linalg.solve(H_i, out[6 * i : 6 * i + 6]) for i, H_i in enumerate(H)]
        )
        got = ctrl.step(state, F_e, dt)
        for name, want in (
            ("F_internal", F), ("reference_W", ref), ("measured_W", meas), ("output_W", out),
            ("P", geo.P),
        ):  # fmt: skip
            scale = max(1.0, float(np.max(np.abs(want))))
            np.testing.assert_allclose(
                getattr(got, name), want, rtol=0, atol=1e-12 * scale, err_msg=name
            )
        np.testing.assert_allclose(ctrl.state.y_O, ref_state.y_O, rtol=0, atol=1e-12)
        assert not ctrl.state.y_O.flags.writeable
        F_e = rng.normal(scale=300.0, size=6 * n)
    with pytest.raises(ValueError, match="F_e_prev"):
        ctrl.step(state, np.full(6 * n, np.nan), dt)
    with pytest.raises(ValueError, match="dt"):
        ctrl.step(state, np.zeros(6 * n), -1.0)
