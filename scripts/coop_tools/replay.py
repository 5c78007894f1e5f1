"""``scripts/coop replay BAG [--rate X]``: republish a bag's messages on their topics.

The role ``ros2 bag play`` plays on a full ROS install: every recorded topic is published again
with its recorded type, bytes untouched (no deserialisation), in record order, including
``/clock``, so live tools (and nodes run with ``use_sim_time``) can subscribe. Pacing follows the
record timestamps (sim time) scaled by ``--rate`` (1 = real time, 0 = as fast as possible).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader, ReaderError

__all__ = ["main", "message_class", "replay"]

DISCOVERY_TIMEOUT_S = 10.0


class ReplayError(ValueError):
    """The bag cannot be replayed (missing, unreadable, unknown message type)."""


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Type``."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise ReplayError(f"message type {msgtype!r} is not available here: {exc}") from None


#: What rosbags raises on a bag that is cut short, empty or not a bag at all.
_UNREADABLE = (ReaderError, OSError, KeyError, TypeError, ValueError, EOFError, IndexError)


def _unreadable(bag: Path, exc: BaseException) -> ReplayError:
    return ReplayError(
        f"{bag}: not a readable bag ({type(exc).__name__}: {exc}); a bag whose recorder was "
        f"killed is rewritten as a complete one by scripts/coop recover {bag}"
    )


def _open(bag: Path) -> Any:
    """An open rosbags Reader, or ReplayError naming the bag and suggesting recover."""
    if not bag.is_dir() and bag.suffix not in (".mcap", ".db3"):
        raise ReplayError(f"{bag}: not a rosbag2 folder")
    try:
        reader = Reader(bag if bag.is_dir() else bag.parent)
        reader.open()
    except _UNREADABLE as exc:
        raise _unreadable(bag, exc) from None
    return reader


def _messages(reader: Any, bag: Path, conns: list[Any]) -> Any:
    try:
        yield from reader.messages(connections=conns)
    except _UNREADABLE as exc:
        raise _unreadable(bag, exc) from None


def replay(
    bag: Path,
    *,
    rate: float = 1.0,
    wait_for_subscribers: int = 0,
    discovery_timeout_s: float = DISCOVERY_TIMEOUT_S,
    topics: list[str] | None = None,
) -> int:
    """Publish every message of ``bag``; returns how many were published."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import try_shutdown

    reader = _open(bag)
    qos = QoSProfile(  # type: ignore[no-untyped-call]
        depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
    )
    rclpy.init()
    published = 0
    try:
        node = rclpy.create_node("coop_replay")
        try:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            pubs = {
                c.id: node.create_publisher(message_class(c.msgtype), c.topic, qos) for c in conns
            }
            if wait_for_subscribers:
                deadline = time.monotonic() + discovery_timeout_s
                while time.monotonic() < deadline:
                    if all(p.get_subscription_count() >= 1 for p in pubs.values()) or (
                        sum(p.get_subscription_count() > 0 for p in pubs.values())
                        >= wait_for_subscribers
                    ):
                        break
                    rclpy.spin_once(node, timeout_sec=0.05)
                else:
                    raise ReplayError(
                        f"fewer than {wait_for_subscribers} subscribed topic(s) within "
                        f"{discovery_timeout_s:.0f} s"
                    )
            t_bag0: int | None = None
            t_wall0 = time.monotonic()
            for conn, stamp, raw in _messages(reader, bag, conns):
                if t_bag0 is None:
                    t_bag0 = stamp
                if rate > 0:
                    due = t_wall0 + (stamp - t_bag0) * 1e-9 / rate
                    lag = due - time.monotonic()
                    if lag > 0:
                        time.sleep(min(lag, 1.0))
                pubs[conn.id].publish(bytes(raw))
                published += 1
            # Let reliable delivery finish before the publishers go away (bounded).
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
        finally:
            reader.close()
        node.destroy_node()  # type: ignore[no-untyped-call]
    finally:
        try_shutdown()
    return published


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/coop replay", description=__doc__.split("\n")[0])
    ap.add_argument("bag", type=Path)
    ap.add_argument("--rate", type=float, default=1.0, help="x real time; 0 = as fast as possible")
    ap.add_argument("--topics", default="", help="comma-separated subset (default: all)")
    ap.add_argument(
        "--wait-for-subscribers",
        type=int,
        default=0,
        help="wait (up to 10 s) until this many topics have a subscriber",
    )
    args = ap.parse_args(argv)
    if args.rate < 0:
        print(f"coop replay: error: --rate {args.rate} must be >= 0", file=sys.stderr)
        return 2
    if not args.bag.exists():
        print(f"coop replay: error: {args.bag} does not exist", file=sys.stderr)
        return 2
    topics = [t for t in args.topics.split(",") if t] or None
    try:
        n = replay(
            args.bag, rate=args.rate, wait_for_subscribers=args.wait_for_subscribers, topics=topics
        )
    except ReplayError as exc:
        print(f"coop replay: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print(f"coop replay: published {n} messages from {args.bag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
