"""Isolation of a run: its ROS domain free of other runs, its children dying with it, its disk.

:func:`free_domain_env` looks at the graph of the run's ``ROS_DOMAIN_ID`` before anything starts
(:func:`domain_nodes`, a short-lived rclpy context) and refuses a domain that holds nodes
(:class:`DomainBusyError`), choosing another when ``scripts/coop`` chose the domain itself.
:class:`DomainLook` does it in a thread, while the launcher checks the scenario.
:func:`die_with_parent` is the ``preexec_fn`` that gives every child the parent-death signal.
:func:`disk_full` tells a run that failed because its disk filled up.
"""

from __future__ import annotations

import os
import shutil
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from coop_tools.workspace import DOMAIN_CHOSEN, free_domain_id

__all__ = [
    "DISK_FULL_BYTES",
    "DOMAIN_LOOK_DEADLINE_S",
    "DOMAIN_LOOK_S",
    "DOMAIN_RETRIES",
    "PARENT_DEATH_SIGNAL",
    "DomainBusyError",
    "DomainLook",
    "check_domain_free",
    "die_with_parent",
    "disk_full",
    "domain_nodes",
    "free_domain_env",
]

#: Exit code of a child whose launcher died before the parent-death signal was set.
_EXIT_ORPHAN = 1


class DomainBusyError(RuntimeError):
    """Another run (or any ROS 2 node) already uses the run's ROS_DOMAIN_ID."""


#: The parent-death signal every child gets (prctl PR_SET_PDEATHSIG): SIGTERM stops a node as
#: SIGTERM to it does (the recorder drains and closes the bag), whatever killed the launcher.
PARENT_DEATH_SIGNAL = signal.SIGTERM
_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> Callable[[], None]:
    """``preexec_fn`` of every child: the kernel sends it SIGTERM when the launcher dies."""

    def set_pdeathsig() -> None:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(PARENT_DEATH_SIGNAL), 0, 0, 0)
        if os.getppid() != parent:  # the launcher died before prctl took effect
            os._exit(_EXIT_ORPHAN)

    return set_pdeathsig


#: Nodes of our own observers (live tools, other domain look-ups): they publish nothing a run
#: reads, so they do not make a domain busy (a user may start `scripts/coop echo` first).
OBSERVER_PREFIXES = ("coop_live_", "coop_domain_look_")

#: How long the launcher looks at the graph of its domain before the run starts (s).
DOMAIN_LOOK_S = 3.0


def domain_nodes(
    domain_id: int, *, look_s: float = DOMAIN_LOOK_S, cancel: threading.Event | None = None
) -> list[str]:
    """Names of the ROS 2 nodes (other than this look-up's own) seen in ``domain_id`` within
    ``look_s`` seconds, with the process's discovery range (loopback only by default).
    ``cancel`` set ends the look early (with what was seen so far)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.utilities import try_shutdown

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node(f"coop_domain_look_{os.getpid()}", context=ctx)
        try:
            deadline = time.monotonic() + look_s
            own = node.get_name()
            seen: list[str] = []
            stop = threading.Event() if cancel is None else cancel
            while time.monotonic() < deadline and not stop.is_set():
                seen = [
                    n
                    for n, _ns in node.get_node_names_and_namespaces()
                    if n != own and not n.startswith(OBSERVER_PREFIXES)
                ]
                if seen:
                    break
                stop.wait(0.05)
            return sorted(set(seen))
        finally:
            node.destroy_node()  # type: ignore[no-untyped-call]
    finally:
        try_shutdown(context=ctx)


#: How often the launcher chooses again when the domain it chose itself was taken meanwhile.
DOMAIN_RETRIES = 3


def free_domain_env(
    env: dict[str, str],
    *,
    expected: Sequence[str] = (),
    cancel: threading.Event | None = None,
) -> dict[str, str]:
    """``env`` with a domain no other run uses; DomainBusyError when the user gave the domain
    and it is taken (a domain scripts/coop chose itself is chosen again). Nodes named in
    ``expected`` (the observers a run waits for, ``--wait-for``) do not make it busy.
    ``cancel`` set ends the look early; what it returns then must not be used."""
    tried: list[int] = []
    while True:
        domain = int(env["ROS_DOMAIN_ID"])
        try:
            check_domain_free(domain, env, expected=expected, cancel=cancel)
            return env
        except DomainBusyError:
            tried.append(domain)
            if env.get(DOMAIN_CHOSEN) != "1" or len(tried) > DOMAIN_RETRIES:
                raise
        env = dict(env, ROS_DOMAIN_ID=str(free_domain_id(exclude=tried)))


def check_domain_free(
    domain_id: int,
    env: Mapping[str, str],
    *,
    expected: Sequence[str] = (),
    cancel: threading.Event | None = None,
) -> None:
    """Raise DomainBusyError naming a node already in the domain (another run, or a run whose
    launcher was killed); nothing has been started yet."""
    rng = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    old = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = rng
    try:
        nodes = [n for n in domain_nodes(domain_id, cancel=cancel) if n not in expected]
    finally:
        if old is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = old
    if nodes:
        raise DomainBusyError(
            f"another run is using ROS_DOMAIN_ID {domain_id} (node {nodes[0]}"
            + (f" and {len(nodes) - 1} more" if len(nodes) > 1 else "")
            + "); nothing was started. Give this run another domain "
            "(unset ROS_DOMAIN_ID to let scripts/coop choose a free one), or stop the other run"
        )


#: The longest a :class:`DomainLook` may take (s): every look of :func:`free_domain_env` with
#: its retries, each with an rclpy context's start and end.
DOMAIN_LOOK_DEADLINE_S = (DOMAIN_LOOK_S + 15.0) * (DOMAIN_RETRIES + 1)


class DomainLook:
    """:func:`free_domain_env` in a thread of its own, started at once.

    The look is mostly waiting for DDS discovery (:data:`DOMAIN_LOOK_S` when the domain is
    free), so the launcher checks the scenario meanwhile and takes :meth:`result` before it
    starts anything; :meth:`cancel` when it stops before that (a check failed).
    """

    def __init__(self, env: dict[str, str], *, expected: Sequence[str] = ()) -> None:
        self._cancel = threading.Event()
        self._env: dict[str, str] | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(
            target=self._look, args=(dict(env), tuple(expected)), name="coop-domain-look"
        )
        self._thread.start()

    def _look(self, env: dict[str, str], expected: tuple[str, ...]) -> None:
        try:
            self._env = free_domain_env(env, expected=expected, cancel=self._cancel)
        except BaseException as exc:  # handed to result()
            self._error = exc

    def result(self) -> dict[str, str]:
        """The run's environment with a free domain (:func:`free_domain_env`'s result).

        Raises:
            DomainBusyError: the domain the user gave is taken.
            RuntimeError: the look did not end within :data:`DOMAIN_LOOK_DEADLINE_S`, or it
                was cancelled.
        """
        self._thread.join(DOMAIN_LOOK_DEADLINE_S)
        if self._thread.is_alive():
            raise RuntimeError(
                f"the look at the ROS domain's graph did not end within "
                f"{DOMAIN_LOOK_DEADLINE_S:g} s; nothing was started"
            )
        if self._cancel.is_set():
            raise RuntimeError("the look at the ROS domain's graph was cancelled")
        if self._error is not None:
            raise self._error
        assert self._env is not None
        return self._env

    def cancel(self) -> None:
        """End the look early and wait for its thread (bounded)."""
        self._cancel.set()
        self._thread.join(DOMAIN_LOOK_DEADLINE_S)


#: A file system with less than this free is full for the run (bytes).
DISK_FULL_BYTES = 256 * 1024


def disk_full(out: Path) -> str:
    """``'12.0 kB free'`` if the file system under ``out`` is (nearly) full, else ``''``."""
    from coop_tools.preflight import format_bytes

    try:
        free = shutil.disk_usage(out).free
    except OSError:
        return ""
    return f"{format_bytes(free)} free" if free < DISK_FULL_BYTES else ""
