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
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import output_from
from coop_stewart_sim.model.so3 import exp_so3
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.runtime.fault_config import ActuatorFault
from coop_stewart_sim.runtime.quiet import PlatformQuietStep
from coop_stewart_sim.scenario import load_scenario

from coop_stewart_sim import build

DRAWS = 300


def _states(rng: np.random.Generator, scn: object, n: int) -> list[ObjectState]:
    path = build.path(scn)  # type: ignore[arg-type]
    out = []
    for _ in range(n):
        d = path.sample(float(rng.uniform(0.0, 20.0)))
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
