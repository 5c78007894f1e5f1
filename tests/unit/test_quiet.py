"""The nodes' quiet steps (``runtime.quiet``) against the checked steps they stand in for.

Oracle: the checked path of the same node, as it ran before the quiet step existed: the
public plant step (``PlatformPlant.step``), the node's monitor gate on its output
(``MonitorGate.platform``, itself held to the monitor report in ``test_monitor_gate``) and the
message builder of ``nodes.convert``. The quiet step must give the same level and the same
message, byte for byte, on states along and off the paper path, commands around the actuator
limits, healthy, weakened and stuck legs; and say -1 where the checked step raises.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from coop_stewart_control.core.errors import ControlError
from coop_stewart_control.core.quiet import (
    CoordinatorQuietStep,
    InternalQuietStep,
    PositionQuietStep,
)
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import output_from
from coop_stewart_sim.model.so3 import exp_so3
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.runtime.fault_config import ActuatorFault
from coop_stewart_sim.runtime.quiet import PlatformQuietStep
from coop_stewart_sim.scenario import load_scenario

from coop_stewart_control import build as cb
from coop_stewart_sim import build

DRAWS = 300


def _states(
    rng: np.random.Generator, scn: object, n: int, dt: float | None = None
) -> list[ObjectState]:
    """n states near the path: at random times, or at 0, dt, 2 dt, ..."""
    path = build.path(scn)  # type: ignore[arg-type]
    out = []
    for j in range(n):
        d = path.sample(float(rng.uniform(0.0, 20.0)) if dt is None else j * dt)
        p = d.p + rng.normal(0.0, 0.01, 3)
        R = exp_so3(rng.normal(0.0, 0.02, 3)) @ d.R
        out.append(ObjectState(p_W=p, R_WO=R, v_W=d.v + rng.normal(0.0, 0.05, 3),
                               w_W=d.w + rng.normal(0.0, 0.05, 3)))  # fmt: skip
    return out


@pytest.mark.unit
def test_the_platform_quiet_step_is_the_checked_step() -> None:
    scn = load_scenario("paper")
    rng = np.random.default_rng(7)
    # a tight cond(H) warning and the default stops, so that levels 0, 1 and 2 all occur
    base = build.monitor_config(scn)
    tight = dataclasses.replace(base, cond_H=dataclasses.replace(base.cond_H, warn_fraction=0.05))
    seen: set[int] = set()
    for cfg_all in (base, tight):
        cfg = mon.platform_config(cfg_all)
        for i, (plant, twin) in enumerate(zip(build.plants(scn), build.plants(scn), strict=True)):
            gate = mon.MonitorGate(cfg, [plant.gp.model], steps=10_000)
            quiet = PlatformQuietStep(twin, gate, 0)
            limit = plant.gp.model.force_continuous_N
            for j, state in enumerate(_states(rng, scn, DRAWS)):
                if j == DRAWS // 3:  # leg 2 weakened, then leg 4 stuck too
                    f = ActuatorFault(platform=plant.gp.model.name, leg=2, mode="weakened",
                                      factor=0.5, at_s=0.0)  # fmt: skip
                    plant.set_actuator_fault(f)
                    twin.set_actuator_fault(f)
                if j == 2 * DRAWS // 3:
                    f = ActuatorFault(platform=plant.gp.model.name, leg=4, mode="stuck",
                                      at_s=0.0)  # fmt: skip
                    plant.set_actuator_fault(f)
                    twin.set_actuator_fault(f)
                F = rng.uniform(-1.3, 1.3, 6) * limit
                out = plant.step(state, F)
                want = gate.platform(0, out)
                applied, command = twin.actuate(F)
                got = quiet(state.x, applied, command)
                assert got == want, (i, j)
                seen.add(got)
                msg = cv.contribution(j, 1e-3, "g", i + 1, out.contribution,
                                      out.kinematics.lengths, out.leg_velocity, out.leg_force,
                                      out.cond_H)  # fmt: skip
                assert cv.contribution_of_values(j, 1e-3, "g", i + 1, quiet.values) == msg
                # the checked step made from the quiet step's work is the plant's
                again = output_from(quiet.take_work(), applied, command, twin.gp.model)
                np.testing.assert_array_equal(again.contribution.inertia, out.contribution.inertia)
                np.testing.assert_array_equal(again.workspace.values, out.workspace.values)
    assert seen == {0, 1, 2}


@pytest.mark.unit
def test_a_degenerate_leg_is_not_quiet() -> None:
    scn = load_scenario("paper")
    plant = build.plants(scn)[0]
    gate = mon.MonitorGate(mon.platform_config(build.monitor_config(scn)), [plant.gp.model], 10)
    quiet = PlatformQuietStep(plant, gate, 0)
    state = build.initial_state(scn)
    x = state.x.copy()
    x[0] = np.nan
    applied, command = plant.actuate(np.zeros(6))
    assert quiet(x, applied, command) == -1
    with pytest.raises(ModelError):
        output_from(quiet.take_work(), applied, command, plant.gp.model)


@pytest.mark.unit
def test_the_position_quiet_step_is_the_checked_step() -> None:
    """Two controllers of the paper scenario, one stepped by the checked step, one by the
    quiet step (committed when it says it is quiet, else by the checked step, as the node
    does), over states off the path with one step of history: the same level, the same
    motion part and controller state bytes, the same estimate after every step."""
    scn = load_scenario("paper")
    rng = np.random.default_rng(3)
    cfg = build.monitor_config(scn)
    tight = dataclasses.replace(
        cfg, tracking=dataclasses.replace(cfg.tracking, position_max_m=0.02)
    )  # so that levels 0, 1 and 2 all occur
    gate = mon.MonitorGate(tight, [], steps=10_000)
    checked, twin = cb.position_controller(scn), cb.position_controller(scn)
    quiet = PositionQuietStep(twin, gate)
    dt, n6 = 1e-3, 12
    states = _states(rng, scn, DRAWS, dt)
    seen: set[int] = set()
    prev = None
    n_quiet = 0
    for k, state in enumerate(states):
        F_recv = None if k == 0 else rng.normal(0.0, 400.0, n6)
        previous = None if prev is None else (prev, rng.normal(0.0, 0.5, 6), F_recv)
        out = checked.step(k * dt, state, previous=previous, dt=dt)
        des = out.desired
        want = gate.position(state, out.theta_hat, out.F_motion, des.p, des.R, F_recv)
        got = quiet(k * dt, state, previous, F_recv, dt)
        if got < 0:  # the node's checked step then
            again = twin.step(k * dt, state, previous=previous, dt=dt)
            np.testing.assert_array_equal(again.F_motion, out.F_motion)
            np.testing.assert_array_equal(twin.adapt.theta_hat, checked.adapt.theta_hat)
            prev = state
            continue
        assert got == want, k
        seen.add(got)
        quiet.commit()
        np.testing.assert_array_equal(twin.adapt.theta_hat, checked.adapt.theta_hat)
        assert twin.adapt.updates == checked.adapt.updates
        assert cv.leg_forces(k, dt, "world", "motion", quiet.F) == cv.leg_forces(
            k, dt, "world", "motion", out.F_motion
        )
        ds = quiet.ds
        assert cv.position_state(
            k, dt, state, ds[0:3], ds[9:18].reshape(3, 3), quiet.v_cmd, quiet.theta, quiet.wrench
        ) == cv.position_state(k, dt, state, des.p, des.R, out.v_cmd, out.theta_hat, out.wrench_cmd)
        n_quiet += 1
        prev = state
    assert seen == {0, 1, 2}
    assert n_quiet > DRAWS // 2, n_quiet
    assert checked.adapt.updates > DRAWS // 2  # the estimate did move


@pytest.mark.unit
def test_the_position_quiet_step_leaves_other_steps_to_the_checked_one() -> None:
    """A non-finite wrench received, and a regressor the compiled law does not do: -1, and
    the controller's estimate is untouched."""
    scn = load_scenario("paper")
    ctl = cb.position_controller(scn)
    gate = mon.MonitorGate(build.monitor_config(scn), [], steps=10)
    quiet = PositionQuietStep(ctl, gate)
    st = build.initial_state(scn)
    before = ctl.adapt
    bad = np.zeros(12)
    bad[3] = np.nan
    assert quiet(1e-3, st, (st, np.zeros(6), bad), bad, 1e-3) == -1
    ctl.cfg = ctl.cfg.model_copy(update={"regressor": "filtered"})
    ok = np.zeros(12)
    assert quiet(1e-3, st, (st, np.zeros(6), ok), ok, 1e-3) == -1
    assert ctl.adapt is before


@pytest.mark.unit
def test_the_internal_quiet_step_is_the_checked_step() -> None:
    """As the position controller's: two internal-force controllers, the checked and the
    quiet step, over states near the path and wrenches received (none at step 0, one
    non-finite): the same level, bytes and integral after every step."""
    scn = load_scenario("paper")
    rng = np.random.default_rng(4)
    cfg = build.monitor_config(scn)
    gate = mon.MonitorGate(cfg, [gp.model for gp in build.grasped_platforms(scn)], 10_000)
    checked, twin = cb.internal_force_controller(scn), cb.internal_force_controller(scn)
    quiet = InternalQuietStep(twin, gate)
    dt, names = 1e-3, [p.name for p in scn.platforms]
    seen: set[int] = set()
    n_quiet = 0
    for k, state in enumerate(_states(rng, scn, DRAWS, dt)):
        scale = 10.0 ** rng.uniform(1.0, 4.5)  # internal wrenches from small to beyond limits
        F_recv = None if k == 0 else rng.normal(0.0, scale, 12)
        if k == DRAWS // 2:
            F_recv = np.full(12, np.nan)
        got = quiet(state, F_recv, dt)
        if F_recv is not None and not np.all(np.isfinite(F_recv)):
            assert got == -1
            with pytest.raises(ControlError):
                checked.step(state, F_recv, dt)
            continue
        out = checked.step(state, F_recv, dt)
        want = gate.internal(out.F_internal, out.measured_W, out.reference_W, F_recv is not None)
        assert got == want, k
        seen.add(got)
        n_quiet += 1
        quiet.commit()
        np.testing.assert_array_equal(twin.state.y_O, checked.state.y_O)
        np.testing.assert_array_equal(twin.state.e_f_W, checked.state.e_f_W)
        assert cv.leg_forces(k, dt, "world", "internal", quiet.F) == cv.leg_forces(
            k, dt, "world", "internal", out.F_internal
        )
        assert cv.internal_state(
            k, dt, names, quiet.reference_W, quiet.measured_W, quiet.output_W
        ) == cv.internal_state(k, dt, names, out.reference_W, out.measured_W, out.output_W)
    assert seen == {0, 1, 2}, seen
    assert n_quiet == DRAWS - 1


@pytest.mark.unit
def test_the_coordinator_quiet_step_is_the_checked_step() -> None:
    """Motion and internal parts from well inside to beyond the actuator limits (and a
    non-finite one): the same command, saturation flags, level and command bytes."""
    scn = load_scenario("paper")
    rng = np.random.default_rng(6)
    models = [gp.model for gp in build.grasped_platforms(scn)]
    gate = mon.MonitorGate(build.monitor_config(scn), models, 10_000)
    coordinator = cb.coordinator(scn)
    quiet = CoordinatorQuietStep(coordinator, gate)
    limit = models[0].force_continuous_N
    seen: set[int] = set()
    for j in range(DRAWS):
        F_m, F_i = rng.uniform(-1.0, 1.0, (2, 12)) * limit * rng.uniform(0.1, 1.5)
        if j == DRAWS // 2:
            F_m[5] = np.inf
        got = quiet(F_m, F_i)
        if not np.all(np.isfinite(F_m)):
            assert got == -1
            continue
        out = coordinator.step(F_m, F_i)
        assert got == gate.coordinator(F_m, F_i, out.F_command), j
        seen.add(got)
        np.testing.assert_array_equal(quiet.F_command, out.F_command)
        np.testing.assert_array_equal(quiet.saturated, out.saturated)
        for i in range(2):
            sl = slice(6 * i, 6 * i + 6)
            assert cv.leg_forces(j, 1e-3, "b", "command", quiet.F_command[sl],
                                 quiet.saturated[sl]) == cv.leg_forces(
                j, 1e-3, "b", "command", out.per_platform[i], out.saturated[sl])  # fmt: skip
    assert seen == {0, 1, 2}, seen
