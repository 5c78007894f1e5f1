"""A stall traced to its root: who waited for whom, followed to the node that stopped first.

Every lockstep node's step-deadline FAULT (and the stop of a node that a peer's FAULT ended while
it was stalled itself) says ``waited for /topic from node``. :func:`stall_root` follows those
waits from every waiting node to a node that was not waiting; :func:`stall_message` reads them
from the nodes' logs and words the answer for the launcher.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

__all__ = ["stall_message", "stall_root"]

_WAITED = re.compile(r"waited for (/\S+) from ([\w?]+(?:, [\w?]+)*)")


def stall_root(waits: Mapping[str, Sequence[str]]) -> tuple[str, list[str]] | None:
    """Follow "A waited for B" from every waiting node to a node that was not waiting itself.

    ``waits`` maps a node whose step deadline fired to the nodes it waited for. Returns the
    root (the node that stopped answering first) and the longest chain of waiting nodes that
    leads to it (nearest first), or None when every wait leads back into a cycle.
    """
    best: tuple[str, list[str]] | None = None

    def follow(node: str, chain: list[str]) -> None:
        nonlocal best
        for peer in waits.get(node, ()):
            if peer in chain:
                continue
            if peer not in waits:
                if best is None or len(chain) > len(best[1]):
                    best = (peer, list(reversed(chain)))
            else:
                follow(peer, [*chain, peer])

    for start in sorted(waits):
        follow(start, [start])
    return best


def stall_message(
    logs: Mapping[str, Path],
    exit_codes: Mapping[str, int | None],
    describe_exit: Callable[[int], str],
) -> str:
    """'' or the node that stopped answering first, from the waits the nodes' logs name.

    ``logs``: node -> its log; ``exit_codes``: node -> exit code (None while running) of the
    nodes started here (a root not among them runs elsewhere).
    """
    waits: dict[str, list[str]] = {}
    topic_of: dict[tuple[str, str], str] = {}
    for name, log in logs.items():
        try:
            text = log.read_text(errors="replace")
        except OSError:
            continue
        for line in text.splitlines():
            if "without its inputs:" in line:  # stopped by a peer while stalled itself
                own = line.rsplit("without its inputs:", 1)[1]
            elif re.match(r"coop \w+: FAULT: no ", line):  # its own step deadline
                own = line
            else:
                continue
            for topic, pubs in _WAITED.findall(own):
                for pub in pubs.split(", "):
                    waits.setdefault(name, []).append(pub)
                    topic_of[(name, pub)] = topic
    found = stall_root(waits)
    if found is None:
        return ""
    root, chain = found
    if root not in exit_codes:
        state = "not started here: its host, process or link is gone"
    elif (code := exit_codes[root]) is None:
        state = "it was still running but silent (frozen or stopped)"
    else:
        state = describe_exit(code)
    waited = "; ".join(
        f"{w} waited for {topic_of[(w, p)]} from {p}"
        for w, p in zip(chain, [root, *chain[:-1]], strict=True)
        if (w, p) in topic_of
    )
    return f"{root} stopped answering first ({state}): {waited}"
