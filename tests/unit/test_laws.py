"""Control laws against an independent reduced model built here from PHYSICS.md formulas."""

from __future__ import annotations

import ast
import pathlib
from dataclasses import dataclass

import numpy as np
import pytest
from coop_stewart_control.core import (
    ControlError,
    distributed_law,
    internal_force_command,
    object_wrench_demand,
    paper_law,
    paper_law_literal_uncorrected,
    saturate_leg_forces,
    tracking_acceleration,
)
from coop_stewart_sim.model.so3 import exp_so3
from coop_stewart_sim.model.trajectory import MultisineAxis, MultisinePath, PathSample
from scipy.spatial.transform import Rotation

GRAVITY_W = np.array([0.0, 0.0, -9.81])
CORE_DIR = pathlib.Path(__file__).parents[2] / "src/coop_stewart_control/coop_stewart_control/core"


# ------------------------------------------------------------------------------------------
# Independent test-side model (PHYSICS.md section 1)
# ------------------------------------------------------------------------------------------


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def block_diag(blocks: list[np.ndarray]) -> np.ndarray:
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        out[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    return out


def grasp_map(r_W: list[np.ndarray]) -> np.ndarray:
    """G (6, 6N) = [[I, 0, I, 0, ...], [[r_1]x, I, [r_2]x, I, ...]]."""
    cols = [np.block([[np.eye(3), np.zeros((3, 3))], [skew(r), np.eye(3)]]) for r in r_W]
    return np.hstack(cols)


def weighted_pinv(G: np.ndarray, length: float) -> np.ndarray:
    """G_W^+ = W^-1 G^T (G W^-1 G^T)^-1 with W_i = blkdiag(I3, I3 / l^2)."""
    n = G.shape[1] // 6
    W_inv = block_diag([np.diag([1, 1, 1, length**2, length**2, length**2])] * n)
    return W_inv @ G.T @ np.linalg.inv(G @ W_inv @ G.T)


def random_spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + np.eye(n))


def random_force_map(rng: np.random.Generator) -> np.ndarray:
    """Well-conditioned 6x6 (cond <= 4)."""
    Q1, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    Q2, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    return Q1 @ np.diag(rng.uniform(0.5, 2.0, 6)) @ Q2


@dataclass
class Scene:
    m: float
    I_b: np.ndarray
    theta: np.ndarray
    R: np.ndarray
    w: np.ndarray
    r_W: list[np.ndarray]
    G: np.ndarray
    G_W_pinv: np.ndarray
    P: np.ndarray
    H: list[np.ndarray]
    J: list[np.ndarray]
    eta: np.ndarray
    gdot: np.ndarray

    @property
    def n(self) -> int:
        return len(self.r_W)

    def M(self) -> np.ndarray:
        return block_diag([self.m * np.eye(3), self.R @ self.I_b @ self.R.T])

    def object_bias(self) -> np.ndarray:
        """N xd + G_l = [-m g; w x I_w w]."""
        I_w = self.R @ self.I_b @ self.R.T
        return np.concatenate([-self.m * GRAVITY_W, np.cross(self.w, I_w @ self.w)])

    def M_c(self) -> np.ndarray:
        return self.M() + self.G @ block_diag(self.J) @ self.G.T

    def h_c(self) -> np.ndarray:
        J = block_diag(self.J)
        return self.object_bias() + self.G @ J @ self.gdot + self.G @ self.eta

    def Hbig(self) -> np.ndarray:
        return block_diag(self.H)


def make_scene(rng: np.random.Generator, n: int, length: float = 1.0) -> Scene:
    m = float(rng.uniform(50.0, 300.0))
    A = rng.normal(size=(3, 3))
    sigma = A @ A.T * 5.0
    I_b = np.trace(sigma) * np.eye(3) - sigma
    theta = np.array([m, I_b[0, 0], I_b[0, 1], I_b[0, 2], I_b[1, 1], I_b[1, 2], I_b[2, 2]])
    R = Rotation.random(random_state=rng).as_matrix()
    w = rng.normal(size=3)
    r_W = [R @ rng.uniform(-1.2, 1.2, 3) for _ in range(n)]
    G = grasp_map(r_W)
    G_W_pinv = weighted_pinv(G, length)
    P = np.eye(6 * n) - G_W_pinv @ G
    gdot = np.concatenate([np.concatenate([np.cross(w, np.cross(w, r)), np.zeros(3)]) for r in r_W])
    return Scene(
        m=m, I_b=I_b, theta=theta, R=R, w=w, r_W=r_W, G=G, G_W_pinv=G_W_pinv, P=P,
        H=[random_force_map(rng) for _ in range(n)],
        J=[random_spd(rng, 6, 50.0) for _ in range(n)],
        eta=rng.normal(scale=100.0, size=6 * n), gdot=gdot,
    )  # fmt: skip


def plant_kwargs(sc: Scene) -> dict[str, object]:
    return {"G": sc.G, "H": sc.H, "J": sc.J, "eta": sc.eta, "gdot": sc.gdot}


# ------------------------------------------------------------------------------------------
# Tracking acceleration
# ------------------------------------------------------------------------------------------


def _sample(rng: np.random.Generator) -> PathSample:
    return PathSample(
        p=rng.normal(size=3), v=rng.normal(size=3), a=rng.normal(size=3),
        R=Rotation.random(random_state=rng).as_matrix(), w=rng.normal(size=3),
        w_dot=rng.normal(size=3),
    )  # fmt: skip


@pytest.mark.unit
def test_tracking_acceleration_formula() -> None:
    rng = np.random.default_rng(30)
    for _ in range(20):
        s = _sample(rng)
        lam = float(rng.uniform(0.5, 10.0))
        np.testing.assert_allclose(
            tracking_acceleration(s, s.p, s.R, s.v, s.w, lam),
            np.concatenate([s.a, s.w_dot]),
            atol=1e-12,
        )
        p, v, w = rng.normal(size=(3, 3))
        R = Rotation.from_rotvec(rng.normal(scale=0.8, size=3)).as_matrix() @ s.R
        e_o = Rotation.from_matrix(R @ s.R.T).as_rotvec()
        expected = np.concatenate(
            [
                s.a - 2 * lam * (v - s.v) - lam**2 * (p - s.p),
                s.w_dot - 2 * lam * (w - s.w) - lam**2 * e_o,
            ]
        )
        np.testing.assert_allclose(tracking_acceleration(s, p, R, v, w, lam), expected, atol=1e-9)


@pytest.mark.unit
def test_tracking_acceleration_closes_the_loop_on_so3() -> None:
    """Double integrator on SE(3) driven by v_cmd converges to a moving desired path."""
    path = MultisinePath(
        x=MultisineAxis(amplitude=(0.3,), omega=(1.0,)),
        alpha=MultisineAxis(amplitude=(0.5,), omega=(1.3,)),
        beta=MultisineAxis(amplitude=(0.2,), omega=(1.7,)),
        gamma=MultisineAxis(amplitude=(0.3,), omega=(2.1,)),
    )
    lam, dt = 4.0, 1e-3
    p, v = np.array([0.2, -0.1, 0.1]), np.zeros(3)
    R, w = exp_so3([0.4, -0.3, 0.5]), np.zeros(3)
    for k in range(5000):
        s = path.sample(k * dt)
        acc = tracking_acceleration(s, p, R, v, w, lam)
        v = v + dt * acc[:3]
        p = p + dt * v
        w = w + dt * acc[3:]
        R = exp_so3(dt * w) @ R
    s = path.sample(5000 * dt)
    assert np.linalg.norm(p - s.p) < 1e-3
    assert np.linalg.norm(Rotation.from_matrix(R @ s.R.T).as_rotvec()) < 1e-3


@pytest.mark.unit
def test_object_wrench_demand_is_newton_euler_at_v() -> None:
    rng = np.random.default_rng(31)
    sc = make_scene(rng, 2)
    v = rng.normal(size=6)
    expected = sc.M() @ v + sc.object_bias()
    np.testing.assert_allclose(
        object_wrench_demand(sc.theta, sc.R, sc.w, v, GRAVITY_W), expected, atol=1e-10
    )


# ------------------------------------------------------------------------------------------
# Motion laws
# ------------------------------------------------------------------------------------------


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize("length", [1.0, 0.25])
def test_both_laws_realize_the_reduced_dynamics(n: int, length: float) -> None:
    rng = np.random.default_rng(40 + n)
    for _ in range(5):
        sc = make_scene(rng, n, length)
        v = rng.normal(size=6)
        target = sc.M_c() @ v + sc.h_c()
        F_paper = paper_law(sc.theta, sc.R, sc.w, v, GRAVITY_W, **plant_kwargs(sc))  # type: ignore[arg-type]
        F_dist = distributed_law(
            sc.theta, sc.R, sc.w, v, GRAVITY_W, G_W_pinv=sc.G_W_pinv, P=sc.P,
            **plant_kwargs(sc),  # type: ignore[arg-type]
        )  # fmt: skip
        for F in (F_paper, F_dist):
            assert F.shape == (6 * n,)
            scale = np.max(np.abs(target))
            np.testing.assert_allclose(sc.G @ sc.Hbig() @ F, target, atol=1e-10 * scale)
        # The true plant then accelerates exactly as commanded.
        xdd = np.linalg.solve(sc.M_c(), sc.G @ sc.Hbig() @ F_dist - sc.h_c())
        np.testing.assert_allclose(xdd, v, atol=1e-9)
        # Paper law is the minimum-norm solution.
        assert np.linalg.norm(F_paper) <= np.linalg.norm(F_dist) + 1e-9


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3])
def test_distributed_law_grasp_wrenches(n: int) -> None:
    rng = np.random.default_rng(50 + n)
    for _ in range(5):
        sc = make_scene(rng, n, length=0.5)
        v = rng.normal(size=6)
        t_dot_d = sc.G.T @ v + sc.gdot
        F_o_d = sc.M() @ v + sc.object_bias()
        J = block_diag(sc.J)
        for xi in (None, rng.normal(scale=50.0, size=6 * n)):
            F = distributed_law(
                sc.theta, sc.R, sc.w, v, GRAVITY_W, G_W_pinv=sc.G_W_pinv, P=sc.P,
                internal_W=xi, **plant_kwargs(sc),  # type: ignore[arg-type]
            )  # fmt: skip
            F_e = sc.Hbig() @ F - J @ t_dot_d - sc.eta
            expected = sc.G_W_pinv @ F_o_d + (0.0 if xi is None else sc.P @ xi)
            np.testing.assert_allclose(F_e, expected, atol=1e-9 * np.max(np.abs(expected)))
            if xi is None:  # exact model, zero set-point: no internal wrench at all
                np.testing.assert_allclose(sc.P @ F_e, 0.0, atol=1e-9 * np.max(np.abs(F_e)))
            np.testing.assert_allclose(sc.G @ F_e, F_o_d, atol=1e-9 * np.max(np.abs(F_o_d)))


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3])
def test_paper_law_leaves_internal_wrench_with_exact_parameters(n: int) -> None:
    """Finding G: minimum-norm leg forces create internal wrenches although the model is exact."""
    rng = np.random.default_rng(60 + n)
    sc = make_scene(rng, n)
    v = rng.normal(size=6)
    F = paper_law(sc.theta, sc.R, sc.w, v, GRAVITY_W, **plant_kwargs(sc))  # type: ignore[arg-type]
    F_e = sc.Hbig() @ F - block_diag(sc.J) @ (sc.G.T @ v + sc.gdot) - sc.eta
    assert np.linalg.norm(sc.P @ F_e) > 1e-3 * np.linalg.norm(F_e)


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3])
def test_internal_force_command_changes_only_internal_wrench(n: int) -> None:
    rng = np.random.default_rng(70 + n)
    sc = make_scene(rng, n, length=0.7)
    F_int_d, y = rng.normal(scale=100.0, size=(2, 6 * n))
    for K_f in (2.0, rng.uniform(0.0, 5.0, 6 * n)):
        F_f = internal_force_command(sc.H, sc.P, F_int_d, K_f, y)
        shift = sc.Hbig() @ F_f
        np.testing.assert_allclose(sc.G @ shift, 0.0, atol=1e-9 * np.max(np.abs(shift)))
        np.testing.assert_allclose(shift, sc.P @ (F_int_d - K_f * y), atol=1e-9 * 1e3)


# ------------------------------------------------------------------------------------------
# Sign regression (PHYSICS.md finding B, check 8)
# ------------------------------------------------------------------------------------------


def _hover(law: object, seconds: float = 1.0) -> float:
    """Closed loop on the exact reduced plant holding a 200 kg object still; returns |p_z|."""
    rng = np.random.default_rng(80)
    m, I_b = 200.0, np.diag([38.0, 17.0, 54.0])
    theta = np.array([m, 38.0, 0.0, 0.0, 17.0, 0.0, 54.0])
    r_b = [np.array([0.0, -1.10, -0.10]), np.array([0.0, 1.10, -0.10])]
    H = [random_force_map(rng) for _ in r_b]
    J = [block_diag([150.0 * np.eye(3), 20.0 * np.eye(3)]) for _ in r_b]
    eta = np.concatenate([np.concatenate([-150.0 * GRAVITY_W, np.zeros(3)]) for _ in r_b])
    target = MultisinePath().sample(0.0)
    p, v, R, w = np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3)
    dt = 1e-3
    for _ in range(int(seconds / dt)):
        r_W = [R @ r for r in r_b]
        G = grasp_map(r_W)
        gdot = np.concatenate(
            [np.concatenate([np.cross(w, np.cross(w, r)), np.zeros(3)]) for r in r_W]
        )
        v_cmd = tracking_acceleration(target, p, R, v, w, 5.0)
        F = law(theta, R, w, v_cmd, GRAVITY_W, G=G, H=H, J=J, eta=eta, gdot=gdot)  # type: ignore[operator]
        I_w = R @ I_b @ R.T
        M_c = block_diag([m * np.eye(3), I_w]) + G @ block_diag(J) @ G.T
        h_c = (
            np.concatenate([-m * GRAVITY_W, np.cross(w, I_w @ w)])
            + G @ block_diag(J) @ gdot
            + G @ eta
        )
        xdd = np.linalg.solve(M_c, G @ block_diag(H) @ F - h_c)
        v, w = v + dt * xdd[:3], w + dt * xdd[3:]
        p, R = p + dt * v, exp_so3(dt * w) @ R
    return float(abs(p[2]))


@pytest.mark.unit
def test_literal_paper_law_drops_the_object_and_corrected_law_holds_it() -> None:
    assert _hover(paper_law) < 1e-9
    assert _hover(paper_law_literal_uncorrected) > 0.5


@pytest.mark.unit
def test_literal_law_equals_its_documented_wrong_model() -> None:
    rng = np.random.default_rng(81)
    sc = make_scene(rng, 3)
    v = rng.normal(size=6)
    F = paper_law_literal_uncorrected(sc.theta, sc.R, sc.w, v, GRAVITY_W, **plant_kwargs(sc))  # type: ignore[arg-type]
    M_c_bad = sc.G @ block_diag(sc.J) @ sc.G.T - sc.M()
    h_bad = sc.G @ block_diag(sc.J) @ sc.gdot + sc.G @ sc.eta - sc.object_bias()
    target = M_c_bad @ v + h_bad
    np.testing.assert_allclose(sc.G @ sc.Hbig() @ F, target, atol=1e-10 * np.max(np.abs(target)))


# ------------------------------------------------------------------------------------------
# Boundaries, limits, purity
# ------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_shape_errors_name_the_argument() -> None:
    rng = np.random.default_rng(90)
    sc = make_scene(rng, 3)
    v = np.zeros(6)
    kw = plant_kwargs(sc)
    with pytest.raises(ControlError, match="H"):
        paper_law(sc.theta, sc.R, sc.w, v, GRAVITY_W, **{**kw, "H": sc.H[:2]})  # type: ignore[arg-type]
    with pytest.raises(ControlError, match="eta"):
        paper_law(sc.theta, sc.R, sc.w, v, GRAVITY_W, **{**kw, "eta": sc.eta[:12]})  # type: ignore[arg-type]
    with pytest.raises(ControlError, match="G"):
        paper_law(sc.theta, sc.R, sc.w, v, GRAVITY_W, **{**kw, "G": sc.G[:, :17]})  # type: ignore[arg-type]
    with pytest.raises(ControlError, match="lam"):
        tracking_acceleration(_sample(rng), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), -1.0)


@pytest.mark.unit
def test_saturation_reports_every_clipped_leg() -> None:
    F = np.array([100.0, -2500.0, 3000.0, 1999.0, -2000.0, 0.0])
    F_sat, mask = saturate_leg_forces(F, 2000.0)
    np.testing.assert_array_equal(F_sat, [100.0, -2000.0, 2000.0, 1999.0, -2000.0, 0.0])
    np.testing.assert_array_equal(mask, [False, True, True, False, False, False])
    limits = np.array([50.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0])
    F_sat, mask = saturate_leg_forces(F, limits)
    np.testing.assert_array_equal(mask, [True, False, False, False, False, False])
    assert F_sat[0] == 50.0
    with pytest.raises(ControlError, match="limit_N"):
        saturate_leg_forces(F, 0.0)
    with pytest.raises(ControlError, match="F"):
        saturate_leg_forces([np.nan], 1.0)


@pytest.mark.unit
def test_core_never_imports_rclpy() -> None:
    sources = sorted(CORE_DIR.glob("*.py"))
    assert len(sources) >= 7
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module is not None:
                names = [node.module]
            assert not any(n.split(".")[0] == "rclpy" for n in names), f"{path.name}: {names}"


# ------------------------------------------------------------------------------------------
# Fast per-step path: closed forms and the controllers' platform model against the references
# ------------------------------------------------------------------------------------------


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3, 4])
def test_min_norm_leg_forces_is_the_pseudo_inverse(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(5):
        sc = make_scene(rng, n)
        v = rng.normal(size=6)
        F = paper_law(sc.theta, sc.R, sc.w, v, GRAVITY_W, **plant_kwargs(sc))  # type: ignore[arg-type]
        B = sc.G @ sc.Hbig()
        rhs = sc.M_c() @ v + sc.h_c()
        expected = np.linalg.pinv(B) @ rhs
        np.testing.assert_allclose(F, expected, rtol=0.0, atol=1e-11 * np.max(np.abs(expected)))


@pytest.mark.unit
def test_min_norm_leg_forces_falls_back_to_least_squares_when_rank_deficient() -> None:
    from coop_stewart_control.core import _kernels as ck

    def _min_norm_leg_forces(G: np.ndarray, H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        F = np.empty(6 * H.shape[0])
        assert ck.min_norm_leg_forces(G.copy(), H.copy(), rhs.copy(), F)
        return F

    rng = np.random.default_rng(110)
    sc = make_scene(rng, 2)
    H = np.array(sc.H)
    H[:, :, 0] = 0.0  # leg 1 of each platform does nothing: B = G H has rank 6 still ...
    rhs = rng.normal(size=6)
    F = _min_norm_leg_forces(sc.G, H, rhs)
    np.testing.assert_allclose(F, np.linalg.pinv(sc.G @ block_diag(list(H))) @ rhs, atol=1e-10)
    H[:, 0, :] = 0.0  # ... but no force along x at all: rank 5, Cholesky fails, lstsq answers
    F = _min_norm_leg_forces(sc.G, H, rhs)
    lstsq, *_ = np.linalg.lstsq(sc.G @ block_diag(list(H)), rhs, rcond=None)
    np.testing.assert_allclose(F, lstsq, atol=1e-10)


def _grasped_platforms(rng: np.random.Generator, n: int) -> list[object]:
    from coop_stewart_sim.model.plant import GraspedPlatform
    from coop_stewart_sim.model.platform import reference_hexapod

    out = []
    for i in range(n):
        angle = 2.0 * np.pi * i / n
        center = 1.1 * np.array([np.sin(angle), -np.cos(angle), 0.0]) + [0.0, 0.0, -1.39]
        model = reference_hexapod(
            f"p{i}", center + rng.normal(scale=0.02, size=3), leg_mass=bool(i % 2 == 0)
        )
        grasp = 1.1 * np.array([np.sin(angle), -np.cos(angle), 0.0]) + [0.0, 0.0, -0.1]
        R_OG = Rotation.from_rotvec(rng.normal(scale=0.05, size=3)).as_matrix()
        out.append(
            GraspedPlatform(model=model, grasp_O=grasp + rng.normal(scale=0.01, size=3), R_OG=R_OG)
        )
    return out


@pytest.mark.unit
@pytest.mark.parametrize("n", [2, 3, 4])
def test_controllers_platform_model_is_the_plant_model(n: int) -> None:
    """The controllers' per-step platform terms (one compiled call for all platforms) against
    the model's public functions, with t_dot = G^T xdd + Gdot^T xd by numpy cross products."""
    from coop_stewart_control.core import _kernels as ck
    from coop_stewart_sim.model import _kernels as pk
    from coop_stewart_sim.model.integrator import ObjectState
    from coop_stewart_sim.model.plant import platform_state_at_grasp
    from coop_stewart_sim.model.platform import inverse_kinematics, platform_dynamics

    rng = np.random.default_rng(120 + n)
    gps = _grasped_platforms(rng, n)
    pp = np.array([gp.model.params for gp in gps])  # type: ignore[attr-defined]
    gr = np.array([gp.params for gp in gps])  # type: ignore[attr-defined]
    for _ in range(10):
        R = Rotation.from_rotvec(rng.normal(scale=0.15, size=3)).as_matrix()
        state = ObjectState(
            p_W=np.array([0.0, 0.0, 1.0]) + rng.normal(scale=0.05, size=3),
            R_WO=R,
            v_W=rng.normal(size=3),
            w_W=rng.normal(size=3),
        )
        xdd = rng.normal(size=6)
        r_W, H, J_all, eta_all = (
            np.empty((n, 3)),
            np.empty((n, 6, 6)),
            np.empty((n, 6, 6)),
            np.empty((n, 6)),
        )
        ck.platform_models(pp, gr, state.x.copy(), r_W, H, J_all, eta_all)
        gdot = np.empty(6 * n)
        pk.velocity_bias(r_W, state.w_W.copy(), gdot)
        wrench = np.empty(6 * n)
        G_all = np.empty((6, 6 * n))
        pk.grasp_map(r_W, G_all)
        ck.platform_wrenches(J_all, eta_all, G_all, xdd, gdot, wrench)
        w = state.w_W
        for i, gp in enumerate(gps):
            p_i, R_WP, r_i, t_i = platform_state_at_grasp(gp, state)  # type: ignore[arg-type]
            np.testing.assert_allclose(r_W[i], R @ gp.grasp_O, rtol=0, atol=1e-15)  # type: ignore[attr-defined]
            ref = inverse_kinematics(gp.model, p_i, R_WP)  # type: ignore[attr-defined]
            np.testing.assert_allclose(H[i], ref.H, rtol=0, atol=1e-14)
            J, eta = platform_dynamics(gp.model, ref, R_WP, t_i)  # type: ignore[attr-defined]
            t_dot = np.concatenate(
                [xdd[:3] + np.cross(xdd[3:], r_i) + np.cross(w, np.cross(w, r_i)), xdd[3:]]
            )
            expected = J @ t_dot + eta
            scale = np.max(np.abs(expected))
            np.testing.assert_allclose(
                wrench[6 * i : 6 * i + 6], expected, rtol=0, atol=1e-13 * scale
            )


def _reference_position_step(  # type: ignore[no-untyped-def]
    pc, adapt, t, state, previous, dt
):
    """The position controller's step composed of the public functions (the oracle)."""
    from coop_stewart_control.core import (
        adaptation_step,
        adaptation_step_filtered,
        regressor,
        regressor_gravity,
        regressor_momentum,
    )
    from coop_stewart_sim.model.grasp import grasp_geometry, grasp_velocity_bias
    from coop_stewart_sim.model.plant import platform_state_at_grasp
    from coop_stewart_sim.model.platform import inverse_kinematics, platform_dynamics

    E = np.zeros(6)
    if previous is not None:
        prev, xdd_prev, F_e_prev = previous
        geo = grasp_geometry(pc.platforms, prev.R_WO, pc.length_scale_m)
        F_star = geo.G @ F_e_prev
        if pc.cfg.regressor == "filtered":
            Y1 = regressor_momentum(prev.R_WO, prev.w_W, prev.v_W)
            Yg = regressor_gravity(pc.gravity_W)
            adapt, E = adaptation_step_filtered(adapt, pc.cfg, Y1, Yg, F_star, dt)
        else:
            a = np.asarray(xdd_prev)
            Y = regressor(prev.R_WO, prev.w_W, a[:3], a[3:], pc.gravity_W)
            adapt, E = adaptation_step(adapt, pc.cfg, Y, F_star, dt)
    theta = np.asarray(adapt.theta_hat)
    des = pc.path.sample(t)
    v_cmd = tracking_acceleration(des, state.p_W, state.R_WO, state.v_W, state.w_W, pc.lam)
    geo = grasp_geometry(pc.platforms, state.R_WO, pc.length_scale_m)
    H, J, eta = [], [], []
    for gp in pc.platforms:
        p_i, R_WP, _, t_i = platform_state_at_grasp(gp, state)
        kin = inverse_kinematics(gp.model, p_i, R_WP)
        J_i, eta_i = platform_dynamics(gp.model, kin, R_WP, t_i)
        H.append(kin.H)
        J.append(J_i)
        eta.append(eta_i)
    kw = {"G": geo.G, "H": H, "J": J, "eta": np.concatenate(eta)}
    kw["gdot"] = grasp_velocity_bias(geo.r_W, state.w_W)
    args = (theta, state.R_WO, state.w_W, v_cmd, pc.gravity_W)
    if pc.law == "paper":
        F = paper_law(*args, **kw)
    elif pc.law == "distributed":
        F = distributed_law(*args, G_W_pinv=geo.G_pinv, P=geo.P, **kw)
    else:
        F = paper_law_literal_uncorrected(*args, **kw)
    expected = {"F_motion": F, "theta_hat": theta, "v_cmd": v_cmd, "E": E}
    expected["wrench_cmd"] = object_wrench_demand(*args)
    return adapt, expected, des


@pytest.mark.unit
@pytest.mark.parametrize("law", ["paper", "distributed", "paper_literal"])
@pytest.mark.parametrize(
    "adaptation", [("gradient", "ideal"), ("rls", "ideal"), ("gradient", "filtered")]
)
def test_position_controller_equals_the_public_functions(
    law: str, adaptation: tuple[str, str]
) -> None:
    """The per-step fast path against the same step composed of the public functions, also
    across a change of the controller's grasps (a grasp_offset fault reassigns them)."""
    import dataclasses

    from coop_stewart_control.core import AdaptationConfig
    from coop_stewart_control.core.controllers import PositionController
    from coop_stewart_sim.model.integrator import ObjectState
    from coop_stewart_sim.model.so3 import exp_so3 as expm

    rng = np.random.default_rng(130)
    gps = _grasped_platforms(rng, 3)
    path = MultisinePath(
        x=MultisineAxis(amplitude=(0.1,), omega=(0.5,)),
        z=MultisineAxis(offset=1.0, amplitude=(0.05,), omega=(1.0,)),
        alpha=MultisineAxis(amplitude=(0.1,), omega=(0.7,)),
    )
    theta0 = (150.0, 19.16, -6.08, 6.48, 35.03, 8.94, 51.81)  # not realizable: projected
    cfg = AdaptationConfig(
        law=adaptation[0], regressor=adaptation[1], gains=(0.01,) * 7, theta_initial=theta0,
        mass_min_kg=10.0, mass_max_kg=1e6, inertia_eps_kg_m2=1e-6, rls_forgetting=1.0,
        filter_rad_s=10.0,
    )  # fmt: skip
    pc = PositionController(
        gps, path, law=law, lam=10.0, gravity_W=GRAVITY_W, adaptation=cfg,  # type: ignore[arg-type]
        length_scale_m=0.8,
    )  # fmt: skip
    adapt = pc.adapt
    dt = 1e-3
    state = ObjectState(np.array([0.0, 0.0, 0.99]), np.eye(3), np.zeros(3), np.zeros(3))
    previous = None
    for k in range(40):
        t = k * dt
        if k == 25:
            gp = pc.platforms[1]
            moved = dataclasses.replace(gp, grasp_O=gp.grasp_O + np.array([0.0, 0.02, 0.0]))
            pc.platforms = [pc.platforms[0], moved, pc.platforms[2]]
        adapt, expected, des = _reference_position_step(pc, adapt, t, state, previous, dt)
        out = pc.step(t, state, previous=previous, dt=dt)
        for name, want in expected.items():
            scale = max(1.0, float(np.max(np.abs(want))))
            np.testing.assert_allclose(
                getattr(out, name), want, rtol=1e-12, atol=1e-12 * scale, err_msg=name
            )
        np.testing.assert_allclose(out.desired.R, des.R, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out.theta_hat, adapt.theta_hat, rtol=1e-12, atol=1e-12)
        # an arbitrary next state and measurements (the controller need not be in the loop)
        xdd = rng.normal(scale=0.5, size=6)
        F_e = rng.normal(scale=300.0, size=18)
        nxt = ObjectState(
            state.p_W + dt * rng.normal(scale=0.1, size=3),
            expm(dt * rng.normal(scale=0.2, size=3)) @ state.R_WO,
            rng.normal(scale=0.1, size=3),
            rng.normal(scale=0.2, size=3),
        )
        previous, state = (state, xdd, F_e), nxt


@pytest.mark.unit
def test_position_controller_rejects_bad_measurements() -> None:
    from coop_stewart_control.core import AdaptationConfig
    from coop_stewart_control.core.controllers import PositionController
    from coop_stewart_sim.model.integrator import ObjectState

    rng = np.random.default_rng(131)
    gps = _grasped_platforms(rng, 2)
    pc = PositionController(
        gps, MultisinePath(), law="paper", lam=5.0, gravity_W=GRAVITY_W,  # type: ignore[arg-type]
        adaptation=AdaptationConfig(gains=(1.0,) * 7, theta_initial=(200.0, 38, 0, 0, 17, 0, 54)),
    )  # fmt: skip
    s = ObjectState(np.array([0.0, 0.0, 1.0]), np.eye(3), np.zeros(3), np.zeros(3))
    pc.step(0.0, s, previous=None, dt=1e-3)
    bad_F = np.zeros(12)
    bad_F[3] = np.nan
    with pytest.raises(ControlError, match="F_e_prev"):
        pc.step(1e-3, s, previous=(s, np.zeros(6), bad_F), dt=1e-3)
    with pytest.raises(ControlError, match="xdd_prev"):
        pc.step(1e-3, s, previous=(s, np.full(6, np.inf), np.zeros(12)), dt=1e-3)
    with pytest.raises(ControlError, match="F_e_prev"):
        pc.step(1e-3, s, previous=(s, np.zeros(6), np.zeros(6)), dt=1e-3)
    with pytest.raises(ControlError, match="dt"):
        pc.step(1e-3, s, previous=(s, np.zeros(6), np.zeros(12)), dt=0.0)
    with pytest.raises(ControlError, match="t"):
        pc.step(np.nan, s, previous=None, dt=1e-3)


@pytest.mark.unit
def test_coordinator_fast_path_equals_saturate_leg_forces() -> None:
    from coop_stewart_control.core.controllers import Coordinator

    rng = np.random.default_rng(132)
    co = Coordinator([2000.0, 3000.0], 2)
    for _ in range(20):
        Fm, Fi = rng.normal(scale=1500.0, size=(2, 12))
        out = co.step(Fm, Fi)
        F_ref, sat_ref = saturate_leg_forces(Fm + Fi, np.repeat([2000.0, 3000.0], 6))
        np.testing.assert_array_equal(out.F_command, F_ref)
        np.testing.assert_array_equal(out.saturated, sat_ref)
        np.testing.assert_array_equal(np.concatenate(out.per_platform), F_ref)
    with pytest.raises(ControlError, match="F"):
        co.step(np.full(12, np.nan), np.zeros(12))
    co.limits = np.repeat([2000.0, 0.0], 6)  # invalid limits still reported
    with pytest.raises(ControlError, match="limit_N"):
        co.step(np.zeros(12), np.zeros(12))
