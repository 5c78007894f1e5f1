"""The bare lockstep of a run's graph: the same nodes, topics and message types, no math.

The yardstick of the multi-process speed (issue "Faster than real time at 1 kHz"): each node of
:func:`coop_stewart_sim.nodes.graph.wiring` becomes a :class:`SkeletonNode` that subscribes to its
per-step inputs (raw, as the real nodes do: the step is read from the bytes) and, once all of
step k are in, publishes its per-step outputs of step k with the
message types of :func:`coop_stewart_sim.topics.run_topics` and their sizes (6N leg forces, a
36-entry apparent inertia, ...), written to CDR bytes as the real nodes write theirs
(:class:`~coop_stewart_sim.nodes.cdr.FixedWriter`); ``object_world`` is the clock: it
publishes ``/clock`` and its outputs of step k, and starts step k + 1 when every contribution of
step k is in. Every node runs
on sim time that follows the steps (``nodes.lockstep.follow_steps``: its clock set to t_k at step
k, no ``/clock`` subscription), as the real nodes do; ``/diagnostics`` goes out every
100 steps, as the monitors send it. Optionally a raw recorder subscribes (serialized, no
deserialisation) to every topic the real recorder records (the step-tagged ones but ``/clock``,
:func:`~coop_stewart_sim.nodes.graph.recorded_topics`) and drops what it gets (the bag's
writing cost is not in it). The people-facing ``live`` topics, which the real nodes publish
only while someone subscribes, are not in the skeleton.

Two deployments: one process per node (:func:`run_processes`) or all nodes in one process on
one EventsExecutor (:func:`run_composed`). Because the skeleton is derived from the graph's
wiring, a change of topology (fewer hops) changes the yardstick with it.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

__all__ = ["main", "make_node", "run_composed", "run_processes"]

#: Wall-clock deadline (s) for discovery: every expected publisher and subscription matched.
DISCOVERY_S = 30.0
#: Wall-clock deadline (s) for the whole loop, per step (generous: a 2-core machine under load).
PER_STEP_S = 0.05
#: Wall-clock deadline (s) for the subscribers to acknowledge a node's last messages.
ACK_S = 5.0
#: Deadline (s) on a skeleton process's ROS teardown (it has nothing left to write by then).
TEARDOWN_S = 3.0
#: How long :func:`run_processes` waits for each node process after the clock node ended (s):
#: its acknowledgements, then its teardown and the teardown's own hard deadline.
END_WAIT_S = 20.0
DIAGNOSTICS_EVERY = 100
CLOCK_NODE = "object_world"


def get_message(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Type``."""
    from coop_tools.replay import message_class

    return message_class(msgtype)


def _message(msgtype: str, n_platforms: int, topic: str) -> Any:
    """A message of ``msgtype`` with the sizes the real nodes publish (values zero)."""
    msg = get_message(msgtype)()
    n_legs = 6 if topic.endswith("/command") else 6 * n_platforms
    if msgtype.endswith("/LegForces"):
        msg.force = [0.0] * n_legs
        msg.saturated = [False] * n_legs
    elif msgtype.endswith("/ContactWrenches"):
        from geometry_msgs.msg import Wrench

        msg.wrench = [Wrench() for _ in range(n_platforms)]
        msg.frame_id = ["world"] * n_platforms
    elif msgtype.endswith("/ControllerState"):
        msg.names = [f"x{i}" for i in range(6)]
        msg.reference = msg.feedback = msg.error = msg.output = [0.0] * 6
        if topic == "/position_controller/state":  # it carries the estimate and the wrench
            msg.estimate, msg.wrench = [0.0] * 7, [0.0] * 6
    elif msgtype.endswith("/JointState"):
        msg.name = [f"leg{k}" for k in range(1, 7)]
        msg.position = msg.velocity = msg.effort = [0.0] * 6
    return msg


def _bytes_of(msg: Any) -> tuple[Callable[..., bytes], list[Any], int | None, int | None]:
    """How the skeleton writes ``msg`` as the real nodes write theirs (CDR bytes from its
    numbers, :class:`~coop_stewart_sim.nodes.cdr.FixedWriter`): the writer, the numbers, and
    where the stamp's seconds and the step are among them (None if it has none)."""
    from coop_stewart_sim.nodes.cdr import FixedWriter

    w = FixedWriter(msg)
    stamp = next((f"{p}.sec" for p in ("header.stamp", "clock") if f"{p}.sec" in w.names), None)
    return (
        w.pack,
        w.values(msg),
        None if stamp is None else w.index(stamp),
        w.index("step") if "step" in w.names else None,
    )


def _drop(_data: bytes) -> None:
    """A raw subscription's callback that keeps nothing."""


def make_node(name: str, platforms: Sequence[str], steps: int, *, record: bool) -> Any:
    """The rclpy node of role ``name`` (a lockstep node of the graph, or ``recorder``)."""
    from coop_stewart_sim.nodes import graph
    from coop_stewart_sim.nodes.convert import step_of_cdr
    from coop_stewart_sim.nodes.lockstep import follow_steps, set_clock, status_qos, step_qos
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from coop_stewart_sim import topics as tp

    wiring = graph.wiring(platforms)
    types = tp.run_topics(platforms)
    n = len(platforms)

    class _Skeleton(Node):
        def __init__(self) -> None:
            # the lockstep nodes on sim time that follows the steps; the recorder, as the
            # real one, on no clock
            lockstep = name != graph.RECORDER
            sim_time = Parameter("use_sim_time", value=lockstep)  # type: ignore[no-untyped-call]
            super().__init__(name, parameter_overrides=[sim_time])
            self.clock = follow_steps(self) if lockstep else None
            self.steps_done = 0
            self.t_first = self.t_last = 0.0
            self.done = False
            mine = wiring[name] if name != graph.RECORDER else graph.Wiring((), ())
            self.inputs = set(mine.subscribes)
            self.got: dict[int, set[str]] = defaultdict(set)
            self.out: dict[str, tuple[Any, ...]] = {
                t: (
                    self.create_publisher(get_message(types[t]), t, step_qos()),
                    *_bytes_of(_message(types[t], n, t)),
                )
                for t in mine.publishes
            }
            self.subs = {  # raw, as the real nodes' step inputs: the step read from the bytes
                t: self.create_subscription(
                    get_message(types[t]), t, self._handler(t), step_qos(), raw=True
                )
                for t in mine.subscribes
            }
            self.raw: dict[str, Any] = {}
            if name == graph.RECORDER:  # raw: what rosbag2 does before it writes
                for t in graph.recorded_topics(wiring):
                    cb = self._on_state_raw if t == tp.OBJECT_STATE else _drop
                    self.raw[t] = self.create_subscription(
                        get_message(types[t]), t, cb, step_qos(), raw=True
                    )
            # the start handshake of the real nodes: each node announces on /run_status once
            # its own endpoints have matched every peer; the clock starts when all have
            self.ready = False
            self.peers_ready: set[str] = set()
            self.status_pub = self.create_publisher(
                get_message(types[tp.RUN_STATUS]), tp.RUN_STATUS, status_qos()
            )
            if name == CLOCK_NODE:
                self.create_subscription(
                    get_message(types[tp.RUN_STATUS]), tp.RUN_STATUS, self._on_status, status_qos()
                )

        def _handler(self, topic: str) -> Callable[[bytes], None]:
            return lambda data: self._on(topic, step_of_cdr(data))

        def _on_state_raw(self, _data: bytes) -> None:
            self.steps_done += 1
            self.done = self.steps_done >= steps

        def _on_status(self, msg: Any) -> None:
            if msg.message == "ready":
                self.peers_ready.add(msg.node)

        def own_matched(self) -> bool:
            """Every publisher and subscription of this node has matched all its peers."""
            for t, (pub, *_) in self.out.items():
                if pub.get_subscription_count() < graph.expected_subscribers(
                    wiring, t, record=record
                ):
                    return False
            for t, sub in [*self.subs.items(), *self.raw.items()]:
                if t != tp.RUN_STATUS and sub.get_publisher_count() < graph.expected_publishers(
                    wiring, t
                ):
                    return False
            return True

        def poll_ready(self) -> None:
            if not self.ready and self.own_matched():
                self.ready = True
                msg = get_message(types[tp.RUN_STATUS])()
                msg.node, msg.message = name, "ready"
                self.status_pub.publish(msg)

        def publish_step(self, k: int) -> None:
            stamp_ns = k * 1_000_000
            if self.clock is not None:
                set_clock(self.clock, stamp_ns)
            for t, (pub, write, values, at_stamp, at_step) in self.out.items():
                if t == tp.DIAGNOSTICS and k % DIAGNOSTICS_EVERY:
                    continue
                if at_step is not None:
                    values[at_step] = k
                if at_stamp is not None:
                    values[at_stamp], values[at_stamp + 1] = divmod(stamp_ns, 1_000_000_000)
                pub.publish(write(*values))

        def _on(self, topic: str, k: int) -> None:
            self.got[k].add(topic)
            if self.got[k] != self.inputs:
                return
            del self.got[k]
            self.steps_done = k + 1
            if name == CLOCK_NODE:
                self.t_last = time.perf_counter()
                if k + 1 >= steps:
                    self.done = True
                else:
                    self.publish_step(k + 1)
                return
            self.publish_step(k)
            self.done = k + 1 >= steps

        def start(self) -> None:
            self.t_first = time.perf_counter()
            self.publish_step(0)

    return _Skeleton()


def _spin(
    nodes: list[Any], ex: Any, platforms: Sequence[str], steps: int, record: bool, *, intra: bool
) -> dict[str, Any]:
    from coop_stewart_sim.nodes import graph

    from coop_tools.intra import IntraProcess

    wiring = graph.wiring(platforms)
    bus = (
        IntraProcess(nodes, functools.partial(graph.expected_publishers, wiring)) if intra else None
    )
    for node in nodes:
        ex.add_node(node)
    loop = ex if bus is None else bus.executor(ex)
    clock = next((nd for nd in nodes if nd.get_name() == CLOCK_NODE), None)
    others = set(graph.lockstep_nodes(platforms)) - {CLOCK_NODE}
    if record:
        others.add(graph.RECORDER)
    deadline = time.monotonic() + DISCOVERY_S
    while not all(nd.ready for nd in nodes) or (
        clock is not None and not others <= clock.peers_ready | {nd.get_name() for nd in nodes}
    ):
        for nd in nodes:
            nd.poll_ready()
        loop.spin_once(timeout_sec=0.02)
        if time.monotonic() > deadline:
            waiting = sorted(nd.get_name() for nd in nodes if not nd.ready)
            if clock is not None:
                waiting += sorted(others - clock.peers_ready - {nd.get_name() for nd in nodes})
            raise TimeoutError(f"skeleton: not ready within {DISCOVERY_S:g} s: {waiting}")
    if clock is not None:
        clock.start()
    deadline = time.monotonic() + DISCOVERY_S + PER_STEP_S * steps
    while not all(nd.done for nd in nodes):
        loop.spin_once(timeout_sec=0.1)
        if time.monotonic() > deadline:
            break
    from rclpy.duration import Duration

    for nd in nodes:  # a process that exits before its last step is acknowledged loses it
        for pub, *_ in nd.out.values():
            pub.wait_for_all_acked(Duration(seconds=ACK_S))
    out: dict[str, Any] = {"steps": {nd.get_name(): nd.steps_done for nd in nodes}}
    if clock is not None and clock.steps_done:
        wall = clock.t_last - clock.t_first
        out.update(wall_s=wall, steps_per_s=clock.steps_done / wall if wall > 0 else None)
    return out


def _run_in_process(
    names: list[str], platforms: list[str], steps: int, record: bool, *, intra: bool = True
) -> NoReturn:
    import rclpy
    from coop_stewart_sim.nodes.lockstep import (
        exit_process,
        make_executor,
        release_ros,
        teardown_deadline,
    )

    rclpy.init()
    nodes: list[Any] = []
    ex: Any = None
    code = 1
    try:
        nodes = [make_node(nm, platforms, steps, record=record) for nm in names]
        ex = make_executor()
        result = _spin(nodes, ex, platforms, steps, record, intra=intra and len(nodes) > 1)
        print(json.dumps(result), flush=True)
        code = 0 if all(v >= steps for v in result["steps"].values()) else 1
    finally:
        # As the real nodes end (nodes.lockstep): the nodes destroyed while their executor
        # still runs, all of it under a deadline, and no interpreter finalization. Destroying
        # them after the executor had gone hung a skeleton process past its runner's wait (CI).
        with teardown_deadline("skeleton", lambda: code, TEARDOWN_S):
            release_ros(ex, nodes)
            ex, nodes = None, []
    exit_process(code)


def _names(platforms: Sequence[str], record: bool) -> list[str]:
    from coop_stewart_sim.nodes import graph

    return [*graph.lockstep_nodes(platforms), *(["recorder"] if record else [])]


def _cmd(
    names: list[str], platforms: Sequence[str], steps: int, record: bool, intra: bool = True
) -> list[str]:
    return [
        sys.executable, "-m", "coop_tools.skeleton", "--node", ",".join(names),
        "--platforms", ",".join(platforms), "--steps", str(steps),
        *(["--record"] if record else []), *([] if intra else ["--no-intra-process"]),
    ]  # fmt: skip


def _check_env(env: dict[str, str]) -> None:
    if not env.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        raise RuntimeError("skeleton: ROS_AUTOMATIC_DISCOVERY_RANGE must be set (LOCALHOST)")


def run_composed(
    platforms: Sequence[str],
    steps: int,
    *,
    record: bool,
    env: dict[str, str],
    intra: bool = True,
) -> dict[str, Any]:
    """Every node (and the raw recorder) in one process on one EventsExecutor; with ``intra``
    (the default, as the real container) the nodes' messages go intra-process
    (:mod:`coop_tools.intra`), else through DDS."""
    _check_env(env)
    names = _names(platforms, record)
    timeout = DISCOVERY_S * 2 + PER_STEP_S * steps + 30
    done = subprocess.run(
        _cmd(names, platforms, steps, record, intra),
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"skeleton (composed) failed: {done.stdout[-500:]}{done.stderr[-1500:]}")
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def run_processes(
    platforms: Sequence[str], steps: int, *, record: bool, env: dict[str, str]
) -> dict[str, Any]:
    """One process per node, as the launcher starts them; the clock node reports."""
    _check_env(env)
    names = _names(platforms, record)
    others = {
        nm: subprocess.Popen(
            _cmd([nm], platforms, steps, record),
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for nm in names
        if nm != CLOCK_NODE
    }
    timeout = DISCOVERY_S * 2 + PER_STEP_S * steps + 30
    try:
        clock = subprocess.run(
            _cmd([CLOCK_NODE], platforms, steps, record),
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    finally:
        for p in others.values():
            try:
                p.wait(timeout=END_WAIT_S)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
    if clock.returncode != 0:
        raise RuntimeError(
            f"skeleton (processes) failed (exit {clock.returncode}): "
            f"{clock.stdout[-500:]}{clock.stderr[-1500:]}"
        )
    result = dict(json.loads(clock.stdout.strip().splitlines()[-1]))
    result["exit_codes"] = {nm: p.returncode for nm, p in others.items()}
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="coop_tools.skeleton", description=__doc__)
    ap.add_argument("--node", required=True, help="comma-separated node names for this process")
    ap.add_argument("--platforms", default="platform1,platform2")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--record", action="store_true")
    ap.add_argument("--no-intra-process", action="store_true", help="composed nodes use DDS")
    args = ap.parse_args(argv)
    if not os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        print("skeleton: ROS_AUTOMATIC_DISCOVERY_RANGE is not set", file=sys.stderr)
        return 2
    return _run_in_process(
        args.node.split(","),
        args.platforms.split(","),
        args.steps,
        args.record,
        intra=not args.no_intra_process,
    )


if __name__ == "__main__":
    sys.exit(main())
