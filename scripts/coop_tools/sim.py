"""Embedded simulation: the whole closed loop in one process, in the nodes' lockstep order.

``simulate(scenario)`` calls the numeric core exactly as the ROS system does (DESIGN.md
"Lockstep on sim time") and returns the run as a :class:`~coop_tools.series.RunSeries`;
``main()`` (``scripts/coop sim``) adds the bag, ``metrics.json``, the report and a summary, all
streamed (``simulate(on_block=...)``: each block of steps goes to a
:class:`~coop_tools.bag.BagStream`, a :class:`~coop_tools.metrics.MetricsAccumulator` and, for
the figures, a :class:`~coop_tools.series.Decimator`; memory stays flat in the duration); it
refuses a duration below one step, a run beyond the free disk or memory and an output folder
that is not ours before it simulates, and a full disk while writing is one line naming the bag
and what reached the disk (recoverable with ``scripts/coop recover``).

Step k, with the scenario's faults and monitors (``coop_stewart_sim.runtime.faults`` /
``.monitors``):

1. faults whose time has come are applied: a payload change to the true object, a grasp offset
   error to the controllers' grasp model, a stuck or weakened leg to its platform's actuators;
2. the controllers receive the contact wrenches measured at an earlier step through a
   :class:`~coop_stewart_sim.runtime.faults.WrenchChannel` (F/T noise and bias are added when they
   are measured; a dropped or delayed message leaves the controllers with the last one received,
   which they reuse: the embedded stand-in for a missing DDS sample);
3. position controller, internal-force controller, coordinator, platforms, as before;
4. the monitors check step k (state k, the wrenches the controllers hold, the leg force demand,
   command and applied force, the tracking error). An ERROR with reaction ``stop`` ends the run
   BEFORE step k's command is applied (the embedded form of "hold the last safe command"):
   outcome ``STOPPED`` (``FAULT`` for a non-finite value), and the message names the monitor,
   the value and the limit. A ``flag`` is recorded and the run goes on;
5. the object world solves and integrates step k.

The series holds every completed step; monitor level transitions and the applied faults are in
:class:`SimOutcome` and in ``series.info.extra`` (``monitor_events``, ``monitor_summary``,
``faults_applied``; ``theta_true_series`` when the payload changes).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from coop_stewart_control.core import _loop as lp
from coop_stewart_control.core.controllers import (
    Coordinator,
    CoordinatorOutput,
    InternalForceController,
    InternalOutput,
    PositionController,
    PositionOutput,
    _packed,
)
from coop_stewart_control.core.internal_force import InternalForceState
from coop_stewart_sim.model import _kernels as pk
from coop_stewart_sim.model.grasp import grasp_geometry
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import (
    ObjectWorld,
    Plant,
    PlantOutput,
    PlatformPlant,
)
from coop_stewart_sim.model.rigid_object import theta_from_object
from coop_stewart_sim.nodes.graph import (
    COORDINATOR,
    INTERNAL_FORCE_CONTROLLER,
    POSITION_CONTROLLER,
)
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.scenario import Scenario, ScenarioError, load_scenario
from scipy.spatial.transform import Rotation

from coop_stewart_control import build
from coop_stewart_sim import build as plant_build
from coop_tools.series import RunInfo, RunSeries

__all__ = ["AppliedFault", "SimOutcome", "main", "run_info", "simulate", "true_theta_steps"]

#: Outcome states (the bag's RunStatus states without RUNNING).
OUTCOME_STATES = ("FINISHED", "STOPPED", "FAULT")


@dataclass(frozen=True)
class AppliedFault:
    """A fault that took effect: at step ``step`` (time ``t`` s), what it was."""

    step: int
    t: float
    kind: str
    description: str

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SimOutcome:
    state: str  # "FINISHED" | "STOPPED" (a monitor asked for a stop) | "FAULT"
    message: str
    steps_done: int
    wall_s: float
    #: the monitor event that stopped the run, if one did
    stopped_by: mon.MonitorEvent | None = None
    #: level transitions of every (monitor, platform) over the run
    events: tuple[mon.RecordedEvent, ...] = ()
    faults: tuple[AppliedFault, ...] = ()
    #: per (monitor, platform) that left OK: worst event and steps at WARN / ERROR
    monitor_summary: tuple[dict[str, object], ...] = field(default=())
    #: contact-wrench messages the channel dropped
    messages_dropped: int = 0


def run_info(scn: Scenario, law: str, mode: str, steps: int, scenario_yaml: str = "") -> RunInfo:
    gps = plant_build.grasped_platforms(scn)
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
        theta_true=tuple(float(x) for x in theta_from_object(plant_build.object_model(scn))),
        mode=mode,
        scenario_yaml=scenario_yaml,
        # Grasp frame orientation in the object frame, per platform: the bag expresses the
        # grasp wrenches in these frames.
        # ... the geometry of the 3D scene (/scene, /tf, the animation) and the limits the
        # report's verdict judges the run by.
        extra={"R_OG": [gp.R_OG.tolist() for gp in gps], **_view_extra(scn)},
    )


def _view_extra(scn: Scenario) -> dict[str, object]:
    from coop_tools.scene_stream import scene_geometry
    from coop_tools.verdict import scenario_limits

    return {"scene": scene_geometry(scn).as_dict(), "limits": scenario_limits(scn)}


def reject_node_kills(scn: Scenario) -> None:
    """The embedded simulation has no processes: a ``kill`` fault is a ScenarioError."""
    for j, entry in enumerate(scn.faults):
        if entry.kill is not None:
            raise ScenarioError(
                f"scenario {scn.name}: faults.{j}.kill: node kill (node "
                f"{entry.kill.node!r} at {entry.kill.at_s:g} s) needs the multi-process run "
                "(scripts/coop run); the embedded simulation has no processes to kill"
            )


def simulate(
    scn: Scenario,
    *,
    law: str | None = None,
    steps: int | None = None,
    record: bool = True,
    progress: Callable[[int], None] | None = None,
    scenario_yaml: str = "",
    compiled: bool = True,
    on_block: Callable[[RunSeries, int], None] | None = None,
    block_steps: int = 10000,
    on_diagnostics: Callable[[int, str, tuple[mon.MonitorEvent, ...]], None] | None = None,
) -> tuple[RunSeries, SimOutcome]:
    """Run the closed loop for ``steps`` steps (default: the scenario's duration).

    ``compiled``: run the uneventful steps in :func:`coop_stewart_control.core._loop.
    run_steps` (False: every step in Python through the public functions, as the nodes do;
    the two give the same run, a test holds them together).

    ``on_block``: stream the run instead of holding it: ``on_block(block, k0)`` receives every
    ``block_steps`` completed steps (the last block may be shorter) as a series whose row 0 is
    step ``k0``, and the returned series has no step (its ``info`` is the run's). Memory then
    stays flat in the duration.

    ``on_diagnostics(k, node, events)``: what each node of the multi-process run publishes on
    ``/diagnostics`` at step k (its own share of the monitors, judged as the node judges it:
    :func:`_role_diagnostics`), for the bag. Those steps (every
    :data:`~coop_stewart_sim.runtime.monitors.DIAGNOSTICS_PERIOD_STEPS`, the last one, a stop)
    then run in Python.

    Never raises for a fault inside the loop (non-finite value, infeasible pose, a monitor's
    stop): the run ends, the outcome says why, and the series holds every completed step.

    Raises:
        ScenarioError: before anything runs, if the scenario asks for a node kill (that needs
            the multi-process run) or has a fault the core rejects.
    """
    reject_node_kills(scn)
    law = law or scn.control.law
    K = scn.steps if steps is None else int(steps)
    dt = scn.dt_s
    n = len(scn.platforms)
    names = [p.name for p in scn.platforms]
    schedule = fl.FaultSchedule(plant_build.faults(scn), dt)
    monitor_cfg = plant_build.monitor_config(scn)
    world = plant_build.object_world(scn)
    plants = plant_build.plants(scn)
    plant = Plant(plants, world)
    true_grasps = [pl.gp for pl in plants]

    def true_P(R_WO: np.ndarray) -> np.ndarray:
        # the recorded F_int = P F_e uses the plant's (true) grasps, as the recorder of a
        # multi-process run does (coop_tools.derived); the controllers' P may be off
        return pk.arg(grasp_geometry(true_grasps, R_WO, scn.control.weighted_pinv_length_m).P)

    pos = build.position_controller(scn, law)
    ifc = build.internal_force_controller(scn)
    coord = build.coordinator(scn)
    R_OG = [gp.R_OG for gp in plant_build.grasped_platforms(scn)]
    sensors = schedule.sensors
    held, dropped = _delivery_plan(schedule, dt, K)
    # the F/T readings sent after each step, step j in row j % M (M > the oldest one held)
    lag = int(np.max(np.arange(K) - held, initial=0)) if K else 0
    meas = np.zeros((lag + 2, 6 * n))
    M = meas.shape[0]
    log = mon.EventLog()
    applied: list[AppliedFault] = []
    stream = on_block is not None and record
    rows = (min(block_steps, K) if stream else K) if record else 1
    series = RunSeries.allocate(run_info(scn, law, "embedded", K, scenario_yaml), max(rows, 1))
    base = 0  # the step of the series' row 0
    R_hist = np.zeros((max(rows, 1), 3, 3))
    Rd_hist = np.zeros_like(R_hist)
    rec = tuple(
        R_hist if f == "R" else Rd_hist if f == "Rd" else getattr(series, f) for f in RECORDED
    )
    payload_changes = any(isinstance(f, fl.PayloadChange) for f in schedule.faults)
    theta_true = np.tile(theta_from_object(world.obj), (K if record and payload_changes else 0, 1))
    fast = _FastLoop(scn, monitor_cfg, plants, names, R_OG, sensors, held, meas)

    def emit(upto: int) -> None:
        """Hand steps ``base .. upto-1`` to ``on_block`` and start the next block."""
        nonlocal base
        m = upto - base
        if m <= 0 or on_block is None:
            return
        block = dataclasses.replace(series.truncated(m))
        for f in RECORDED:
            if f not in ("R", "Rd"):
                setattr(block, f, getattr(block, f).copy())
        block.q_WO = Rotation.from_matrix(R_hist[:m]).as_quat()
        block.q_d_WO = Rotation.from_matrix(Rd_hist[:m]).as_quat()
        on_block(block, base)
        base = upto

    starts = sorted({fl.first_step(f.at_s, dt) for f in schedule.faults})
    prev_state: ObjectState | None = None
    prev_xdd = np.zeros(6)
    state_msg, message = "FINISHED", ""
    stopped_by: mon.MonitorEvent | None = None
    done = 0
    t0 = time.perf_counter()
    k = 0
    python_next = False  # the compiled loop stopped before step k: it needs Python
    P = mon.DIAGNOSTICS_PERIOD_STEPS
    diag_steps = on_diagnostics is not None
    while k < K:
        if (
            compiled
            and not python_next
            and prev_state is not None
            and k not in starts
            and not (diag_steps and mon.diagnostics_scheduled(k, K))
            and (pos.fast_gradient or pos.cfg.law == "none")
        ):
            # the uneventful steps up to the next fault, block or the end, in compiled chunks
            end = min([K, *(s for s in starts if s > k)])
            if diag_steps:  # up to the next step whose /diagnostics the nodes publish
                end = min(end, (k // P + 1) * P, K - 1)
            if stream:
                end = min(end, base + rows)
            k_stop = fast.run(k, end, world, plant, pos, ifc, coord, prev_state, prev_xdd,
                              log, record, rec, base)  # fmt: skip
            python_next = k_stop < end
            if k_stop > k:
                prev_state, prev_xdd = fast.prev_state, fast.prev_xdd
                if record and payload_changes:
                    theta_true[k:k_stop] = theta_from_object(world.obj)
                k = done = k_stop
                if stream and k - base == rows:
                    emit(k)
                if progress is not None:
                    progress(k - 1)
                continue
        # one step in Python: a fault starts, a monitor changes level, an error, step 0
        python_next = False
        state = world.state
        t = k * dt
        try:
            if k in starts:  # each role's faults that start now, as the nodes apply them
                schedule.start_payload_changes(k, world)
                build.start_grasp_offsets(scn, schedule, k, (pos, ifc))
                for name, pl in zip(names, plants, strict=True):
                    schedule.start_actuator_faults(k, name, pl)
                applied += [
                    AppliedFault(step=k, t=t, kind=f.kind, description=f.describe())
                    for f in schedule.starting(k)
                ]  # the others act through the channel and the sensor model
            F_recv = meas[held[k] % M].copy() if held[k] >= 0 else None
            previous = None
            if prev_state is not None and F_recv is not None:
                previous = (prev_state, prev_xdd, F_recv)
            po = pos.step(t, state, previous=previous, dt=dt)
            io = ifc.step(state, F_recv, dt)
            co = coord.step(po.F_motion, io.F_internal)
            # the plant: every platform, then the object (one compiled call)
            step = plant.step(co.per_platform)
            outs = step.outputs
            signals = _StepSignals(plants, names, state, po, io, co, outs, F_recv)
            report = _monitor_step(monitor_cfg, signals)
            if on_diagnostics is not None and mon.diagnostics_due(k, K, report):
                # a node publishes at this step only then (its own stop is the step's stop)
                _role_diagnostics(on_diagnostics, k, K, monitor_cfg, signals)
            log.update(k, t, report)
            stop = report.stop
            if stop is not None:
                stopped_by = stop
                state_msg, message = mon.stop_outcome(k, dt, stop)
                break
            res = step.object
            finite = mon.check_finite({"object.xdd": res.xdd, "object.F_e": res.F_e})
            if finite.level is not mon.Level.OK:
                log.update(k, t, mon.MonitorReport((finite,)))
                stopped_by, state_msg = finite, "FAULT"
                message = f"step {k} (t = {t:.3f} s): monitor non_finite: {finite.message}"
                break
        except (ValueError, np.linalg.LinAlgError) as exc:
            state_msg, message = "FAULT", f"step {k} (t = {t:.3f} s): {exc}"
            break
        if record:
            lp.record_step(
                rec, k - base, t, pk.arg(state.x), _packed(po.desired), res.xdd, res.F_e,
                pk.arg(po.wrench_cmd), pk.arg(po.theta_hat), pk.arg(po.v_cmd),
                np.stack([o.leg_force for o in outs]), np.ascontiguousarray(co.saturated),
                pk.arg(po.F_motion), pk.arg(io.F_internal), pk.arg(io.reference_W),
                pk.arg(io.measured_W), pk.arg(io.output_W), plant.work, true_P(state.R_WO),
            )  # fmt: skip
            if payload_changes:
                theta_true[k] = theta_from_object(world.obj)
        R_WG = [state.R_WO @ R for R in R_OG]
        meas[k % M] = fl.measure_wrenches(res.F_e, R_WG, sensors, k, dt, names)
        prev_state, prev_xdd = state, res.xdd
        k = done = k + 1
        if stream and k - base == rows:
            emit(k)
        if progress is not None:
            progress(k - 1)
    wall = time.perf_counter() - t0
    if stream:
        emit(done)
        series = series.truncated(0)
    elif record:
        series = series.truncated(done)
        if done:
            series.q_WO[:] = Rotation.from_matrix(R_hist[:done]).as_quat()
            series.q_d_WO[:] = Rotation.from_matrix(Rd_hist[:done]).as_quat()
    outcome = SimOutcome(
        state=state_msg,
        message=message,
        steps_done=done,
        wall_s=wall,
        stopped_by=stopped_by,
        events=tuple(log.records),
        faults=tuple(applied),
        monitor_summary=tuple(log.summary()),
        messages_dropped=int(dropped[:done].sum()),
    )
    extra = dict(series.info.extra)
    extra["monitor_events"] = [r.as_dict() for r in log.records]
    extra["monitor_summary"] = list(outcome.monitor_summary)
    extra["faults_applied"] = [a.as_dict() for a in applied]
    if record and payload_changes:
        extra["theta_true_series"] = theta_true[:done].tolist()
    series.info = dataclasses.replace(series.info, extra=extra)
    return series, outcome


#: The series arrays :func:`coop_stewart_control.core._loop.record_step` writes, in its order
#: (``R`` and ``Rd``: the orientations, turned into quaternions at the end).
RECORDED = (
    "t", "p_W", "v_W", "w_W", "R", "Rd", "acc_W", "p_d_W", "F_e", "wrench_cmd", "theta_hat",
    "v_cmd", "leg_force", "saturated", "leg_motion", "leg_internal", "int_ref", "int_meas",
    "int_out", "leg_length", "leg_velocity", "cond_H", "contrib_inertia", "contrib_bias",
    "F_int",
)  # fmt: skip
#: Steps per compiled call (the progress bar moves between calls).
CHUNK_STEPS = 2000


def _delivery_plan(schedule: fl.FaultSchedule, dt: float, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Per step k: the step whose F/T reading the controllers hold (-1: none yet), from the
    :class:`~coop_stewart_sim.runtime.faults.WrenchChannel` of the run's drops and delays; and
    per step j whether the reading sent after it was dropped."""
    channel = fl.WrenchChannel(schedule.drops, schedule.delays, dt=dt)
    held = np.full(K, -1, dtype=np.int64)
    dropped = np.zeros(K, dtype=np.int64)
    tag = np.zeros(1)
    for k in range(K):
        if k > 0:
            held[k] = channel.receive(k).measured_step
        before = channel.dropped
        channel.send(k, tag)
        dropped[k] = channel.dropped - before
    return held, dropped


class _FastLoop:
    """The compiled loop's arrays for one run, and the state handed over to and from it."""

    def __init__(
        self,
        scn: Scenario,
        cfg: mon.MonitorConfig,
        plants: list[PlatformPlant],
        names: list[str],
        R_OG: list[np.ndarray],
        sensors: tuple[fl.SensorFault, ...],
        held: np.ndarray,
        meas: np.ndarray,
    ) -> None:
        n = len(plants)
        # the kernel's key layout (core._loop): non_finite, per platform the monitors between
        # it and tracking in MONITOR_NAMES' order, tracking
        first, *per_platform, last = mon.MONITOR_NAMES
        assert (first, last, len(per_platform)) == ("non_finite", "tracking", 8)
        self.keys = [(first, "")]
        for name in names:
            self.keys += [(m, name) for m in per_platform]
        self.keys.append((last, ""))
        self.mc, self.ml = mon.level_config(cfg, [pl.gp.model for pl in plants])
        self.sensors, self.names = sensors, names
        self.held, self.meas, self.R_OG = held, meas, np.array(R_OG, dtype=np.float64)
        self.dt = scn.dt_s
        self.n = n
        self.prev_state: ObjectState | None = None
        self.prev_xdd = np.zeros(6)

    def run(
        self,
        k0: int,
        k1: int,
        world: ObjectWorld,
        plant: Plant,
        pos: PositionController,
        ifc: InternalForceController,
        coord: Coordinator,
        prev_state: ObjectState,
        prev_xdd: np.ndarray,
        log: mon.EventLog,
        record: bool,
        rec: tuple[np.ndarray, ...],
        rec_base: int,
    ) -> int:
        """Steps ``k0 ..`` up to ``k1`` (exclusive) or the first one that needs Python; the
        objects' state is brought up to date; returns the first step not done."""
        n = self.n
        # a plain tuple (a NamedTuple would be another type to the compiled loop)
        ctl = (*pos.kernel_args(), *ifc.kernel_args(), coord.kernel_limits)
        mode = np.zeros((n, 6), dtype=np.int64)
        factor = np.ones((n, 6))
        stuck = np.full((n, 6), np.nan)
        for i, pl in enumerate(plant.platforms):
            for j, f in pl.actuator_faults.items():
                mode[i, j] = lp.ACT_WEAKENED if f.mode == "weakened" else lp.ACT_STUCK
                factor[i, j] = f.factor
                if j in pl._stuck_N:
                    stuck[i, j] = pl._stuck_N[j]
        pl_args = (plant.params, plant.grasp_params, world.object_params, world.gravity_W,
                   mode, factor, stuck)  # fmt: skip
        levels = np.array([int(log._levels.get(key, mon.Level.OK)) for key in self.keys])
        counts = np.zeros((len(self.keys), 2), dtype=np.int64)
        last = [pl._last_applied for pl in plant.platforms]
        applied = np.array([np.zeros(6) if a is None else a for a in last], dtype=np.float64)
        st = (
            np.array(world.state.x), np.array(pos.adapt.theta_hat, dtype=np.float64),
            np.array(ifc.state.y_O, dtype=np.float64), np.array(ifc.state.e_f_W, dtype=np.float64),
            np.array(prev_state.x), np.array(prev_xdd, dtype=np.float64), applied,
            np.zeros(1, dtype=np.int64),
        )  # fmt: skip
        k = k0
        while k < k1:
            end = min(k1, k + CHUNK_STEPS)
            err = (
                fl.sensor_errors_range(self.sensors, self.names, k, end, self.dt)
                if self.sensors
                else None
            )
            sens = np.zeros((end - k if self.sensors else 0, n, 6)) if err is None else err
            io = (self.held, self.meas, self.R_OG, sens)
            k_stop = int(
                lp.run_steps(k, end, self.dt, ctl, pl_args, io,
                             (self.mc, self.ml, levels, counts), st, record, rec, rec_base)
            )  # fmt: skip
            k = k_stop
            if k_stop < end:
                break
        if k == k0:
            return k0
        x, theta, y_O, e_W, x_prev, xdd_prev, applied, updates = st
        world.state = ObjectState.trusted(x)
        world.step_index += k - k0
        if updates[0]:
            theta.flags.writeable = False
            pos.adapt = dataclasses.replace(
                pos.adapt, theta_hat=theta, theta_raw=theta,
                updates=pos.adapt.updates + int(updates[0]),
            )  # fmt: skip
        y_O.flags.writeable = False
        e_W.flags.writeable = False
        ifc.state = InternalForceState(y_O=y_O, e_f_W=e_W)
        self.prev_state = ObjectState.trusted(x_prev)
        self.prev_xdd = xdd_prev
        for i, pl in enumerate(plant.platforms):
            pl._last_applied = applied[i].copy()
            for j in pl.actuator_faults:
                if mode[i, j] == lp.ACT_STUCK:
                    pl._stuck_N[j] = float(stuck[i, j])
        for key, (warn, error) in zip(self.keys, counts.tolist(), strict=True):
            if warn or error:
                at = log.steps_at.setdefault(key, [0, 0])
                at[0] += warn
                at[1] += error
        return k


class _StepSignals(NamedTuple):
    """What the monitors judge of one step: the plants, their names, the object state, the
    controllers', the coordinator's and the plants' outputs, the wrenches received."""

    plants: list[PlatformPlant]
    names: list[str]
    state: ObjectState
    po: PositionOutput
    io: InternalOutput
    co: CoordinatorOutput
    outs: list[PlantOutput]
    F_recv: np.ndarray | None


def _role_diagnostics(
    sink: Callable[[int, str, tuple[mon.MonitorEvent, ...]], None],
    k: int,
    steps: int,
    cfg: mon.MonitorConfig,
    sig: _StepSignals,
) -> None:
    """What each node publishes on /diagnostics at step k: its own report (the functions its
    node calls), when due (:func:`~coop_stewart_sim.runtime.monitors.diagnostics_due`). The
    nodes run a step in stages, each on the one before's outputs: the two controllers, the
    coordinator, the platforms; after a stage in which a node stops, the later ones never run
    step k, so they publish nothing of it."""
    plants, names, state, po, io, co, outs, F_recv = sig
    models = [pl.gp.model for pl in plants]

    def controllers() -> list[tuple[str, mon.MonitorReport]]:
        named = [mon.PlatformSignals(name=n, model=m) for n, m in zip(names, models, strict=True)]
        return [
            (POSITION_CONTROLLER, mon.position_report(
                cfg, state, po.theta_hat, po.F_motion, po.desired.p, po.desired.R, F_recv)),
            (INTERNAL_FORCE_CONTROLLER, mon.internal_report(
                cfg, named, io.F_internal, io.measured_W, io.reference_W, F_recv is not None)),
        ]  # fmt: skip

    def coordinator() -> list[tuple[str, mon.MonitorReport]]:
        report = mon.coordinator_report(
            cfg, names, models, po.F_motion, io.F_internal, co.per_platform
        )
        return [(COORDINATOR, report)]

    def platforms() -> list[tuple[str, mon.MonitorReport]]:
        pcfg = mon.platform_config(cfg)
        return [
            (n, mon.platform_report(pcfg, n, m, o))
            for n, m, o in zip(names, models, outs, strict=True)
        ]

    for stage in (controllers, coordinator, platforms):
        reports = stage()
        for node, report in reports:
            if report.events and mon.diagnostics_due(k, steps, report):
                sink(k, node, report.events)
        if any(report.stop is not None for _, report in reports):
            return


def _monitor_step(cfg: mon.MonitorConfig, sig: _StepSignals) -> mon.MonitorReport:
    """Every monitor on step k, with the signals the nodes would have."""
    plants, names, state, po, io, _co, outs, F_recv = sig
    demand = po.F_motion + io.F_internal
    sigs = [
        mon.plant_signals(names[i], pl.gp.model, o, demand[6 * i : 6 * i + 6])
        for i, (pl, o) in enumerate(zip(plants, outs, strict=True))
    ]
    finite = mon.position_finite(state, po.theta_hat, po.F_motion, F_recv)
    finite.update(mon.internal_finite(io.F_internal))
    return mon.evaluate(
        cfg,
        platforms=sigs,
        internal_W=None if F_recv is None else io.measured_W,
        internal_reference_W=None if F_recv is None else io.reference_W,
        tracking=(state.p_W, state.R_WO, po.desired.p, po.desired.R),
        finite=finite,
    )


def main(argv: list[str] | None = None) -> int:
    """``scripts/coop sim``: 0 finished, 1 stopped/fault or an output that could not be written,
    2 bad scenario or option (nothing was run or changed)."""
    ap = argparse.ArgumentParser(
        prog="scripts/coop sim",
        description="Whole closed loop in one process; writes a bag, metrics.json, a report.",
    )
    ap.add_argument("--scenario", default="paper", help="built-in name or path to a YAML file")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: a new runs/sim-<scenario>-<law>-<run id>, linked from "
        "runs/sim-<scenario>-<law>-latest)",
    )
    ap.add_argument("--law", choices=["paper", "distributed"], default=None)
    ap.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default: scenario)"
    )
    ap.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    ap.add_argument("--no-report", action="store_true", help="skip figures and report")
    ap.add_argument(
        "--force",
        action="store_true",
        help="write into an existing folder not made by scripts/coop (its bag, figures, "
        "metrics and report are replaced; nothing else is touched)",
    )
    ap.add_argument(
        "--ignore-limits",
        action="store_true",
        help="start even when the estimated bag or memory exceeds what is free",
    )
    args = ap.parse_args(argv)
    from coop_stewart_sim.scenario import resolve_scenario_path

    from coop_tools import outdir, preflight

    try:
        scn = load_scenario(args.scenario)
        if args.duration is not None:
            scn = scn.with_overrides(duration_s=args.duration)
        preflight.check_steps(scn)
        law = args.law or scn.control.law
        reject_node_kills(scn)
        scenario_file = resolve_scenario_path(args.scenario).resolve()
        yaml_text = scenario_file.read_text()
        run_id = outdir.new_run_id()
        out = args.out or outdir.default_out("sim", scn.name, law, run_id)
        outdir.check_target(out)
        est = preflight.estimate(scn, storage=args.storage, streamed=True)
        preflight.check_resources(
            est, out, ignore_limits=args.ignore_limits, prog="coop sim", echo=_warn
        )
        # The path's feasibility last: it takes about 20 ms per simulated second (12 s for a
        # 600 s run), and a run the disk cannot hold is refused at once.
        build.check_scenario(scn)
        claimed = outdir.claim(
            out,
            command="scripts/coop sim",
            run_id=run_id,
            replace=SIM_OUTPUTS,
            force=args.force,
            protect=(scenario_file,),
        )
    except (ScenarioError, preflight.StepsError, preflight.ResourceError, OSError) as exc:
        print(f"coop sim: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # outdir.OutputError and the core's config errors
        print(f"coop sim: error: {exc}", file=sys.stderr)
        return 2
    with claimed:
        if args.out is None:
            outdir.update_latest(out, out.with_name(f"sim-{scn.name}-{law}-latest"))
        return _run_and_write(scn, law, out, args.storage, yaml_text, not args.no_report)


#: What ``scripts/coop sim`` writes into its folder (replaced on a rerun into the same folder).
SIM_OUTPUTS = ("bag", "figures", "metrics.json", "report.md", "report.html")


def _warn(text: str) -> None:
    print(text, file=sys.stderr)


def true_theta_steps(scn: Scenario) -> Callable[[int, int], np.ndarray]:
    """``theta_true(a, b)``: the true object parameters of steps ``a..b-1`` ((b - a, 7)) as
    :func:`simulate` sees them (the payload changes among ``scn``'s faults take effect at their
    first step), for a bag written while the run streams."""
    schedule = fl.FaultSchedule(plant_build.faults(scn), scn.dt_s)
    obj = plant_build.object_world(scn).obj
    starts, thetas = [0], [theta_from_object(obj)]
    for step in sorted({fl.first_step(f.at_s, scn.dt_s) for f in schedule.faults}):
        payload = [f for f in schedule.starting(step) if isinstance(f, fl.PayloadChange)]
        for f in payload:
            obj = f.new_object(obj)
        if payload:
            starts.append(step)
            thetas.append(theta_from_object(obj))
    start_steps = np.asarray(starts, dtype=np.int64)
    table = np.asarray(thetas, dtype=np.float64)

    def rows(a: int, b: int) -> np.ndarray:
        idx = np.searchsorted(start_steps, np.arange(a, b), side="right") - 1
        return np.asarray(table[idx], dtype=np.float64)

    return rows


def _run_and_write(
    scn: Scenario, law: str, out: Path, storage: str, yaml_text: str, report: bool
) -> int:
    """Simulate ``scn`` streaming: every block of steps goes to the bag, the metrics and (for
    the figures, decimated when the run is long) a :class:`~coop_tools.series.Decimator` as it
    is done, so memory stays flat in the duration."""
    from coop_tools import bag, metrics, preflight
    from coop_tools.progress import progress_bar
    from coop_tools.series import Decimator

    bag_path = out / "bag"
    info = run_info(scn, law, "embedded", scn.steps, yaml_text)
    try:
        stream = bag.BagStream(bag_path, info, storage=storage, theta_true=true_theta_steps(scn))
    except bag.BagWriteError as exc:
        print(f"coop sim: error: {exc}", file=sys.stderr)
        return 1
    acc = metrics.MetricsAccumulator(info)
    plot = Decimator(info) if report else None

    def on_block(block: RunSeries, k0: int) -> None:
        stream.write(block, k0)
        acc.update(block, k0)
        if plot is not None:
            plot.update(block, k0)

    try:
        with progress_bar(scn.steps, "simulating") as tick:
            series, outcome = simulate(
                scn, law=law, progress=tick, scenario_yaml=yaml_text, on_block=on_block,
                block_steps=preflight.STREAM_BLOCK_STEPS, on_diagnostics=stream.add_diagnostics,
            )  # fmt: skip
        # what the run knows only at its end goes into the bag's metadata; the true
        # parameters are in /object/inertia_true already
        extra = {**series.info.extra, "wall_s": outcome.wall_s}  # analyze reports the speed
        final_info = dataclasses.replace(series.info, extra=extra)
        outcome_extra = {
            k: v for k, v in extra.items() if k not in info.extra and k != "theta_true_series"
        }
        stream.close(outcome.state, outcome.message, extra=outcome_extra)
    except bag.BagWriteError as exc:
        print(f"coop sim: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if not stream.is_open:
            print(f"coop sim: interrupted; no bag was kept at {bag_path}", file=sys.stderr)
            return 1
        stream.close("STOPPED", f"interrupted (Ctrl-C) after {stream.steps_handed} steps")
        print(
            f"coop sim: interrupted after {stream.steps_handed} steps; the bag {bag_path} holds "
            "them (STOPPED)",
            file=sys.stderr,
        )
        return 1
    if acc.steps == 0:  # stopped before the first step completed: nothing to measure
        print(
            f"coop sim: {scn.name} / {law}: {outcome.state} after 0 steps\n"
            f"  {outcome.state.lower()}: {outcome.message}\n  files: {bag_path}"
        )
        return 1
    m = acc.result(wall_s=outcome.wall_s, info=final_info)
    try:
        metrics.write_metrics(m, out / "metrics.json")
        if plot is not None and acc.steps > 1:
            from coop_tools import figures
            from coop_tools import report as report_mod

            plotted = plot.series(final_info)
            figs = figures.make_figures(plotted, out / "figures")
            report_mod.write_report([plotted], [m], figs, out)
    except OSError as exc:
        from coop_tools.outdir import describe_os_error

        print(
            f"coop sim: error: cannot write into {out}: {describe_os_error(exc)}; the bag "
            f"{bag_path} is complete ({acc.steps} steps)",
            file=sys.stderr,
        )
        return 1
    _print_summary(m, outcome, out)
    return 0 if outcome.state == "FINISHED" else 1


def _print_summary(m: dict, outcome: SimOutcome, out: Path) -> None:  # type: ignore[type-arg]
    from coop_tools.workspace import echo

    tr, iw, est, legs = m["tracking"], m["internal_wrench"], m["estimate"], m["legs"]
    echo(
        f"coop sim: {m['scenario']} / {m['law']}: {outcome.state} after {outcome.steps_done} steps "
        f"({m['duration_s']:.2f} s simulated in {outcome.wall_s:.2f} s)"
    )
    if outcome.message:
        echo(f"  {outcome.state.lower()}: {outcome.message}")
    for f in outcome.faults:
        echo(f"  fault injected at step {f.step} (t = {f.t:.3f} s): {f.description}")
    for ev in outcome.monitor_summary:
        echo(
            f"  monitor {ev['monitor']} {ev['level']} at t = {float(ev['t']):.3f} s: "  # type: ignore[arg-type]
            f"{ev['message']} ({ev['steps_warn']} steps WARN, {ev['steps_error']} steps ERROR)"
        )
    echo(
        f"  tracking: position error final {tr['pos_err_final_m'] * 1e3:.4f} mm, "
        f"rms last 5 s {tr['pos_err_rms_last5s_m'] * 1e3:.4f} mm; "
        f"orientation final {tr['ori_err_final_rad']:.2e} rad"
    )
    echo(f"  estimate: mass {est['theta_final'][0]:.3f} kg (true {est['theta_true'][0]:.3f} kg)")
    echo(
        f"  internal wrench last 5 s: max |f| {iw['force_max_last5s_N']:.2f} N, "
        f"max |tau| {iw['moment_max_last5s_Nm']:.2f} N m"
    )
    echo(
        f"  legs: force {legs['force_min_N']:.0f} .. {legs['force_max_N']:.0f} N, length "
        f"{legs['length_min_m']:.3f} .. {legs['length_max_m']:.3f} m, stroke margin "
        f"{legs['stroke_margin_min_m'] * 1e3:.1f} mm; cond(H) max {m['cond_H_max']:.2f}"
    )
    echo(
        f"  files: {out / 'bag'}, {out / 'metrics.json'}"
        + (f", {out / 'report.html'}" if (out / "report.html").exists() else "")
    )


if __name__ == "__main__":
    sys.exit(main())
