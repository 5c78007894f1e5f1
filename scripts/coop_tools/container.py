"""Several nodes of a run in ONE process on one executor, as a ROS 2 component container holds
them (``scripts/coop run --compose`` and ``--group``).

Each member is built from its own class with its own ``--ros-args`` (``-r __node:=NAME`` and
``-p key:=value``: the same arguments the launcher gives it as a process, passed as the node's
``cli_args``), so it keeps its name, parameters and topics and the graph looks the same from
outside. All members, the recorder included, are added to one EventsExecutor
(:func:`~coop_stewart_sim.nodes.lockstep.make_executor`); between events every member checks its
deadlines (``poll``), as each single-node ``main()`` does. The process ends when every lockstep
member has an outcome and the recorder (if a member) has closed its bag.

What the launcher reads stays per node: lines a member prints (``coop NAME: ...``) go to
``LOGS/NAME.log`` as well as to this process's own output, and the members' exit codes (the
codes their own ``main()`` would have returned) are written as JSON to ``--codes``. The
process exits with the code of the member that failed first in spirit (:func:`container_code`).

SIGINT or SIGTERM: the lockstep members stop (exit code 130 each), the recorder drains what
already arrived and closes the bag, then the process exits. One thread runs every member, so a
member that hangs in a callback stalls them all and no peer's deadline can fire: while the loop
runs, the process touches ``--heartbeat`` every :data:`HEARTBEAT_S` (removed when the loop
ends), and the launcher stops a container whose heartbeat is stale; SIGUSR1 makes the process
write every thread's Python stack to its output (faulthandler), which names the stuck callback.
A scenario's ``kill`` fault SIGKILLs a process, so the launcher never composes a node that a
scenario kills.
"""

from __future__ import annotations

import argparse
import faulthandler
import gc
import importlib
import json
import os
import re
import resource
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import IO, Any

from coop_stewart_sim.nodes.graph import (
    COORDINATOR,
    INTERNAL_FORCE_CONTROLLER,
    OBJECT_WORLD,
    PLATFORM_ROLE,
    POSITION_CONTROLLER,
    RECORDER,
    expected_publishers,
)

from coop_tools.intra import IntraProcess

__all__ = ["ROLE_CLASSES", "Member", "container_code", "main", "parse_member"]

#: Node class of each role: (module, class); each takes its ``--ros-args`` as ``cli_args``.
ROLE_CLASSES = {
    OBJECT_WORLD: ("coop_stewart_sim.nodes.object_world_node", "ObjectWorldNode"),
    PLATFORM_ROLE: ("coop_stewart_sim.nodes.platform_node", "PlatformNode"),
    POSITION_CONTROLLER: (
        "coop_stewart_control.nodes.position_controller_node",
        "PositionControllerNode",
    ),
    INTERNAL_FORCE_CONTROLLER: (
        "coop_stewart_control.nodes.internal_force_controller_node",
        "InternalForceControllerNode",
    ),
    COORDINATOR: ("coop_stewart_control.nodes.coordinator_node", "CoordinatorNode"),
    RECORDER: ("coop_tools.recorder", "Recorder"),
}
#: Exit codes of the members, worst first: the container exits with the first one present.
_RANK = (1, 2, 4, 130, 3)
_EXIT_FAULT, _EXIT_CONFIG, _EXIT_STOPPED, _EXIT_INTERRUPTED = 1, 2, 3, 130
_LINE = re.compile(r"coop (\w+):")
#: The members' deadlines are checked after an event only when this much wall time passed
#: since the last check (s): a step is tens of events here, and checking every member after
#: each of them cost 7 % of the loop; deadlines (>= 10 ms) are still seen within a millisecond.
CHECK_EVERY_S = 1e-3
#: How often the loop touches its heartbeat file (wall s).
HEARTBEAT_S = 0.5


@dataclass(frozen=True)
class Member:
    """One node of the container: its name, role and own ``--ros-args ...`` arguments."""

    name: str
    role: str
    args: tuple[str, ...]


def parse_member(text: str) -> Member:
    """``{"name": ..., "role": ..., "args": [...]}`` -> Member.

    Raises:
        ValueError: not that JSON object, or a role no node class serves.
    """
    try:
        d = json.loads(text)
        member = Member(str(d["name"]), str(d["role"]), tuple(str(a) for a in d["args"]))
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--node {text!r}: not a member description ({exc})") from None
    if member.role not in ROLE_CLASSES:
        raise ValueError(f"--node {member.name}: unknown role {member.role!r}")
    return member


def container_code(codes: Mapping[str, int]) -> int:
    """The process's exit code from its members': 0 if all finished, else the worst present
    (FAULT, configuration error, monitor stop, interrupt, stopped by a peer)."""
    present = set(codes.values()) - {0}
    for code in _RANK:
        if code in present:
            return code
    return _EXIT_FAULT if present else 0


def write_codes(path: Path, codes: Mapping[str, int]) -> None:
    """Member -> exit code, as JSON, replaced atomically (the launcher reads it)."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(dict(codes), indent=1) + "\n")
    tmp.replace(path)


class _LogRouter:
    """sys.stderr of the container: every line goes to the process's own output; a member's
    lines (``coop NAME: ...``) also go to that member's log, as its own process would write."""

    def __init__(self, out: IO[str], logs: Mapping[str, IO[str]]) -> None:
        self.out, self.logs, self._part = out, logs, ""

    def write(self, text: str) -> int:
        self.out.write(text)
        self._part += text
        *lines, self._part = self._part.split("\n")
        for line in lines:
            m = _LINE.match(line)
            if m and (log := self.logs.get(m.group(1))) is not None:
                log.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.out.flush()
        for log in self.logs.values():
            log.flush()

    def isatty(self) -> bool:
        return False

    def fileno(self) -> int:  # faulthandler (the EventsExecutor enables it) writes here
        return self.out.fileno()


def _build(member: Member) -> Any:
    module, cls = ROLE_CLASSES[member.role]
    return getattr(importlib.import_module(module), cls)(cli_args=list(member.args))


def run_members(
    members: Sequence[Member],
    heartbeat: Path | None = None,
    *,
    intra: bool = True,
    codes_path: Path | None = None,
) -> dict[str, int]:
    """Build, spin and end the members in this process; returns name -> exit code.

    ``heartbeat``: a file touched every :data:`HEARTBEAT_S` while the loop runs, removed after.
    ``intra``: the members' messages to each other go intra-process (:mod:`coop_tools.intra`);
    else through DDS, as between processes.
    ``codes_path``: where the codes are written if the ROS teardown hangs and the process ends
    without returning (:func:`~coop_stewart_sim.nodes.lockstep.teardown_deadline`).
    """
    import rclpy
    from coop_stewart_sim.nodes.lockstep import (
        POLL_S,
        make_executor,
        release_ros,
        share_step_clock,
        teardown_deadline,
    )
    from rclpy.exceptions import ParameterException
    from rclpy.signals import SignalHandlerOptions

    from coop_tools.recorder import end_recording

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    built: dict[str, Any] = {}
    codes: dict[str, int] = {}
    got_signal: list[int] = []

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        got_signal.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    executor: Any = None
    try:
        for m in members:
            try:
                built[m.name] = _build(m)
            except (ValueError, OSError, ParameterException) as exc:
                print(f"coop {m.name}: error: {exc}", file=sys.stderr, flush=True)
                codes[m.name] = _EXIT_CONFIG
                break
        if codes:  # a member's configuration is wrong: the others never start
            codes.update({m.name: _EXIT_STOPPED for m in members if m.name not in codes})
            return codes
        rec = next((built[m.name] for m in members if m.role == RECORDER), None)
        nodes = [built[m.name] for m in members if m.role != RECORDER]
        share_step_clock(nodes)
        bus = None
        if intra and nodes and len(built) > 1:  # before add_node: it rewires the callbacks
            run_graph = nodes[0].graph
            bus = IntraProcess(built.values(), lambda t: expected_publishers(run_graph, t))
        executor = make_executor()
        for node in built.values():
            executor.add_node(node)
        loop = executor if bus is None else bus.executor(executor)
        checked, wait, beat = 0.0, 0.0, 0.0
        while True:
            if got_signal:
                for node in nodes:
                    if node.outcome is None:
                        node.outcome, node.exit_code = "INTERRUPTED", _EXIT_INTERRUPTED
                if rec is not None:
                    rec.stop_signal = True
            loop.spin_once(timeout_sec=wait)
            now = time.monotonic()
            if now - checked < CHECK_EVERY_S and not got_signal:
                continue
            checked = now
            if heartbeat is not None and now - beat > HEARTBEAT_S:
                heartbeat.touch()
                beat = now
            pending = [n for n in nodes if n.outcome is None]
            for node in pending:
                node.poll()
            if rec is not None and RECORDER not in codes:
                reason = rec.poll()
                if reason is not None:
                    codes[RECORDER] = end_recording(rec, loop, reason)
            pending = [n for n in pending if n.outcome is None]
            recording = rec is not None and RECORDER not in codes
            if not pending and not recording:
                break
            wait = min([n.wait_s() for n in pending] + ([POLL_S] if recording else []))
        if heartbeat is not None:
            heartbeat.unlink(missing_ok=True)
        ru = resource.getrusage(resource.RUSAGE_SELF)
        for m in members:
            if m.role == RECORDER:
                continue
            node = built[m.name]
            if node.exit_code != _EXIT_INTERRUPTED:  # as its own main(): no flush when stopped
                node.flush()
            print(
                f"coop {node.label}: {node.outcome}; composed, process cpu "
                f"{ru.ru_utime + ru.ru_stime:.2f} s",
                file=sys.stderr,
                flush=True,
            )
            codes[m.name] = int(node.exit_code)
        return codes
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for m in members:  # a recorder built before another member's error closes its bag too
            r = built.get(m.name) if m.role == RECORDER else None
            if r is not None and r.open:
                try:
                    r.close()
                except OSError:
                    r.abort()

        def stuck() -> int:  # the teardown hangs: the members' outcomes are final, say them
            if codes_path is not None:
                write_codes(codes_path, codes)
            return container_code(codes)

        with teardown_deadline("container", stuck):
            release_ros(executor, built.values())
            executor = None  # its destructor runs here, under the deadline
            loop = bus = rec = None  # they hold the executor and the nodes too
            nodes = []
            built.clear()
            gc.collect()


#: Environment variable: a folder where the container writes a cProfile of its loop.
PROFILE_ENV = "COOP_PROFILE_DIR"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m coop_tools.container",
        description="Several nodes of a run in one process on one executor.",
    )
    ap.add_argument(
        "--node",
        action="append",
        required=True,
        metavar="JSON",
        help='a member: {"name": ..., "role": ..., "args": ["--ros-args", ...]}',
    )
    ap.add_argument("--logs", type=Path, required=True, help="folder of the members' logs")
    ap.add_argument("--codes", type=Path, required=True, help="JSON file: member -> exit code")
    ap.add_argument("--heartbeat", type=Path, default=None, help="file touched while the loop runs")
    ap.add_argument(
        "--no-intra-process",
        action="store_true",
        help="the members' messages to each other go through DDS (default: intra-process)",
    )
    args = ap.parse_args(argv)
    try:
        members = [parse_member(t) for t in args.node]
    except ValueError as exc:
        print(f"coop container: error: {exc}", file=sys.stderr, flush=True)
        return _EXIT_CONFIG
    args.logs.mkdir(parents=True, exist_ok=True)
    logs = {m.name: (args.logs / f"{m.name}.log").open("w") for m in members}
    real_stderr = sys.stderr
    sys.stderr = _LogRouter(real_stderr, logs)
    try:
        faulthandler.register(signal.SIGUSR1, file=real_stderr, all_threads=True)
        profile_dir = os.environ.get(PROFILE_ENV)
        if profile_dir:  # a developer's look at where the composed loop's time goes
            import cProfile

            prof = cProfile.Profile()
            codes = prof.runcall(
                run_members,
                members,
                args.heartbeat,
                intra=not args.no_intra_process,
                codes_path=args.codes,
            )
            prof.dump_stats(Path(profile_dir) / f"{args.codes.stem.split('.')[0]}.prof")
        else:
            codes = run_members(
                members, args.heartbeat, intra=not args.no_intra_process, codes_path=args.codes
            )
    finally:
        sys.stderr.flush()
        sys.stderr = real_stderr
        for log in logs.values():
            log.close()
    write_codes(args.codes, codes)
    print(
        "coop container: " + ", ".join(f"{n} exit code {c}" for n, c in codes.items()),
        file=sys.stderr,
        flush=True,
    )
    return container_code(codes)


if __name__ == "__main__":
    from coop_stewart_sim.nodes.lockstep import exit_process

    exit_process(main())
