"""What every lockstep node shares: parameters, QoS, the step gate, readiness, deadlines, status.

A node declares its parameters from :data:`~coop_stewart_sim.nodes.graph.PARAMETERS`, loads the
scenario, creates its publishers and its step inputs, and implements :meth:`LockstepNode.on_step`.
The base class then

* announces ``RunStatus RUNNING`` on ``/run_status`` once every publisher and every input has
  matched the peers :func:`~coop_stewart_sim.nodes.graph.wiring` says it has (discovery);
* collects the inputs of step k in a :class:`StepGate` (each topic must deliver steps 0, 1, 2, ...
  in order) and calls ``on_step(k, inputs)`` once all of them are in;
* runs on sim time that follows the steps: ``use_sim_time`` is true and the node's clock reads
  t_k = k dt while it computes step k (:func:`follow_steps`). The node does not subscribe to
  ``/clock``: the step it computes already says the time, exactly, where a ``/clock`` message
  on a topic of its own could come before or after the step's inputs; and ``/clock`` with one
  reader (the recorder) instead of seven costs ``object_world`` less per step;
* turns a wait that passes its wall-clock deadline into a FAULT that names the node, the topic and
  the step, reported on ``/run_status`` and stderr, and a non-zero exit code;
* stops when a peer reports FAULT or STOPPED and finishes when ``object_world`` reports
  FINISHED;
* ends the run with a controlled stop (:meth:`LockstepNode.check`) when its share of the
  runtime monitors asks for one: ``RunStatus STOPPED`` with the monitor's message, exit code
  :data:`EXIT_MONITOR_STOP`, and the step's outputs are not published (the step is not done);
* SIGKILLs itself when step ``kill_at_step`` is due (the scenario's ``kill`` fault; the
  launcher sets the parameter): a real SIGKILL at a deterministic step.

Nothing here is driven by a timer: :func:`main_of` spins the executor one event at a time and
checks the deadlines in between.
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import functools
import gc
import math
import os
import resource
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import rclpy
import rclpy.utilities
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.clock import ROSClock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rclpy.utilities import try_shutdown

from coop_stewart_msgs.msg import RunStatus
from coop_stewart_sim import topics as tp
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import (
    OBJECT_WORLD,
    PARAMETERS,
    ParamSpec,
    expected_publishers,
    expected_subscribers,
    wiring,
)
from coop_stewart_sim.runtime.gate import LockstepError, StepGate
from coop_stewart_sim.runtime.monitors import stop_outcome
from coop_stewart_sim.scenario import load_run_scenario

__all__ = [
    "EXIT_CONFIG",
    "EXIT_FAULT",
    "EXIT_FINISHED",
    "EXIT_INTERRUPTED",
    "EXIT_MONITOR_STOP",
    "EXIT_STOPPED",
    "LiveTopic",
    "LockstepError",
    "LockstepNode",
    "StepGate",
    "declare_parameters",
    "exit_process",
    "follow_steps",
    "main_of",
    "make_executor",
    "release_ros",
    "set_clock",
    "status_qos",
    "step_qos",
    "teardown_deadline",
]

EXIT_FINISHED = 0
EXIT_FAULT = 1
EXIT_CONFIG = 2
EXIT_STOPPED = 3  # a peer reported FAULT, or a peer's monitor stopped the run
EXIT_MONITOR_STOP = 4  # this node's monitor asked for a controlled stop
EXIT_INTERRUPTED = 130
#: Longest the executor waits for an event before the deadlines are checked again (s).
POLL_S = 0.05
#: Deadline for the peers to acknowledge everything published, before a node exits (s).
FLUSH_TIMEOUT_S = 5.0
#: Longest the ROS teardown of a process whose work is done (destroying its nodes, shutting
#: rclpy down) may take before the process exits without it (s). Seen once in many CI runs: a
#: node that had printed FINISHED never returned from that teardown.
TEARDOWN_TIMEOUT_S = 10.0
#: If the teardown hangs in C++ holding the interpreter, nothing in Python can run: faulthandler
#: then dumps every thread's stack this much later (s), and the process ends with its outcome
#: (see :func:`teardown_deadline`).
TEARDOWN_HARD_S = 5.0
#: Environment variable holding the run id the launcher gives its nodes.
RUN_ID_ENV = "COOP_RUN_ID"
#: A node stopped by a peer while it has waited this fraction of its step deadline was stalled.
STALLED_FRACTION = 0.5
#: How often a running node looks at the graph for publishers of another run (s).
FOREIGN_CHECK_S = 1.0
#: History of the per-step topics: in lockstep a writer is at most a step or two ahead of the
#: loop's readers; the depth leaves a slow recorder or observer about a second of slack.
STEP_QOS_DEPTH = 1000
STATUS_QOS_DEPTH = 100
#: How often a node looks whether its live (people-facing) topics have a subscriber (s, wall).
LIVE_CHECK_S = 0.25


def step_qos() -> QoSProfile:
    """Per-step topics: reliable, volatile, a history that loses nothing in lockstep."""
    return QoSProfile(  # type: ignore[no-untyped-call]
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST,
        depth=STEP_QOS_DEPTH,
    )


def status_qos() -> QoSProfile:
    """``/run_status`` and ``/run_info``: reliable and latched (late joiners get the last ones)."""
    return QoSProfile(  # type: ignore[no-untyped-call]
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy.KEEP_LAST,
        depth=STATUS_QOS_DEPTH,
    )


def make_executor() -> Any:
    """The EventsExecutor (2.6x the steps/s of SingleThreadedExecutor here), else the latter."""
    try:
        from rclpy.experimental import EventsExecutor  # type: ignore[attr-defined]

        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()


_KINDS = {
    "string": ParameterType.PARAMETER_STRING,
    "double": ParameterType.PARAMETER_DOUBLE,
    "integer": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
}


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    d = ParameterDescriptor(
        name=spec.name,
        type=_KINDS[spec.kind],
        description=spec.description,
        read_only=spec.read_only,
    )
    if spec.choices:
        d.additional_constraints = f"one of {list(spec.choices)}"
    lo = -sys.float_info.max if spec.minimum is None else spec.minimum
    hi = sys.float_info.max if spec.maximum is None else spec.maximum
    if spec.kind == "double" and (spec.minimum is not None or spec.maximum is not None):
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if spec.kind == "integer" and (spec.minimum is not None or spec.maximum is not None):
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


def declare_parameters(node: Node, specs: tuple[ParamSpec, ...]) -> dict[str, Any]:
    """Declare every parameter once with its descriptor; return name -> value.

    Raises:
        ValueError: a value is outside its choices (ranges and types are enforced by rclpy,
            which raises ``ParameterException``).
    """
    values = {}
    for spec in specs:
        p = node.declare_parameter(spec.name, spec.default, _descriptor(spec))
        spec.check(p.value, node.get_name())
        values[spec.name] = p.value
    return values


class LiveTopic:
    """A people-facing topic (``Wiring.live``): published only while something subscribes.

    The subscription count is looked at every :data:`LIVE_CHECK_S` of wall time, not at every
    step, so a topic nobody listens to costs the lockstep neither the message nor the query;
    a new subscriber gets messages from at most that long after it matched.
    """

    def __init__(self, publisher: Publisher) -> None:
        self.publisher = publisher
        self._checked = -math.inf
        self._wanted = False

    def wanted(self) -> bool:
        now = time.monotonic()
        if now - self._checked > LIVE_CHECK_S:
            self._checked = now
            self._wanted = self.publisher.get_subscription_count() > 0
        return self._wanted

    def publish(self, build: Callable[[], Any]) -> None:
        """Publish ``build()`` if someone subscribes (``build`` is not called otherwise)."""
        if self.wanted():
            self.publisher.publish(build())


#: rclpy's C time point (what ``rclpy.time.Time`` wraps): :func:`set_clock` sets the clock
#: with it directly, 1.4 instead of 2.6 us a step and node here (rclpy 7.1.6, pinned;
#: ``tests/ros/test_step_clock.py`` reads the clock back); None: ``Time`` is used.
try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy_impl

    _time_point: Callable[[int, ClockType], Any] | None = _rclpy_impl.rcl_time_point_t
except (ImportError, AttributeError):  # pragma: no cover - another rclpy
    _time_point = None


def follow_steps(node: Node) -> ROSClock:
    """Make ``node``'s sim-time clock follow the lockstep instead of ``/clock``; return it.

    ``node`` was made with ``use_sim_time`` true, so its TimeSource subscribed to ``/clock``;
    that subscription is destroyed here, and the node sets its clock itself (:func:`set_clock`;
    :meth:`LockstepNode.set_time` at each step). ``use_sim_time`` stays true and the clock stays
    a ROS clock with ROS time active, so what reads it (``get_clock().now()``, a user's
    controller) gets sim time, as with ``/clock``. Setting ``use_sim_time`` false and true
    again brings the ``/clock`` subscription back (rclpy's TimeSource makes it then); both say
    the same time.
    """
    clock = node.get_clock()
    if not isinstance(clock, ROSClock) or not clock.ros_time_is_active:
        raise RuntimeError(f"{node.get_name()}: follow_steps needs a node with use_sim_time true")
    for sub in list(node.subscriptions):
        if sub.topic_name == tp.CLOCK:
            node.destroy_subscription(sub)
    return clock


def set_clock(clock: ROSClock, ns: int) -> None:
    """Set the ROS time of ``clock`` (a clock of :func:`follow_steps`) to ``ns``."""
    if _time_point is None:  # pragma: no cover - an rclpy without the binding
        clock.set_ros_time_override(Time(nanoseconds=ns, clock_type=ClockType.ROS_TIME))
        return
    handle = clock.handle
    with handle:
        handle.set_ros_time_override(_time_point(ns, ClockType.ROS_TIME))


class StepClock:
    """A sim-time clock of :func:`follow_steps` and the step it reads (-1: none yet)."""

    def __init__(self, clock: ROSClock) -> None:
        self.clock = clock
        self.k = -1


def share_step_clock(nodes: Iterable[Any]) -> None:
    """Make the lockstep nodes among ``nodes`` (members of one container, one scenario) read
    one clock, set once per step by whichever of them computes the step first, instead of one
    clock each (an rcl call a node and step, about 4 % of a composed step on this project's
    2-core machines). Each node's ``get_clock()`` returns that clock, and ``use_sim_time``
    stays true; it reads t_k while any of them computes step k: every node's step k comes
    before object_world's, which sets t_{k+1}. Nodes with timers keep their own clock (a
    timer holds the clock it was made with)."""
    lockstep = [n for n in nodes if isinstance(n, LockstepNode) and not list(n.timers)]
    for node in lockstep[1:]:
        node._step_clock = lockstep[0]._step_clock
        node._clock = lockstep[0]._step_clock.clock  # what rclpy's Node.get_clock() returns


class LockstepNode(Node):
    """Base of the lockstep nodes; subclasses create publishers and inputs, implement on_step."""

    def __init__(self, role: str, default_name: str, *, cli_args: list[str] | None = None) -> None:
        """``cli_args``: this node's own ``--ros-args`` (name, parameters) when several nodes
        share one process (``coop_tools.container``); else the process's arguments apply."""
        super().__init__(
            default_name,
            cli_args=cli_args,
            parameter_overrides=[
                Parameter("use_sim_time", Parameter.Type.BOOL, True)  # type: ignore[no-untyped-call]
            ],
        )
        self._step_clock = StepClock(follow_steps(self))
        self.p = declare_parameters(self, PARAMETERS[role])
        self.scn = load_run_scenario(self.p["scenario_file"], self.p["duration_s"])
        self.dt = self.scn.dt_s
        self.steps = self.scn.steps
        self.platforms = [pc.name for pc in self.scn.platforms]
        self.label = default_name  # name in RunStatus and messages (the platform's name)
        self.graph = wiring(self.platforms)
        self.record = bool(self.p["record"])
        #: The launcher's run id (``COOP_RUN_ID``); '' accepts any (a run split over hosts).
        self.run_id = os.environ.get(RUN_ID_ENV, "")
        self.outcome: str | None = None
        self.exit_code = EXIT_FINISHED
        self.ready = False
        self.started = False
        self.peers_ready: set[str] = set()
        self.gate: StepGate | None = None
        self._pubs: dict[str, Publisher] = {}
        self._inputs: dict[str, Any] = {}
        self._t_start = time.monotonic()
        self._foreign_checked = self._t_start
        self._waiting_since = self._t_start
        self._t_in = 0
        self._timing: list[tuple[int, int, int]] | None = [] if self.p["timing_log"] else None
        self._status_pub = self.create_publisher(RunStatus, tp.RUN_STATUS, status_qos())
        self.create_subscription(RunStatus, tp.RUN_STATUS, self._on_status, status_qos())

    # ------------------------------------------------------------------------- wiring
    def publisher(self, msg_type: Any, topic: str) -> Publisher:
        pub = self.create_publisher(msg_type, topic, step_qos())
        self._pubs[topic] = pub
        return pub

    def live(self, msg_type: Any, topic: str) -> LiveTopic:
        """A publisher of one of this node's ``Wiring.live`` topics (published on demand;
        discovery does not wait for its subscribers)."""
        if topic not in self.graph[self.label].live:
            raise ValueError(f"{self.label}: {topic} is not one of its live topics")
        return LiveTopic(self.create_publisher(msg_type, topic, step_qos()))

    def inputs(
        self, spec: Mapping[str, tuple[Any, int, Callable[[bytes], tuple[int, Any]]]]
    ) -> None:
        """Subscribe the step inputs: topic -> (message type, lag, CDR bytes -> (step, value)).

        The subscriptions are raw: the ``convert`` functions read the numbers from the bytes
        (``nodes.convert.*_from_cdr``), with no message object in between."""
        self.gate = StepGate(self.label, {t: lag for t, (_, lag, _) in spec.items()})
        for topic, (msg_type, _, convert) in spec.items():
            self._inputs[topic] = self.create_subscription(
                msg_type,
                topic,
                functools.partial(self._on_input, topic, convert),
                step_qos(),
                raw=True,
            )

    def on_step(self, k: int, inputs: dict[str, Any]) -> None:
        raise NotImplementedError

    def set_time(self, k: int) -> None:
        """Set this node's clock to t_k (done before ``on_step(k)``; ``object_world`` sets it
        when it publishes step k, and its ``on_step(k)`` then finds it set)."""
        sc = self._step_clock
        if k != sc.k:
            sc.k = k
            set_clock(sc.clock, cv.stamp_ns(k, self.dt))

    def injected(self, k: int, fault: Any) -> None:
        """Say in this node's log that ``fault`` took effect here at step k."""
        print(f"coop {self.label}: fault injected at step {k}: {fault.describe()}",
              file=sys.stderr, flush=True)  # fmt: skip

    def on_start(self) -> None:
        """Called once discovery is complete (object_world publishes step 0 here)."""

    def peers_missing(self) -> list[str]:
        """Peers whose readiness the start waits for (only object_world waits for any)."""
        return []

    def sent(self) -> None:
        """Mark the critical output of the current step as published (timing log)."""
        if self._timing is not None and self.gate is not None:
            self._timing.append((self.gate.k - 1, self._t_in, time.monotonic_ns()))

    # ------------------------------------------------------------------------- loop
    def _on_input(self, topic: str, convert: Callable[[Any], tuple[int, Any]], msg: Any) -> None:
        if self.outcome is not None or self.gate is None:
            return
        try:
            step, value = convert(msg)
            self.gate.put(topic, step, value)
        except (ValueError, LockstepError) as exc:
            if isinstance(exc, LockstepError) and self.gate.first(topic) and step > 0:
                # This run's publishers start at step 0 and lose nothing (reliable, in order,
                # matched before step 0): a later step first is another run's.
                domain = os.environ.get("ROS_DOMAIN_ID", "0")
                self.fault(
                    f"another run is using ROS_DOMAIN_ID {domain}: input {topic} delivered "
                    f"step {step} before this run's step 0 (or this run lost its first steps)"
                )
                return
            self.fault(f"input {topic}: {exc}")
            return
        while self.outcome is None and (values := self.gate.pop()) is not None:
            k = self.gate.k - 1
            if k == self.p["kill_at_step"]:
                print(
                    f"coop {self.label}: fault injection: SIGKILL at step {k}",
                    file=sys.stderr,
                    flush=True,
                )
                os.kill(os.getpid(), signal.SIGKILL)
            self._t_in = time.monotonic_ns()
            self.set_time(k)
            try:
                self.on_step(k, values)
            except (ValueError, np.linalg.LinAlgError) as exc:
                self.fault(f"step {k} (t = {k * self.dt:.3f} s): {exc}")
                return
            self._waiting_since = time.monotonic()

    def unmatched(self) -> list[str]:
        """Per-step publishers and inputs that have not yet matched all their peers."""
        out = []
        for topic, pub in self._pubs.items():
            n, need = (
                pub.get_subscription_count(),
                expected_subscribers(self.graph, topic, record=self.record),
            )
            if n < need:
                out.append(f"{topic} has {n} of {need} subscribers")
        for topic, sub in self._inputs.items():
            n, need = sub.get_publisher_count(), expected_publishers(self.graph, topic)
            if n < need:
                out.append(f"{topic} has {n} of {need} publishers")
        return out

    def foreign(self) -> str:
        """'' or why the graph holds another run: an input with more publishers than the run
        has (a second ``object_world`` on ``/object/state``, ...)."""
        for topic, sub in self._inputs.items():
            n, need = sub.get_publisher_count(), expected_publishers(self.graph, topic)
            if n > need:
                names = [i.node_name for i in self.get_publishers_info_by_topic(topic)]
                twice = sorted({x for x in names if names.count(x) > 1}) or sorted(set(names))
                domain = os.environ.get("ROS_DOMAIN_ID", "0")
                return (
                    f"another run is using ROS_DOMAIN_ID {domain} (node {', '.join(twice)}): "
                    f"{topic} has {n} publishers, this run has {need}"
                )
        return ""

    def poll(self) -> None:
        """Discovery and deadlines, checked between executor events (wall clock)."""
        if self.outcome is not None:
            return
        now = time.monotonic()
        if now - self._foreign_checked > FOREIGN_CHECK_S or not self.started:
            self._foreign_checked = now
            if why := self.foreign():
                self.fault(why)
                return
        if not self.started:
            missing = self.unmatched() if not self.ready else []
            if not self.ready and not missing:
                self.ready = True
                self.status(RunStatus.RUNNING, "ready")
            if self.ready:
                missing = self.peers_missing()
                if not missing:
                    self.started = True
                    self._waiting_since = now
                    self.on_start()
                    return
            limit = self.p["discovery_timeout_s"]
            if now - self._t_start > limit:
                self.fault(f"discovery not complete within {limit:g} s: {'; '.join(missing)}")
            return
        if self.gate is None:
            return
        limit = self._step_limit()
        if now - self._waiting_since > limit:
            self.fault(
                f"no {', '.join(self.gate.missing())} within {limit:g} s "
                f"(last completed step: {self.gate.k - 1}); {self.waiting_for()}"
            )

    def waiting_for(self) -> str:
        """``waited for /topic from node, ...`` for every input step k still lacks: what this
        node waits for and from whom (the launcher follows these to the node that stopped)."""
        if self.gate is None:
            return ""
        whom = []
        for topic in dict.fromkeys(m.split(" step ")[0] for m in self.gate.missing()):
            pubs = sorted(n for n, w in self.graph.items() if topic in w.publishes)
            whom.append(f"waited for {topic} from {', '.join(pubs) or '?'}")
        return "; ".join(whom)

    def _step_limit(self) -> float:
        first = self.gate is not None and self.gate.k == 0
        return float(self.p["step_timeout_s"] + (self.p["discovery_timeout_s"] if first else 0.0))

    def wait_s(self) -> float:
        """How long the executor may wait for the next event: until the next deadline, at most
        :data:`POLL_S` (so a deadline is noticed when it passes, not up to POLL_S later)."""
        if not self.started or self.gate is None:
            return POLL_S
        left = self._waiting_since + self._step_limit() - time.monotonic()
        return min(POLL_S, max(0.0, left) + 1e-3)

    # ------------------------------------------------------------------------- status
    def stepped(self) -> bool:
        """True once this node completed at least one step."""
        return self.gate is not None and self.gate.k > 0

    def last_step(self) -> int:
        return max(0, (self.gate.k - 1) if self.gate is not None else 0)

    def status(self, state: int, message: str = "") -> None:
        k = self.last_step()
        self._status_pub.publish(cv.run_status(k, self.dt, state, self.label, message, self.run_id))

    def _on_status(self, msg: RunStatus) -> None:
        if self.outcome is not None:
            return
        if msg.run_id and self.run_id and msg.run_id != self.run_id:
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            self.fault(
                f"another run is using ROS_DOMAIN_ID {domain} (node {msg.node}, run "
                f"{msg.run_id}; this is run {self.run_id})"
            )
            return
        if msg.node == self.label:
            return
        if msg.state == RunStatus.RUNNING:
            self.peers_ready.add(msg.node)
        elif msg.state == RunStatus.FAULT:
            self.stop(f"stopped: {msg.node} reported FAULT: {msg.message}")
        elif msg.state == RunStatus.STOPPED and msg.node != OBJECT_WORLD:
            self.stop(f"stopped: {msg.node} reported STOPPED: {msg.message}")
        elif msg.node == OBJECT_WORLD and msg.state == RunStatus.FINISHED and not self.stepped():
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            self.fault(
                f"{msg.node} reported FINISHED before this node ran a single step: it is another "
                f"run's (ROS_DOMAIN_ID {domain} is shared) or this node never got its inputs"
            )
        elif msg.node == OBJECT_WORLD and msg.state in (RunStatus.FINISHED, RunStatus.STOPPED):
            self.finish()

    def fault(self, message: str) -> None:
        if self.outcome is not None:
            return
        print(f"coop {self.label}: FAULT: {message}", file=sys.stderr, flush=True)
        self.outcome, self.exit_code = "FAULT", EXIT_FAULT
        self.status(RunStatus.FAULT, message)

    def stop(self, message: str) -> None:
        if self.outcome is not None:
            return
        waited = time.monotonic() - self._waiting_since
        if self.started and waited > STALLED_FRACTION * self._step_limit():
            # Stopped while stalled itself: say on whom, so that the chain can be followed.
            message = f"{message}; after {waited:.1f} s without its inputs: {self.waiting_for()}"
        print(f"coop {self.label}: {message}", file=sys.stderr, flush=True)
        self.outcome, self.exit_code = "STOPPED", EXIT_STOPPED
        self.status(RunStatus.STOPPED, message)

    def check(self, k: int, report: Any, diagnostics: Any = None) -> bool:
        """Publish this node's monitor ``report`` of step k; True if the run must stop here.

        A stopping event ends the run before step k's outputs are published: ``non_finite``
        as a FAULT, any other as a controlled stop (``STOPPED``, exit
        :data:`EXIT_MONITOR_STOP`), the message worded as the embedded simulation's.
        """
        if diagnostics is not None:
            diagnostics.update(k, report)
        stop = report.stop
        if stop is None:
            return False
        state, message = stop_outcome(k, self.dt, stop)
        if state == "FAULT":
            self.fault(message)
        else:
            self.monitor_stop(message)
        return True

    def monitor_stop(self, message: str) -> None:
        if self.outcome is not None:
            return
        print(f"coop {self.label}: STOPPED by monitor: {message}", file=sys.stderr, flush=True)
        self.outcome, self.exit_code = "STOPPED", EXIT_MONITOR_STOP
        self.status(RunStatus.STOPPED, message)

    def finish(self) -> None:
        """FINISHED; a node that ran no step reports FAULT instead (nothing was done)."""
        if self.outcome is not None:
            return
        if not self.stepped():
            self.fault("the run ended before this node ran a single step")
            return
        self.outcome, self.exit_code = "FINISHED", EXIT_FINISHED
        self.status(RunStatus.FINISHED, "")

    def flush(self) -> None:
        """Wait (bounded) until the peers acknowledged everything; write the timing log."""
        deadline = time.monotonic() + FLUSH_TIMEOUT_S
        unacked = []
        for pub in [*self._pubs.values(), self._status_pub]:
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                unacked.append(pub.topic_name)
        if unacked:  # what a subscriber (the recorder) lacks is then named in its log too
            print(
                f"coop {self.label}: not acknowledged by every subscriber within "
                f"{FLUSH_TIMEOUT_S:g} s: {', '.join(unacked)}",
                file=sys.stderr,
                flush=True,
            )
        if self._timing is not None:
            path = Path(self.p["timing_log"])
            path.parent.mkdir(parents=True, exist_ok=True)
            rows = "\n".join(f"{k},{a},{b}" for k, a, b in self._timing)
            path.write_text("step,t_in_ns,t_out_ns\n" + rows + "\n")


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _ITimerSpec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


class _SigVal(ctypes.Union):
    _fields_ = [("sival_int", ctypes.c_int), ("sival_ptr", ctypes.c_void_p)]


class _SigEvThread(ctypes.Structure):
    _fields_ = [("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p)]


class _SigEvUnion(ctypes.Union):
    _fields_ = [("pad", ctypes.c_int * 12), ("thread", _SigEvThread)]


class _SigEvent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes)."""

    _fields_ = [
        ("sigev_value", _SigVal),
        ("sigev_signo", ctypes.c_int),
        ("sigev_notify", ctypes.c_int),
        ("sigev_un", _SigEvUnion),
    ]


_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


def _exit_timer(delay_s: float, code: int) -> Callable[[], None] | None:
    """Arm a POSIX timer whose expiry runs ``_exit(code)`` in a thread of its own (libc's
    ``timer_create`` with ``SIGEV_THREAD``): it ends the process with ``code`` even while the
    interpreter is held by a C call that never returns, where no Python code can run. Returns
    the function that disarms it, or None where the C library has no such timer."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        create, settime, delete = libc.timer_create, libc.timer_settime, libc.timer_delete
        exit_fn = ctypes.cast(libc._exit, ctypes.c_void_p).value
    except (OSError, AttributeError):
        return None
    sev = _SigEvent()
    sev.sigev_notify = _SIGEV_THREAD
    sev.sigev_value.sival_int = code  # _exit's int argument: the sigval passed by value
    sev.sigev_un.thread.function = exit_fn
    timer = ctypes.c_void_p()
    if create(_CLOCK_MONOTONIC, ctypes.byref(sev), ctypes.byref(timer)) != 0:
        return None
    whole = int(delay_s)
    spec = _ITimerSpec(it_value=_Timespec(whole, int((delay_s - whole) * 1e9)))
    if settime(timer, 0, ctypes.byref(spec), None) != 0:
        delete(timer)
        return None
    return lambda: delete(timer)


#: After faulthandler dumped the stacks of a teardown that holds the interpreter, the process
#: exits with its outcome this much later (s).
TEARDOWN_DUMP_S = 0.5


@contextlib.contextmanager
def teardown_deadline(
    label: str, exit_code: Callable[[], int], timeout_s: float | None = None
) -> Iterator[None]:
    """Bound the ROS teardown in the ``with`` body: past ``timeout_s`` the process says so on
    stderr and exits with ``exit_code()`` (the outcome it had already reached: its work is done
    and flushed). If the interpreter itself is held (a C call in the teardown that never
    returns: seen in Fast DDS' destruction of an event handler), nothing in Python can run:
    faulthandler dumps every thread's stack :data:`TEARDOWN_HARD_S` later, and a POSIX timer
    (:func:`_exit_timer`) ends the process with the same outcome :data:`TEARDOWN_DUMP_S` after
    that (where the C library has none, faulthandler exits with 1). ``timeout_s`` defaults to
    :data:`TEARDOWN_TIMEOUT_S`; ``exit_code`` is asked when the deadline is set (the outcome is
    final by then) and again when it expires."""
    if timeout_s is None:
        timeout_s = TEARDOWN_TIMEOUT_S

    def expire() -> None:
        code = exit_code()
        print(
            f"coop {label}: the ROS teardown (destroying the nodes, rclpy shutdown) did not end "
            f"within {timeout_s:g} s; exiting with code {code} without it",
            file=sys.stderr,
            flush=True,
        )
        sys.stdout.flush()
        os._exit(code)

    timer = threading.Timer(timeout_s, expire)
    timer.daemon = True
    timer.start()
    hard = timeout_s + TEARDOWN_HARD_S
    disarm = _exit_timer(hard + TEARDOWN_DUMP_S, exit_code())
    faulthandler.dump_traceback_later(hard, exit=disarm is None)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()
        if disarm is not None:
            disarm()
        timer.cancel()


def release_ros(executor: Any, nodes: Iterable[Node]) -> None:
    """Tear ROS down completely, now: destroy ``nodes``, stop ``executor``, shut rclpy down and
    destroy its context (the DDS participant and its shared-memory files).

    The nodes go first, while their executor still runs: ``destroy_node`` ends by waking the
    node's executor, and waking an EventsExecutor that was already shut down hung, holding the
    interpreter (twice in one CI run, in ``rclpy/node.py``'s ``_wake_executor``).

    Run it inside :func:`teardown_deadline`, and drop the caller's own references to the
    executor and the nodes right after it, still inside: the executor's C++ destructor then
    runs under the deadline too. Left to the interpreter, it ran when ``main()`` returned or at
    finalization, where no deadline holds: a node that had printed FINISHED once never exited
    (CI, the two-host test), with nothing in its log."""
    for node in nodes:
        node.destroy_node()  # type: ignore[no-untyped-call]
    if executor is not None:
        executor.shutdown(timeout_sec=TEARDOWN_TIMEOUT_S)
    try_shutdown()  # drops the context's hold on the executor (its shutdown callback)
    rclpy.utilities.get_default_context().destroy()


def exit_process(code: int) -> NoReturn:
    """End a node's process with ``code`` once :func:`release_ros` is done, without the
    interpreter's finalization: nothing is left to write (stdio is flushed here), tearing down
    the loaded libraries takes about 2 s, and no deadline would hold over it."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def main_of(factory: Callable[[], LockstepNode], name: str, args: list[str] | None = None) -> int:
    """The Jazzy main() idiom around one lockstep node; returns the process exit code."""
    rclpy.init(args=args)
    node: LockstepNode | None = None
    executor: Any = None
    code = EXIT_FAULT  # until the node reaches an outcome
    try:
        try:
            node = factory()
        except (ValueError, ParameterException) as exc:
            print(f"coop {name}: error: {exc}", file=sys.stderr, flush=True)
            code = EXIT_CONFIG
            return code
        executor = make_executor()
        executor.add_node(node)
        while node.outcome is None:
            executor.spin_once(timeout_sec=node.wait_s())
            node.poll()
        node.flush()
        ru = resource.getrusage(resource.RUSAGE_SELF)
        print(
            f"coop {node.label}: {node.outcome}; cpu {ru.ru_utime + ru.ru_stime:.2f} s",
            file=sys.stderr,
            flush=True,
        )
        code = node.exit_code
        return code
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_INTERRUPTED
        return code
    finally:
        with teardown_deadline(node.label if node is not None else name, lambda: code):
            release_ros(executor, [node] if node is not None else [])
            executor = node = None  # their destructors run here, under the deadline
            gc.collect()
