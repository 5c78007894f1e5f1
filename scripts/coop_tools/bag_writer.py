"""The recorder's bag work in a process of its own: ``python -m coop_tools.bag_writer``.

The recorder node (:mod:`coop_tools.recorder`) receives every step-tagged message as the CDR
bytes DDS (or a container's intra-process delivery) brought; what it costs to keep them (the
bag's writes and chunk compression, the people-facing topics of
:class:`coop_tools.derived.DerivedTopics` and the 3D scene of
:class:`coop_tools.scene_stream.SceneStream`) is done here, in a child process on the other core,
as rosbag2's recorder writes in a thread of its own. The recorder hands each message on through
a pipe with :class:`WriterProcess` and never waits for the bag; only when the pipe is full (the
writer fell about a megabyte behind) does a hand-over wait, so nothing is dropped.

Protocol. The child's stdin takes one JSON line (:class:`BagSpec`), then frames of
``<kind u8, topic index u16, stamp_ns i64, length u32>`` and ``length`` bytes: ``MESSAGE``
(index into :func:`bag_topics`, the record's time, the CDR bytes), ``FLUSH`` (write the
people-facing topics of the complete steps and put everything on disk), ``CLOSE`` (the same,
then the bag's index and metadata), ``ABORT`` (close without index: what reached the disk stays
recoverable by ``scripts/coop recover``). Its stdout gives JSON lines: ``{"ready": ...}`` once
the bag is open, ``{"error": ..., "steps": n}`` when a write failed (then it aborts and exits
1), ``{"closed": messages}`` at the end. End of input without ``CLOSE`` closes the bag as
``CLOSE`` would (the recorder's own exit paths always say which). Its stdout carries the replies
alone: the child points what else would print there at its stderr, which the recorder relays
into its log, and a line that is not a reply is relayed too, not parsed. The child gets SIGKILL when
the recorder dies (``PR_SET_PDEATHSIG``): a recorder killed outright leaves what was flushed,
recoverable, as before; it ignores SIGINT and SIGTERM, which the recorder handles for both.
"""

from __future__ import annotations

import ctypes
import json
import os
import select
import signal
import struct
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any

from coop_tools.preload import OwnChild, onto_stdio, replies_to_own_fd, reply_of

__all__ = [
    "ABORT",
    "CLOSE",
    "FLUSH",
    "MESSAGE",
    "BagSpec",
    "MadeTopics",
    "WriterError",
    "WriterProcess",
    "bag_topics",
    "flush_storage",
    "main",
    "prefork",
]

#: What the child imports to write a bag and make the people-facing topics and the scene
#: (:mod:`coop_tools.preload` imports them before it forks).
WRITER_MODULES = (
    "coop_stewart_sim.build",
    "coop_stewart_sim.scenario",
    "coop_stewart_sim.topics",
    "coop_tools.bag",
    "coop_tools.derived",
    "coop_tools.scene_stream",
    "coop_tools.sim",
)

MESSAGE, FLUSH, CLOSE, ABORT = 0, 1, 2, 3
_HEAD = struct.Struct("<BHqI")
#: The recorder sends what it has gathered once it is this big (and at every poll).
SEND_BYTES = 1 << 16
#: The pipe's capacity asked for (Linux ``F_SETPIPE_SZ``; at most ``/proc/sys/fs/pipe-max-size``).
PIPE_BYTES = 1 << 20
_F_SETPIPE_SZ = 1031
#: Longest wait for the child to open the bag, and to close it (s).
READY_TIMEOUT_S = 60.0
CLOSE_TIMEOUT_S = 60.0
#: Longest wait for the child to abandon the bag (close it without index) before it is killed.
ABORT_TIMEOUT_S = 10.0
_PR_SET_PDEATHSIG = 1


class WriterError(OSError):
    """The bag writer process failed (a write, the bag's opening, or the process itself)."""


@dataclass(frozen=True)
class BagSpec:
    """What the child needs to open the bag: the recorder's parameters."""

    bag_path: str
    storage: str
    scenario_file: str
    duration_s: float
    law: str
    run_id: str
    parent_pid: int


def bag_topics(platforms: list[str] | tuple[str, ...]) -> list[str]:
    """The recorder's bag topics in frame-index order (``/run_info`` and ``run_topics``)."""
    from coop_stewart_sim import topics as tp
    from coop_tools import bag

    return [bag.RUN_INFO, *tp.run_topics(list(platforms))]


def run_info_of(spec: BagSpec, scn: Any) -> Any:
    """The run's :class:`~coop_tools.series.RunInfo` (mode ``ros``); ``scn``: its scenario
    (``load_run_scenario(spec.scenario_file, spec.duration_s)``)."""
    from coop_stewart_sim.scenario import resolve_scenario_path

    from coop_tools.sim import run_info

    law = spec.law or scn.control.law
    yaml_text = resolve_scenario_path(spec.scenario_file).read_text()
    info = run_info(scn, law, "ros", scn.steps, scenario_yaml=yaml_text)
    info.extra["run_id"] = spec.run_id
    return info


def flush_storage(writer: Any) -> None:
    """Put everything written so far on disk (rosbags has no public flush)."""
    storage: Any = writer.storage
    if storage is None:
        return
    if hasattr(storage, "close_chunk"):  # mcap: write the pending chunk and its index
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
    elif hasattr(storage, "conn"):  # sqlite3: commit the open transaction
        storage.conn.commit()


# ------------------------------------------------------------------------------ the recorder's end
#: A child started ahead (:func:`prefork`) with this end of its stdin, stdout
#: and stderr; the next :class:`WriterProcess` adopts it.
_Started = tuple["subprocess.Popen[bytes] | OwnChild", IO[bytes], IO[bytes], IO[bytes]]
_AHEAD: _Started | None = None
#: The child's command line (``python -m``; a forked one takes it as its title).
WRITER_ARGV = (sys.executable, "-m", "coop_tools.bag_writer")


def _start() -> _Started:
    """``python -m coop_tools.bag_writer`` with pipes on its stdin, stdout and stderr."""
    here = str(Path(__file__).resolve().parents[1])  # scripts/, where coop_tools is
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (here, env.get("PYTHONPATH", "")) if p)
    proc = subprocess.Popen(
        list(WRITER_ARGV),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        bufsize=0,
        close_fds=True,
        env=env,
    )
    assert proc.stdin is not None and proc.stdout is not None and proc.stderr is not None
    return proc, proc.stdin, proc.stdout, proc.stderr


def prefork() -> None:
    """Fork the bag writer child now, for the next :class:`WriterProcess` to adopt.

    The preload server's recorder process (:mod:`coop_tools.preload`) calls it before
    ``rclpy.init`` starts threads: the child then has the writer's modules loaded
    (:data:`WRITER_MODULES`) instead of importing them again (about 2 s of CPU). It is what
    ``python -m coop_tools.bag_writer`` would be: the same ``main``, command line and pipes; it
    waits for its :class:`BagSpec` and ends at EOF when no recorder adopts it.
    """
    global _AHEAD
    r_in, w_in = os.pipe()
    r_out, w_out = os.pipe()
    r_err, w_err = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            onto_stdio(r_in, w_out, w_err, w_in, r_out, r_err)
            import setproctitle

            setproctitle.setproctitle(" ".join(WRITER_ARGV))
            code = main()
        except BaseException:
            import traceback

            traceback.print_exc()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    for fd in (r_in, w_out, w_err):
        os.close(fd)
    _AHEAD = (
        OwnChild(pid, WRITER_ARGV),
        os.fdopen(w_in, "wb", buffering=0),
        os.fdopen(r_out, "rb", buffering=0),
        os.fdopen(r_err, "rb", buffering=0),
    )


class WriterProcess:
    """The recorder's handle on its bag writer child (see the module docstring).

    :meth:`put` gathers frames and sends them once :data:`SEND_BYTES` are gathered; :meth:`send`
    sends what is gathered (the recorder calls it at every poll). A failed write or a dead child
    is reported by :meth:`failure` (None while all is well).
    """

    def __init__(self, spec: BagSpec) -> None:
        self.spec = spec
        global _AHEAD
        started, _AHEAD = _AHEAD, None  # one forked ahead (prefork), else a new one
        self.proc: subprocess.Popen[bytes] | OwnChild
        self.proc, self._in, self._out, self._err = started or _start()
        self._fd_in, self._fd_out = self._in.fileno(), self._out.fileno()
        # What the child prints (a warning, a traceback) goes through this process's
        # sys.stderr, line by line (_relay): into the recorder's log in either deployment (a
        # container routes its members' lines by their "coop NAME:" prefix).
        self._fd_err = self._err.fileno()
        os.set_blocking(self._fd_err, False)
        self._err_part = bytearray()
        try:
            import fcntl

            fcntl.fcntl(self._fd_in, _F_SETPIPE_SZ, PIPE_BYTES)
        except OSError:
            pass  # the default capacity: the hand-over waits sooner, nothing else changes
        os.set_blocking(self._fd_out, False)
        self._buf = bytearray()
        self._replies = bytearray()
        self._failure: str | None = None
        self.steps_written = 0
        self.closed = False
        #: the child has opened the bag (its "ready" reply came); its topics, in index order
        self.ready = False
        self.topics: list[str] = []
        #: the messages the closed bag holds (the child's "closed" reply), -1 before it came
        self.total = -1
        self._pack = _HEAD.pack
        self._raw_send(json.dumps(asdict(spec)).encode() + b"\n")

    # -------------------------------------------------------------------- sending
    def put(self, index: int, stamp_ns: int, data: bytes | memoryview) -> None:
        buf = self._buf
        buf += self._pack(MESSAGE, index, stamp_ns, len(data))
        buf += data
        if len(buf) >= SEND_BYTES:
            self.send()

    def send(self) -> None:
        """Hand what is gathered to the child (waits only while the pipe is full)."""
        if self._buf and self._failure is None:
            data, self._buf = self._buf, bytearray()
            self._raw_send(data)

    def command(self, kind: int) -> None:
        self._buf += self._pack(kind, 0, 0, 0)
        self.send()

    def _raw_send(self, data: bytes | bytearray) -> None:
        view = memoryview(data)
        try:
            while view:
                n = os.write(self._fd_in, view)
                view = view[n:]
        except BrokenPipeError:
            self._read_replies(wait_s=2.0)  # the child's last words, if it said them
            if self._failure is None:
                self._failure = self._exit_reason()

    # -------------------------------------------------------------------- replies
    def _relay(self, *, final: bool = False) -> None:
        """The child's stderr so far to sys.stderr, each line as ``coop recorder: ...`` (its
        own lines say so already); ``final``: the rest too, once it exited."""
        while True:
            try:
                chunk = os.read(self._fd_err, 1 << 16)
            except (BlockingIOError, OSError):
                break
            if not chunk:
                break
            self._err_part += chunk
        *lines, rest = bytes(self._err_part).split(b"\n")
        if final and rest:
            lines, rest = [*lines, rest], b""
        self._err_part = bytearray(rest)
        for raw in lines:
            line = raw.decode(errors="replace")
            if line.strip():
                own = line.startswith("coop recorder:")
                print(line if own else f"coop recorder: bag writer: {line}", file=sys.stderr)
        if lines:
            sys.stderr.flush()

    def _read_replies(self, wait_s: float = 0.0) -> list[dict[str, Any]]:
        self._relay()
        deadline = time.monotonic() + wait_s
        out: list[dict[str, Any]] = []
        while True:
            try:
                chunk = os.read(self._fd_out, 1 << 16)
            except BlockingIOError:
                chunk = None
            if chunk:
                self._replies += chunk
            while b"\n" in self._replies:
                line, _, rest = self._replies.partition(b"\n")
                self._replies = bytearray(rest)
                reply = reply_of(line, "coop recorder: bag writer")
                if reply is None:
                    continue
                if "ready" in reply:
                    self.topics = list(reply["ready"])
                    self.ready = True
                if "closed" in reply:
                    self.total = int(reply["closed"])
                if "error" in reply:
                    self.steps_written = int(reply.get("steps", 0))
                    self._failure = self._failure or str(reply["error"])
                out.append(reply)
            left = deadline - time.monotonic()
            if chunk == b"" or left <= 0 or out:
                return out
            select.select([self._fd_out], [], [], left)

    def _exit_reason(self) -> str:
        try:
            code = self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            return "the bag writer process stopped taking messages"
        self._relay(final=True)  # its last words (a traceback) before the reason
        if code < 0:
            return f"the bag writer process died: killed by {signal.Signals(-code).name}"
        return f"the bag writer process exited with code {code}"

    def failure(self) -> str | None:
        """Why the bag cannot be written any more (a write failed, the child died), or None."""
        if self._failure is None and not self.closed:
            self._read_replies()
            if self._failure is None and self.proc.poll() is not None:
                self._read_replies()
                self._failure = self._failure or self._exit_reason()
        return self._failure

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> None:
        """Until the child has opened the bag.

        Raises:
            WriterError: it could not (its reason), or not within ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self._read_replies(wait_s=min(0.5, deadline - time.monotonic()))
            if self.ready:
                return
            if self._failure is not None or self.proc.poll() is not None:
                self._read_replies()
                self.kill()
                raise WriterError(self._failure or self._exit_reason())
        self.kill()
        raise WriterError(f"the bag writer process did not open the bag within {timeout_s:g} s")

    def finish(self, kind: int = CLOSE, timeout_s: float = CLOSE_TIMEOUT_S) -> int:
        """Send ``kind`` (CLOSE or ABORT), end the input, wait for the child; returns the
        messages the bag holds (CLOSE).

        Raises:
            WriterError: the bag could not be closed (the reason), or not within ``timeout_s``.
        """
        if self.closed:
            return 0
        self.closed = True
        if self._failure is None:
            self.command(kind)
        try:
            self._in.close()
        except BrokenPipeError:
            pass
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self._read_replies(wait_s=min(0.5, deadline - time.monotonic()))
            if self.proc.poll() is not None:
                while self._read_replies():  # what it said before it exited, to the end
                    pass
                self._relay(final=True)
                break
        else:
            self.kill()
            raise WriterError(
                f"the bag writer process did not close the bag within {timeout_s:g} s"
            )
        self._out.close()
        self._err.close()
        if self._failure is not None:
            raise WriterError(self._failure)
        if kind == CLOSE and (self.total < 0 or self.proc.returncode != 0):
            raise WriterError(self._exit_reason())
        return max(self.total, 0)

    def kill(self) -> None:
        self.closed = True
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=5.0)


# ------------------------------------------------------------------------------ the child
class MadeTopics:
    """What the recorder makes from the step-tagged messages, in the order it writes it: the 3D
    scene (:class:`coop_tools.scene_stream.SceneStream`: ``/tf_static``, ``/scene``, ``/tf``) and
    the people-facing topics (:class:`coop_tools.derived.DerivedTopics`, a block of steps at a
    time). The bag writer child feeds it every message it writes; ``scripts/coop recover``
    feeds it what a killed recorder left, to make again what did not reach the disk.

    A recorded message the people-facing topics cannot serve (:class:`~coop_tools.derived.\
DerivedError`) ends them: :attr:`stopped` then says at which step and why, and the scene and
    the step-tagged topics go on.
    """

    def __init__(self, info: Any, store: Any, scn: Any, *, first_derived_step: int = 0) -> None:
        """``first_derived_step``: the first step of the people-facing topics to make (see
        :class:`~coop_tools.derived.DerivedTopics`); the scene is always made from the start
        (its trail holds the positions of earlier scene steps)."""
        from coop_stewart_sim import build
        from coop_tools import derived, scene_stream
        from coop_tools.sim import true_theta_steps

        self.scene = scene_stream.SceneStream(info, store)
        self.derived: Any = derived.DerivedTopics(
            info, store, grasped=build.grasped_platforms(scn),
            length_scale_m=scn.control.weighted_pinv_length_m, theta_true=true_theta_steps(scn),
            first_step=first_derived_step,
        )  # fmt: skip
        self._derived_mod = derived
        self.stopped: str | None = None

    def feed(self, topic: str, data: bytes) -> list[tuple[str, int, bytes]]:
        """``(topic, stamp_ns, serialized)`` this message completes (scene, then a block of
        people-facing steps once :data:`~coop_tools.derived.BLOCK_STEPS` are waiting)."""
        out = self.scene.feed(topic, data)
        if self.derived is not None:
            self.derived.feed(topic, data)
            if self.derived.waiting() >= self._derived_mod.BLOCK_STEPS:
                out = [*out, *self.take()]
        return out

    def take(self) -> list[tuple[str, int, bytes]]:
        """The people-facing messages of every complete step not yet taken (at a flush and at
        the end); what a block gave before a :class:`DerivedError` is kept."""
        out: list[tuple[str, int, bytes]] = []
        if self.derived is None:
            return out
        try:
            out.extend(self.derived.take(force=True))
        except self._derived_mod.DerivedError as exc:
            self.stopped = (
                f"the people-facing topics stop at step {self.derived.steps_taken}: {exc}"
            )
            self.derived = None
        return out


class _Bag:
    """The open bag and what writes into it (the child's state)."""

    def __init__(self, spec: BagSpec) -> None:
        from coop_stewart_sim.scenario import load_run_scenario

        from coop_stewart_sim import topics as tp
        from coop_tools import bag

        scn = load_run_scenario(spec.scenario_file, spec.duration_s)
        info = run_info_of(spec, scn)
        store = bag.make_typestore()
        self.topics = bag_topics(info.platforms)
        self.writer = bag.open_writer(Path(spec.bag_path), spec.storage)
        self.conns = bag.open_run_bag(self.writer, store, info, with_scene=True)
        self.by_index = [self.conns[t] for t in self.topics]
        self.per_step = [
            i
            for i, t in enumerate(self.topics)
            if t not in (bag.RUN_INFO, tp.DIAGNOSTICS, tp.RUN_STATUS)
        ]
        self.counts = [0] * len(self.topics)
        self.put = bag.message_writer(self.writer)
        self.made = MadeTopics(info, store, scn)
        self._said_stop = False

    def steps(self) -> int:
        return min((self.counts[i] for i in self.per_step), default=0)

    def message(self, index: int, stamp_ns: int, data: bytes) -> None:
        conn = self.by_index[index]
        self.put(conn, stamp_ns, data)
        self.counts[index] += 1
        self._write(self.made.feed(conn.topic, data))

    def _write(self, made: list[tuple[str, int, bytes]]) -> None:
        for topic, stamp_ns, raw in made:
            self.put(self.conns[topic], stamp_ns, raw)
        if self.made.stopped and not self._said_stop:  # the bag keeps the step-tagged topics
            print(f"coop recorder: {self.made.stopped}", file=sys.stderr, flush=True)
            self._said_stop = True

    def flush(self) -> None:
        self._write(self.made.take())
        flush_storage(self.writer)

    def close(self) -> int:
        self._write(self.made.take())
        self.writer.close()
        return sum(self.writer.counts.values())

    def abort(self) -> None:
        try:
            self.writer.abort()
        except OSError:
            pass


def _serve(fd: int, spec: BagSpec, out_fd: int = 1) -> int:
    """Open the bag of ``spec``, write what the frames on ``fd`` say, reply on ``out_fd``;
    returns the exit code (1 when the bag could not be opened or written)."""
    from coop_tools.outdir import describe_os_error

    def _reply(obj: dict[str, Any]) -> None:
        os.write(out_fd, json.dumps(obj).encode() + b"\n")

    try:
        bagw = _Bag(spec)
    except Exception as exc:  # rosbags' WriterError is neither OSError nor ValueError
        reason = describe_os_error(exc) if isinstance(exc, OSError) else str(exc)
        _reply({"error": f"cannot open the bag {spec.bag_path}: {reason}", "steps": 0})
        return 1
    _reply({"ready": bagw.topics})
    buf = bytearray()
    unpack, head = _HEAD.unpack_from, _HEAD.size
    kind = MESSAGE
    try:
        while True:
            chunk = os.read(fd, PIPE_BYTES)
            if not chunk:
                break  # the input ended without CLOSE: close the bag as CLOSE would
            buf += chunk
            pos, end = 0, len(buf)
            with memoryview(buf) as view:  # one copy of each message, not two
                while end - pos >= head:
                    kind, index, stamp, n = unpack(view, pos)
                    if end - pos - head < n:
                        break
                    start = pos + head
                    pos = start + n
                    if kind == MESSAGE:
                        bagw.message(index, stamp, bytes(view[start:pos]))
                    elif kind == FLUSH:
                        bagw.flush()
                    else:
                        break
            del buf[:pos]
            if kind in (CLOSE, ABORT):
                break
        if kind == ABORT:
            bagw.abort()
            _reply({"closed": 0})
            return 0
        _reply({"closed": bagw.close()})
        return 0
    except OSError as exc:  # disk full: keep what is on disk, say so
        bagw.abort()
        _reply({"error": describe_os_error(exc), "steps": bagw.steps()})
        return 1
    except Exception as exc:  # a message it cannot handle: the same, and the traceback
        import traceback

        traceback.print_exc()
        bagw.abort()
        why = f"the bag writer failed: {type(exc).__name__}: {exc}"
        _reply({"error": why, "steps": bagw.steps()})
        return 1


def main() -> int:
    reply_fd = replies_to_own_fd()  # stderr: the recorder relays it into its log
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the recorder handles the signals for both
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    line = bytearray()
    while not line.endswith(b"\n"):
        c = os.read(0, 1)
        if not c:
            return 1
        line += c
    spec = BagSpec(**json.loads(line))
    try:  # die with the recorder (a SIGKILL of it kills this too, as one process before)
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != spec.parent_pid:
        return 1  # the recorder is gone already
    return _serve(0, spec, reply_fd)


if __name__ == "__main__":
    sys.exit(main())
