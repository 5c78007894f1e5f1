"""The preloaded parent the launcher forks the node processes of a run from (a fork server).

Started as ``python -m MODULE``, every process of a processes run spent 1.5-2 s of CPU on the
same work before its node existed: importing rclpy, numpy, numba and the core, and numba's load
of its cached kernels. Seven processes on two cores made the start CPU-bound (about 12 s from
the first process to step 0). A :class:`Preload` server does that work once, while the launcher
checks the scenario and looks at the domain: it imports the modules it is given (the launcher
gives its node modules and the container) and
loads every kernel (:func:`coop_tools.warmup.warm_kernels`); each node process is then a fork of
it that only runs its module's ``main`` (``rclpy.init``, the node, discovery).

A forked process is what ``python -m MODULE ARGS`` would have been:

- ``sys.argv`` and ``__main__`` (:func:`runpy.run_module`), the run's environment and working
  folder, applied before its ``main`` runs (``rclpy.init`` reads ``ROS_DOMAIN_ID`` and
  ``ROS_LOG_DIR`` there; nothing the server imports reads the run's variables at import: the
  server starts from the same project environment, :func:`coop_tools.workspace.coop_environment`);
- its command line (``/proc/PID/cmdline``, ``ps``) reads ``python -m MODULE ARGS``
  (setproctitle), so tools and tests find a node by ``__node:=NAME`` as before. Its
  ``/proc/PID/environ`` is the server's (the block a process got at its start: the launcher's
  environment of the run, before ``ROS_LOG_DIR`` and ``COOP_RUN_ID`` were added), as for any
  process that changed ``os.environ``;
- its own session and process group (the launcher signals groups); stdin ``/dev/null``,
  stdout and stderr into its log;
- the parent-death signal: it ends when the server ends, and the server when the launcher does
  (:func:`coop_tools.isolation.die_with_parent` on both), so a killed launcher still stops the
  nodes and the recorder still closes the bag;
- a preloaded module's :data:`FORK_HOOK` function, if it has one, runs first in the forked
  process, while it has no thread (``rclpy.init`` starts them): the recorder's forks its bag
  writer child there (:func:`coop_tools.bag_writer.prefork`), so that needs no imports either;
- its exit status: the server reaps it and sends it to the launcher, whose :class:`Forked`
  handle answers ``pid``, ``poll()``, ``wait(timeout)`` and ``returncode`` as
  :class:`subprocess.Popen` does (a negative code: killed by that signal).

Why not :mod:`multiprocessing`'s ``forkserver``: it is one server per parent process for that
process' lifetime, started from the parent's ``os.environ`` (the launcher gives each run an
environment of its own, and the library path must be right when the server's Python starts), and
its children run a pickled function rather than a command line with its own log.

Protocol (one JSON object per line): the launcher writes ``{"argv", "env", "cwd", "log"}`` on
the server's stdin; the server answers on its stdout ``{"ready": seconds}`` once, then
``{"pid": N}`` (or ``{"error": text}``) for each request in order, and ``{"exit": N, "code": C}``
when a child ends. EOF on its stdin ends the server once its children have ended.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "READY_DEADLINE_S",
    "Forked",
    "OwnChild",
    "Preload",
    "PreloadError",
    "onto_stdio",
    "replies_to_own_fd",
    "reply_of",
]

#: How long the server may take to import and load the kernels (s). About 4 s of CPU here; a
#: kernel cache that ``scripts/coop setup`` did not fill makes numba compile them (minutes).
READY_DEADLINE_S = 300.0
#: How long the server may take to answer one fork request (s).
FORK_DEADLINE_S = 30.0
#: A module-level function a preloaded module may define: called in its forked process before
#: the module runs as ``__main__`` (the process has no thread yet).
FORK_HOOK = "preload_forked"
#: How long the server may take to end after its stdin closed, its children being gone (s).
CLOSE_DEADLINE_S = 10.0
#: How often the server looks for ended children while it waits for requests (s).
REAP_S = 0.02
#: Room for the forked processes' command lines (characters): a padding argument of the
#: server's own, whose argv strings setproctitle overwrites (a node's is about 300).
TITLE_ROOM = 8192
#: Exit code of a forked child whose start failed (its log holds the traceback).
EXIT_START_FAILED = 1


class PreloadError(RuntimeError):
    """The server did not start, or did not answer a request in time."""


# ----------------------------------------------------------------------------- the server


def _write(fd: int, obj: Mapping[str, Any]) -> None:
    os.write(fd, (json.dumps(obj) + "\n").encode())


def replies_to_own_fd() -> int:
    """In a process whose stdout is its replies' channel (this server, the bag writer child):
    give the replies a descriptor of their own, returned, and point fd 1 at stderr, so that what
    anything else prints on stdout (a library's debug output, numba's ``NUMBA_DEBUG_CACHE``
    lines) goes to the log instead of into the replies."""
    reply_fd = os.dup(1)
    os.dup2(2, 1)
    return reply_fd


def reply_of(line: bytes | bytearray, who: str) -> dict[str, Any] | None:
    """The JSON reply ``line`` of a child whose stdout carries its replies, or None for any
    other line (printed before it took its stdout over, :func:`replies_to_own_fd`): that one is
    relayed to stderr as ``WHO: LINE``, not parsed."""
    try:
        reply = json.loads(line)
    except ValueError:
        reply = None
    if isinstance(reply, dict):
        return reply
    text = line.decode(errors="replace")
    if text.strip():
        print(f"{who}: {text}", file=sys.stderr)
    return None


def onto_stdio(stdin: int, stdout: int, stderr: int, *others: int) -> None:
    """In a forked child: make ``stdin``, ``stdout``, ``stderr`` its descriptors 0, 1 and 2, and
    close them and ``others`` where they are not 0-2 (a descriptor the fork inherited may be one
    of 0-2 already: the server's request pipe is its fd 0)."""
    os.dup2(stdin, 0)
    os.dup2(stdout, 1)
    os.dup2(stderr, 2)
    for fd in {stdin, stdout, stderr, *others} - {0, 1, 2}:
        os.close(fd)


def _preload(modules: Sequence[str]) -> float:
    t0 = time.perf_counter()
    import importlib

    import setproctitle  # noqa: F401 (every child sets its title with it: fail here, not there)

    from coop_tools.bag_writer import WRITER_MODULES

    for name in (*modules, *WRITER_MODULES):
        importlib.import_module(name)
    from coop_tools.warmup import warm_kernels

    warm_kernels()
    return time.perf_counter() - t0


def _become(req: Mapping[str, Any], server_pid: int, channel: Sequence[int]) -> None:
    """In the forked child: turn into ``python -m MODULE ARGS`` and run it; never returns."""
    import runpy

    import setproctitle

    from coop_tools.isolation import die_with_parent

    os.setsid()
    die_with_parent(server_pid)()
    for fd in channel:
        os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    log = os.open(req["log"], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    onto_stdio(null, log, log)
    argv = list(req["argv"])
    # Before the environment changes: setproctitle takes the room of the original argv and
    # environment strings, and clearing os.environ first leaves it only the argv's.
    setproctitle.setproctitle(" ".join(argv))
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    module, args = argv[2], argv[3:]
    sys.argv = [argv[0], *args]  # run_module puts the module's file in sys.argv[0]
    # As with python -m, the module runs as __main__ only (its imports are loaded already).
    preloaded = sys.modules.pop(module, None)
    hook = getattr(preloaded, FORK_HOOK, None)
    if callable(hook):  # what the module does in its forked process first (no thread yet)
        hook()
    code: int = 0
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            code = exc.code or 0
        else:
            print(exc.code, file=sys.stderr)
            code = 1
    except BaseException:
        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def serve(req_fd: int, reply_fd: int, modules: Sequence[str]) -> int:
    """The server's loop (``python -m coop_tools.preload MODULE ...``): imports ``modules``,
    then forks on request; returns its exit code."""
    try:
        seconds = _preload(modules)
    except BaseException:
        _write(reply_fd, {"error": traceback.format_exc()})
        return 1
    _write(reply_fd, {"ready": round(seconds, 3)})
    me = os.getpid()
    children: set[int] = set()
    pending = b""
    open_ = True
    while open_ or children:
        readable, _, _ = select.select([req_fd] if open_ else [], [], [], REAP_S)
        if readable:
            data = os.read(req_fd, 1 << 16)
            open_ = bool(data)
            pending += data
            *lines, pending = pending.split(b"\n")
            for line in lines:
                req = json.loads(line)
                sys.stdout.flush()
                sys.stderr.flush()
                try:
                    pid = os.fork()
                except OSError as exc:
                    _write(reply_fd, {"error": f"fork failed: {exc}"})
                    continue
                if pid == 0:
                    try:
                        _become(req, me, (req_fd, reply_fd))
                    except BaseException:
                        traceback.print_exc()
                    finally:
                        os._exit(EXIT_START_FAILED)
                children.add(pid)
                _write(reply_fd, {"pid": pid})
        while children:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            children.discard(pid)
            _write(reply_fd, {"exit": pid, "code": os.waitstatus_to_exitcode(status)})
    return 0


def main() -> int:
    # Titles go into the room of the argv strings only (SPT_NOENV), which TITLE_ROOM's padding
    # argument makes large enough: the environment block stays as it is, for the tools that
    # read /proc/PID/environ (the tests find their processes by a variable there).
    os.environ["SPT_NOENV"] = "1"
    import setproctitle

    setproctitle.setproctitle(f"{sys.executable} -m coop_tools.preload")
    reply_fd = replies_to_own_fd()  # what an imported module prints goes to the server's log
    modules = [a for a in sys.argv[1:] if a.strip()]  # the last argument is TITLE_ROOM's padding
    return serve(0, reply_fd, modules)


# ----------------------------------------------------------------------------- the launcher's end


class _Process:
    """The part of :class:`subprocess.Popen`'s interface the launcher and the recorder use on a
    forked process: ``pid``, ``args``, ``returncode``, ``poll``, ``wait``, ``send_signal``,
    ``kill``. Subclasses say how its exit status is learnt (:meth:`poll`)."""

    def __init__(self, pid: int, args: Sequence[str]) -> None:
        self.pid = pid
        self.args = list(args)
        self.returncode: int | None = None

    def poll(self) -> int | None:
        raise NotImplementedError

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            time.sleep(REAP_S)
        assert self.returncode is not None
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class Forked(_Process):
    """The launcher's handle on a process the server forked: the server reaps it and sends its
    exit status (:meth:`Preload.collect`)."""

    def __init__(self, server: Preload, pid: int, args: Sequence[str]) -> None:
        super().__init__(pid, args)
        self.server = server

    def poll(self) -> int | None:
        if self.returncode is None:
            self.server.collect()
        return self.returncode


class OwnChild(_Process):
    """A handle on a child this process forked itself (``os.fork``; it reaps it)."""

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid == self.pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode


class Preload:
    """A running server (:meth:`start`), and the processes forked from it (:meth:`spawn`).

    Raises :class:`PreloadError` when the server does not get ready, dies, or does not answer in
    time; the launcher then starts its processes the plain way and says why.
    """

    def __init__(self, proc: subprocess.Popen[bytes], stderr: Any, modules: Sequence[str]) -> None:
        self.proc = proc
        #: what the server imports before it forks
        self.modules = tuple(modules)
        self._stderr = stderr
        assert proc.stdout is not None and proc.stdin is not None
        self._out = proc.stdout.fileno()
        os.set_blocking(self._out, False)
        self._pending = b""
        self._replies: list[dict[str, Any]] = []
        self._children: dict[int, Forked] = {}
        self._exits: dict[int, int] = {}
        self._eof = False
        self.ready_s: float | None = None

    @classmethod
    def start(
        cls, python: str, env: Mapping[str, str], cwd: Path, modules: Sequence[str]
    ) -> Preload:
        """Start a server that imports ``modules`` (and the bag writer's) and loads the kernels;
        it does so while the caller goes on (:meth:`spawn` waits for it)."""
        from coop_tools.isolation import die_with_parent

        err = tempfile.TemporaryFile()
        proc = subprocess.Popen(
            [python, "-m", "coop_tools.preload", *modules, " " * TITLE_ROOM],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=err,
            env=dict(env),
            cwd=cwd,
            start_new_session=True,
            preexec_fn=die_with_parent(os.getpid()),
        )
        return cls(proc, err, modules)

    def serves(self, argv: Sequence[str]) -> bool:
        """Whether ``argv`` is ``PYTHON -m MODULE ...`` of a module the server preloads."""
        return len(argv) >= 3 and argv[1] == "-m" and argv[2] in self.modules

    def _why_dead(self) -> str:
        code = self.proc.poll()
        self._stderr.seek(0)
        tail = self._stderr.read().decode(errors="replace").strip().splitlines()[-5:]
        said = "; ".join(tail) or "nothing on its stderr"
        return f"exit {code}: {said}" if code is not None else said

    def collect(self, wait_s: float = 0.0) -> None:
        """Read what the server sent (waiting at most ``wait_s`` for something)."""
        if self._eof:
            return
        if wait_s > 0:
            select.select([self._out], [], [], wait_s)
        while True:
            try:
                data = os.read(self._out, 1 << 16)
            except BlockingIOError:
                break
            if not data:
                self._eof = True
                self._lost()
                break
            self._pending += data
        *lines, self._pending = self._pending.split(b"\n")
        for line in lines:
            msg = reply_of(line, "coop run: preload server")
            if msg is None:
                continue
            if "exit" in msg:
                self._ended(int(msg["exit"]), int(msg["code"]))
            else:
                self._replies.append(msg)

    def _ended(self, pid: int, code: int) -> None:
        ch = self._children.get(pid)
        if ch is None:
            self._exits[pid] = code  # before its handle exists (the pid reply is still queued)
        else:
            ch.returncode = code

    def _lost(self) -> None:
        """The server is gone: its children got the parent-death signal and nobody can reap
        them for us. A child that is gone ended by that signal (its real status is lost)."""
        from coop_tools.isolation import PARENT_DEATH_SIGNAL

        deadline = time.monotonic() + CLOSE_DEADLINE_S
        for ch in self._children.values():
            while ch.returncode is None and time.monotonic() < deadline:
                try:
                    os.kill(ch.pid, 0)
                except ProcessLookupError:
                    ch.returncode = -int(PARENT_DEATH_SIGNAL)
                    break
                time.sleep(REAP_S)

    def _reply(self, deadline: float, what: str) -> dict[str, Any]:
        while not self._replies:
            if self._eof:
                raise PreloadError(f"the preload server died {what}: {self._why_dead()}")
            if time.monotonic() > deadline:
                raise PreloadError(f"the preload server did not answer {what} in time")
            self.collect(wait_s=0.1)
        msg = self._replies.pop(0)
        if "error" in msg:
            raise PreloadError(f"the preload server failed {what}: {msg['error'].strip()}")
        return msg

    def wait_ready(self, deadline_s: float = READY_DEADLINE_S) -> float:
        """Wait until the server has imported everything; returns the seconds it took."""
        if self.ready_s is None:
            msg = self._reply(time.monotonic() + deadline_s, "while it preloaded")
            self.ready_s = float(msg["ready"])
        return self.ready_s

    def spawn(self, argv: Sequence[str], *, env: Mapping[str, str], cwd: Path, log: Path) -> Forked:
        """Fork ``argv`` (``PYTHON -m MODULE ARGS``) from the server. A module the server did
        not preload (see :meth:`serves`) is imported in the child, as ``python -m`` would."""
        if len(argv) < 3 or argv[1] != "-m":
            raise ValueError(f"not a PYTHON -m MODULE command line: {list(argv)}")
        self.wait_ready()
        req = {"argv": list(argv), "env": dict(env), "cwd": str(cwd), "log": str(log)}
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write((json.dumps(req) + "\n").encode())
            self.proc.stdin.flush()
        except BrokenPipeError:
            raise PreloadError(f"the preload server died: {self._why_dead()}") from None
        pid = int(self._reply(time.monotonic() + FORK_DEADLINE_S, "a fork")["pid"])
        ch = Forked(self, pid, argv)
        self._children[pid] = ch
        if pid in self._exits:
            ch.returncode = self._exits.pop(pid)
        return ch

    def close(self) -> None:
        """End the server: its stdin closes; it ends once its children have (the launcher
        stops them first); killed after :data:`CLOSE_DEADLINE_S`. One that forked nothing (a
        refused run) is killed at once: it may still be importing, and has nothing to lose."""
        if not self._children and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            try:
                self.proc.stdin.close()
            except BrokenPipeError:
                pass
        try:
            self.proc.wait(timeout=CLOSE_DEADLINE_S)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=CLOSE_DEADLINE_S)
        self.collect()
        assert self.proc.stdout is not None
        self.proc.stdout.close()
        self._stderr.close()


if __name__ == "__main__":
    sys.exit(main())
