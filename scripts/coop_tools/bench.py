"""``scripts/coop bench``: measured speed of the closed loop, written as JSON.

ROS (``ros``): the multi-process real-time factor at 1 kHz control (recorder on), a per-step
latency breakdown and the bare rclpy hop round trip measured in the same run (its floor); see
:mod:`coop_tools.bench_ros`. ``--ros-duration 0`` skips it.

Embedded: control steps per second of the whole loop (every plant, the object, both controllers
and the coordinator, monitors on, series recording in memory, no bag) for 2, 3, 4 and 8
platforms (``steps_per_s_by_platforms``; ``steps_per_s`` is the paper scenario's), median of
``--repeat`` runs of ``--steps`` steps; ``plant_steps_per_s``: the plant side alone (every
platform's contribution with its workspace values, the object solve and the integration) for
the paper scenario, as the compiled loop runs it, and ``plant_steps_per_s_python`` called
from Python per step (:meth:`~coop_stewart_sim.model.plant.Plant.advance`);
``first_compile_s``: the kernels compiled from nothing (a fresh process with an empty numba
cache), ``warm_start_s``: the same process with the project's cache (what a node pays at
start); plus a cProfile of where the time goes (2 platforms).
The figures depend on the machine; the JSON records which one, and the inputs are fixed, so a
rerun on the same machine reproduces them within noise.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from coop_stewart_sim.model.plant import Plant
from coop_stewart_sim.scenario import Scenario, load_scenario

from coop_stewart_sim import build
from coop_tools.sim import simulate

__all__ = ["embedded_benchmark", "main"]

SCENARIOS = {2: "paper", 3: "tri", 4: "quad", 8: "octa (bench only)"}

#: Eight hexapods 2 m apart under a 14.5 m, 800 kg slab (the quad scenario's layout, longer):
#: a bench-only scenario for the cost per platform.
_OCTA_YAML = """
extends: paper
name: octa
description: Eight platforms 2 m apart carry an 800 kg, 14.5 m slab (benchmark only).
object:
  mass_kg: 800.0
  inertia_O_kg_m2: [[14018.7, 0.0, 0.0], [0.0, 68.0, 0.0], [0.0, 0.0, 14082.7]]
platforms:
{platforms}
control:
  internal_setpoint_O: {setpoints}
  adaptation:
    theta_initial: [780.0, 14000.0, 0.0, 0.0, 70.0, 0.0, 14000.0]
"""


def _scenario(n: int) -> Scenario:
    if n != 8:
        return load_scenario(SCENARIOS[n])
    rows = "\n".join(
        f"  - {{name: platform{i + 1}, base_center_W_m: [0.0, {y:.1f}, -1.39], "
        f"grasp_O_m: [0.0, {y:.1f}, -0.10]}}"
        for i, y in enumerate(range(-7, 8, 2))
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "octa.yaml"
        path.write_text(_OCTA_YAML.format(platforms=rows, setpoints=[[0.0] * 6] * 8))
        return load_scenario(str(path))


def _profile(steps: int) -> list[dict[str, Any]]:
    scn = load_scenario("paper")
    prof = cProfile.Profile()
    prof.enable()
    simulate(scn, steps=steps)
    prof.disable()
    st = pstats.Stats(prof, stream=io.StringIO())
    total = sum(v[2] for v in st.stats.values())  # type: ignore[attr-defined]
    rows = []
    for (fname, line, func), (_cc, nc, tt, ct, _) in sorted(
        st.stats.items(),  # type: ignore[attr-defined]
        key=lambda kv: kv[1][2],
        reverse=True,
    )[:15]:
        rows.append(
            {
                "function": f"{Path(fname).name}:{line}({func})",
                "calls_per_step": nc / steps,
                "self_us_per_step": 1e6 * tt / steps,
                "cumulative_us_per_step": 1e6 * ct / steps,
                "self_share": tt / total if total else 0.0,
            }
        )
    return rows


def plant_benchmark(steps: int, repeat: int) -> dict[str, Any]:
    """Plant steps per second (paper scenario, 2 platforms: every platform's contribution with
    its workspace values and cond(H), the object solve and the integration), median of
    ``repeat`` runs of ``steps``:

    * ``plant_steps_per_s``: the plant's kernel as the compiled embedded loop calls it
      (``steps`` steps in one compiled call, :func:`coop_tools._bench_kernels.plant_steps`);
    * ``plant_steps_per_s_python``: :meth:`Plant.advance` called from Python once per step
      (what a plant node pays per step: the checks and the call's overhead on top).
    """
    from coop_tools._bench_kernels import plant_steps

    scn = load_scenario("paper")
    world = build.object_world(scn)
    plant = Plant(build.plants(scn), world)
    initial = world.state
    forces = np.zeros((len(scn.platforms), 6))
    plant.advance(forces)
    n = len(scn.platforms)
    bufs = (np.empty((n, pk.PW_SIZE)), np.empty(6), np.empty(6 * n), np.empty(pk.X_SIZE))
    args = (plant.params, plant.grasp_params, world.object_params, world.gravity_W,
            np.array(initial.x), forces, world.dt, *bufs)  # fmt: skip
    if not plant_steps(10, *args):
        raise RuntimeError("bench: the plant step failed at the paper scenario's initial state")
    compiled, python = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        plant_steps(steps, *args)
        compiled.append(steps / (time.perf_counter() - t0))
        world.state = initial
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.advance(forces)
        python.append(steps / (time.perf_counter() - t0))
    return {
        "plant_steps_per_s": statistics.median(compiled),
        "plant_steps_per_s_all": compiled,
        "plant_steps_per_s_python": statistics.median(python),
        "plant_steps_per_s_python_all": python,
    }


def compile_benchmark() -> dict[str, float]:
    """Seconds of :mod:`coop_tools.warmup` in a fresh process, with an empty numba cache
    (``first_compile_s``) and with the project's cache (``warm_start_s``)."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key, extra in (("first_compile_s", {"NUMBA_CACHE_DIR": tmp}), ("warm_start_s", {})):
            env = dict(os.environ, **extra)
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "coop_tools.warmup"],
                env=env,
                check=True,
                capture_output=True,
                timeout=1800,
            )
            out[key] = time.perf_counter() - t0
    return out


def embedded_benchmark(steps: int, repeat: int, *, compile_times: bool = True) -> dict[str, Any]:
    out: dict[str, Any] = {"steps": steps, "repeat": repeat, "by_platforms": {}}
    for n, name in SCENARIOS.items():
        scn = _scenario(n)
        simulate(scn, steps=50)  # warm-up (imports, kernel cache)
        rates = []
        for _ in range(repeat):
            _, oc = simulate(scn, steps=steps)
            if oc.state != "FINISHED":
                raise RuntimeError(f"bench scenario {name}: {oc.state}: {oc.message}")
            rates.append(steps / oc.wall_s)
        out["by_platforms"][str(n)] = {
            "scenario": name,
            "steps_per_s_median": statistics.median(rates),
            "steps_per_s_all": rates,
            "us_per_step": 1e6 / statistics.median(rates),
        }
    out["steps_per_s"] = out["by_platforms"]["2"]["steps_per_s_median"]
    out["steps_per_s_by_platforms"] = {
        k: v["steps_per_s_median"] for k, v in out["by_platforms"].items()
    }
    out["real_time_factor_at_1kHz"] = out["steps_per_s"] / 1000.0
    out.update(plant_benchmark(10 * steps, repeat))
    if compile_times:
        out.update(compile_benchmark())
    out["profile_2_platforms"] = _profile(min(steps, 1000))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/coop bench", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/bench.json"))
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--ros-duration", type=float, default=5.0, help="simulated s of the ROS run (0: skip)"
    )
    ap.add_argument(
        "--ros-platforms",
        default="3,4",
        help="also the ROS runs with these platform counts (3: tri, 4: quad; '' for none)",
    )
    ap.add_argument(
        "--no-compile-times",
        action="store_true",
        help="skip first_compile_s / warm_start_s (each a fresh process, up to minutes)",
    )
    ap.add_argument(
        "--sweep-cases", type=int, default=8, help="cases of the Dask sweep benchmark (0: skip)"
    )
    args = ap.parse_args(argv)
    result: dict[str, Any] = {
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
        },
        "embedded": embedded_benchmark(
            args.steps, args.repeat, compile_times=not args.no_compile_times
        ),
    }
    if args.ros_duration > 0:
        from coop_tools.bench_ros import MORE_PLATFORMS, ros_benchmark

        wanted = [int(n) for n in args.ros_platforms.split(",") if n.strip()]
        unknown = sorted(set(wanted) - set(MORE_PLATFORMS))
        if unknown:
            known = sorted(MORE_PLATFORMS)
            ap.error(f"--ros-platforms: no scenario for {unknown} (known: {known})")
        more = {n: MORE_PLATFORMS[n] for n in wanted}
        result["ros"] = ros_benchmark(args.ros_duration, more)
    if args.sweep_cases > 0:
        from coop_tools.sweep.bench import sweep_benchmark

        result["sweep"] = sweep_benchmark(cases=args.sweep_cases)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    e = result["embedded"]
    for n, r in e["by_platforms"].items():
        print(
            f"embedded, {n} platforms ({r['scenario']}): {r['steps_per_s_median']:.0f} steps/s "
            f"({r['us_per_step']:.0f} us/step)"
        )
    print(f"embedded plant only (paper): {e['plant_steps_per_s']:.0f} plant steps/s")
    if "first_compile_s" in e:
        print(
            f"kernels: first compile {e['first_compile_s']:.1f} s, "
            f"warm start {e['warm_start_s']:.1f} s"
        )
    if "ros" in result:
        r = result["ros"]
        print(
            f"ros: real-time factor {r['real_time_factor']:.3f} at 1 kHz (one process per node), "
            f"{r['real_time_factor_composed']:.3f} composed; "
            f"hop RTT median {r['hop_rtt_ms_median']:.3f} ms; skeleton "
            f"{r['skeleton_steps_per_s']:.0f} / {r['skeleton_steps_per_s_composed']:.0f} steps/s"
        )
        for n, b in r["by_platforms"].items():
            print(
                f"ros, {n} platforms ({b['scenario']}): real-time factor "
                f"{b['real_time_factor']:.3f}, {b['real_time_factor_composed']:.3f} composed"
            )
    if "sweep" in result:
        s = result["sweep"]
        print(
            f"sweep: {s['cases_per_s_1']:.2f} cases/s with 1 worker, {s['cases_per_s_2']:.2f} "
            f"with 2 (scaling efficiency {s['scaling_efficiency']:.2f})"
        )
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
