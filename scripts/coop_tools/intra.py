"""Intra-process delivery between the nodes of one container, as rclcpp's intra-process comms.

In one process rclpy still sends every message through DDS: the publisher serialises it, the
middleware hands it to the participant's own readers, and each subscription deserialises it into
a new Python object (about 50 us for ``/object/state``, once per subscriber, on this 2-core
machine). A container built
with :class:`IntraProcess` does what an rclcpp component container does with
``use_intra_process_comms``:

- a message a member publishes on an *intra* topic goes to the members' subscriptions of that
  topic as the same object, through one FIFO queue that the container's loop drains between
  executor events (:meth:`IntraProcess.executor`), never from inside the publishing
  callback; the raw subscriptions (the recorder's) get it serialised once, as the bytes DDS
  would have sent (``encode``: :func:`coop_tools.cdr.encoder`, 2-4 times faster than
  rclpy's ``serialize_message``, whose result is also longer than the message for some types);
- it also goes to DDS, but only while the topic has subscribers outside the container
  (``get_subscription_count()`` above the number of the members' own subscriptions of it):
  another container of a ``--group`` run, a ``ros2 topic echo``. The count is looked at
  every :data:`OUTSIDE_CHECK_S` of wall time, not at every message (a look cost about 2 % of
  the composed loop): a subscriber that matches while the run goes gets the messages from at
  most that long after it matched, as the nodes' people-facing topics do; the subscribers
  matched before the start (the other containers of a ``--group`` run: the start waits for
  them) get every message;
- the members' DDS subscriptions of intra topics stay, so the graph looks the same from outside
  (``ros2 node info``, the start handshake's matched counts), but they drop what DDS brings them:
  they had it already.

A topic is intra when it is volatile and every publisher the run has on it is a member
(``run_publishers``: the run graph's count). Latched topics (``/run_status``, ``/run_info``,
TRANSIENT_LOCAL: late joiners get them from DDS's history) and topics with a publisher outside
the container stay on DDS as they are.

Contract (the same as rclcpp's, which hands subscribers a shared const message): a message is
not modified after it is published, nor by a subscriber.
"""

from __future__ import annotations

import inspect
import math
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["BATCH", "OUTSIDE_CHECK_S", "IntraProcess", "type_name"]

#: Deliveries made between two looks at the executor (:meth:`IntraProcess.executor`): a step
#: of the paper run is about 30 deliveries, so DDS events (statuses, signals, another host's
#: messages) wait at most a few steps.
BATCH = 256
#: How often a publisher of an intra topic looks whether someone outside the container
#: subscribes (wall s).
OUTSIDE_CHECK_S = 0.25


def _drop(_msg: Any) -> None:
    """The DDS callback of a member's subscription to an intra topic: it had the message."""


def type_name(msg_type: type) -> str:
    """``pkg/msg/Type`` of an rclpy message class."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _encoder(name: str) -> Callable[[Any], bytes]:
    """The project's CDR encoder of ``name``, else rclpy's serialisation cut to its length."""
    from coop_tools.bag import make_typestore
    from coop_tools.cdr import serialiser

    return serialiser(name, make_typestore(), kind="rclpy")


def _message_only(callback: Callable[..., Any]) -> bool:
    try:
        inspect.signature(callback).bind(object())
    except (TypeError, ValueError):
        return False
    return True


class IntraProcess:
    """The intra-process links of ``nodes`` (rclpy nodes in one process, not yet added to an
    executor: their subscriptions' callbacks are replaced here).

    Args:
        nodes: the container's members.
        run_publishers: topic -> how many publishers the whole run has on it (0 if the run
            graph does not know the topic: such a topic stays on DDS).
        encode: ``pkg/msg/Type -> (message -> the bytes DDS sends)``, for the raw
            subscriptions (default: :func:`coop_tools.cdr.encoder` of the project's typestore;
            for a type it refuses, rclpy's ``serialize_message`` cut to
            :func:`coop_tools.cdr.exact_length`).
    """

    def __init__(
        self,
        nodes: Iterable[Any],
        run_publishers: Callable[[str], int],
        encode: Callable[[str], Callable[[Any], bytes]] | None = None,
    ) -> None:
        from rclpy.qos import DurabilityPolicy
        from rclpy.serialization import deserialize_message

        self._encode = encode if encode is not None else _encoder
        self._deserialize = deserialize_message
        self._queue: deque[tuple[Callable[[Any], None], Any]] = deque()
        nodes = list(nodes)
        pubs: dict[str, list[Any]] = {}
        for node in nodes:
            for pub in node.publishers:
                pubs.setdefault(pub.topic_name, []).append(pub)
        subs: dict[str, list[Any]] = {}
        for node in nodes:
            for sub in node.subscriptions:
                subs.setdefault(sub.topic_name, []).append(sub)
        #: intra topic -> (object callbacks, raw callbacks, the members' DDS subscriptions)
        self.links: dict[
            str, tuple[list[Callable[[Any], None]], list[Callable[[Any], None]], int]
        ] = {}
        for topic, tpubs in pubs.items():
            volatile = all(p.qos_profile.durability == DurabilityPolicy.VOLATILE for p in tpubs)
            tsubs = subs.get(topic, [])
            if not volatile or len(tpubs) != run_publishers(topic) or not tsubs:
                continue
            if not all(_message_only(s.callback) for s in tsubs):
                continue  # a callback that wants the message info keeps DDS's
            plain = [s.callback for s in tsubs if not s.raw]
            raw = [s.callback for s in tsubs if s.raw]
            self.links[topic] = (plain, raw, len(tsubs))
            for s in tsubs:  # what DDS still brings (when someone else listens): taken raw
                s.callback, s.raw = _drop, True
            for pub in tpubs:
                pub.publish = self._publisher(pub, topic)

    def _publisher(self, pub: Any, topic: str) -> Callable[[Any], None]:
        from rclpy.publisher import Publisher

        plain, raw, local = self.links[topic]
        queue, msg_type, deserialize = self._queue, pub.msg_type, self._deserialize
        encode = self._encode(type_name(msg_type)) if raw else None
        outside = [-math.inf, False]  # last look (monotonic s), and whether someone listened

        def publish(msg: Any) -> None:
            if isinstance(msg, bytes):
                data, obj = msg, (deserialize(msg, msg_type) if plain else None)
            elif isinstance(msg, msg_type):
                data, obj = (encode(msg) if encode is not None else b""), msg
            else:
                raise TypeError(f"Expected {msg_type}, got {type(msg)}")
            for cb in plain:
                queue.append((cb, obj))
            for cb in raw:
                queue.append((cb, data))
            now = time.monotonic()
            if now - outside[0] > OUTSIDE_CHECK_S:
                outside[0], outside[1] = now, pub.get_subscription_count() > local
            if outside[1]:  # someone outside the process listens
                Publisher.publish(pub, msg)

        return publish

    def pending(self) -> int:
        """Deliveries queued and not yet made."""
        return len(self._queue)

    def drain(self, limit: int = BATCH) -> int:
        """Make up to ``limit`` queued deliveries (in publishing order); returns how many."""
        queue = self._queue
        n = 0
        while queue and n < limit:
            cb, msg = queue.popleft()
            cb(msg)
            n += 1
        return n

    def executor(self, executor: Any) -> _Spinner:
        """``executor`` with the queued deliveries first: its ``spin_once(timeout_sec)`` is one
        turn of a container's loop (and of the recorder's drain at the end of a run)."""
        return _Spinner(self, executor)


class _Spinner:
    def __init__(self, intra: IntraProcess, executor: Any) -> None:
        self._intra, self._executor = intra, executor

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Queued deliveries first (then a look at DDS without waiting), else the executor's
        next event within ``timeout_sec``."""
        if self._intra.pending():
            self._intra.drain()
            self._executor.spin_once(timeout_sec=0.0)
        else:
            self._executor.spin_once(timeout_sec=timeout_sec)
