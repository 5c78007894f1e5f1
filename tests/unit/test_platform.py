"""Stewart platform model: reference geometry, IK/FK, H, workspace, dynamics (checks 2, 6)."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace

import numpy as np
import pytest
from coop_stewart_sim.model.errors import ForwardKinematicsError, InfeasiblePoseError, ModelError
from coop_stewart_sim.model.platform import (
    PlatformKinematics,
    PlatformModel,
    check_workspace,
    forward_kinematics,
    hexapod,
    inverse_kinematics,
    leg_velocities,
    massless_legs,
    platform_dynamics,
    reference_hexapod,
    report_from,
    workspace_report,
)
from coop_stewart_sim.model.so3 import exp_so3, log_so3

pytestmark = pytest.mark.unit

SEED = 4242
BASE_1 = np.array([0.0, -1.10, -1.39])
GRASP_1_B = np.array([0.0, -1.10, -0.10])
OBJECT_Z_REF = 1.0


def _ref() -> PlatformModel:
    return reference_hexapod("platform1", BASE_1)


def _pose_near_reference(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    R = exp_so3(rng.uniform(-0.15, 0.15, 3))
    p_obj = np.array([0.0, 0.0, OBJECT_Z_REF]) + rng.uniform(-0.1, 0.1, 3)
    return p_obj + R @ GRASP_1_B, R


def _perturbed(p: np.ndarray, R: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return p + delta[:3], exp_so3(delta[3:]) @ R


# ------------------------------------------------------------------------------ geometry
def test_reference_geometry_by_hand() -> None:
    model = _ref()
    angles_b = np.radians([12, 108, 132, 228, 252, 348])
    angles_p = np.radians([48, 72, 168, 192, 288, 312])
    for k in range(6):
        np.testing.assert_allclose(
            model.base_joints_W[k],
            BASE_1 + 0.9 * np.array([math.cos(angles_b[k]), math.sin(angles_b[k]), 0.0]),
            atol=1e-15,
        )
        np.testing.assert_allclose(
            model.platform_joints_P[k],
            0.5 * np.array([math.cos(angles_p[k]), math.sin(angles_p[k]), 0.0]),
            atol=1e-15,
        )
    # every leg spans 36 deg between the circles: horizontal distance^2 = .81 + .25 - .9 cos 36
    horizontal_sq = 0.81 + 0.25 - 0.9 * math.cos(math.radians(36.0))
    vertical = OBJECT_Z_REF + GRASP_1_B[2] - BASE_1[2]
    kin = inverse_kinematics(model, np.array([0.0, -1.10, 0.90]), np.eye(3))
    np.testing.assert_allclose(kin.lengths, math.sqrt(vertical**2 + horizontal_sq), rtol=1e-14)
    assert 2.3 < kin.lengths[0] < 2.4  # mid-stroke is 2.39 m
    rep = check_workspace(model, kin, np.eye(3))
    assert rep.stroke_margin_min_m == pytest.approx(kin.lengths[0] - 1.74, rel=1e-12)
    cone = math.atan2(math.sqrt(horizontal_sq), vertical)
    assert rep.base_cone_max_rad == pytest.approx(cone, rel=1e-12)
    assert rep.top_cone_max_rad == pytest.approx(cone, rel=1e-12)
    assert 6.0 < rep.cond_H < 6.3


def test_reference_vertical_range_matches_stroke() -> None:
    """Object CoM height range with level object: limited by the stroke, not cones or cond."""
    model = _ref()
    horizontal_sq = 0.81 + 0.25 - 0.9 * math.cos(math.radians(36.0))
    offset = GRASP_1_B[2] - BASE_1[2]
    z_low = math.sqrt(1.74**2 - horizontal_sq) - offset
    z_high = math.sqrt(3.04**2 - horizontal_sq) - offset
    assert 0.35 < z_low < 0.36 and 1.69 < z_high < 1.70
    for z in np.linspace(z_low + 1e-6, z_high - 1e-6, 30):
        kin = inverse_kinematics(model, np.array([0.0, -1.10, z - 0.10]), np.eye(3))
        check_workspace(model, kin, np.eye(3))
    for z, word in ((z_low - 1e-4, "retracted"), (z_high + 1e-4, "extended")):
        kin = inverse_kinematics(model, np.array([0.0, -1.10, z - 0.10]), np.eye(3))
        with pytest.raises(InfeasiblePoseError, match=f"stroke \\(length, {word}\\)") as info:
            check_workspace(model, kin, np.eye(3))
        assert info.value.limit in (1.74, 3.04)


def test_poses_near_reference_are_feasible() -> None:
    model = _ref()
    rng = np.random.default_rng(SEED)
    for _ in range(200):
        p, R = _pose_near_reference(rng)
        rep = check_workspace(model, inverse_kinematics(model, p, R), R)
        assert rep.stroke_margin_min_m > 0.2
        assert rep.cond_H < 8.0


def test_workspace_errors_name_the_limit() -> None:
    model = _ref()
    p0 = np.array([0.0, -1.10, 0.90])
    kin = inverse_kinematics(model, p0 + np.array([0.0, 0.9, 0.0]), np.eye(3))
    with pytest.raises(InfeasiblePoseError, match="base cone") as info:
        check_workspace(model, kin, np.eye(3))
    assert info.value.value > info.value.limit == pytest.approx(math.radians(32))
    assert "0.558505" in str(info.value) and "platform1" in str(info.value)
    R = exp_so3([0.45, 0.0, 0.0])
    with pytest.raises(InfeasiblePoseError, match="top cone"):
        check_workspace(model, inverse_kinematics(model, p0, R), R)
    tight = replace(model, cond_max=5.0)
    with pytest.raises(InfeasiblePoseError, match=r"cond\(H\)"):
        check_workspace(tight, inverse_kinematics(tight, p0, np.eye(3)), np.eye(3))
    rep = workspace_report(model, kin, np.eye(3))  # the report never raises
    assert rep.base_cone_max_rad > model.base_cone_max_rad


def test_model_validation_names_field_value_and_limit() -> None:
    model = _ref()
    with pytest.raises(ModelError, match=r"leg_length_max: value 1.5 violates limit > 1.74"):
        replace(model, leg_length_max=1.5)
    with pytest.raises(ModelError, match="mass: value -1 violates limit > 0"):
        replace(model, mass=-1.0)
    with pytest.raises(ModelError, match="base_joints_W: shape"):
        replace(model, base_joints_W=np.zeros((5, 3)))
    with pytest.raises(ModelError, match="not finite"):
        replace(model, com_P=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ModelError, match="inertia_com_P: smallest eigenvalue"):
        replace(model, inertia_com_P=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ModelError, match="force_peak_N"):
        replace(model, force_peak_N=1000.0)
    with pytest.raises(ModelError, match="leg_pairs"):
        hexapod(
            "x", BASE_1, 0.9, [0] * 6, 0.5, [0] * 6, [(0, 0)] * 5 + [(6, 0)],
            leg_length_min=1, leg_length_max=2, base_cone_max_rad=0.5, top_cone_max_rad=0.5,
            force_continuous_N=1, force_peak_N=1, mass=1, com_P=np.zeros(3),
            inertia_com_P=np.eye(3), cylinder_mass=0, cylinder_com_offset=0,
            cylinder_inertia=0, rod_mass=0, rod_com_offset=0, rod_inertia=0, cond_max=10,
        )  # fmt: skip
    arr = model.base_joints_W
    with pytest.raises(ValueError, match="read-only"):
        arr[0, 0] = 1.0


# ------------------------------------------------------------------------------ kinematics
def test_leg_rates_equal_finite_differences() -> None:
    """Check 2: l_dot = H^T t with t = [v_o; w], R_dot = [w]x R."""
    model = _ref()
    rng = np.random.default_rng(SEED + 1)
    h = 1e-6
    for _ in range(20):
        p, R = _pose_near_reference(rng)
        twist = rng.normal(size=6)
        l_plus = inverse_kinematics(model, *_perturbed(p, R, h * twist)).lengths
        l_minus = inverse_kinematics(model, *_perturbed(p, R, -h * twist)).lengths
        rates = leg_velocities(inverse_kinematics(model, p, R), twist)
        np.testing.assert_allclose(rates, (l_plus - l_minus) / (2 * h), atol=1e-8)


def test_forward_kinematics_inverts_inverse_kinematics() -> None:
    """Check 2: FK(IK(pose)) = pose, from the reference pose as initial guess."""
    model = _ref()
    rng = np.random.default_rng(SEED + 2)
    p_guess = np.array([0.0, -1.10, 0.90])
    for _ in range(30):
        p, R = _pose_near_reference(rng)
        lengths = inverse_kinematics(model, p, R).lengths
        p_fk, R_fk = forward_kinematics(model, lengths, p_guess, np.eye(3))
        np.testing.assert_allclose(p_fk, p, atol=1e-10)
        assert np.linalg.norm(log_so3(R_fk @ R.T)) < 1e-10
        np.testing.assert_allclose(
            inverse_kinematics(model, p_fk, R_fk).lengths, lengths, atol=1e-12
        )


def test_forward_kinematics_failure_reports_iterations_and_residual() -> None:
    model = _ref()
    lengths = inverse_kinematics(model, np.array([0.05, -1.0, 1.0]), exp_so3([0.1, 0, 0])).lengths
    with pytest.raises(ForwardKinematicsError, match="after 1 iterations") as info:
        forward_kinematics(model, lengths, np.array([0.0, -1.10, 0.90]), np.eye(3), max_iter=1)
    assert info.value.iterations == 1 and info.value.residual > info.value.tolerance
    with pytest.raises(ModelError, match="lengths: shape"):
        forward_kinematics(model, lengths[:5], np.zeros(3), np.eye(3))


# ------------------------------------------------------------------------------ dynamics
def _leg_energy(
    model: PlatformModel, p: np.ndarray, R: np.ndarray, twist: np.ndarray
) -> tuple[float, float]:
    """Kinetic and potential energy of the six legs from each part's own motion.

    Part positions: cylinder CoM b + e1 s, rod CoM a - e2 s. Velocities from the time
    derivative of s = (a - b)/|a - b| with a_dot = v + w x rho (no use of J or H).
    """
    kinetic = potential = 0.0
    g = model.gravity_W
    v, w = twist[:3], twist[3:]
    for k in range(6):
        b = model.base_joints_W[k]
        rho = R @ model.platform_joints_P[k]
        a = p + rho
        a_dot = v + np.cross(w, rho)
        length = np.linalg.norm(a - b)
        s = (a - b) / length
        s_dot = (a_dot - s * (s @ a_dot)) / length
        l_dot = s @ a_dot
        v1 = model.cylinder_com_offset * s_dot
        v2 = a_dot - model.rod_com_offset * s_dot
        assert np.allclose(v2, l_dot * s + (length - model.rod_com_offset) * s_dot)
        kinetic += 0.5 * model.cylinder_mass * v1 @ v1 + 0.5 * model.rod_mass * v2 @ v2
        # leg angular velocity perpendicular to s has magnitude |s_dot| (axial inertia is zero)
        kinetic += 0.5 * (model.cylinder_inertia + model.rod_inertia) * s_dot @ s_dot
        potential -= model.cylinder_mass * g @ (b + model.cylinder_com_offset * s)
        potential -= model.rod_mass * g @ (a - model.rod_com_offset * s)
    return kinetic, potential


def _body_energy(
    model: PlatformModel, p: np.ndarray, R: np.ndarray, twist: np.ndarray
) -> tuple[float, float]:
    v, w = twist[:3], twist[3:]
    c = R @ model.com_P
    v_c = v + np.cross(w, c)
    inertia_W = R @ model.inertia_com_P @ R.T
    kinetic = 0.5 * model.mass * v_c @ v_c + 0.5 * w @ inertia_W @ w
    return kinetic, -model.mass * model.gravity_W @ (p + c)


def test_task_inertia_equals_kinetic_energy_of_all_parts() -> None:
    model = _ref()
    rng = np.random.default_rng(SEED + 3)
    for _ in range(20):
        p, R = _pose_near_reference(rng)
        twist = rng.normal(size=6)
        J, _ = platform_dynamics(model, inverse_kinematics(model, p, R), R, np.zeros(6))
        np.testing.assert_allclose(J, J.T, atol=1e-12)
        assert np.linalg.eigvalsh(J)[0] > 0.0
        expected = _leg_energy(model, p, R, twist)[0] + _body_energy(model, p, R, twist)[0]
        assert 0.5 * twist @ J @ twist == pytest.approx(expected, rel=1e-12)


def test_gravity_bias_is_gradient_of_potential_energy() -> None:
    """eta at rest = dV/d(pose) along [dp; dphi] (virtual work), by central differences."""
    model = _ref()
    rng = np.random.default_rng(SEED + 4)
    h = 1e-6

    def potential(p: np.ndarray, R: np.ndarray) -> float:
        zero = np.zeros(6)
        return _leg_energy(model, p, R, zero)[1] + _body_energy(model, p, R, zero)[1]

    for _ in range(10):
        p, R = _pose_near_reference(rng)
        _, eta = platform_dynamics(model, inverse_kinematics(model, p, R), R, np.zeros(6))
        grad = np.empty(6)
        for j in range(6):
            e = np.zeros(6)
            e[j] = h
            grad[j] = (potential(*_perturbed(p, R, e)) - potential(*_perturbed(p, R, -e))) / (2 * h)
        np.testing.assert_allclose(eta, grad, rtol=0, atol=1e-6)


def test_massless_legs_reduce_to_the_platform_body() -> None:
    model = massless_legs(_ref())
    rng = np.random.default_rng(SEED + 5)
    p, R = _pose_near_reference(rng)
    w = rng.normal(size=3)
    twist = np.concatenate((rng.normal(size=3), w))
    J, eta = platform_dynamics(model, inverse_kinematics(model, p, R), R, twist)
    c = R @ model.com_P
    m = model.mass
    I_c = R @ model.inertia_com_P @ R.T
    g = model.gravity_W
    # spatial inertia about o, and Newton-Euler about o for v_o_dot = w_dot = 0
    c_x = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    J_ref = np.block([[m * np.eye(3), -m * c_x], [m * c_x, I_c - m * c_x @ c_x]])
    a_c = np.cross(w, np.cross(w, c))  # CoM acceleration
    f = m * (a_c - g)
    tau = np.cross(w, I_c @ w) + np.cross(c, f)
    np.testing.assert_allclose(J, J_ref, atol=1e-12)
    np.testing.assert_allclose(eta, np.concatenate((f, tau)), atol=1e-11)


# ------------------------------------------------------------------------------ hot-path kernels
def _numpy_kinematics(model: PlatformModel, p: np.ndarray, R: np.ndarray) -> dict[str, np.ndarray]:
    """IK by the vector formulas with numpy (reference for the scalar kernel)."""
    rho = model.platform_joints_P @ R.T
    legs = rho + (p - model.base_joints_W)
    lengths = np.linalg.norm(legs, axis=1)
    unit = legs / lengths[:, None]
    return {
        "lengths": lengths,
        "unit": unit,
        "rho": rho,
        "H": np.vstack((unit.T, np.cross(rho, unit).T)),
    }


def test_inverse_kinematics_matches_vector_formulas() -> None:
    model = _ref()
    rng = np.random.default_rng(SEED + 6)
    for _ in range(20):
        p, R = _pose_near_reference(rng)
        kin = inverse_kinematics(model, p, R)
        ref = _numpy_kinematics(model, p, R)
        np.testing.assert_allclose(kin.lengths, ref["lengths"], rtol=1e-14)
        np.testing.assert_allclose(kin.unit_W, ref["unit"], rtol=0, atol=1e-14)
        np.testing.assert_allclose(kin.rho_W, ref["rho"], rtol=0, atol=1e-14)
        np.testing.assert_allclose(kin.H, ref["H"], rtol=0, atol=1e-14)
        for arr in (kin.lengths, kin.unit_W, kin.rho_W, kin.H):
            assert not arr.flags.writeable


def test_workspace_report_matches_numpy_reference() -> None:
    model = _ref()
    rng = np.random.default_rng(SEED + 7)
    for _ in range(20):
        p, R = _pose_near_reference(rng)
        kin = inverse_kinematics(model, p, R)
        rep = workspace_report(model, kin, R)
        scaled = np.array(kin.H)
        scaled[3:] /= model.radius_m
        assert rep.cond_H == pytest.approx(np.linalg.cond(scaled), rel=1e-13)
        margin = np.minimum(kin.lengths - model.leg_length_min, model.leg_length_max - kin.lengths)
        np.testing.assert_allclose(rep.stroke_margin_m, margin, rtol=1e-14)
        np.testing.assert_allclose(
            rep.base_cone_rad, np.arccos(kin.unit_W @ model.base_normal_W), rtol=1e-12
        )
        np.testing.assert_allclose(rep.top_cone_rad, np.arccos(kin.unit_W @ R[:, 2]), rtol=1e-12)
        assert rep.stroke_margin_min_m == np.min(rep.stroke_margin_m)
        assert rep.base_cone_max_rad == np.max(rep.base_cone_rad)
        assert rep.top_cone_max_rad == np.max(rep.top_cone_rad)


def _symmetric_test_matrices(rng: np.random.Generator) -> list[np.ndarray]:
    """Symmetric matrices with spread, clustered, repeated, zero and signed spectra."""
    out = []
    for spectrum in (
        lambda: rng.uniform(0.1, 10.0, 6),
        lambda: np.logspace(-10, 2, 6) * rng.uniform(0.5, 2.0, 6),
        lambda: 1.0 + 1e-9 * rng.normal(size=6),
        lambda: np.array([1e-3, 1e-3, 5.0, 5.0, 5.0, 7.0]),
        lambda: np.array([2.0, 3.0, 3.0, 3.0, 3.0, 3.0]),
        lambda: np.array([-4.0, -1.0, 0.0, 0.0, 2.0, 9.0]),
    ):
        for _ in range(50):
            Q = np.linalg.qr(rng.normal(size=(6, 6)))[0]
            A = (Q * spectrum()) @ Q.T
            out.append((A + A.T) / 2)
    out += [np.diag(rng.normal(size=6)), np.zeros((6, 6)), np.eye(6)]
    return out


def test_tridiagonal_qr_eigenvalues_equal_lapack() -> None:
    """The QL eigenvalues of cond(H) (Householder + implicit QL, compiled) equal LAPACK's
    (``numpy.linalg.eigvalsh``) to its own accuracy, eps * |A|, on hard spectra."""
    from coop_stewart_sim.model import _kernels as pk

    rng = np.random.default_rng(SEED + 11)
    for A in _symmetric_test_matrices(rng):
        d, e = np.empty(6), np.empty(6)
        A_in = A.copy()
        pk.sym_tridiagonal(A, d, e)
        np.testing.assert_array_equal(A, A_in)  # the input is not modified
        assert pk.tridiagonal_eigenvalues(d, e)
        ref = np.linalg.eigvalsh(A)
        scale = max(np.abs(ref).max(), 1e-300)
        np.testing.assert_allclose(np.sort(d), ref, rtol=0, atol=2e-14 * scale)


def test_cond_h_of_ill_conditioned_and_singular_h_equals_the_svd() -> None:
    """cond(H) from the Gram eigenvalues equals numpy's SVD condition number over a range of
    conditioning, and a singular H gives a value far above any cond(H) limit."""
    from coop_stewart_sim.model import _kernels as pk

    model = _ref()
    rng = np.random.default_rng(SEED + 12)
    p, R = _pose_near_reference(rng)
    kin = inverse_kinematics(model, p, R)
    pp = np.array(model.params)
    for target in (1e1, 1e3, 1e5):
        U, _, Vt = np.linalg.svd(rng.normal(size=(6, 6)))
        H = (U * np.geomspace(1.0, 1.0 / target, 6)) @ Vt
        H_unscaled = H.copy()
        H_unscaled[3:] *= model.radius_m  # workspace divides the moment rows by radius_m
        out = np.empty(18)
        got = pk.workspace(pp, np.array(kin.lengths), H_unscaled, np.array(R), out)
        # the Gram matrix squares the conditioning: relative error about eps * cond^2
        assert got == pytest.approx(np.linalg.cond(H), rel=1e-13 * target**2)
    singular = np.array(kin.H)
    singular[5] = singular[4]
    assert pk.workspace(pp, np.array(kin.lengths), singular, np.array(R), np.empty(18)) > 1e7


def test_dynamics_of_a_hand_built_kinematics_equal_the_inverse_kinematics_ones() -> None:
    """platform_dynamics and workspace_report read any PlatformKinematics, not only IK's."""
    model = _ref()
    rng = np.random.default_rng(SEED + 8)
    p, R = _pose_near_reference(rng)
    twist = rng.normal(size=6)
    kin = inverse_kinematics(model, p, R)
    copy = PlatformKinematics(
        lengths=kin.lengths.copy(), unit_W=kin.unit_W.copy(), rho_W=kin.rho_W.copy(), H=kin.H.copy()
    )
    J, eta = platform_dynamics(model, kin, R, twist)
    J_copy, eta_copy = platform_dynamics(model, copy, R, twist)
    np.testing.assert_array_equal(J_copy, J)
    np.testing.assert_array_equal(eta_copy, eta)
    assert workspace_report(model, copy, R).cond_H == workspace_report(model, kin, R).cond_H
    np.testing.assert_array_equal(J, J.T)


def test_equal_models_give_equal_results_and_every_bit_of_input_counts() -> None:
    """Equal models built apart (or pickled) give bit-identical results; a change in the last
    bit of an argument, or another model, gives a fresh evaluation (no memo, no identity
    cache)."""
    model = _ref()
    twin = _ref()  # another object with the same values (one per component in the sim)
    rng = np.random.default_rng(SEED + 9)
    p, R = _pose_near_reference(rng)
    twist = rng.normal(size=6)
    kin = inverse_kinematics(model, p, R)
    for other_model in (twin, pickle.loads(pickle.dumps(model))):
        np.testing.assert_array_equal(inverse_kinematics(other_model, p.copy(), R.copy()).H, kin.H)
    J, eta = platform_dynamics(model, kin, R, twist)
    J_twin, eta_twin = platform_dynamics(twin, kin, R.copy(), twist.copy())
    np.testing.assert_array_equal(J_twin, J)
    np.testing.assert_array_equal(eta_twin, eta)
    assert not (J.flags.writeable or eta.flags.writeable)
    p_next = p.copy()
    p_next[2] = np.nextafter(p_next[2], np.inf)
    kin_next = inverse_kinematics(model, p_next, R)
    np.testing.assert_allclose(
        kin_next.lengths, _numpy_kinematics(model, p_next, R)["lengths"], rtol=1e-14
    )
    twist_next = twist.copy()
    twist_next[4] = np.nextafter(twist_next[4], np.inf)
    J_next, _ = platform_dynamics(model, kin_next, R, twist_next)
    other = massless_legs(model)
    J_other, _ = platform_dynamics(other, inverse_kinematics(other, p_next, R), R, twist_next)
    assert not np.allclose(J_other, J_next)


def test_zero_length_leg_gives_nan_like_numpy() -> None:
    """Coincident joints: nan directions (no ZeroDivisionError), as the vector code gave."""
    model = hexapod(
        "p", (0.0, 0.0, 0.0), 0.5, [48, 72, 168, 192, 288, 312], 0.5, [48, 72, 168, 192, 288, 312],
        [(k, k) for k in range(6)], leg_length_min=1.0, leg_length_max=2.0,
        base_cone_max_rad=0.5, top_cone_max_rad=0.5, force_continuous_N=1.0, force_peak_N=1.0,
        mass=1.0, com_P=np.zeros(3), inertia_com_P=np.eye(3), cylinder_mass=1.0,
        cylinder_com_offset=0.5, cylinder_inertia=0.1, rod_mass=1.0, rod_com_offset=0.5,
        rod_inertia=0.1, cond_max=10.0,
    )  # fmt: skip
    with np.errstate(all="ignore"):
        kin = inverse_kinematics(model, np.zeros(3), np.eye(3))
        J, eta = platform_dynamics(model, kin, np.eye(3), np.zeros(6))
    np.testing.assert_array_equal(kin.lengths, 0.0)
    assert np.all(np.isnan(kin.unit_W)) and np.all(np.isnan(kin.H))
    assert np.all(np.isnan(J)) and np.all(np.isnan(eta))


def test_zero_length_leg_is_a_model_error_in_the_workspace_check() -> None:
    """workspace_report / check_workspace name the coincident leg (no LinAlgError from the SVD)."""
    angles = [48, 72, 168, 192, 288, 312]
    model = hexapod(
        "p", (0.0, 0.0, 0.0), 0.5, angles, 0.5, angles, [(k, k) for k in range(6)],
        leg_length_min=1.0, leg_length_max=2.0, base_cone_max_rad=0.5, top_cone_max_rad=0.5,
        force_continuous_N=1.0, force_peak_N=1.0, mass=1.0, com_P=np.zeros(3),
        inertia_com_P=np.eye(3), cylinder_mass=1.0, cylinder_com_offset=0.5,
        cylinder_inertia=0.1, rod_mass=1.0, rod_com_offset=0.5, rod_inertia=0.1, cond_max=10.0,
    )  # fmt: skip
    with np.errstate(all="ignore"):
        kin = inverse_kinematics(model, np.zeros(3), np.eye(3))
    for check in (workspace_report, check_workspace):
        with pytest.raises(ModelError, match=r"^leg 0: length 0 m violates limit > 0 \(a platform"):
            check(model, kin, np.eye(3))


def test_hexapod_accepts_integer_like_leg_pairs_and_checks_inputs_once() -> None:
    """numpy integer indices are indices; validation does not change the model's numbers."""
    pairs = [(np.int64(k), np.int32(k)) for k in range(6)]
    ref = _ref()
    model = hexapod(
        "platform1", BASE_1, 0.9, [12.0, 108.0, 132.0, 228.0, 252.0, 348.0], 0.5,
        np.array([48.0, 72.0, 168.0, 192.0, 288.0, 312.0]), pairs,
        leg_length_min=1.74, leg_length_max=3.04, base_cone_max_rad=math.radians(32.0),
        top_cone_max_rad=math.radians(36.0), force_continuous_N=2000.0, force_peak_N=3000.0,
        mass=80.0, com_P=[0.0, 0.0, -0.05], inertia_com_P=np.diag([7.0, 7.0, 12.0]),
        cylinder_mass=30.0, cylinder_com_offset=0.6, cylinder_inertia=7.2, rod_mass=10.0,
        rod_com_offset=0.75, rod_inertia=2.1, cond_max=10.0,
    )  # fmt: skip
    np.testing.assert_array_equal(model.params, ref.params)
    p, R = np.array([0.0, -1.1, 0.9]), np.eye(3)
    np.testing.assert_array_equal(
        inverse_kinematics(model, p, R).H, inverse_kinematics(ref, p.copy(), R.copy()).H
    )


def test_forward_kinematics_returns_writable_arrays() -> None:
    model = _ref()
    p0, R0 = np.array([0.0, -1.1, 0.9]), exp_so3([0.01, 0.02, 0.0])
    lengths = inverse_kinematics(model, p0, R0).lengths
    p, R = forward_kinematics(model, lengths, p0, R0)
    assert p.flags.writeable and R.flags.writeable
    np.testing.assert_allclose(p, p0, atol=1e-9)


@pytest.mark.unit
def test_report_extremes_are_numpys_with_nan_and_infinities() -> None:
    """The report's smallest margin and largest cone angles are numpy's min / max of its 18
    values, also when some are NaN (propagated, wherever it is) or infinite."""
    rng = np.random.default_rng(11)
    for trial in range(200):
        values = rng.normal(size=18)
        if trial % 4 == 1:
            values[rng.integers(18)] = np.nan
        elif trial % 4 == 2:
            values[rng.integers(18)] = rng.choice([np.inf, -np.inf])
        elif trial % 4 == 3:
            values[rng.integers(18, size=2)] = [np.inf, -np.inf]
        rep = report_from(values.copy(), 2.0)
        got = (rep.stroke_margin_min_m, rep.base_cone_max_rad, rep.top_cone_max_rad)
        want = (values[:6].min(), values[6:12].max(), values[12:].max())
        for g, w in zip(got, want, strict=True):
            assert type(g) is float
            assert (math.isnan(g) and math.isnan(w)) or g == w, (trial, got, want)
