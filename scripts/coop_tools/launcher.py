"""``scripts/coop run``: the multi-process system of one scenario, recorded into a bag.

Validates the scenario before any process starts, then starts the recorder and one process per
node (``object_world``, ``position_controller``, ``internal_force_controller``, ``coordinator``,
one ``platform`` per platform), each in its own process group with the project's environment
(loopback-only discovery, the run's ``ROS_DOMAIN_ID``) and its output captured to
``DIR/logs/<node>.log``. Discovery and every step have deadlines inside the nodes; the launcher
watches the processes: when one dies it says which and why (exit code or signal, the last lines
of its log), stops the others (SIGINT, then SIGTERM, then SIGKILL, each with a timeout, whole
process groups) and still closes a readable bag. At the end it reads the bag back, writes
``DIR/metrics.json`` (the embedded run's keys), the report when the analysis modules are there,
and prints a summary. ``--only`` starts a subset; the other nodes then run elsewhere (same
``ROS_DOMAIN_ID``, a discovery range that reaches them).

The processes are forked from one preloaded parent (:mod:`coop_tools.preload`, started first: it
imports the nodes and loads the kernels once while the scenario is checked); each is still what
``python -m MODULE ARGS`` would be (command line, session, log, exit code). ``--no-preload``
starts each with ``python -m``, as does a server that fails (the launcher says why).

Two deployments of the same nodes: one process per node (the default) or, with ``--compose``,
every node started here (recorder included) in one process on one executor
(:mod:`coop_tools.container`, as a ROS 2 component container); ``--group A,B --group C,D``
composes chosen sets. Each node keeps its name, parameters and topics either way, its log
(``DIR/logs/<node>.log``) and its exit code, so the supervision below judges nodes, not
processes. A node that a ``kill`` fault of the scenario SIGKILLs keeps a process of its own.

Before anything starts: a duration below one step, a bag or memory estimate beyond what is free
(:mod:`coop_tools.preflight`), an output folder that is not ours or is locked
(:mod:`coop_tools.outdir`) and a domain in which the graph already holds nodes (another run, or
one left behind) are refused. Every child gets the parent-death signal (``PR_SET_PDEATHSIG``,
SIGTERM), so nodes and recorder end and the bag is closed whatever kills the launcher, SIGKILL
included. A stall is traced to its root: every step-deadline FAULT names what the node waited
for and from whom, and :func:`stall_root` follows those waits to the node that stopped first.

:func:`build_commands` (pure) builds every command line and is what the unit tests check;
:func:`run` is the library entry point; :func:`main` the command line.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import IO, Any

from coop_stewart_sim.nodes.graph import (
    OBJECT_WORLD,
    PARAMETERS,
    RECORDER,
    lockstep_nodes,
    role_of,
)
from coop_stewart_sim.runtime.pacing import PacingSummary, parse_summary
from coop_stewart_sim.scenario import load_scenario, resolve_scenario_path

from coop_tools.isolation import DomainBusyError, DomainLook, die_with_parent, disk_full
from coop_tools.preload import Forked, Preload, PreloadError
from coop_tools.stall import stall_message, stall_root
from coop_tools.workspace import ROOT, coop_environment, echo, venv_python

__all__ = [
    "DomainBusyError",
    "LaunchError",
    "NodeCommand",
    "RunOptions",
    "RunResult",
    "build_commands",
    "compose_commands",
    "deployment_groups",
    "kill_steps",
    "main",
    "parse_groups",
    "parse_only",
    "run",
    "stall_root",
    "stop_processes",
]

#: Module run (``python -m``) for each role; the console entry points run the same ``main``.
ROLE_MODULES = {
    OBJECT_WORLD: "coop_stewart_sim.nodes.object_world_node",
    "platform": "coop_stewart_sim.nodes.platform_node",
    "position_controller": "coop_stewart_control.nodes.position_controller_node",
    "internal_force_controller": "coop_stewart_control.nodes.internal_force_controller_node",
    "coordinator": "coop_stewart_control.nodes.coordinator_node",
    RECORDER: "coop_tools.recorder",
}
#: Role (and default process name) of a process that holds several nodes (--compose, --group).
CONTAINER = "container"
CONTAINER_MODULE = "coop_tools.container"
#: What the preload server imports before it forks the processes (:mod:`coop_tools.preload`).
PRELOADED = (*ROLE_MODULES.values(), CONTAINER_MODULE)
#: The recorder's progress file in DIR/logs (with --progress, the command line's default).
PROGRESS_FILE = "progress.json"
#: Exit codes of the nodes (coop_stewart_sim.nodes.lockstep) and what they mean.
EXIT_MEANING = {
    0: "finished",
    1: "FAULT or error",
    2: "configuration error",
    3: "stopped by a peer's FAULT or controlled stop",
    4: "controlled stop: a monitor asked for it",
    130: "interrupted",
}
#: Exit codes of the launcher (``scripts/coop run``).
EXIT_OK = 0
EXIT_FAILED = 1  # a node died, reported FAULT, missed a deadline; or the bag cannot be read
EXIT_USAGE = 2  # bad scenario or options: nothing was started
EXIT_MONITOR_STOP = 3  # a monitor's reaction "stop" ended the run (controlled stop)
EXIT_SIGINT = 130  # SIGINT to the launcher (Ctrl-C)
EXIT_SIGTERM = 143  # SIGTERM to the launcher
#: Exit codes of nodes that did not fail by themselves (a peer's FAULT, an interrupt).
_SECONDARY = (3, 130)
_MONITOR_STOP = 4
#: SIGINT, SIGTERM, SIGKILL: how long each may take before the next is sent (s).
STOP_TIMEOUTS_S = (5.0, 3.0, 2.0)
POLL_S = 0.1
#: After the first process failed: how long the others may take to exit by themselves (s).
SETTLE_S = 0.5
#: ... and how long the cause may take to exit when only peers it stopped have exited yet (s).
CAUSE_WAIT_S = 8.0
#: After the nodes finished: how long the recorder may take to close the bag by itself (s).
RECORDER_CLOSE_S = 15.0
#: A container whose loop has not come back for this many step deadlines (at least
#: CONTAINER_STALL_MIN_S) is stalled: one of its nodes hangs, or the process is stopped.
CONTAINER_STALL_STEPS = 3
CONTAINER_STALL_MIN_S = 10.0
#: After SIGUSR1 to a stalled container: time for its stack dump to reach its log (s).
STACK_DUMP_S = 0.5
#: Launcher's own deadline: discovery + step deadlines + this much wall time per step (s).
WALL_PER_STEP_S = 0.05
LOG_TAIL_LINES = 12
_FINISHED_LINE = re.compile(r"FINISHED (\d+) steps in ([0-9.]+) s")


class LaunchError(ValueError):
    """The run cannot start: an unknown node name or parameter, a value out of its range."""


#: Outputs of a run folder that a new run into the same folder replaces.
RUN_OUTPUTS = ("bag", "logs", "figures", "metrics.json", "report.md", "report.html")


@dataclass(frozen=True)
class RunOptions:
    scenario: str = "paper"
    out: Path | None = None
    duration_s: float | None = None
    law: str | None = None
    storage: str = "mcap"
    only: tuple[str, ...] | None = None
    real_time: float = 0.0
    step_timeout_s: float = 5.0
    discovery_timeout_s: float = 30.0
    record: bool = True
    wait_for: tuple[str, ...] = ()
    timing_dir: Path | None = None
    report: bool = True
    #: write into an existing folder not made by scripts/coop (only our entries are replaced)
    force: bool = False
    #: start even when the estimated bag or memory exceeds what is free
    ignore_limits: bool = False
    #: look at the graph before starting: refuse when another run uses the domain
    check_domain: bool = True
    #: the run id (default: a new one; with --only, give the same one on every host to have
    #: the nodes check it, else none is checked)
    run_id: str | None = None
    #: every node started here (recorder included) in one process on one executor
    compose: bool = False
    #: sets of nodes that share one process each (the others get a process of their own)
    groups: tuple[tuple[str, ...], ...] = ()
    #: the nodes of one container send each other their messages intra-process (as rclcpp's
    #: intra-process comms; DDS only for subscribers outside), else through DDS
    intra_process: bool = True
    #: show progress while the run goes (a bar on a terminal, else a line every few seconds);
    #: read from the recorder's progress file, so only when the recorder runs here
    progress: bool = False
    #: fork the node processes from one preloaded parent (:mod:`coop_tools.preload`: the
    #: imports and the kernel loads once, not in every process), else start each with
    #: ``python -m``
    preload: bool = True


@dataclass(frozen=True)
class NodeCommand:
    name: str
    role: str
    argv: tuple[str, ...]
    #: the nodes a container process holds (role CONTAINER), each with its own command
    members: tuple[NodeCommand, ...] = ()

    def ros_args(self) -> tuple[str, ...]:
        """This node's own ``--ros-args ...`` (its name and parameters)."""
        return self.argv[self.argv.index("--ros-args") :]

    def holds_recorder(self) -> bool:
        return self.role == RECORDER or any(m.role == RECORDER for m in self.members)


@dataclass
class RunResult:
    exit_code: int
    out: Path
    bag: Path | None
    failure: str = ""
    exit_codes: dict[str, int] = field(default_factory=dict)
    loop_wall_s: float | None = None
    #: the whole of :func:`run` (checks, start, loop, end, read-back), s
    wall_s: float | None = None
    #: a paced run (``--real-time X``): how it kept pace (late steps, worst lateness)
    pacing: PacingSummary | None = None
    series: Any = None
    metrics: dict[str, Any] | None = None


# ----------------------------------------------------------------------------- pure part


def parse_only(text: str, platforms: Sequence[str]) -> tuple[str, ...]:
    """``"object_world,platform1"`` -> names in start order; LaunchError for unknown ones."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise LaunchError("--only: no node name given")
    known = [RECORDER, *lockstep_nodes(platforms)]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise LaunchError(f"--only: unknown node(s) {unknown}; the nodes of this run are {known}")
    return tuple(n for n in known if n in names)


def parse_groups(texts: Sequence[str], platforms: Sequence[str]) -> tuple[tuple[str, ...], ...]:
    """``["object_world,platform1,platform2", ...]`` -> node sets, each in start order.

    Raises:
        LaunchError: an unknown node, or a node in two groups.
    """
    groups = tuple(parse_only(t, platforms) for t in texts)
    seen: set[str] = set()
    for g in groups:
        twice = seen & set(g)
        if twice:
            raise LaunchError(f"--group: {sorted(twice)} in more than one group")
        seen |= set(g)
    return groups


def compose_commands(
    commands: Sequence[NodeCommand],
    groups: Sequence[Sequence[str]],
    python: str,
    logs: Path,
    *,
    intra_process: bool = True,
) -> list[NodeCommand]:
    """The processes of the run when each of ``groups`` shares one process (a container).

    A container takes the place of its first member in the start order and holds the members'
    own commands; a group with fewer than two of its nodes among ``commands`` stays as it is.
    Containers are named ``container`` (one) or ``container1``, ``container2``, ...
    """
    by_group = {n: i for i, g in enumerate(groups) for n in g}
    members: dict[int, list[NodeCommand]] = {}
    for c in commands:
        if c.name in by_group:
            members.setdefault(by_group[c.name], []).append(c)
    composed = [i for i in sorted(members) if len(members[i]) > 1]
    names = {
        i: CONTAINER if len(composed) == 1 else f"{CONTAINER}{j + 1}"
        for j, i in enumerate(composed)
    }
    out: list[NodeCommand] = []
    for c in commands:
        i = by_group.get(c.name)
        if i not in names:
            out.append(c)
            continue
        if c is not members[i][0]:
            continue
        name = names[i]
        argv = [python, "-m", CONTAINER_MODULE, "--logs", str(logs)]
        argv += ["--codes", str(logs / f"{name}.codes.json")]
        argv += ["--heartbeat", str(logs / f"{name}.alive")]
        argv += [] if intra_process else ["--no-intra-process"]
        for m in members[i]:
            spec = {"name": m.name, "role": m.role, "args": list(m.ros_args())}
            argv += ["--node", json.dumps(spec)]
        out.append(NodeCommand(name, CONTAINER, tuple(argv), members=tuple(members[i])))
    return out


def _ros_value(value: object) -> str:
    """A parameter value as rcl's ``-p name:=value`` parses it back to the same type."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return "'" + str(value).replace("'", "''") + "'"


def node_command(name: str, role: str, params: Mapping[str, object], python: str) -> NodeCommand:
    """Command line of one node; every parameter is checked against the role's schema.

    Raises:
        LaunchError: an undeclared parameter, a wrong type or a value out of range.
    """
    specs = {s.name: s for s in PARAMETERS[role]}
    args = ["--ros-args", "-r", f"__node:={name}"]
    for key, value in params.items():
        if key not in specs:
            raise LaunchError(
                f"node {name}: undeclared parameter {key!r}; {role} declares {sorted(specs)}"
            )
        try:
            specs[key].check(value, f"node {name}")
        except ValueError as exc:
            raise LaunchError(str(exc)) from None
        args += ["-p", f"{key}:={_ros_value(value)}"]
    return NodeCommand(name, role, (python, "-m", ROLE_MODULES[role], *args))


def build_commands(
    opts: RunOptions,
    scenario_file: Path,
    platforms: Sequence[str],
    bag_path: Path,
    python: str,
    *,
    kills: Mapping[str, int] | None = None,
    progress_file: Path | None = None,
) -> list[NodeCommand]:
    """Every process of the run (recorder first, object_world last), filtered by ``--only``.

    ``kills`` maps a lockstep node to the step at which it is SIGKILLed (the scenario's
    ``kill`` faults, see :func:`kill_steps`); that node gets ``kill_at_step``. The recorder
    writes its progress to ``progress_file`` if one is given.
    """
    kills = dict(kills or {})
    names = [RECORDER] if opts.record else []
    names += [
        *platforms,
        "position_controller",
        "internal_force_controller",
        "coordinator",
        OBJECT_WORLD,
    ]
    if opts.only is not None:
        names = [n for n in names if n in opts.only]
    out = []
    for name in names:
        role = role_of(name, platforms)
        params: dict[str, object] = {
            "scenario_file": str(scenario_file),
            "duration_s": float(opts.duration_s or 0.0),
            "step_timeout_s": float(opts.step_timeout_s),
            "discovery_timeout_s": float(opts.discovery_timeout_s),
        }
        if role == RECORDER:
            params.update(bag_path=str(bag_path), storage=opts.storage, law=opts.law or "")
            if progress_file is not None:
                params["progress_file"] = str(progress_file)
        else:
            params["record"] = opts.record
            if opts.timing_dir is not None:
                params["timing_log"] = str(opts.timing_dir / f"{name}.csv")
            if name in kills:
                params["kill_at_step"] = int(kills[name])
        if role == "platform":
            params["platform_index"] = list(platforms).index(name) + 1
        if role == "position_controller":
            params["law"] = opts.law or ""
        if role == OBJECT_WORLD:
            params["real_time_factor"] = float(opts.real_time)
            if opts.wait_for:
                params["wait_for"] = ",".join(opts.wait_for)
        out.append(node_command(name, role, params, python))
    return out


def deployment_groups(
    opts: RunOptions, names: Sequence[str], kills: Mapping[str, int]
) -> tuple[tuple[str, ...], ...]:
    """The node sets that share a process: ``--compose`` (all of ``names``), ``--group``, or
    none (one process per node). A node the scenario kills (``kills``) keeps a process of its
    own: the fault is a real SIGKILL, which would end every node of a shared process.

    Raises:
        LaunchError: both ``--compose`` and ``--group``.
    """
    if opts.compose and opts.groups:
        raise LaunchError("--compose puts every node in one process; --group chooses the sets")
    groups = [tuple(names)] if opts.compose else [tuple(g) for g in opts.groups]
    return tuple(kept for g in groups if (kept := tuple(n for n in g if n not in kills)))


def kill_steps(scn: Any, platforms: Sequence[str]) -> dict[str, int]:
    """Node -> step of the scenario's ``kill`` faults (the first one per node).

    Raises:
        LaunchError: a kill names the recorder or a node this scenario does not have.
    """
    from coop_stewart_sim.runtime import faults as fl

    from coop_stewart_sim import build

    known = lockstep_nodes(platforms)
    out: dict[str, int] = {}
    for f in build.faults(scn):
        if isinstance(f, fl.NodeKill):
            if f.node not in known:
                raise LaunchError(
                    f"faults: kill.node: {f.node!r} is not a lockstep node of this run; "
                    f"one of {known} (the recorder is not killed by a scenario)"
                )
            out.setdefault(f.node, fl.first_step(f.at_s, scn.dt_s))
    return out


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code} ({EXIT_MEANING.get(code, 'error')})"


# ------------------------------------------------------------------------------ processes


@dataclass
class _Child:
    cmd: NodeCommand
    proc: subprocess.Popen[bytes] | Forked
    log: Path
    log_file: IO[bytes]


def _log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    try:
        text = path.read_text(errors="replace").rstrip().splitlines()
    except OSError:
        return "(no log)"
    return "\n".join("    " + line for line in text[-lines:]) or "    (empty log)"


def stop_processes(
    procs: Sequence[subprocess.Popen[bytes] | Forked], timeouts_s: Sequence[float] = STOP_TIMEOUTS_S
) -> None:
    """SIGINT, then SIGTERM, then SIGKILL to each process group, each with a timeout."""
    for sig, timeout in zip(
        (signal.SIGINT, signal.SIGTERM, signal.SIGKILL), timeouts_s, strict=True
    ):
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            return
        for p in alive:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.02)
    for p in procs:  # reap; after SIGKILL of the group this returns at once
        try:
            p.wait(timeout=timeouts_s[-1])
        except subprocess.TimeoutExpired:
            pass


class _Terminated(Exception):
    """The launcher got SIGTERM: stop the run as after Ctrl-C."""


def _raise_terminated(_signum: int, _frame: FrameType | None) -> None:
    raise _Terminated


class _SignalsDeferred:
    """While the children are stopped and the bag closed, SIGINT and SIGTERM are noted, not
    raised: a second Ctrl-C must not leave a child process or an unclosed bag behind."""

    def __enter__(self) -> _SignalsDeferred:
        self.got: list[int] = []
        self._old = {
            s: signal.signal(s, lambda n, _f: self.got.append(n))
            for s in (signal.SIGINT, signal.SIGTERM)
        }
        return self

    def __exit__(self, *_exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def run(opts: RunOptions, *, echo: Callable[[str], None] = print) -> RunResult:
    """Run the system; returns its outcome (never leaves a child process behind).

    Raises:
        ScenarioError: the scenario does not load or its path is infeasible (nothing started).
        LaunchError: an unknown node or parameter (nothing started).
    """
    t0 = time.monotonic()
    env = coop_environment()
    # The look at the domain's graph waits for discovery (3 s when it is free): it goes on in a
    # thread while the scenario is checked, and its result is taken before anything starts.
    look = (
        DomainLook(env, expected=opts.wait_for) if opts.check_domain and opts.only is None else None
    )
    # The preload server imports too while the scenario is checked (one process: nothing to
    # share, so none for --compose or a single --only node).
    several = not opts.compose and (opts.only is None or len(opts.only) > 1)
    server = (
        Preload.start(str(venv_python()), env, ROOT, PRELOADED)
        if opts.preload and several
        else None
    )
    try:
        result = _run_checked(opts, env, look, server, echo)
        result.wall_s = time.monotonic() - t0
        return result
    finally:
        if look is not None:
            look.cancel()  # a no-op once its result was taken
        if server is not None:
            server.close()


def _run_checked(
    opts: RunOptions,
    env: dict[str, str],
    look: DomainLook | None,
    server: Preload | None,
    echo: Callable[[str], None],
) -> RunResult:
    import coop_stewart_control.build as build

    from coop_tools import outdir, preflight

    scenario_file = resolve_scenario_path(opts.scenario).resolve()
    scn = load_scenario(scenario_file)
    if opts.duration_s is not None:
        scn = scn.with_overrides(duration_s=opts.duration_s)
    preflight.check_steps(scn)
    law = opts.law or scn.control.law
    platforms = [p.name for p in scn.platforms]
    if opts.only is not None:
        parse_only(",".join(opts.only), platforms)
    kills = kill_steps(scn, platforms)
    if opts.run_id is not None and not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", opts.run_id):
        raise LaunchError(f"--run-id {opts.run_id!r}: use 1 to 64 letters, digits, '_', '.' or '-'")
    run_id = opts.run_id or outdir.new_run_id()
    out = opts.out or outdir.default_out("run", scn.name, law, run_id)
    bag_path = out / "bag"
    progress_file = out / "logs" / PROGRESS_FILE if opts.progress else None
    commands = build_commands(
        opts,
        scenario_file,
        platforms,
        bag_path,
        str(venv_python()),
        kills=kills,
        progress_file=progress_file,
    )
    if not commands:
        raise LaunchError("--only: nothing to start")
    started_recorder = any(c.role == RECORDER for c in commands)
    groups = deployment_groups(opts, [c.name for c in commands], kills)
    if groups:
        commands = compose_commands(
            commands, groups, str(venv_python()), out / "logs", intra_process=opts.intra_process
        )
    outdir.check_target(out)
    est = preflight.estimate(scn, storage=opts.storage, record=started_recorder)
    preflight.check_resources(
        est, out, ignore_limits=opts.ignore_limits, echo=echo, prog="coop run"
    )
    # The path's feasibility last (about 20 ms per simulated second, while the domain look
    # waits): a run the disk cannot hold, or a bad option, is refused at once.
    build.check_scenario(scn)
    if look is not None:
        env = look.result()
    claimed = outdir.claim(
        out,
        command="scripts/coop run",
        run_id=run_id,
        replace=RUN_OUTPUTS,
        force=opts.force,
        protect=(scenario_file,),
    )
    try:
        if opts.out is None:
            outdir.update_latest(out, out.with_name(f"run-{scn.name}-{law}-latest"))
        return _run_claimed(
            opts, scn, law, out, bag_path, commands, kills, env, run_id, server, echo
        )
    finally:
        claimed.release()


def _run_claimed(
    opts: RunOptions,
    scn: Any,
    law: str,
    out: Path,
    bag_path: Path,
    commands: Sequence[NodeCommand],
    kills: Mapping[str, int],
    env: dict[str, str],
    run_id: str,
    server: Preload | None,
    echo: Callable[[str], None],
) -> RunResult:
    platforms = [p.name for p in scn.platforms]
    started_recorder = any(c.holds_recorder() for c in commands)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    env["ROS_LOG_DIR"] = str(logs / "ros")
    # Across hosts (--only) the halves share an id only when the user gives one.
    env["COOP_RUN_ID"] = run_id if opts.only is None or opts.run_id else ""
    echo(
        f"coop run: {scn.name} / {law}: {scn.steps} steps of {scn.dt_s * 1e3:g} ms, "
        f"{len(platforms)} platforms; ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
        f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}; run {run_id} in {out}"
    )
    if opts.only is not None:
        others = [n for n in [RECORDER, *lockstep_nodes(platforms)] if n not in opts.only]
        echo(
            f"coop run: starting only {', '.join(c.name for c in commands)}; "
            f"{', '.join(others) or 'nothing'} must run elsewhere"
        )
    for node, k in kills.items():
        echo(f"coop run: fault injection: {node} is SIGKILLed at step {k} (t = {k * scn.dt_s:g} s)")
        if opts.compose or any(node in g for g in opts.groups):
            echo(f"coop run: {node} keeps a process of its own: its kill fault is a real SIGKILL")
    for cmd in commands:
        if cmd.members:
            echo(
                f"coop run: {cmd.name}: {', '.join(m.name for m in cmd.members)} in one process "
                "on one executor"
                + (", messages intra-process" if opts.intra_process else ", messages through DDS")
            )
    children: list[_Child] = []
    result = RunResult(exit_code=0, out=out, bag=bag_path if started_recorder else None)
    old_term = signal.signal(signal.SIGTERM, _raise_terminated)
    interrupted: int = 0
    t0 = time.monotonic()
    try:
        for cmd in commands:
            log = logs / f"{cmd.name}.log"
            for left in (f"{cmd.name}.alive", f"{cmd.name}.codes.json") if cmd.members else ():
                (logs / left).unlink(missing_ok=True)  # a container's, from an earlier run
            fh = log.open("wb")
            proc: subprocess.Popen[bytes] | Forked | None = None
            if server is not None and server.serves(cmd.argv):
                try:
                    proc = server.spawn(cmd.argv, env=env, cwd=ROOT, log=log)
                except PreloadError as exc:
                    echo(f"coop run: {exc}; the processes start with python -m instead")
                    server = None
            if proc is None:
                proc = subprocess.Popen(
                    list(cmd.argv),
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                    env=env,
                    cwd=ROOT,
                    start_new_session=True,
                    preexec_fn=die_with_parent(os.getpid()),
                )
            children.append(_Child(cmd, proc, log, fh))
        limit = (
            opts.discovery_timeout_s
            + 3 * opts.step_timeout_s
            + 30.0
            + scn.steps
            * max(
                WALL_PER_STEP_S,
                scn.dt_s / max(opts.real_time, 1e-9) if opts.real_time > 0 else WALL_PER_STEP_S,
            )
        )
        shown = None
        if opts.progress and started_recorder:
            from coop_tools.progress import RunProgress

            shown = RunProgress(
                logs / PROGRESS_FILE, scn.steps, scn.dt_s, echo=echo, tty=sys.stderr.isatty()
            )
        try:
            stall_s = max(CONTAINER_STALL_STEPS * opts.step_timeout_s, CONTAINER_STALL_MIN_S)
            result.failure = _watch(
                children,
                t0 + limit,
                kills,
                tick=shown.update if shown else None,
                stall_s=stall_s,
            )
        finally:
            if shown is not None:
                shown.close()
    except KeyboardInterrupt:
        interrupted = int(signal.SIGINT)
    except _Terminated:
        interrupted = int(signal.SIGTERM)
    finally:
        signal.signal(signal.SIGTERM, old_term)
        with _SignalsDeferred():
            if interrupted:
                result.failure = (
                    f"interrupted by {signal.Signals(interrupted).name} to the launcher; "
                    "the nodes were stopped and the bag closed"
                )
            # After a monitor's controlled stop the recorder closes the bag by itself.
            done = not result.failure or result.failure.startswith("controlled stop")
            _shutdown(children, nodes_done=done)
            for ch in children:
                ch.log_file.close()
                result.exit_codes.update(_node_codes(ch))
    wall = time.monotonic() - t0
    result.loop_wall_s = _loop_wall(logs / f"{OBJECT_WORLD}.log")
    result.pacing = _pacing(logs / f"{OBJECT_WORLD}.log") if opts.real_time > 0 else None
    if result.failure and (full := disk_full(out)):
        # The nodes' logs are on the same disk: their own words are lost; say what happened.
        what = (
            f"what reached the disk of the bag is recoverable with scripts/coop recover {bag_path}"
            if started_recorder
            else "no bag was recorded here"
        )
        result.failure = (
            f"disk full under {out} ({full}): the recorder and the nodes' logs could not be "
            f"written; {what}"
        )
    if result.failure:
        stopped = result.failure.startswith("controlled stop")
        echo(f"coop run: {'STOPPED' if stopped else 'FAILED'}: {result.failure}")
        result.exit_code = {
            int(signal.SIGINT): EXIT_SIGINT,
            int(signal.SIGTERM): EXIT_SIGTERM,
        }.get(interrupted, EXIT_MONITOR_STOP if stopped else EXIT_FAILED)
    _finish(result, opts, scn.name, law, wall, echo)
    return result


def _watch(
    children: Sequence[_Child],
    deadline: float,
    kills: Mapping[str, int] | None = None,
    *,
    tick: Callable[[], None] | None = None,
    stall_s: float = CONTAINER_STALL_MIN_S,
) -> str:
    """Wait until every node finished (''), one failed, a container stalled (its heartbeat is
    older than ``stall_s``) or the deadline; returns the failure. ``tick`` (the progress
    display) is called between the looks at the processes."""
    nodes = [c for c in children if c.cmd.role != RECORDER]
    while True:
        if tick is not None:
            tick()
        for ch in children:
            if ch.cmd.members and ch.proc.poll() is None and (why := _stalled(ch, stall_s)):
                return why
        failed = [c for c in children if c.proc.poll() not in (None, 0)]
        if failed:
            # A node stopped by a peer's FAULT (exit 3) exits first when the faulty one is still
            # flushing: wait for the cause to exit too (nodes exit by themselves after a FAULT).
            settle = time.monotonic() + (SETTLE_S if _primary(children) else CAUSE_WAIT_S)
            while time.monotonic() < settle and not _primary(children):
                time.sleep(POLL_S)
            time.sleep(SETTLE_S)
            return _root_cause(children, kills or {})
        if nodes and all(c.proc.poll() == 0 for c in nodes):
            return ""
        if not nodes and all(c.proc.poll() is not None for c in children):
            return ""
        if time.monotonic() > deadline:
            running = [c.cmd.name for c in children if c.proc.poll() is None]
            return (
                f"the run did not finish before the launcher's deadline; still running: {running}"
            )
        time.sleep(POLL_S)


def _stalled(ch: _Child, stall_s: float) -> str:
    """'' or why the container ``ch`` is stalled: its loop's heartbeat is older than ``stall_s``.

    Asks the container for its Python stack (SIGUSR1, faulthandler) and quotes the innermost
    frames: the callback that hangs.
    """
    beat = ch.log.parent / f"{ch.cmd.name}.alive"
    try:
        age = time.time() - beat.stat().st_mtime
    except FileNotFoundError:  # the loop has not started yet, or has ended
        return ""
    if age <= stall_s:
        return ""
    try:
        os.kill(ch.proc.pid, signal.SIGUSR1)
    except ProcessLookupError:
        return ""
    time.sleep(STACK_DUMP_S)
    try:
        text = ch.log.read_text(errors="replace")
    except OSError:
        text = ""
    _, found, dump = text.rpartition("(most recent call first):")
    frames = [ln for ln in dump.splitlines() if ln.strip().startswith("File ")][:6]
    stack = (
        "innermost frames of its stack (the callback that hangs):\n"
        + "\n".join("    " + ln.strip() for ln in frames)
        if found and frames
        else "it wrote no stack: the process is stopped (SIGSTOP) or stuck outside Python"
    )
    names = ", ".join(m.name for m in ch.cmd.members)
    return (
        f"{ch.cmd.name} stalled: its loop ({names}) did not come back for {age:.1f} s, so none "
        f"of its nodes can run or keep a deadline; {stack}"
    )


def _primary(children: Sequence[_Child]) -> list[_Child]:
    """Processes that failed by themselves (not stopped by a peer's FAULT, not interrupted)."""
    return [c for c in children if c.proc.poll() not in (None, 0, *_SECONDARY)]


@dataclass(frozen=True)
class _Unit:
    """What the root cause is traced on: a node (in its own process or in a container that
    reported its members' codes), or a container that died without saying them."""

    name: str
    code: int | None
    log: Path
    holds_recorder: bool


def _member_codes(ch: _Child) -> dict[str, int]:
    """A container's members' exit codes as it wrote them; {} while it runs or if it could not."""
    if ch.proc.poll() is None:
        return {}
    try:
        codes = json.loads((ch.log.parent / f"{ch.cmd.name}.codes.json").read_text())
    except (OSError, ValueError):
        return {}
    return {m.name: int(codes[m.name]) for m in ch.cmd.members if m.name in codes}


def _node_codes(ch: _Child) -> dict[str, int]:
    """Node -> exit code; a container's members get the container's code if it said none."""
    code: Any = ch.proc.returncode  # None only for one still running after SIGKILL
    if not ch.cmd.members:
        return {ch.cmd.name: code}
    codes = _member_codes(ch)
    return {m.name: codes.get(m.name, code) for m in ch.cmd.members}


def _units(children: Sequence[_Child]) -> list[_Unit]:
    out = []
    for ch in children:
        codes = _member_codes(ch) if ch.cmd.members else {}
        if codes:
            out += [
                _Unit(
                    m.name, codes.get(m.name), ch.log.parent / f"{m.name}.log", m.holds_recorder()
                )
                for m in ch.cmd.members
            ]
        else:
            out.append(_Unit(ch.cmd.name, ch.proc.poll(), ch.log, ch.cmd.holds_recorder()))
    return out


def _root_cause(children: Sequence[_Child], kills: Mapping[str, int]) -> str:
    """The node that failed first in spirit: killed or FAULT before 'stopped by a peer'.

    A node that ended the run by a monitor's controlled stop (exit 4) gives a message that
    starts with ``controlled stop`` and quotes the monitor's message from its log. The nodes of
    a container are judged one by one, from the exit codes the container wrote.
    """
    units = _units(children)
    done = [(u, u.code) for u in units if u.code not in (None, 0)]
    primary = [x for x in done if x[1] not in _SECONDARY] or done
    stops = [u for u, code in primary if code == _MONITOR_STOP]
    if stops and len(stops) == len(primary):
        msgs = [f"{u.name}: {_stop_message(u.log)}" for u in stops]
        return "controlled stop by a monitor: " + "; ".join(msgs)
    lines = []
    stall = stall_message({u.name: u.log for u in units}, {u.name: u.code for u in units},
                          describe_exit)  # fmt: skip
    if stall:
        lines.append(stall)
    for u, code in primary:
        assert code is not None
        injected = ""
        if code == -signal.SIGKILL and u.name in kills:
            injected = f" (fault injection: the scenario's kill at step {kills[u.name]})"
        if u.holds_recorder and code < 0:
            injected = (
                "; the bag has no metadata: recover the part written before with "
                "scripts/coop recover BAG_DIR"
            )
        lines.append(
            f"{u.name} died: {describe_exit(code)}{injected}; last lines of {u.log}:\n"
            f"{_log_tail(u.log)}"
        )
    return "\n".join(lines)


_STOP_LINE = re.compile(r"STOPPED by monitor: (.*)")


def _stop_message(log: Path) -> str:
    try:
        m = _STOP_LINE.search(log.read_text(errors="replace"))
    except OSError:
        return "(no log)"
    return m.group(1).strip() if m else "(no monitor message in the log)"


def _shutdown(children: Sequence[_Child], *, nodes_done: bool) -> None:
    """Stop the nodes, then let the recorder close the bag (signal it if it does not)."""
    nodes = [c.proc for c in children if not c.cmd.holds_recorder()]
    recorder = [c.proc for c in children if c.cmd.holds_recorder()]
    stop_processes(nodes)
    if recorder and nodes_done:
        deadline = time.monotonic() + RECORDER_CLOSE_S
        while time.monotonic() < deadline and recorder[0].poll() is None:
            time.sleep(0.05)
    stop_processes(recorder)


def _loop_wall(log: Path) -> float | None:
    try:
        m = _FINISHED_LINE.search(log.read_text(errors="replace"))
    except OSError:
        return None
    return float(m.group(2)) if m else None


def _pacing(log: Path) -> PacingSummary | None:
    try:
        return parse_summary(log.read_text(errors="replace"))
    except OSError:
        return None


def _finish(
    result: RunResult,
    opts: RunOptions,
    scenario: str,
    law: str,
    wall: float,
    echo: Callable[[str], None],
) -> None:
    """Read the bag back, write metrics.json and the report, print the summary."""
    from coop_tools import bag, metrics

    echo(
        "coop run: processes: "
        + ", ".join(f"{n} {describe_exit(c)}" for n, c in result.exit_codes.items())
    )
    if result.bag is None:
        echo(f"coop run: no recorder here; logs in {result.out / 'logs'}")
        return
    try:
        series = bag.read_bag(result.bag)
    except bag.BagError as exc:
        echo(
            f"coop run: the bag cannot be read: {exc}\n"
            f"  what was written before is recoverable: scripts/coop recover {result.bag}"
        )
        result.exit_code = result.exit_code or EXIT_FAILED
        return
    result.series = series
    m = metrics.compute_metrics(series, wall_s=result.loop_wall_s or wall)
    if result.pacing is not None:
        m["pacing"] = result.pacing.as_dict()
    metrics.write_metrics(m, result.out / "metrics.json")
    result.metrics = m
    report = ""
    have_report = all(importlib.util.find_spec(f"coop_tools.{x}") for x in ("figures", "report"))
    if opts.report and have_report and series.n_steps > 1:
        from coop_tools import figures
        from coop_tools import report as report_mod

        figs = figures.make_figures(series, result.out / "figures")
        report_mod.write_report([series], [m], figs, result.out)
        report = f", {result.out / 'report.html'}"
    loop = result.loop_wall_s
    rate = (
        f"{series.n_steps / loop:.0f} steps/s, real-time factor "
        f"{series.n_steps * series.info.dt_s / loop:.2f}"
        if loop
        else "loop time unknown"
    )
    echo(
        f"coop run: {scenario} / {law}: {series.n_steps} of {series.info.steps} steps in the bag "
        f"({series.n_steps * series.info.dt_s:.3f} s simulated; {rate}; {wall:.1f} s in all)"
    )
    tr, est = m["tracking"], m["estimate"]
    echo(
        f"  tracking: position error final {tr['pos_err_final_m'] * 1e3:.4f} mm; "
        f"estimate: mass {est['theta_final'][0]:.3f} kg (true {est['theta_true'][0]:.3f} kg)"
    )
    if (pacing := result.pacing) is not None:
        echo(
            f"  pacing: {pacing.real_time_factor:g}x real time, {pacing.late_steps} of "
            f"{pacing.steps} steps late by more than {pacing.tolerance_s * 1e3:g} ms (worst "
            f"{pacing.worst_lateness_s * 1e3:.1f} ms)"
        )
    echo(
        f"  files: {result.bag}, {result.out / 'metrics.json'}{report}, logs in "
        f"{result.out / 'logs'}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scripts/coop run",
        description="Run the multi-process ROS 2 system; record a bag, write metrics and a report.",
    )
    ap.add_argument("--scenario", default="paper", help="built-in name or path to a YAML file")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: a new runs/run-<scenario>-<law>-<run id>, linked from "
        "runs/run-<scenario>-<law>-latest)",
    )
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: scenario)")
    ap.add_argument("--law", choices=["paper", "distributed"], default=None)
    ap.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    ap.add_argument(
        "--only", default=None, help="comma-separated nodes to start here (the rest run elsewhere)"
    )
    ap.add_argument(
        "--real-time",
        type=float,
        default=0.0,
        metavar="X",
        help="pace the loop to X times real time (0: as fast as possible)",
    )
    ap.add_argument(
        "--step-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="deadline (wall s) on each step's inputs",
    )
    ap.add_argument(
        "--discovery-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="deadline (wall s) for all nodes to discover each other",
    )
    ap.add_argument(
        "--wait-for",
        default="",
        metavar="NODE,...",
        help="observers whose RunStatus RUNNING the first step waits for",
    )
    ap.add_argument(
        "--compose",
        action="store_true",
        help="every node started here, recorder included, in ONE process on one executor "
        "(as a ROS 2 component container; same node names, parameters and topics)",
    )
    ap.add_argument(
        "--group",
        action="append",
        default=[],
        metavar="NODE,...",
        help="nodes that share one process (repeat for more sets; the others get a process each)",
    )
    ap.add_argument(
        "--no-intra-process",
        action="store_true",
        help="composed nodes send each other their messages through DDS (default: "
        "intra-process, as rclcpp's intra-process comms; DDS only for subscribers outside)",
    )
    ap.add_argument(
        "--no-preload",
        action="store_true",
        help="start every node process with python -m (default: fork them from one process "
        "that imported the nodes and loaded the kernels once)",
    )
    ap.add_argument("--no-record", action="store_true", help="run without the recorder")
    ap.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress display (default: a bar on a terminal, else a line every 5 s; "
        "from the recorder, so none without it)",
    )
    ap.add_argument("--no-report", action="store_true", help="skip figures and report")
    ap.add_argument(
        "--force",
        action="store_true",
        help="write into an existing folder not made by scripts/coop (its bag, logs, figures, "
        "metrics and report are replaced; nothing else is touched)",
    )
    ap.add_argument(
        "--ignore-limits",
        action="store_true",
        help="start even when the estimated bag or memory exceeds what is free",
    )
    ap.add_argument(
        "--run-id",
        default=None,
        metavar="ID",
        help="the run's id (default: a new one); with --only give the same on every host",
    )
    args = ap.parse_args(argv)
    try:
        scn = load_scenario(args.scenario)
        names = [p.name for p in scn.platforms]
        only = None if args.only is None else parse_only(args.only, names)
        opts = RunOptions(
            scenario=args.scenario,
            out=args.out,
            duration_s=args.duration,
            law=args.law,
            storage=args.storage,
            only=only,
            real_time=args.real_time,
            step_timeout_s=args.step_timeout,
            discovery_timeout_s=args.discovery_timeout,
            record=not args.no_record,
            report=not args.no_report,
            force=args.force,
            ignore_limits=args.ignore_limits,
            run_id=args.run_id,
            compose=args.compose,
            groups=parse_groups(args.group, names),
            intra_process=not args.no_intra_process,
            preload=not args.no_preload,
            wait_for=tuple(n.strip() for n in args.wait_for.split(",") if n.strip()),
            progress=not args.no_progress,
        )
        result = run(opts, echo=echo)
    except DomainBusyError as exc:
        print(f"coop run: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except ValueError as exc:  # ScenarioError, LaunchError, OutputError, StepsError, ...
        print(f"coop run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"coop run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return result.exit_code


if __name__ == "__main__":
    sys.exit(main())
