"""Speed of the multi-process system: real-time factor, per-step latency breakdown, hop floor.

:func:`ros_benchmark` runs the paper scenario through the launcher (recorder on, nothing paced),
once with every node its own process and once with all of them in one process (``--compose``),
each node writing per-step monotonic times, and measures in the same call the bare rclpy round
trip between two processes (EventsExecutor, the same QoS), which is the floor of every hop of
the loop. All times are wall-clock on this machine (CLOCK_MONOTONIC
is shared by all processes, so cross-process differences are meaningful).

``scripts/coop bench-ros [--duration S]`` prints the JSON (``scripts/coop bench`` embeds
it under ``ros``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["hop_rtt", "latency_breakdown", "main", "ros_benchmark"]

PING = "/coop_bench/ping"
PONG = "/coop_bench/pong"
HOP_ROUND_TRIPS = 2000
HOP_WARMUP = 200
HOP_DEADLINE_S = 60.0


def _pingpong(role: str, n: int) -> int:
    """One side of the round-trip measurement ('echo' answers, 'probe' measures)."""
    import rclpy
    from coop_stewart_sim.nodes.lockstep import make_executor, step_qos
    from rclpy.utilities import try_shutdown
    from std_msgs.msg import UInt64

    rclpy.init()
    node = rclpy.create_node(f"coop_bench_{role}")
    out_topic, in_topic = (PING, PONG) if role == "probe" else (PONG, PING)
    pub = node.create_publisher(UInt64, out_topic, step_qos())
    rtts: list[float] = []
    state = {"t0": 0.0, "done": False}

    def on_msg(m: UInt64) -> None:
        if role == "echo":
            pub.publish(m)
            state["done"] = m.data + 1 >= n
            return
        rtts.append(time.perf_counter() - state["t0"])
        if m.data + 1 >= n:
            state["done"] = True
            return
        state["t0"] = time.perf_counter()
        pub.publish(UInt64(data=m.data + 1))

    sub = node.create_subscription(UInt64, in_topic, on_msg, step_qos())
    ex = make_executor()
    ex.add_node(node)
    deadline = time.monotonic() + HOP_DEADLINE_S
    try:
        if role == "probe":
            while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
                ex.spin_once(timeout_sec=0.05)
                if time.monotonic() > deadline:
                    raise TimeoutError("hop benchmark: the echo process was not discovered")
            settle = time.monotonic() + 0.5  # let the echo side match its reader too
            while time.monotonic() < settle:
                ex.spin_once(timeout_sec=0.05)
            state["t0"] = time.perf_counter()
            pub.publish(UInt64(data=0))
        while not state["done"] and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
        if role == "probe":
            print(json.dumps(rtts))
        pub.wait_for_all_acked()
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    return 0 if state["done"] else 1


def hop_rtt(env: dict[str, str], n: int = HOP_ROUND_TRIPS) -> dict[str, float]:
    """Median and p99 round trip (ms) of a UInt64 between two rclpy processes."""
    cmd = [sys.executable, "-m", "coop_tools.bench_ros", "--pingpong"]
    echo = subprocess.Popen(
        [*cmd, "echo", str(n)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        probe = subprocess.run(
            [*cmd, "probe", str(n)],
            env=env,
            capture_output=True,
            text=True,
            timeout=HOP_DEADLINE_S + 10,
            check=False,
        )
    finally:
        try:
            echo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo.wait(timeout=10)
    if probe.returncode != 0:
        raise RuntimeError(f"hop benchmark failed: {probe.stderr[-2000:]}")
    rtt = np.asarray(json.loads(probe.stdout.strip().splitlines()[-1])[HOP_WARMUP:]) * 1e3
    return {
        "median": float(np.median(rtt)),
        "p99": float(np.percentile(rtt, 99)),
        "round_trips": int(rtt.size),
    }


def _read_timing(path: Path) -> dict[int, tuple[int, int]]:
    rows = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.int64, ndmin=2)
    return {int(k): (int(a), int(b)) for k, a, b in rows}


def latency_breakdown(timing_dir: Path, platforms: list[str]) -> dict[str, Any]:
    """Median per-step times (ms) of each leg of the loop, from the nodes' timing logs.

    ``S_k`` is when object_world published the state of step k; each node logs when all its
    inputs of step k were in (``in``) and when its critical output was published (``out``).
    """
    t = {p.stem: _read_timing(p) for p in timing_dir.glob("*.csv")}
    ow, pos, ifc, co = (
        t["object_world"],
        t["position_controller"],
        t["internal_force_controller"],
        t["coordinator"],
    )
    plats = [t[p] for p in platforms]
    legs: dict[str, list[float]] = {
        k: []
        for k in (
            "state_to_controllers_answered",
            "controllers_to_coordinator_out",
            "coordinator_to_platforms_out",
            "platforms_to_object_in",
            "object_solve_and_publish",
            "step_total",
        )
    }
    compute: dict[str, list[float]] = {n: [] for n in t}
    steps = sorted(ow)[1:-1]
    for k in steps:
        S = ow[k - 1][1]
        ctrl = max(pos[k][1], ifc[k][1])
        plat = max(p[k][1] for p in plats)
        legs["state_to_controllers_answered"].append(ctrl - S)
        legs["controllers_to_coordinator_out"].append(co[k][1] - ctrl)
        legs["coordinator_to_platforms_out"].append(plat - co[k][1])
        legs["platforms_to_object_in"].append(ow[k][0] - plat)
        legs["object_solve_and_publish"].append(ow[k][1] - ow[k][0])
        legs["step_total"].append(ow[k][1] - S)
    for name, rows in t.items():
        compute[name] = [rows[k][1] - rows[k][0] for k in steps if k in rows]
    med = {k: statistics.median(v) / 1e6 for k, v in legs.items() if v}
    return {
        "median_ms": med,
        "node_compute_median_ms": {k: statistics.median(v) / 1e6 for k, v in compute.items() if v},
        "steps": len(steps),
    }


def _timed_run(
    duration_s: float, *, compose: bool, scenario: str = "paper", preload: bool = True
) -> tuple[Any, dict[str, Any]]:
    """One launcher run of ``scenario`` with timing logs; (result, latency breakdown). The
    result's ``wall_s`` is the whole of ``launcher.run`` (start and read-back included)."""
    from coop_tools import launcher

    with tempfile.TemporaryDirectory(prefix="coop-bench-ros-") as tmp:
        out = Path(tmp)
        opts = launcher.RunOptions(
            scenario=scenario,
            duration_s=duration_s,
            out=out / "run",
            timing_dir=out / "timing",
            report=False,
            compose=compose,
            preload=preload,
        )
        res = launcher.run(opts, echo=lambda s: print(s, file=sys.stderr))
        if res.exit_code != 0 or res.loop_wall_s is None:
            how = "composed" if compose else "one process per node"
            raise RuntimeError(f"ROS benchmark run ({how}) failed: {res.failure}")
        return res, latency_breakdown(out / "timing", list(res.series.info.platforms))


#: Simulated seconds of the runs that time the start (``start``): 50 steps.
START_RUN_S = 0.05


def start_times() -> dict[str, float]:
    """Whole ``launcher.run`` of a 50-step paper run, one process per node, with the preload
    server and without (``--no-preload``), one after the other (s)."""
    return {
        name: _timed_run(START_RUN_S, compose=False, preload=preload)[0].wall_s
        for name, preload in (("preload", True), ("no_preload", False))
    }


#: More platforms, for ``by_platforms``: the bench's own scenarios (as the embedded bench).
MORE_PLATFORMS = {3: "tri", 4: "quad"}


def ros_benchmark(
    duration_s: float = 20.0, more_platforms: dict[int, str] | None = None
) -> dict[str, Any]:
    """Runs of the paper scenario (``duration_s`` simulated) in both deployments, the hop floor.

    Keys: ``real_time_factor``, ``steps_per_s``, ``hop_rtt_ms_median``, ``hop_rtt_ms_p99``,
    ``latency_ms`` (per-step breakdown), ``node_compute_ms``, ``duration_s``, ``steps`` of the run
    with one process per node; ``real_time_factor_composed``, ``steps_per_s_composed``,
    ``latency_ms_composed``, ``node_compute_ms_composed`` of the same run with every node and the
    recorder in one process (``--compose``); and the yardstick of the same graph without math
    (:mod:`coop_tools.skeleton`, raw recorder on): ``skeleton_steps_per_s`` (one process per
    node), ``skeleton_steps_per_s_composed`` (all in one process on one executor),
    ``ratio_to_skeleton`` and ``ratio_to_skeleton_composed`` (each run's steps/s over its
    skeleton's). ``outside_loop_s`` and ``outside_loop_s_composed``: the run's wall time outside
    its loop (start, discovery, close, read-back); ``start_50_steps_s``: :func:`start_times`.
    ``by_platforms``: for each of ``more_platforms`` (default
    :data:`MORE_PLATFORMS`; ``{}`` for none), the scenario and both real-time factors.
    """
    from coop_tools import skeleton
    from coop_tools.workspace import coop_environment

    env = coop_environment()
    hop = hop_rtt(env)
    res, br = _timed_run(duration_s, compose=False)
    res_c, br_c = _timed_run(duration_s, compose=True)
    steps = res.series.n_steps
    dt = res.series.info.dt_s
    platforms = list(res.series.info.platforms)
    bare = skeleton.run_processes(platforms, steps, record=True, env=env)
    bare_composed = skeleton.run_composed(platforms, steps, record=True, env=env)
    composed_rate = res_c.series.n_steps / res_c.loop_wall_s
    by_platforms: dict[str, Any] = {}
    for n, scenario in (MORE_PLATFORMS if more_platforms is None else more_platforms).items():
        rtf = {}
        for compose in (False, True):
            r, _ = _timed_run(duration_s, compose=compose, scenario=scenario)
            rtf[compose] = r.series.n_steps * r.series.info.dt_s / r.loop_wall_s
        by_platforms[str(n)] = {
            "scenario": scenario,
            "real_time_factor": rtf[False],
            "real_time_factor_composed": rtf[True],
        }
    return {
        "scenario": "paper",
        "duration_s": steps * dt,
        "steps": steps,
        "loop_wall_s": res.loop_wall_s,
        "steps_per_s": steps / res.loop_wall_s,
        "real_time_factor": steps * dt / res.loop_wall_s,
        "recorder": True,
        "hop_rtt_ms_median": hop["median"],
        "hop_rtt_ms_p99": hop["p99"],
        "latency_ms": br["median_ms"],
        "node_compute_ms": br["node_compute_median_ms"],
        "skeleton_steps_per_s": bare["steps_per_s"],
        "skeleton_steps_per_s_composed": bare_composed["steps_per_s"],
        "ratio_to_skeleton": steps / res.loop_wall_s / bare["steps_per_s"],
        "loop_wall_s_composed": res_c.loop_wall_s,
        "steps_per_s_composed": composed_rate,
        "real_time_factor_composed": composed_rate * dt,
        "latency_ms_composed": br_c["median_ms"],
        "node_compute_ms_composed": br_c["node_compute_median_ms"],
        "ratio_to_skeleton_composed": composed_rate / bare_composed["steps_per_s"],
        "by_platforms": by_platforms,
        "outside_loop_s": res.wall_s - res.loop_wall_s,
        "outside_loop_s_composed": res_c.wall_s - res_c.loop_wall_s,
        "start_50_steps_s": start_times(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/coop bench-ros", description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated s (default 20)")
    ap.add_argument("--pingpong", nargs=2, metavar=("ROLE", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.pingpong:
        return _pingpong(args.pingpong[0], int(args.pingpong[1]))
    print(json.dumps(ros_benchmark(args.duration), indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
