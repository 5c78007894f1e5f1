"""MultisinePath: derivatives against finite differences, validation naming the key."""

from __future__ import annotations

import numpy as np
import pytest
from coop_stewart_sim.model import (
    AXIS_NAMES,
    MultisineAxis,
    MultisinePath,
    PathError,
    PathSample,
)
from scipy.spatial.transform import Rotation

H_FD = 1e-5  # central-difference step [s]


def _random_path(rng: np.random.Generator, n_terms: int = 3) -> MultisinePath:
    axes = {}
    for name in AXIS_NAMES:
        scale = 0.3 if name in ("x", "y", "z") else 0.4
        axes[name] = MultisineAxis(
            offset=float(rng.uniform(-0.5, 0.5)),
            amplitude=tuple(rng.uniform(-scale, scale, n_terms)),
            omega=tuple(rng.uniform(0.0, 3.0, n_terms)),
            phase=tuple(rng.uniform(-np.pi, np.pi, n_terms)),
        )
    return MultisinePath(**axes)


def _w_from_rotations(R_minus: np.ndarray, R_0: np.ndarray, R_plus: np.ndarray) -> np.ndarray:
    """World angular velocity from dR/dt R^T by central differences."""
    S = (R_plus - R_minus) / (2.0 * H_FD) @ R_0.T
    assert np.allclose(S, -S.T, atol=1e-7), "dR/dt R^T must be skew"
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


@pytest.mark.unit
def test_derivatives_match_finite_differences() -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        path = _random_path(rng)
        for t in rng.uniform(0.0, 20.0, 4):
            s0, sm, sp = path.sample(t), path.sample(t - H_FD), path.sample(t + H_FD)
            np.testing.assert_allclose(s0.v, (sp.p - sm.p) / (2 * H_FD), atol=1e-8)
            np.testing.assert_allclose(s0.a, (sp.v - sm.v) / (2 * H_FD), atol=1e-8)
            w_fd = _w_from_rotations(sm.R, s0.R, sp.R)
            np.testing.assert_allclose(s0.w, w_fd, atol=1e-8)
            np.testing.assert_allclose(s0.w_dot, (sp.w - sm.w) / (2 * H_FD), atol=1e-7)


@pytest.mark.unit
def test_rotation_is_zyx_euler_of_the_angles() -> None:
    rng = np.random.default_rng(2)
    path = _random_path(rng)
    for t in (0.0, 1.3, 7.7):
        q, _, _ = path.coordinates(t)
        s = path.sample(t)
        expected = Rotation.from_euler("ZYX", [q[3], q[4], q[5]]).as_matrix()
        np.testing.assert_allclose(s.R, expected, atol=1e-14)
        np.testing.assert_allclose(s.R @ s.R.T, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(s.p, q[:3], atol=0.0)


@pytest.mark.unit
def test_single_axis_values() -> None:
    path = MultisinePath(z=MultisineAxis(offset=1.0, amplitude=(0.2,), omega=(0.5,)))
    t = 0.7
    s = path.sample(t)
    np.testing.assert_allclose(s.p, [0.0, 0.0, 1.0 + 0.2 * np.sin(0.5 * t)], atol=1e-15)
    np.testing.assert_allclose(s.v, [0.0, 0.0, 0.1 * np.cos(0.5 * t)], atol=1e-15)
    np.testing.assert_allclose(s.a, [0.0, 0.0, -0.05 * np.sin(0.5 * t)], atol=1e-15)
    np.testing.assert_allclose(s.R, np.eye(3), atol=0.0)
    np.testing.assert_allclose(s.w, np.zeros(3), atol=0.0)


@pytest.mark.unit
def test_yaw_only_gives_constant_axis_rotation() -> None:
    path = MultisinePath(alpha=MultisineAxis(amplitude=(0.3,), omega=(2.0,)))
    t = 0.4
    s = path.sample(t)
    np.testing.assert_allclose(s.w, [0.0, 0.0, 0.6 * np.cos(2.0 * t)], atol=1e-15)
    np.testing.assert_allclose(s.w_dot, [0.0, 0.0, -1.2 * np.sin(2.0 * t)], atol=1e-15)


@pytest.mark.unit
def test_constant_path_and_sample_is_read_only() -> None:
    s = MultisinePath().sample(3.0)
    for arr in (s.p, s.v, s.a, s.w, s.w_dot):
        np.testing.assert_array_equal(arr, np.zeros(3))
    np.testing.assert_array_equal(s.R, np.eye(3))
    with pytest.raises(ValueError):
        s.p[0] = 1.0
    np.testing.assert_array_equal(s.twist, np.zeros(6))
    np.testing.assert_array_equal(s.acceleration, np.zeros(6))


@pytest.mark.unit
@pytest.mark.parametrize(
    ("axis", "needle"),
    [
        (MultisineAxis(amplitude=(1.0,), omega=(-1.0,)), "x.omega[0]"),
        (MultisineAxis(amplitude=(float("nan"),), omega=(1.0,)), "x.amplitude"),
        (MultisineAxis(amplitude=(1.0, 2.0), omega=(1.0,)), "x.omega"),
        (MultisineAxis(amplitude=(1.0,), omega=(1.0,), phase=(0.0, 1.0)), "x.phase"),
        (MultisineAxis(amplitude=(1.0,), omega=(float("inf"),)), "x.omega"),
    ],
)
def test_invalid_axis_values_name_the_entry(axis: MultisineAxis, needle: str) -> None:
    """The one schema of a path is the scenario's ``path:`` (tests/unit/test_bad_input.py);
    the core type still refuses values that would break the kernel, naming the entry."""
    with pytest.raises(PathError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        MultisinePath(x=axis)


@pytest.mark.unit
def test_invalid_axis_in_constructor_names_the_axis() -> None:
    with pytest.raises(PathError, match=r"alpha\.omega\[1\]"):
        MultisinePath(alpha=MultisineAxis(amplitude=(0.1, 0.1), omega=(1.0, -2.0)))


@pytest.mark.unit
def test_path_sample_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="R"):
        PathSample(
            p=np.zeros(3), v=np.zeros(3), a=np.zeros(3), R=np.eye(2), w=np.zeros(3),
            w_dot=np.zeros(3),
        )  # fmt: skip


@pytest.mark.unit
def test_sample_equals_the_checked_construction() -> None:
    """``sample`` builds the PathSample from scalars without re-validation; compare with the
    validated construction from ``coordinates`` and the Euler-rate matrices."""
    from coop_stewart_sim.model.trajectory import _sample_checked

    rng = np.random.default_rng(14)
    for _ in range(100):
        axes = {
            name: MultisineAxis(
                offset=float(rng.normal()),
                amplitude=tuple(rng.normal(size=3).tolist()),
                omega=tuple(rng.uniform(0.0, 3.0, 3).tolist()),
                phase=tuple(rng.normal(size=3).tolist()),
            )
            for name in ("x", "y", "z", "alpha", "beta", "gamma")
        }
        path = MultisinePath(**axes)
        t = float(rng.uniform(0.0, 30.0))
        fast, ref = path.sample(t), _sample_checked(*path.coordinates(t))
        for name in ("p", "v", "a", "R", "w", "w_dot"):
            got, want = getattr(fast, name), getattr(ref, name)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * max(1.0, np.abs(want).max()))
            assert not got.flags.writeable
            assert got.shape == want.shape and got.dtype == np.float64
    with pytest.raises(PathError, match="must be finite"), np.errstate(invalid="ignore"):
        MultisinePath(x=MultisineAxis(amplitude=(1.0,), omega=(1.0,))).sample(float("inf"))


@pytest.mark.unit
def test_packed_is_the_fields_in_the_kernels_order() -> None:
    """``packed`` of a sampled path (its own buffer) and of a sample built from arrays (a
    concatenation) are ``[p, v, a, R row-major, w, w_dot]``, read-only."""
    path = _random_path(np.random.default_rng(5))
    for t in (0.0, 0.37, 12.5):
        s = path.sample(t)
        built = PathSample(p=s.p, v=s.v, a=s.a, R=s.R, w=s.w, w_dot=s.w_dot)
        expected = np.concatenate((s.p, s.v, s.a, s.R.reshape(9), s.w, s.w_dot))
        for sample in (s, built):
            packed = sample.packed
            assert packed.shape == (24,)
            np.testing.assert_array_equal(packed, expected)
            assert not packed.flags.writeable
