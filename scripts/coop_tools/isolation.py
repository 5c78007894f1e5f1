"""Isolation of a run: its ROS domain free of other runs, its children dying with it, its disk.

:func:`free_domain_env` looks at the graph of the run's ``ROS_DOMAIN_ID`` before anything starts
(:func:`domain_nodes`, a short-lived rclpy context) and refuses a domain that holds nodes
(:class:`DomainBusyError`), choosing another when ``scripts/coop`` chose the domain itself.
:func:`die_with_parent` is the ``preexec_fn`` that gives every child the parent-death signal.
:func:`disk_full` tells a run that failed because its disk filled up.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from coop_tools.workspace import DOMAIN_CHOSEN, free_domain_id

__all__ = [
    "DISK_FULL_BYTES",
    "DOMAIN_LOOK_S",
    "DOMAIN_RETRIES",
    "PARENT_DEATH_SIGNAL",
    "DomainBusyError",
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


def domain_nodes(domain_id: int, *, look_s: float = DOMAIN_LOOK_S) -> list[str]:
    """Names of the ROS 2 nodes (other than this look-up's own) seen in ``domain_id`` within
    ``look_s`` seconds, with the process's discovery range (loopback only by default)."""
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
            while time.monotonic() < deadline:
                seen = [
                    n
                    for n, _ns in node.get_node_names_and_namespaces()
                    if n != own and not n.startswith(OBSERVER_PREFIXES)
                ]
                if seen:
                    break
                time.sleep(0.05)
            return sorted(set(seen))
        finally:
            node.destroy_node()  # type: ignore[no-untyped-call]
    finally:
        try_shutdown(context=ctx)


#: How often the launcher chooses again when the domain it chose itself was taken meanwhile.
DOMAIN_RETRIES = 3


def free_domain_env(env: dict[str, str], *, expected: Sequence[str] = ()) -> dict[str, str]:
    """``env`` with a domain no other run uses; DomainBusyError when the user gave the domain
    and it is taken (a domain scripts/coop chose itself is chosen again). Nodes named in
    ``expected`` (the observers a run waits for, ``--wait-for``) do not make it busy."""
    tried: list[int] = []
    while True:
        domain = int(env["ROS_DOMAIN_ID"])
        try:
            check_domain_free(domain, env, expected=expected)
            return env
        except DomainBusyError:
            tried.append(domain)
            if env.get(DOMAIN_CHOSEN) != "1" or len(tried) > DOMAIN_RETRIES:
                raise
        env = dict(env, ROS_DOMAIN_ID=str(free_domain_id(exclude=tried)))


def check_domain_free(
    domain_id: int, env: Mapping[str, str], *, expected: Sequence[str] = ()
) -> None:
    """Raise DomainBusyError naming a node already in the domain (another run, or a run whose
    launcher was killed); nothing has been started yet."""
    rng = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    old = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = rng
    try:
        nodes = [n for n in domain_nodes(domain_id) if n not in expected]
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
