"""Energy balance of the integrated cooperative plant (PHYSICS.md section 6, check 7).

The plant ``cooperative_rhs`` is integrated with scipy's DOP853 at rtol 1e-11. The change of
kinetic plus potential energy of the object, the platform bodies AND the 12 legs must equal the
work of the leg forces, the integral of ``F . l_dot``. The energies are computed here from each
part's own position and velocity (object CoM, platform CoM, cylinder and rod CoMs), never from
the model's J or eta.
"""

from __future__ import annotations

import numpy as np
import pytest
from coop_stewart_sim.model.coupled import (
    CooperativeSystem,
    cooperative_rhs,
    object_force_map,
    platform_poses,
    reduced_dynamics,
)
from coop_stewart_sim.model.platform import (
    PlatformModel,
    inverse_kinematics,
    platform_dynamics,
    reference_hexapod,
)
from coop_stewart_sim.model.rigid_object import ObjectModel
from coop_stewart_sim.model.so3 import exp_so3
from scipy.integrate import solve_ivp

pytestmark = pytest.mark.unit

SEED = 314
DURATION_S = 0.5
#: PHYSICS.md asks for 1e-5; the balance holds to about 1e-12 at rtol 1e-11, so hold it tighter:
#: a 2 % error in the legs' Coriolis terms gives about 1e-6 and would pass at 1e-5.
REL_TOL = 1e-8


def _system(three: bool = False) -> CooperativeSystem:
    obj = ObjectModel(
        mass=200.0, inertia_B=np.array([[38.0, 1.0, 0.5], [1.0, 17.0, -0.8], [0.5, -0.8, 54.0]])
    )
    if not three:
        return CooperativeSystem(
            obj=obj,
            platforms=(
                reference_hexapod("platform1", (0.0, -1.10, -1.39)),
                reference_hexapod("platform2", (0.0, 1.10, -1.39)),
            ),
            grasp_offsets_B=np.array([[0.0, -1.10, -0.10], [0.0, 1.10, -0.10]]),
        )
    rz = exp_so3([0.0, 0.0, np.radians(6.0)])  # platform 3 frame turned 6 deg in the object
    return CooperativeSystem(
        obj=obj,
        platforms=(
            reference_hexapod("platform1", (0.0, -1.10, -1.39)),
            reference_hexapod("platform2", (0.0, 1.10, -1.39)),
            reference_hexapod("platform3", (1.30, 0.0, -1.39)),
        ),
        grasp_offsets_B=np.array([[0.0, -1.10, -0.10], [0.0, 1.10, -0.10], [1.30, 0.0, -0.10]]),
        grasp_rotations=np.array([np.eye(3), np.eye(3), rz]),
    )


def _part_energies(
    model: PlatformModel, p: np.ndarray, R: np.ndarray, v: np.ndarray, w: np.ndarray
):
    """(kinetic, potential, leg lengths, leg rates) of one platform body and its six legs."""
    g = model.gravity_W
    c = R @ model.com_P
    v_c = v + np.cross(w, c)
    kinetic = 0.5 * model.mass * v_c @ v_c + 0.5 * w @ (R @ model.inertia_com_P @ R.T) @ w
    potential = -model.mass * g @ (p + c)
    lengths = np.empty(6)
    rates = np.empty(6)
    for k in range(6):
        b = model.base_joints_W[k]
        rho = R @ model.platform_joints_P[k]
        a = p + rho
        a_dot = v + np.cross(w, rho)
        lengths[k] = np.linalg.norm(a - b)
        s = (a - b) / lengths[k]
        rates[k] = s @ a_dot
        s_dot = (a_dot - s * rates[k]) / lengths[k]
        v_cyl = model.cylinder_com_offset * s_dot
        v_rod = a_dot - model.rod_com_offset * s_dot
        kinetic += 0.5 * model.cylinder_mass * v_cyl @ v_cyl + 0.5 * model.rod_mass * v_rod @ v_rod
        kinetic += 0.5 * (model.cylinder_inertia + model.rod_inertia) * s_dot @ s_dot
        potential -= model.cylinder_mass * g @ (b + model.cylinder_com_offset * s)
        potential -= model.rod_mass * g @ (a - model.rod_com_offset * s)
    return kinetic, potential, lengths, rates


def _energy(system: CooperativeSystem, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mechanical energy, all leg lengths and all leg rates at state x."""
    p, R, v, w = x[:3], x[3:12].reshape(3, 3), x[12:15], x[15:18]
    obj = system.obj
    energy = 0.5 * obj.mass * v @ v + 0.5 * w @ (R @ obj.inertia_B @ R.T) @ w
    energy -= obj.mass * system.gravity_W @ p
    r_W, p_i, R_i = platform_poses(system, p, R)
    lengths, rates = [], []
    for i, plat in enumerate(system.platforms):
        kin, pot, l_i, ld_i = _part_energies(plat, p_i[i], R_i[i], v + np.cross(w, r_W[i]), w)
        energy += kin + pot
        lengths.append(l_i)
        rates.append(ld_i)
    return energy, np.concatenate(lengths), np.concatenate(rates)


def _holding_forces(system: CooperativeSystem, x: np.ndarray) -> np.ndarray:
    """Minimum-norm leg forces with zero object acceleration at x."""
    R, w = x[3:12].reshape(3, 3), x[15:18]
    r_W, p_i, R_i = platform_poses(system, x[:3], R)
    kins, Js, etas = [], [], []
    for i, plat in enumerate(system.platforms):
        kin = inverse_kinematics(plat, p_i[i], R_i[i])
        J, eta = platform_dynamics(
            plat, kin, R_i[i], np.concatenate((x[12:15] + np.cross(w, r_W[i]), w))
        )
        kins.append(kin)
        Js.append(J)
        etas.append(eta)
    _, h_c = reduced_dynamics(system.obj, R, w, r_W, Js, etas, system.gravity_W)
    return np.linalg.pinv(object_force_map(r_W, [k.H for k in kins])) @ h_c


def _initial_state(rng: np.random.Generator) -> np.ndarray:
    p = np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.05, 0.05, 3)
    R = exp_so3(rng.uniform(-0.1, 0.1, 3))
    return np.concatenate((p, R.reshape(9), rng.normal(0, 0.1, 3), rng.normal(0, 0.1, 3)))


def _check_stroke(system: CooperativeSystem, lengths: np.ndarray) -> None:
    for i, plat in enumerate(system.platforms):
        seg = lengths[6 * i : 6 * i + 6]
        assert np.all(seg > plat.leg_length_min) and np.all(seg < plat.leg_length_max)


@pytest.mark.parametrize("three", [False, True], ids=["N2", "N3"])
def test_energy_balance_with_constant_leg_forces(three: bool) -> None:
    """With constant leg forces the work is exactly sum F_k (l_k(T) - l_k(0))."""
    system = _system(three)
    rng = np.random.default_rng(SEED + int(three))
    x0 = _initial_state(rng)
    u = _holding_forces(system, x0) + rng.uniform(-100.0, 100.0, 6 * system.count)
    sol = solve_ivp(
        lambda t, x: cooperative_rhs(t, x, u, system), (0.0, DURATION_S), x0,
        method="DOP853", rtol=1e-11, atol=1e-11,
    )  # fmt: skip
    assert sol.success
    e0, l0, _ = _energy(system, x0)
    e1, l1, _ = _energy(system, sol.y[:, -1])
    _check_stroke(system, l1)
    work = float(u @ (l1 - l0))
    assert abs(work) > 20.0  # the test must move something
    assert e1 - e0 == pytest.approx(work, rel=REL_TOL)
    # the motion is a real one: the object moved and rotated
    assert np.linalg.norm(sol.y[:3, -1] - x0[:3]) > 0.01


def test_energy_balance_with_smooth_leg_forces() -> None:
    """Time-varying forces: work = integral of F(t) . l_dot, integrated alongside the plant."""
    system = _system()
    rng = np.random.default_rng(SEED + 7)
    x0 = _initial_state(rng)
    u0 = _holding_forces(system, x0)
    amp = rng.uniform(-150.0, 150.0, 12)
    phase = rng.uniform(0.0, 2 * np.pi, 12)

    def forces(t: float) -> np.ndarray:
        return u0 + amp * np.sin(6.0 * t + phase)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        u = forces(t)
        _, _, rates = _energy(system, y[:18])
        return np.concatenate((cooperative_rhs(t, y[:18], u, system), [u @ rates]))

    sol = solve_ivp(
        rhs, (0.0, DURATION_S), np.concatenate((x0, [0.0])), method="DOP853", rtol=1e-11,
        atol=1e-11,
    )  # fmt: skip
    assert sol.success
    e0, _, _ = _energy(system, x0)
    e1, l1, _ = _energy(system, sol.y[:18, -1])
    _check_stroke(system, l1)
    work = float(sol.y[18, -1])
    assert abs(work) > 20.0
    assert e1 - e0 == pytest.approx(work, rel=REL_TOL)
