"""Compile (or load) every compiled kernel of the core once: ``scripts/coop setup``'s last stage.

numba caches each kernel beside its source (``__pycache__``) per argument types. This runs
every public path of the core that reaches a kernel (the plant's public functions, the
per-platform and the whole-plant step, the object step, both controllers with every law and
regressor mode, the public laws, the nodes' monitor gates) with the argument types the
project passes, so that no node, simulation or test compiles on start. Prints one JSON line:
the seconds it took and whether every kernel came from the cache (``cache_misses`` counts
kernels that were compiled).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any, Literal

__all__ = ["main", "warm_kernels"]


def _dispatchers() -> list[Any]:
    from coop_stewart_control.core import _kernels as ck
    from coop_stewart_control.core import _loop as lp
    from coop_stewart_control.core import quiet as cq
    from coop_stewart_sim.model import _kernels as pk
    from coop_stewart_sim.runtime import _grading, _levels, quiet

    out = []
    for mod in (pk, ck, lp, cq, _grading, _levels, quiet):
        for name in dir(mod):
            obj = getattr(mod, name)
            if hasattr(obj, "stats") and hasattr(obj, "py_func") and obj.__module__ == mod.__name__:
                out.append(obj)
    return out


def warm_kernels() -> dict[str, float | int]:
    """Run every kernel path once; returns ``{"seconds", "kernels", "cache_misses"}``."""
    t0 = time.perf_counter()
    import numpy as np
    from coop_stewart_control.core import laws
    from coop_stewart_control.core.quiet import (
        CoordinatorQuietStep,
        InternalQuietStep,
        PositionQuietStep,
    )
    from coop_stewart_control.core.regressor import regressor as regressor_Y
    from coop_stewart_control.core.regressor import regressor_momentum
    from coop_stewart_sim.model import coupled, grasp, platform, so3
    from coop_stewart_sim.runtime.monitors import MonitorGate
    from coop_stewart_sim.runtime.quiet import PlatformQuietStep
    from coop_stewart_sim.scenario import load_scenario

    from coop_stewart_control import build
    from coop_stewart_sim import build as plant_build
    from coop_tools.sim import simulate

    for name in ("paper", "tri"):
        scn = load_scenario(name)
        for law in ("paper", "distributed", "paper_literal"):
            simulate(scn, law=law, steps=3, record=True)
        simulate(scn, steps=3, record=False)  # the compiled loop without recording
        # the nodes' per-platform and object steps, both regressor modes
        world = plant_build.object_world(scn)
        outs = [pl.step(world.state, np.zeros(6)) for pl in plant_build.plants(scn)]
        world.step([o.contribution for o in outs])
        modes: tuple[Literal["ideal", "filtered"], ...] = ("ideal", "filtered")
        for mode in modes:
            pc = build.position_controller(scn)
            pc.cfg = pc.cfg.model_copy(update={"regressor": mode})
            st = world.state
            for _ in range(2):
                po = pc.step(0.0, st, previous=(st, np.zeros(6), np.zeros(6 * len(outs))), dt=1e-3)
        # the nodes' monitor gates, with the argument types their nodes pass
        models = [g.model for g in plant_build.grasped_platforms(scn)]
        gate = MonitorGate(plant_build.monitor_config(scn), models, 10)
        gate.platform(0, outs[0])
        plant = plant_build.plants(scn)[0]
        applied, command = plant.actuate(np.zeros(6))
        PlatformQuietStep(plant, gate, 0)(world.state.x, applied, command)
        z = np.zeros(6 * len(outs))
        gate.coordinator(z, z, z)
        gate.internal(z, z.reshape(-1, 6), z, True)
        for recv in (None, z.reshape(-1, 6)):
            gate.position(st, po.theta_hat, po.F_motion, po.desired.p, po.desired.R, recv)
        pq = PositionQuietStep(build.position_controller(scn), gate)
        pq(0.0, st, None, None, 1e-3)
        pq(1e-3, st, (st, np.zeros(6), z), z, 1e-3)
        iq = InternalQuietStep(build.internal_force_controller(scn), gate)
        iq(st, None, 1e-3)
        iq(st, z, 1e-3)
        CoordinatorQuietStep(build.coordinator(scn), gate)(z, z)
        gp = plant_build.grasped_platforms(scn)[0]
        R = np.eye(3)
        kin = platform.inverse_kinematics(gp.model, gp.grasp_O + world.state.p_W, R)
        J, eta = platform.platform_dynamics(gp.model, kin, R, np.zeros(6))
        platform.workspace_report(gp.model, kin, R)
        r_W = np.array([p.grasp_O_m for p in scn.platforms])
        G = grasp.grasp_map(r_W)
        Gp = grasp.weighted_pinv(G, 1.0)
        P = grasp.internal_projector(G, Gp)
        gdot = grasp.grasp_velocity_bias(r_W, np.zeros(3))
        n = len(r_W)
        Hs, Js = [kin.H] * n, [J] * n
        coupled.reduced_dynamics(world.obj, R, np.zeros(3), r_W, Js, [eta] * n, np.zeros(3))
        coupled.object_force_map(r_W, Hs)
        theta = np.array([200.0, 38.0, 0.0, 0.0, 17.0, 0.0, 54.0])
        kw: dict[str, Any] = {"G": G, "H": Hs, "J": Js, "eta": np.tile(eta, n), "gdot": gdot}
        laws.paper_law(theta, R, np.zeros(3), np.zeros(6), np.zeros(3), **kw)
        laws.distributed_law(
            theta, R, np.zeros(3), np.zeros(6), np.zeros(3), G_W_pinv=Gp, P=P, **kw
        )
        laws.internal_force_command(Hs, P, np.zeros(6 * n), 1.0, np.zeros(6 * n))
        regressor_Y(R, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
        regressor_momentum(R, np.zeros(3), np.zeros(3))
        so3.log_so3(so3.exp_so3([0.1, 0.2, 0.3]))
        # the position controller's state message (nodes.convert.position_state)
        from coop_stewart_sim.model import _kernels as pk

        pk.pose_errors(world.state.x.copy(), np.zeros(3), np.eye(3), np.empty(18))
        sys_ = coupled.CooperativeSystem(
            obj=world.obj, platforms=tuple(g.model for g in plant_build.grasped_platforms(scn)),
            grasp_offsets_B=r_W,
        )  # fmt: skip
        coupled.cooperative_rhs(0.0, world.state.as_vector(), np.zeros(6 * n), sys_)
    kernels = _dispatchers()
    misses = 0
    for d in kernels:
        misses += int(sum(d.stats.cache_misses.values()))
    return {
        "seconds": time.perf_counter() - t0,
        "kernels": len(kernels),
        "cache_misses": int(misses),
    }


def main() -> int:
    print(json.dumps(warm_kernels()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
