"""``recorder``: every topic of a run, written into a rosbag2 bag.

One rclpy node subscribes to every step-tagged topic the nodes publish
(:func:`~coop_stewart_sim.nodes.graph.recorded_topics`) in serialized form (``raw=True``) and
hands the CDR bytes as they come to its bag writer, a child process
(:mod:`coop_tools.bag_writer`) that writes them with a rosbags :class:`~rosbags.rosbag2.Writer`
and does all the work below on the other core. The
people-facing standard-typed topics (``/object/pose``, ``/<p>/legs``, the grasp and internal
wrenches, ...), which the nodes publish only while someone subscribes, the bag writer writes
into the same bag, from the step-tagged messages, by the code that writes the embedded run's bag
(:class:`coop_tools.derived.DerivedTopics`, stamped at their step's sim time, a block of steps
at a time, at every flush and before the bag closes), so that every topic of
``run_topics(platforms)`` has one message per step. The bag's connections carry the message
definitions of
:func:`coop_tools.bag.make_typestore` (so ``ros2 bag play`` replays it once coop_stewart_msgs is
built) and ``/run_info`` (the run's :class:`~coop_tools.series.RunInfo`, mode ``ros``) is
written at t = 0. The bag writer also writes the 3D scene's ``/scene``, ``/tf`` and
``/tf_static`` (:class:`coop_tools.scene_stream.SceneStream`, at the scene's rate); the recorder
publishes them live only while someone subscribes (:class:`coop_tools.scene_live.LiveScene`).
Record timestamps are sim time: each message's own header stamp (read from the CDR bytes), the
step's for the derived topics and for ``/clock``, which the bag writer writes from the steps too
(:func:`~coop_stewart_sim.nodes.graph.recorded_topics` says why).

The storage is flushed every ``flush_period_s`` (mcap: the pending chunk is closed and written;
sqlite3: the transaction is committed), so a SIGKILL loses at most the last period; with
``progress_file`` set, the steps handed to the bag so far and their sim time are written there
(JSON) at every flush, for the launcher's progress display. The bag is
closed on SIGINT/SIGTERM (after draining what already arrived), once the run ended (FINISHED,
STOPPED or FAULT on ``/run_status``) and every per-step topic is complete or nothing came for
``quiet_s``, and when the run stalls past its deadlines. mcap chunks are zstd-compressed
(:func:`coop_tools.bag.open_writer`). A write that fails (disk full) ends the recording at once:
``FAULT`` on ``/run_status`` naming the bag and the steps recorded (the nodes stop), the storage
is closed without index (what reached the disk stays recoverable), exit code 1; a bag writer
that dies is the same FAULT, named. The launcher gives each recorder and node the parent-death
signal, so a killed launcher still closes the bag; the bag writer gets SIGKILL when its recorder
dies, so a recorder killed outright leaves what was flushed, recoverable.
"""

from __future__ import annotations

import functools
import gc
import importlib
import json
import os
import resource
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

import rclpy
import ruamel.yaml  # noqa: F401  (rosbags writes the metadata with it: load it now, not at the stop)
from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.nodes.graph import (
    OBJECT_WORLD,
    PARAMETERS,
    RECORDER,
    expected_publishers,
    recorded_topics,
    wiring,
)
from coop_stewart_sim.nodes.lockstep import (
    EXIT_CONFIG,
    EXIT_FAULT,
    EXIT_FINISHED,
    FLUSH_TIMEOUT_S,
    declare_parameters,
    exit_process,
    make_executor,
    release_ros,
    status_qos,
    step_qos,
    teardown_deadline,
)
from coop_stewart_sim.scenario import Scenario, load_run_scenario
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from coop_stewart_msgs.msg import RunStatus
from coop_stewart_sim import topics as tp
from coop_tools import bag, bag_writer, cdr, scene_live

__all__ = ["Recorder", "end_recording", "main", "preload_forked"]


def preload_forked() -> None:
    """In a recorder process forked by the preload server (``coop_tools.preload.FORK_HOOK``),
    before this module runs: fork the bag writer child now, while the process has no thread
    (:func:`coop_tools.bag_writer.prefork`; the :class:`Recorder` adopts it)."""
    bag_writer.prefork()


#: Longest wait for an event before the flush period and deadlines are checked (s).
POLL_S = 0.05
#: How often what was gathered for the bag writer is sent, and its health looked at (s); it
#: is also sent whenever bag_writer.SEND_BYTES are gathered.
SEND_PERIOD_S = 0.02
#: After a stop signal: drain until nothing came for this long (s), at most DRAIN_MAX_S.
DRAIN_QUIET_S = 0.2
DRAIN_MAX_S = 1.5
_NS_PER_S = 1_000_000_000
#: The recorder gives up after this many step deadlines without any message.
IDLE_STEPS = 3
#: How often the recorder looks for publishers of another run on its topics (s).
FOREIGN_CHECK_S = 0.5
#: After the graph shows another run: how long to wait for its status, which names its run
#: id, before closing (s); nothing is written meanwhile.
FOREIGN_GRACE_S = 1.0
#: After a run that finished, how long the recorder waits for the steps it still lacks (s):
#: the nodes' own flush deadline (they wait that long for the recorder's acknowledgements),
#: and a little more. Under load a reliable sample can be dropped on the way; every later one
#: of its topic is then held back until the writer's next heartbeat brings the repair (50 ms
#: later with the project's Fast DDS profiles, up to 3 s with Fast DDS's default, as a node on
#: another host may have), so the run's end can come before them.
REPAIR_WAIT_S = FLUSH_TIMEOUT_S + 1.0
#: Topics that do not carry one message per step.
NOT_PER_STEP = (tp.DIAGNOSTICS, tp.RUN_STATUS)


def _message_class(msgtype: str) -> Any:
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class Recorder(Node):
    def __init__(self, *, cli_args: list[str] | None = None) -> None:
        super().__init__(RECORDER, cli_args=cli_args)
        #: The launcher's run id; statuses of another run id are not recorded.
        self.run_id = os.environ.get("COOP_RUN_ID", "")
        self.p = declare_parameters(self, PARAMETERS[RECORDER])
        scn = load_run_scenario(self.p["scenario_file"], self.p["duration_s"])  # before the child
        spec = bag_writer.BagSpec(
            bag_path=self.p["bag_path"], storage=self.p["storage"],
            scenario_file=self.p["scenario_file"], duration_s=self.p["duration_s"],
            law=self.p["law"], run_id=self.run_id, parent_pid=os.getpid(),
        )  # fmt: skip
        #: the bag writer child, started first: its start overlaps the rest of this one's
        self.sink = bag_writer.WriterProcess(spec)
        try:
            self._setup(spec, scn)
        except BaseException:
            self.sink.kill()
            raise

    def _setup(self, spec: bag_writer.BagSpec, scn: Scenario) -> None:
        info = bag_writer.run_info_of(spec, scn)
        self.dt, self.steps = scn.dt_s, scn.steps
        platforms = [pc.name for pc in scn.platforms]
        graph = wiring(platforms)
        self.path = Path(self.p["bag_path"])
        store = bag.make_typestore()
        self._topics = bag_writer.bag_topics(platforms)
        self._index = {t: i for i, t in enumerate(self._topics)}
        self.now_ns = 0
        self.counts: dict[str, int] = {}
        self.ended = False
        self.finished = False  # the run ended with object_world's FINISHED (not a stop)
        self._t_ended = 0.0  # when the first status that ended the run came (monotonic)
        self.stop_signal = False
        self.outcome = ""
        self._t_start = self._last_msg = self._last_flush = self._last_send = time.monotonic()
        self._started = False  # a step-tagged message came
        text = bag.run_info_json(info)  # the bag writer writes it into the bag at t = 0
        self.create_publisher(String, bag.RUN_INFO, status_qos()).publish(String(data=text))
        self._status_pub = self.create_publisher(RunStatus, tp.RUN_STATUS, status_qos())
        self._subs: dict[str, tuple[Any, int]] = {}
        types = tp.run_topics(platforms)
        for topic in recorded_topics(graph):
            msgtype = types[topic]
            handler = self._on_status if topic == tp.RUN_STATUS else self._on_message
            qos = status_qos() if topic == tp.RUN_STATUS else step_qos()
            sub = self.create_subscription(
                _message_class(msgtype),
                topic,
                functools.partial(handler, self._index[topic]),
                qos,
                raw=True,
            )
            self._subs[topic] = (sub, expected_publishers(graph, topic))
            self.counts[topic] = 0
        self.ready = False
        self.write_error = ""
        self._foreign_checked = 0.0
        #: (time, reason) when the graph first showed another run's publishers: the recorder
        #: stops writing at once and waits FOREIGN_GRACE_S for that run's status (its run id)
        self._foreign_seen: tuple[float, str] | None = None
        self.foreign = ""
        self.scene = scene_live.LiveScene(self, info, store)
        self._put = self.sink.put
        self.total_messages = 0
        # The bag writer opens the bag meanwhile (about a second: its imports): poll() waits
        # for it before this recorder says it is ready, and names why if it cannot.

    @property
    def open(self) -> bool:
        """The bag is not closed yet (nor abandoned)."""
        return not self.sink.closed

    # ---------------------------------------------------------------------- callbacks
    def _write(self, index: int, data: bytes) -> None:
        if self.write_error or self._foreign_seen is not None:  # nothing of another run
            return
        stamp = cdr.stamp_ns(data)  # every recorded message starts with a std_msgs/Header
        if stamp > self.now_ns:
            self.now_ns = stamp
        self._put(index, stamp, data)  # to the bag writer (bag_writer.WriterProcess)
        self.counts[self._topics[index]] += 1
        self._last_msg = time.monotonic()

    def _write_failed(self, reason: str) -> None:
        """The bag cannot be written any more (the bag writer's reason): FAULT, naming it."""
        per_step = [self.counts[t] for t in self._subs if t not in NOT_PER_STEP]
        steps = self.sink.steps_written or min(per_step, default=0)
        self.write_error = (
            f"FAULT: cannot write the bag {self.path}: {reason}; {steps} steps were recorded "
            f"before, what reached the disk is recoverable with scripts/coop recover {self.path}"
        )
        self._status(RunStatus.FAULT, self.write_error[len("FAULT: ") :])

    def _on_message(self, index: int, data: bytes) -> None:
        self._started = True
        self._write(index, data)
        if self.write_error or self._foreign_seen is not None:
            return
        self.scene.feed(self._topics[index], data)  # live /scene, /tf while someone looks

    def _on_status(self, index: int, data: bytes) -> None:
        msg = deserialize_message(data, RunStatus)
        if msg.run_id and self.run_id and msg.run_id != self.run_id:
            # Another run's status: not ours to record; the run ends at the next poll.
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            self.foreign = self.foreign or (
                f"FAULT: another run is using ROS_DOMAIN_ID {domain} (node {msg.node}, run "
                f"{msg.run_id}); its messages were not recorded"
            )
            return
        self._write(index, data)
        if msg.node == RECORDER:
            return
        if msg.state in (RunStatus.FAULT, RunStatus.STOPPED) or (
            msg.node == OBJECT_WORLD and msg.state == RunStatus.FINISHED
        ):
            if not self.ended:
                self.finished = msg.state == RunStatus.FINISHED
                self._t_ended = time.monotonic()
            self.ended = True
            self.outcome = self.outcome or f"{msg.node}: {msg.message or 'FINISHED'}"

    # ---------------------------------------------------------------------- loop
    def complete(self) -> bool:
        """Every step-tagged topic the recorder subscribes to has every step."""
        return not self.short()

    def short(self) -> dict[str, int]:
        """The step-tagged topics that lack steps: topic -> messages recorded."""
        return {
            t: self.counts[t]
            for t in self._subs
            if t not in NOT_PER_STEP and self.counts[t] < self.steps
        }

    def poll(self) -> str | None:
        """Flush, readiness and the reasons to close; returns the reason or None."""
        now = time.monotonic()
        if self.write_error:
            return self.write_error
        if now - self._last_send > SEND_PERIOD_S:  # not at every message: a syscall or two
            self._last_send = now
            failure = self.sink.failure()
            if failure is not None and not self.sink.ready:  # the bag never opened
                self.write_error = f"FAULT: {failure}"
                self._status(RunStatus.FAULT, failure)
                return self.write_error
            if failure is not None:
                self._write_failed(failure)
                return self.write_error
            self.sink.send()
        if now - self._last_flush > self.p["flush_period_s"]:
            self.sink.command(bag_writer.FLUSH)  # the people-facing topics, then the disk
            self._last_flush = now
            self._write_progress()
        if not self.ready and not self.sink.ready:
            self.sink.failure()  # reads the bag writer's "ready" once it came
            if self.sink.ready and self.sink.topics != self._topics:  # not the same code
                self.write_error = (
                    f"FAULT: the bag writer's topics {self.sink.topics} are not the recorder's "
                    f"{self._topics}"
                )
                return self.write_error
        if not self.ready and self.sink.ready:
            if all(sub.get_publisher_count() >= need for sub, need in self._subs.values()):
                self.ready = True
                self._status(RunStatus.RUNNING, "ready")
        if self.stop_signal:
            return "stop signal"
        if self.foreign:
            return self.foreign
        if self._foreign_seen is not None:
            t_seen, why = self._foreign_seen
            return why if now - t_seen > FOREIGN_GRACE_S else None
        if now - self._foreign_checked > FOREIGN_CHECK_S:
            self._foreign_checked = now
            for topic, (sub, need) in self._subs.items():
                if topic != tp.RUN_STATUS and sub.get_publisher_count() > need:
                    domain = os.environ.get("ROS_DOMAIN_ID", "0")
                    names = sorted({i.node_name for i in self.get_publishers_info_by_topic(topic)})
                    self._foreign_seen = (
                        now,
                        f"FAULT: another run is using ROS_DOMAIN_ID {domain} (node "
                        f"{', '.join(names)}): {topic} has {sub.get_publisher_count()} "
                        f"publishers, this run has {need}; the bag was closed before more of it "
                        "came in",
                    )
                    return None
        if self.ended and self.complete():
            return f"run ended ({self.outcome})"
        if self.ended and now - self._last_msg > self.p["quiet_s"]:
            if not self.finished:  # a stop: the steps after it never come
                return f"run ended ({self.outcome})"
            if now - self._t_ended > REPAIR_WAIT_S:  # every node finished: it was on its way
                lacking = ", ".join(f"{t} has {n}" for t, n in sorted(self.short().items()))
                return (
                    f"FAULT: the run finished ({self.outcome}) but the bag lacks steps of its "
                    f"{self.steps}: {lacking}; they did not come within {REPAIR_WAIT_S:g} s"
                )
        if not self._started:
            limit = self.p["discovery_timeout_s"] + self.p["step_timeout_s"]
            if now - self._t_start > limit:
                why = "" if self.sink.ready else " (the bag writer has not opened the bag)"
                return f"FAULT: the run did not start within {limit:g} s{why}"
        elif now - self._last_msg > IDLE_STEPS * self.p["step_timeout_s"]:
            # Longer than the nodes' own step deadline: their named FAULT comes first.
            return f"FAULT: no message for {IDLE_STEPS * self.p['step_timeout_s']:g} s"
        return None

    def _write_progress(self) -> None:
        """Steps recorded so far and their sim time, for the launcher (``progress_file``)."""
        if not self.p["progress_file"]:
            return
        path = Path(self.p["progress_file"])
        tmp = path.with_name(path.name + ".tmp")
        try:  # a display aid: a failure here costs the display, never the bag
            tmp.write_text(
                json.dumps({"steps": self.counts[tp.OBJECT_STATE], "t_s": self.now_ns / 1e9})
            )
            tmp.replace(path)
        except OSError:
            pass

    def _status(self, state: int, message: str) -> None:
        k = max(0, round(self.now_ns / (self.dt * _NS_PER_S)))
        self._status_pub.publish(cv.run_status(k, self.dt, state, RECORDER, message, self.run_id))

    def close(self) -> None:
        """Close the bag (the bag writer writes the people-facing topics of the last steps, the
        index and the metadata).

        Raises:
            WriterError: it could not (the reason).
        """
        self.total_messages = self.sink.finish(bag_writer.CLOSE)

    def abort(self) -> None:
        """Close the storage without index or metadata (what is on disk stays recoverable)."""
        try:
            self.sink.finish(bag_writer.ABORT, timeout_s=bag_writer.ABORT_TIMEOUT_S)
        except OSError:
            self.sink.kill()


def end_recording(rec: Recorder, executor: Any, reason: str) -> int:
    """Drain after a stop signal, close the bag (without index after a write error), say so;
    returns the recorder's exit code. ``executor`` is the one ``rec`` spins on."""
    if reason == "stop signal":  # take what already arrived, then close
        t_end = time.monotonic() + DRAIN_MAX_S
        quiet_since = time.monotonic()
        while time.monotonic() < t_end and time.monotonic() - quiet_since < DRAIN_QUIET_S:
            before = rec._last_msg
            executor.spin_once(timeout_sec=DRAIN_QUIET_S / 4)
            if rec._last_msg != before:
                quiet_since = time.monotonic()
    if rec.write_error:
        rec.abort()
        print(f"coop recorder: {rec.write_error}", file=sys.stderr, flush=True)
        return EXIT_FAULT
    rec._status(RunStatus.FINISHED, f"bag closed: {reason}")
    try:
        rec.close()
    except OSError as exc:
        rec._write_failed(str(exc))
        rec.abort()
        print(f"coop recorder: {rec.write_error}", file=sys.stderr, flush=True)
        return EXIT_FAULT
    total = rec.total_messages
    ru = resource.getrusage(resource.RUSAGE_SELF)
    print(
        f"coop recorder: {reason}; bag closed: {rec.path} ({total} messages); "
        f"cpu {ru.ru_utime + ru.ru_stime:.2f} s",
        file=sys.stderr,
        flush=True,
    )
    return EXIT_FAULT if reason.startswith("FAULT") else EXIT_FINISHED


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    rec: Recorder | None = None

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        if rec is not None:
            rec.stop_signal = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    code = EXIT_FAULT  # until the recording ends
    executor: Any = None
    try:
        try:
            rec = Recorder()
        except (ValueError, OSError, rclpy.exceptions.ParameterException) as exc:
            print(f"coop recorder: error: {exc}", file=sys.stderr, flush=True)
            code = EXIT_CONFIG
            return code
        executor = make_executor()
        executor.add_node(rec)
        reason = None
        while reason is None:
            executor.spin_once(timeout_sec=POLL_S)
            reason = rec.poll()
        code = end_recording(rec, executor, reason)
        return code
    finally:
        if rec is not None and rec.open:
            try:
                rec.close()
            except OSError:
                rec.abort()
        with teardown_deadline("recorder", lambda: code):  # the bag is closed: bound the rest
            release_ros(executor, [rec] if rec is not None else [])
            executor = rec = None  # their destructors run here, under the deadline
            gc.collect()


if __name__ == "__main__":
    exit_process(main())
