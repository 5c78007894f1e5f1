"""Embedded simulation: the whole closed loop in one process, in the nodes' lockstep order.

``simulate(scenario)`` calls the numeric core exactly as the ROS system does (DESIGN.md
"Lockstep on sim time") and returns the run as a :class:`~coop_tools.series.RunSeries`;
``main()`` (``scripts/coop sim``) adds the bag, ``metrics.json``, the report and a summary.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from coop_stewart_control.core.controllers import (
    CoordinatorOutput,
    InternalOutput,
    PositionOutput,
)
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import ObjectStepResult, PlantOutput
from coop_stewart_sim.model.rigid_object import theta_from_object
from coop_stewart_sim.scenario import Scenario, ScenarioError, load_scenario
from scipy.spatial.transform import Rotation

from coop_stewart_control import build
from coop_tools.series import RunInfo, RunSeries

__all__ = ["SimOutcome", "main", "run_info", "simulate"]


@dataclass(frozen=True)
class SimOutcome:
    state: str  # "FINISHED" | "FAULT"
    message: str
    steps_done: int
    wall_s: float


def run_info(scn: Scenario, law: str, mode: str, steps: int, scenario_yaml: str = "") -> RunInfo:
    gps = build.grasped_platforms(scn)
    return RunInfo(
        scenario=scn.name,
        law=law,
        dt_s=scn.dt_s,
        duration_s=steps * scn.dt_s,
        steps=steps,
        platforms=tuple(p.name for p in scn.platforms),
        grasp_O_m=tuple(p.grasp_O_m for p in scn.platforms),
        leg_min_m=tuple(gp.model.leg_length_min for gp in gps),
        leg_max_m=tuple(gp.model.leg_length_max for gp in gps),
        force_continuous_N=tuple(gp.model.force_continuous_N for gp in gps),
        force_peak_N=tuple(gp.model.force_peak_N for gp in gps),
        theta_true=tuple(float(x) for x in theta_from_object(build.object_model(scn))),
        mode=mode,
        scenario_yaml=scenario_yaml,
    )


def simulate(
    scn: Scenario,
    *,
    law: str | None = None,
    steps: int | None = None,
    record: bool = True,
    progress: Callable[[int], None] | None = None,
    scenario_yaml: str = "",
) -> tuple[RunSeries, SimOutcome]:
    """Run the closed loop for ``steps`` steps (default: the scenario's duration).

    Never raises for a fault inside the loop (non-finite value, infeasible pose): the run stops,
    the outcome says why, and the series holds every completed step.
    """
    law = law or scn.control.law
    K = scn.steps if steps is None else int(steps)
    dt = scn.dt_s
    n = len(scn.platforms)
    world = build.object_world(scn)
    plants = build.plants(scn)
    pos = build.position_controller(scn, law)
    ifc = build.internal_force_controller(scn)
    coord = build.coordinator(scn)
    series = RunSeries.allocate(
        run_info(scn, law, "embedded", K, scenario_yaml), K if record else 1
    )
    R_hist = np.zeros((K if record else 1, 3, 3))
    Rd_hist = np.zeros_like(R_hist)
    previous: tuple[ObjectState, np.ndarray, np.ndarray] | None = None
    state_msg, message = "FINISHED", ""
    done = 0
    t0 = time.perf_counter()
    for k in range(K):
        state = world.state
        t = k * dt
        try:
            po = pos.step(t, state, previous=previous, dt=dt)
            io = ifc.step(state, None if previous is None else previous[2], dt)
            co = coord.step(po.F_motion, io.F_internal)
            outs = [pl.step(state, co.per_platform[i]) for i, pl in enumerate(plants)]
            res = world.step([o.contribution for o in outs])
            if not (np.all(np.isfinite(res.xdd)) and np.all(np.isfinite(res.F_e))):
                raise ModelError(f"non-finite acceleration or contact wrench at step {k}")
        except (ValueError, np.linalg.LinAlgError) as exc:
            state_msg, message = "FAULT", f"step {k} (t = {t:.3f} s): {exc}"
            break
        if record:
            _record(series, k, t, state, po, io, co, outs, res, R_hist, Rd_hist, n)
        previous = (state, res.xdd, res.F_e)
        done = k + 1
        if progress is not None:
            progress(k)
    wall = time.perf_counter() - t0
    if record:
        series = series.truncated(done)
        if done:
            series.q_WO[:] = Rotation.from_matrix(R_hist[:done]).as_quat()
            series.q_d_WO[:] = Rotation.from_matrix(Rd_hist[:done]).as_quat()
    return series, SimOutcome(state=state_msg, message=message, steps_done=done, wall_s=wall)


def _record(
    s: RunSeries,
    k: int,
    t: float,
    state: ObjectState,
    po: PositionOutput,
    io: InternalOutput,
    co: CoordinatorOutput,
    outs: list[PlantOutput],
    res: ObjectStepResult,
    R_hist: np.ndarray,
    Rd_hist: np.ndarray,
    n: int,
) -> None:
    s.t[k] = t
    s.p_W[k] = state.p_W
    s.v_W[k] = state.v_W
    s.w_W[k] = state.w_W
    R_hist[k] = state.R_WO
    Rd_hist[k] = po.desired.R
    s.acc_W[k] = res.xdd
    s.p_d_W[k] = po.desired.p
    F_e = res.F_e.reshape(n, 6)
    s.F_e[k] = F_e
    s.wrench_cmd[k] = po.wrench_cmd
    s.theta_hat[k] = po.theta_hat
    s.v_cmd[k] = po.v_cmd
    s.leg_force[k] = co.F_command.reshape(n, 6)
    s.saturated[k] = co.saturated.reshape(n, 6)
    s.leg_motion[k] = po.F_motion.reshape(n, 6)
    s.leg_internal[k] = io.F_internal.reshape(n, 6)
    s.int_ref[k] = io.reference_W.reshape(n, 6)
    s.int_meas[k] = io.measured_W.reshape(n, 6)
    s.int_out[k] = io.output_W.reshape(n, 6)
    for i, o in enumerate(outs):
        s.leg_length[k, i] = o.kinematics.lengths
        s.leg_velocity[k, i] = o.leg_velocity
        s.cond_H[k, i] = o.cond_H
        s.contrib_inertia[k, i] = o.contribution.inertia
        s.contrib_bias[k, i] = o.contribution.bias
    # Internal part of the measured contact wrenches at state k: P F_e (P at state k).
    s.F_int[k] = (io.P @ res.F_e).reshape(n, 6)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scripts/coop sim",
        description="Whole closed loop in one process; writes a bag, metrics.json, a report.",
    )
    ap.add_argument("--scenario", default="paper", help="built-in name or path to a YAML file")
    ap.add_argument(
        "--out", type=Path, default=None, help="output folder (default: runs/sim-<scenario>-<law>)"
    )
    ap.add_argument("--law", choices=["paper", "distributed"], default=None)
    ap.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default: scenario)"
    )
    ap.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    ap.add_argument("--no-report", action="store_true", help="skip figures and report")
    args = ap.parse_args(argv)
    try:
        scn = load_scenario(args.scenario)
        if args.duration is not None:
            scn = scn.with_overrides(duration_s=args.duration)
        law = args.law or scn.control.law
        build.check_path_feasible(scn)
    except ScenarioError as exc:
        print(f"coop sim: error: {exc}", file=sys.stderr)
        return 2
    from coop_stewart_sim.scenario import resolve_scenario_path

    from coop_tools import bag, metrics
    from coop_tools.progress import progress_bar

    out = args.out or Path("runs") / f"sim-{scn.name}-{law}"
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / "bag"
    if bag_path.exists():
        import shutil

        shutil.rmtree(bag_path)
    yaml_text = resolve_scenario_path(args.scenario).read_text()
    with progress_bar(scn.steps, "simulating") as tick:
        series, outcome = simulate(scn, law=law, progress=tick, scenario_yaml=yaml_text)
    bag.write_bag(
        series,
        bag_path,
        storage=args.storage,
        final_state=outcome.state,
        final_message=outcome.message,
    )
    m = metrics.compute_metrics(series, wall_s=outcome.wall_s)
    metrics.write_metrics(m, out / "metrics.json")
    if not args.no_report and series.n_steps > 1:
        from coop_tools import figures, report

        figs = figures.make_figures(series, out / "figures")
        report.write_report([series], [m], figs, out)
    _print_summary(m, outcome, out)
    return 0 if outcome.state == "FINISHED" else 1


def _print_summary(m: dict, outcome: SimOutcome, out: Path) -> None:  # type: ignore[type-arg]
    tr, iw, est, legs = m["tracking"], m["internal_wrench"], m["estimate"], m["legs"]
    print(
        f"coop sim: {m['scenario']} / {m['law']}: {outcome.state} after {outcome.steps_done} steps "
        f"({m['duration_s']:.2f} s simulated in {outcome.wall_s:.2f} s)"
    )
    if outcome.message:
        print(f"  fault: {outcome.message}")
    print(
        f"  tracking: position error final {tr['pos_err_final_m'] * 1e3:.4f} mm, "
        f"rms last 5 s {tr['pos_err_rms_last5s_m'] * 1e3:.4f} mm; "
        f"orientation final {tr['ori_err_final_rad']:.2e} rad"
    )
    print(f"  estimate: mass {est['theta_final'][0]:.3f} kg (true {est['theta_true'][0]:.3f} kg)")
    print(
        f"  internal wrench last 5 s: max |f| {iw['force_max_last5s_N']:.2f} N, "
        f"max |tau| {iw['moment_max_last5s_Nm']:.2f} N m"
    )
    print(
        f"  legs: force {legs['force_min_N']:.0f} .. {legs['force_max_N']:.0f} N, length "
        f"{legs['length_min_m']:.3f} .. {legs['length_max_m']:.3f} m, stroke margin "
        f"{legs['stroke_margin_min_m'] * 1e3:.1f} mm; cond(H) max {m['cond_H_max']:.2f}"
    )
    print(
        f"  files: {out / 'bag'}, {out / 'metrics.json'}"
        + (f", {out / 'report.html'}" if (out / "report.html").exists() else "")
    )


if __name__ == "__main__":
    sys.exit(main())
