"""Scenario -> numeric-core objects: models, plants and controllers, the same for every process.

The embedded simulation and each ROS node build what they need from the scenario through these
functions, so that all of them hold identical models.
"""

from __future__ import annotations

import math

import numpy as np
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform, ObjectWorld, PlatformPlant
from coop_stewart_sim.model.platform import (
    PlatformModel,
    check_workspace,
    hexapod,
    inverse_kinematics,
)
from coop_stewart_sim.model.rigid_object import ObjectModel
from coop_stewart_sim.model.so3 import exp_so3, rot_zyx
from coop_stewart_sim.scenario import HexapodConfig, PlatformConfig, Scenario, ScenarioError

from .core.adaptation import AdaptationConfig
from .core.controllers import Coordinator, InternalForceController, PositionController
from .core.internal_force import InternalForceConfig
from .core.trajectory import MultisineAxis, MultisinePath

__all__ = [
    "check_path_feasible",
    "coordinator",
    "grasped_platforms",
    "initial_state",
    "internal_force_controller",
    "object_model",
    "object_world",
    "path",
    "plants",
    "platform_model",
    "position_controller",
]


def platform_model(scn: Scenario, i: int) -> PlatformModel:
    pc: PlatformConfig = scn.platforms[i]
    hx: HexapodConfig = scn.hexapod_of(i)
    legs = hx.legs
    return hexapod(
        pc.name,
        pc.base_center_W_m,
        hx.base_radius_m,
        hx.base_angles_deg,
        hx.platform_radius_m,
        hx.platform_angles_deg,
        hx.leg_pairs,
        leg_length_min=hx.leg_min_m,
        leg_length_max=hx.leg_max_m,
        base_cone_max_rad=math.radians(hx.base_cone_max_deg),
        top_cone_max_rad=math.radians(hx.top_cone_max_deg),
        force_continuous_N=hx.force_continuous_N,
        force_peak_N=hx.force_peak_N,
        mass=hx.body_mass_kg,
        com_P=hx.body_com_P_m,
        inertia_com_P=np.asarray(hx.body_inertia_com_kg_m2),
        cylinder_mass=legs.cylinder_mass_kg,
        cylinder_com_offset=legs.cylinder_com_from_base_m,
        cylinder_inertia=legs.cylinder_inertia_kg_m2,
        rod_mass=legs.rod_mass_kg,
        rod_com_offset=legs.rod_com_from_top_m,
        rod_inertia=legs.rod_inertia_kg_m2,
        cond_max=hx.cond_max,
        gravity_W=scn.gravity_W_m_s2,
    )


def grasped_platforms(scn: Scenario) -> list[GraspedPlatform]:
    out = []
    for i, pc in enumerate(scn.platforms):
        out.append(
            GraspedPlatform(
                model=platform_model(scn, i),
                grasp_O=np.asarray(pc.grasp_O_m, dtype=np.float64),
                R_OG=rot_zyx(*pc.grasp_euler_zyx_rad),
            )
        )
    return out


def object_model(scn: Scenario) -> ObjectModel:
    return ObjectModel(
        mass=scn.object.mass_kg, inertia_B=np.asarray(scn.object.inertia_O_kg_m2, np.float64)
    )


def _axis(a: object) -> MultisineAxis:
    from coop_stewart_sim.scenario import AxisPath

    assert isinstance(a, AxisPath)
    return MultisineAxis(
        offset=a.offset,
        amplitude=tuple(t.amplitude for t in a.terms),
        omega=tuple(t.omega_rad_s for t in a.terms),
        phase=tuple(t.phase_rad for t in a.terms),
    )


def path(scn: Scenario) -> MultisinePath:
    pc = scn.path
    return MultisinePath(
        x=_axis(pc.x),
        y=_axis(pc.y),
        z=_axis(pc.z),
        alpha=_axis(pc.yaw),
        beta=_axis(pc.pitch),
        gamma=_axis(pc.roll),
    )


def initial_state(scn: Scenario) -> ObjectState:
    """Object at rest at the desired pose of t = 0 plus the scenario's offsets."""
    s0 = path(scn).sample(0.0)
    p = s0.p + np.asarray(scn.initial.position_offset_W_m)
    R = exp_so3(np.asarray(scn.initial.rotation_offset_W_rad)) @ s0.R
    return ObjectState(p_W=p, R_WO=R, v_W=np.zeros(3), w_W=np.zeros(3))


def check_path_feasible(scn: Scenario, *, samples_per_s: float = 50.0) -> None:
    """Every platform inside stroke, joint cones and cond(H) along the whole desired path.

    Raises:
        ScenarioError: naming the platform, the time, the limit and the value.
    """
    gps = grasped_platforms(scn)
    pth = path(scn)
    n = max(2, int(scn.duration_s * samples_per_s) + 1)
    states = [initial_state(scn)]
    for t in np.linspace(0.0, scn.duration_s, n):
        d = pth.sample(float(t))
        states.append(ObjectState(p_W=d.p, R_WO=d.R, v_W=d.v, w_W=d.w))
    for k, st in enumerate(states):
        when = (
            "initial pose"
            if k == 0
            else f"desired path at t = {(k - 1) * scn.duration_s / (n - 1):.2f} s"
        )
        for gp in gps:
            R_WP = st.R_WO @ gp.R_OG
            p_i = st.p_W + st.R_WO @ gp.grasp_O
            kin = inverse_kinematics(gp.model, p_i, R_WP)
            try:
                check_workspace(gp.model, kin, R_WP)
            except ValueError as exc:
                raise ScenarioError(f"scenario {scn.name}: {when}: {exc}") from None


def object_world(scn: Scenario) -> ObjectWorld:
    return ObjectWorld(
        object_model(scn),
        [pc.grasp_O_m for pc in scn.platforms],
        scn.gravity_W_m_s2,
        scn.dt_s,
        initial_state(scn),
    )


def plants(scn: Scenario) -> list[PlatformPlant]:
    return [PlatformPlant(gp) for gp in grasped_platforms(scn)]


def adaptation_config(scn: Scenario) -> AdaptationConfig:
    a = scn.control.adaptation
    return AdaptationConfig(
        law=a.law,
        gains=tuple(a.gains),
        mass_min=a.mass_min_kg,
        mass_max=a.mass_max_kg,
        eps=a.inertia_eps_kg_m2,
        dead_zone=a.dead_zone_N,
        rls_forgetting=a.rls_forgetting,
        rls_initial_cov=(a.rls_initial_cov,) * 7,
        regressor=a.regressor,
        filter_bandwidth=a.filter_rad_s,
    )


def position_controller(scn: Scenario, law: str | None = None) -> PositionController:
    return PositionController(
        grasped_platforms(scn),
        path(scn),
        law=(law or scn.control.law),  # type: ignore[arg-type]
        lam=scn.control.lambda_rad_s,
        gravity_W=scn.gravity_W_m_s2,
        adaptation=adaptation_config(scn),
        theta_initial=scn.control.adaptation.theta_initial,
        length_scale_m=scn.control.weighted_pinv_length_m,
    )


def internal_force_controller(scn: Scenario) -> InternalForceController:
    n = len(scn.platforms)
    sp = scn.control.internal_setpoint_O
    F_d = np.concatenate([np.asarray(v, np.float64) for v in sp]) if sp else np.zeros(6 * n)
    cfg = InternalForceConfig(n_grasps=n, K_f=scn.control.internal_gain_K_f, F_int_d_O=F_d)
    return InternalForceController(
        grasped_platforms(scn), cfg, length_scale_m=scn.control.weighted_pinv_length_m
    )


def coordinator(scn: Scenario) -> Coordinator:
    n = len(scn.platforms)
    mode = scn.control.force_limit
    if mode == "none":
        return Coordinator(None, n)
    lim = [
        scn.hexapod_of(i).force_peak_N if mode == "peak" else scn.hexapod_of(i).force_continuous_N
        for i in range(n)
    ]
    return Coordinator(lim, n)
