"""Scenario -> controllers: the same controllers in every process.

The embedded simulation and each controller node build their controllers from the scenario
through these functions. The controllers (:func:`position_controller`,
:func:`internal_force_controller`) hold :func:`controller_grasped_platforms`, which differ from
the plant's true grasps (:func:`coop_stewart_sim.build.grasped_platforms`) by any
``grasp_offset`` fault. :func:`check_scenario` is what must pass before a run starts.

The plant side (models, world, plants, faults, monitors, desired path) is built by
:mod:`coop_stewart_sim.build`; a tool that builds a whole run (``scripts/``) imports both.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from coop_stewart_sim.build import check_each, check_plant, faults, grasped_platforms, path
from coop_stewart_sim.control_config import AdaptationConfig
from coop_stewart_sim.model.plant import GraspedPlatform
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.scenario import Scenario

from .core.controllers import Coordinator, InternalForceController, PositionController
from .core.internal_force import InternalForceConfig

__all__ = [
    "adaptation_config",
    "check_scenario",
    "controller_grasped_platforms",
    "coordinator",
    "internal_force_controller",
    "position_controller",
    "start_grasp_offsets",
]


def controller_grasped_platforms(scn: Scenario, t_s: float = 0.0) -> list[GraspedPlatform]:
    """The controllers' model of the grasps at time ``t_s`` [s]: the true grasps of
    :func:`grasped_platforms`, each moved by the ``grasp_offset`` faults with ``at_s <= t_s``."""
    gps = grasped_platforms(scn)
    names = [p.name for p in scn.platforms]
    for f in faults(scn):
        if isinstance(f, fl.GraspOffsetError) and f.at_s <= t_s:
            i = fl.platform_index(f, names)
            gps[i] = dataclasses.replace(gps[i], grasp_O=gps[i].grasp_O + np.asarray(f.offset_O_m))
    return gps


def start_grasp_offsets(
    scn: Scenario, schedule: fl.FaultSchedule, step: int, controllers: Sequence[Any]
) -> list[fl.GraspOffsetError]:
    """The ``grasp_offset`` faults that start at ``step``: each of ``controllers`` (the
    position and the internal-force controller, or one of them in its node) gets the grasp
    model of :func:`controller_grasped_platforms` at ``step * dt``, a new list (the
    controllers rebuild their grasp kernels when it changes)."""
    out = [f for f in schedule.starting(step) if isinstance(f, fl.GraspOffsetError)]
    if out:
        for c in controllers:
            c.platforms = controller_grasped_platforms(scn, step * schedule.dt)
    return out


def check_scenario(scn: Scenario) -> None:
    """Everything that must hold before a run starts; nothing is started.

    The plant's share (:func:`coop_stewart_sim.build.check_plant`: platform geometry,
    inertias, object, path, monitors, faults, the initial pose and the desired path inside the
    workspace), then the controllers' configurations.

    Raises:
        ScenarioError: naming the key, the value and the limit.
    """
    check_plant(scn)
    check_each(
        scn,
        (("control.adaptation", adaptation_config), ("control", position_controller),
         ("control", internal_force_controller), ("control", coordinator)),
    )  # fmt: skip


def adaptation_config(scn: Scenario) -> AdaptationConfig:
    """The scenario's ``control.adaptation`` (already the control core's own type)."""
    return scn.control.adaptation


def position_controller(scn: Scenario, law: str | None = None) -> PositionController:
    return PositionController(
        controller_grasped_platforms(scn, 0.0),
        path(scn),
        law=(law or scn.control.law),  # type: ignore[arg-type]
        lam=scn.control.lambda_rad_s,
        gravity_W=scn.gravity_W_m_s2,
        adaptation=adaptation_config(scn),
        length_scale_m=scn.control.weighted_pinv_length_m,
    )


def internal_force_controller(scn: Scenario) -> InternalForceController:
    n = len(scn.platforms)
    sp = scn.control.internal_setpoint_O
    F_d = np.concatenate([np.asarray(v, np.float64) for v in sp]) if sp else np.zeros(6 * n)
    cfg = InternalForceConfig(n_grasps=n, K_f=scn.control.internal_gain_K_f, F_int_d_O=F_d)
    return InternalForceController(
        controller_grasped_platforms(scn, 0.0),
        cfg,
        length_scale_m=scn.control.weighted_pinv_length_m,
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
