"""Scenario -> plant objects: platform models, grasps, object, world, plants, faults, monitors.

The embedded simulation and each plant node (``platform<i>``, ``object_world``) build what they
need from the scenario through these functions, so that all of them hold identical models. The
plant side (:func:`plants`, :func:`object_world`, :func:`grasped_platforms`) always holds the TRUE
grasps and object. The controllers are built by ``coop_stewart_control.build`` (which uses this
module; this module never uses it). :func:`check_plant` is the plant's share of what must pass
before a run starts: the models build, and the initial pose and the desired path stay inside
every platform's workspace (:func:`check_path_feasible`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform, ObjectWorld, PlatformPlant
from coop_stewart_sim.model.platform import (
    PlatformKinematics,
    PlatformModel,
    check_workspace,
    hexapod,
    inverse_kinematics,
    workspace_report,
)
from coop_stewart_sim.model.rigid_object import ObjectModel
from coop_stewart_sim.model.so3 import exp_so3, rot_zyx
from coop_stewart_sim.model.trajectory import MultisineAxis, MultisinePath
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.scenario import HexapodConfig, PlatformConfig, Scenario, ScenarioError

__all__ = [
    "check_each",
    "check_path_feasible",
    "check_plant",
    "faults",
    "grasped_platforms",
    "initial_state",
    "monitor_config",
    "object_model",
    "object_world",
    "path",
    "plants",
    "platform_model",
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
    """The desired pose of t = 0 plus the scenario's offsets, moving as ``initial.velocity`` says.

    ``path``: the desired path's CoM velocity and angular velocity at t = 0 (the offsets shift
    the pose only); ``rest``: zero twist.
    """
    s0 = path(scn).sample(0.0)
    p = s0.p + np.asarray(scn.initial.position_offset_W_m)
    R = exp_so3(np.asarray(scn.initial.rotation_offset_W_rad)) @ s0.R
    if scn.initial.velocity == "path":
        return ObjectState(p_W=p, R_WO=R, v_W=s0.v, w_W=s0.w)
    return ObjectState(p_W=p, R_WO=R, v_W=np.zeros(3), w_W=np.zeros(3))


def check_path_feasible(scn: Scenario, *, samples_per_s: float = 50.0) -> None:
    """Every platform inside stroke, joint cones and cond(H) along the whole desired path.

    Checked at the initial pose and at ``samples_per_s`` samples of the desired path, in the
    order leg stroke (a zero-length or non-finite leg is a stroke violation: coincident joints),
    cond(H) (singular geometry), joint cones.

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
        for i, gp in enumerate(gps):
            R_WP = st.R_WO @ gp.R_OG
            p_i = st.p_W + st.R_WO @ gp.grasp_O
            with np.errstate(all="ignore"):
                kin = inverse_kinematics(gp.model, p_i, R_WP)
            _check_pose(scn, i, gp.model, kin, R_WP, when)


def _check_pose(
    scn: Scenario,
    i: int,
    model: PlatformModel,
    kin: PlatformKinematics,
    R_WP: np.ndarray,
    when: str,
) -> None:
    key = f"platforms.{i}.hexapod" if scn.platforms[i].hexapod is not None else "hexapod"
    where = f"scenario {scn.name}: {when}: platform {model.name!r}"
    lengths = kin.lengths
    for j, length in enumerate(lengths.tolist()):
        if not (math.isfinite(length) and model.leg_length_min <= length <= model.leg_length_max):
            raise ScenarioError(
                f"{where}: leg {j + 1} length {length:.6g} m outside the stroke "
                f"[{key}.leg_min_m = {model.leg_length_min:g}, "
                f"{key}.leg_max_m = {model.leg_length_max:g}] m"
                + (" (a platform joint coincides with its base joint)" if length < 1e-9 else "")
            )
    rep = workspace_report(model, kin, R_WP)
    if not rep.cond_H <= model.cond_max:
        raise ScenarioError(
            f"{where}: cond(H) = {rep.cond_H:.6g} violates limit {key}.cond_max = "
            f"{model.cond_max:g} (singular geometry: check {key}.base_angles_deg, "
            f"platform_angles_deg, leg_pairs and the radii)"
        )
    try:
        check_workspace(model, kin, R_WP)
    except ValueError as exc:
        raise ScenarioError(f"scenario {scn.name}: {when}: {exc}") from None


def faults(scn: Scenario) -> list[fl.Fault]:
    """The scenario's ``faults:``, in file order (already the runtime's own types, checked by
    the scenario loader; a fault names its platform as ``platforms:`` does)."""
    return [entry.spec for entry in scn.faults]


def monitor_config(scn: Scenario) -> mon.MonitorConfig:
    """The scenario's ``monitors:`` (already the monitors' own type; the ERROR limits of stroke,
    cones, cond(H) and forces are the hexapods')."""
    return scn.monitors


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


def check_plant(scn: Scenario) -> None:
    """The plant's share of what must hold before a run starts; nothing is started.

    Builds every plant-side object (platform geometry and inertias, object, desired path,
    monitors, faults), then checks the initial pose and the desired path against stroke, cond(H)
    and joint cones (:func:`check_path_feasible`).

    Raises:
        ScenarioError: naming the key, the value and the limit.
    """
    for i in range(len(scn.platforms)):
        key = f"platforms.{i}.hexapod" if scn.platforms[i].hexapod is not None else "hexapod"
        try:
            platform_model(scn, i)
        except ValueError as exc:
            raise ScenarioError(f"scenario {scn.name}: {key}: {exc}") from None
    check_each(
        scn,
        (("object", object_model), ("path", path), ("monitors", monitor_config),
         ("faults", faults)),
    )  # fmt: skip
    check_path_feasible(scn)


def check_each(scn: Scenario, builders: Sequence[tuple[str, Callable[[Scenario], object]]]) -> None:
    """Build each ``(key, builder)`` of ``scn``; a ValueError becomes a ScenarioError naming
    the scenario and the key."""
    for what, fn in builders:
        try:
            fn(scn)
        except ScenarioError:
            raise
        except ValueError as exc:
            raise ScenarioError(f"scenario {scn.name}: {what}: {exc}") from None
