"""``scripts/coop bench``: measured speed of the closed loop, written as JSON.

ROS (``ros``): the multi-process real-time factor at 1 kHz control (recorder on), a per-step
latency breakdown and the bare rclpy hop round trip measured in the same run (its floor); see
:mod:`coop_tools.bench_ros`. ``--ros-duration 0`` skips it.

Embedded: control steps per second of the whole loop (every plant, the object, both controllers
and the coordinator, series recording included, no bag) for 2, 3 and 4 platforms, median of
``--repeat`` runs of ``--steps`` steps, plus a cProfile of where the time goes (2 platforms).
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
import sys
from pathlib import Path
from typing import Any

import numpy as np
from coop_stewart_sim.scenario import load_scenario

from coop_tools.sim import simulate

__all__ = ["embedded_benchmark", "main"]

SCENARIOS = {2: "paper", 3: "tri", 4: "quad"}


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


def embedded_benchmark(steps: int, repeat: int) -> dict[str, Any]:
    out: dict[str, Any] = {"steps": steps, "repeat": repeat, "by_platforms": {}}
    for n, name in SCENARIOS.items():
        scn = load_scenario(name)
        simulate(scn, steps=50)  # warm-up (imports, caches)
        rates = []
        for _ in range(repeat):
            _, oc = simulate(scn, steps=steps)
            rates.append(steps / oc.wall_s)
        out["by_platforms"][str(n)] = {
            "scenario": name,
            "steps_per_s_median": statistics.median(rates),
            "steps_per_s_all": rates,
            "us_per_step": 1e6 / statistics.median(rates),
        }
    out["steps_per_s"] = out["by_platforms"]["2"]["steps_per_s_median"]
    out["real_time_factor_at_1kHz"] = out["steps_per_s"] / 1000.0
    out["profile_2_platforms"] = _profile(min(steps, 1000))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/coop bench", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/bench.json"))
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--ros-duration", type=float, default=5.0, help="simulated s of the ROS run (0: skip)"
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
        "embedded": embedded_benchmark(args.steps, args.repeat),
    }
    if args.ros_duration > 0:
        from coop_tools.bench_ros import ros_benchmark

        result["ros"] = ros_benchmark(args.ros_duration)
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
    if "ros" in result:
        r = result["ros"]
        print(
            f"ros: real-time factor {r['real_time_factor']:.3f} at 1 kHz, "
            f"hop RTT median {r['hop_rtt_ms_median']:.3f} ms"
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
