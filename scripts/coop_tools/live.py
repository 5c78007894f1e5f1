"""Live tools where no ros2cli exists: ``scripts/coop topics | echo | hz | plot``.

They work on any topic of the ROS graph by the type its publishers announce (ours, standard, or
any message package importable here), in the caller's ``ROS_DOMAIN_ID`` (``scripts/coop`` uses
0, the ROS default, when it is unset; a run prints its domain), loopback-only unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` widens it.

* ``topics [--wait S]``: names, types and publishing nodes.
* ``echo TOPIC [--once] [--count N] [--field PATH] [--timeout S]``: messages as YAML-like text,
  as ``ros2 topic echo`` prints them (``---`` between messages); ``--field pose.position.x`` or
  ``markers[0].ns`` prints one field.
* ``hz TOPIC [--seconds S] [--timeout S]``: message rate per wall second, and per second of sim
  time when the messages carry a header stamp.
* ``plot TOPIC FIELD... [--seconds S] [--out PNG]``: numeric fields over time (header stamp, else
  receive time), in a live matplotlib window, or into a PNG with ``--out`` or without a display.

A topic that has no publisher within ``--timeout`` (or a field its type does not have) is a
one-line error naming it, exit code 2. Ctrl-C ends ``echo`` and ``hz`` (exit 0).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from coop_tools.live_graph import (
    LiveError,
    field_paths_ok,
    get_field,
    message_class,
    message_to_text,
    stamp_s,
    wait_for_topic,
    with_node,
)

__all__ = ["EXIT_BAD_INPUT", "main"]

EXIT_BAD_INPUT = 2
DEFAULT_TIMEOUT_S = 10.0
_REPORT_PERIOD_S = 1.0
DESCRIPTIONS = {
    "topics": "List the topics of the ROS graph with their types and publishing nodes.",
    "echo": "Print a topic's messages as YAML-like text (as ros2 topic echo).",
    "hz": "Message rate of a topic, per wall second and per second of sim time.",
    "plot": "Plot numeric fields of a topic over time (a window, or a PNG with --out).",
}


def _topics(args: argparse.Namespace) -> int:
    def run(node: Any, spin: Any) -> int:
        deadline = time.monotonic() + args.wait
        while time.monotonic() < deadline:
            spin(0.1)
        names = sorted(node.get_topic_names_and_types())
        if not names:
            print(f"no topics (ROS_DOMAIN_ID={_domain()})", file=sys.stderr)
            return 1
        width = max(len(n) for n, _ in names)
        for name, types in names:
            pubs = node.get_publishers_info_by_topic(name)
            nodes = sorted({p.node_name for p in pubs})
            print(
                f"{name:<{width}}  {', '.join(types)}  publishers: {len(pubs)}"
                + (f" ({', '.join(nodes)})" if nodes else "")
            )
        return 0

    return with_node(run)


def _domain() -> str:
    import os

    return os.environ.get("ROS_DOMAIN_ID", "0")


def _echo(args: argparse.Namespace) -> int:
    count = 1 if args.once else args.count

    def run(node: Any, spin: Any) -> int:
        msgtype, qos = wait_for_topic(node, spin, args.topic, args.timeout)
        cls = message_class(msgtype)
        if args.field:
            field_paths_ok(cls, [args.field], msgtype)
        got: list[Any] = []
        node.create_subscription(cls, args.topic, got.append, qos)
        printed = 0
        deadline = time.monotonic() + args.timeout
        while count == 0 or printed < count:
            spin(0.1)
            while got and (count == 0 or printed < count):
                msg = got.pop(0)
                value = get_field(msg, args.field, msgtype) if args.field else msg
                print(message_to_text(value), flush=True)
                print("---", flush=True)
                printed += 1
            if printed == 0 and time.monotonic() > deadline:
                raise LiveError(f"no message on {args.topic} within {args.timeout:g} s")
        return 0

    return with_node(run)


def _hz(args: argparse.Namespace) -> int:
    def run(node: Any, spin: Any) -> int:
        msgtype, qos = wait_for_topic(node, spin, args.topic, args.timeout)
        cls = message_class(msgtype)
        arrivals: list[float] = []
        stamps: list[float] = []

        def on_msg(msg: Any) -> None:
            arrivals.append(time.monotonic())
            s = stamp_s(msg)
            if s is not None:
                stamps.append(s)

        node.create_subscription(cls, args.topic, on_msg, qos)
        t_end = time.monotonic() + args.seconds if args.seconds > 0 else math.inf
        next_report = time.monotonic() + _REPORT_PERIOD_S
        first_deadline = time.monotonic() + args.timeout
        while time.monotonic() < t_end:
            spin(0.05)
            if not arrivals and time.monotonic() > first_deadline:
                raise LiveError(f"no message on {args.topic} within {args.timeout:g} s")
            if time.monotonic() >= next_report and len(arrivals) >= 2:
                print(_rate_line(arrivals, stamps), flush=True)
                next_report += _REPORT_PERIOD_S
        if len(arrivals) < 2:
            raise LiveError(f"fewer than 2 messages on {args.topic} in {args.seconds:g} s")
        print(_rate_line(arrivals, stamps), flush=True)
        return 0

    return with_node(run)


def _rate_line(arrivals: list[float], stamps: list[float]) -> str:
    n = len(arrivals)
    span = arrivals[-1] - arrivals[0]
    wall = (n - 1) / span if span > 0 else math.inf
    text = f"average rate: {wall:.3f} Hz (wall), {n} messages"
    if len(stamps) >= 2 and stamps[-1] > stamps[0]:
        sim = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        text += f"; {sim:.3f} Hz of sim time (header stamps)"
    return text


def _plot(args: argparse.Namespace) -> int:
    import os

    out: Path | None = args.out
    if out is None and not os.environ.get("DISPLAY"):
        out = Path(f"plot{args.topic.replace('/', '_')}.png")
        print(f"coop plot: no display; writing {out}", file=sys.stderr)

    def run(node: Any, spin: Any) -> int:
        from coop_tools.live_plot import LivePlot

        msgtype, qos = wait_for_topic(node, spin, args.topic, args.timeout)
        cls = message_class(msgtype)
        field_paths_ok(cls, args.fields, msgtype)
        plot = LivePlot(args.topic, args.fields, msgtype, window=out is None)
        node.create_subscription(cls, args.topic, plot.add, qos)
        t_end = time.monotonic() + args.seconds
        first_deadline = time.monotonic() + args.timeout
        while time.monotonic() < t_end and plot.open():
            spin(0.05)
            plot.refresh()
            if not plot.n and time.monotonic() > first_deadline:
                raise LiveError(f"no message on {args.topic} within {args.timeout:g} s")
        if not plot.n:
            raise LiveError(f"no message on {args.topic} in {args.seconds:g} s")
        if out is not None:
            plot.save(out)
            print(f"coop plot: {out}")
        for line in plot.summary():
            print(line)
        return 0

    return with_node(run)


def _parser(tool: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=f"scripts/coop {tool}", description=DESCRIPTIONS[tool])
    if tool == "topics":
        ap.add_argument("--wait", type=float, default=2.0, help="discovery time (s)")
        return ap
    ap.add_argument("topic", help="topic name, e.g. /object/pose")
    if tool == "plot":
        ap.add_argument("fields", nargs="+", help="numeric fields, e.g. pose.position.x")
        ap.add_argument("--seconds", type=float, default=10.0, help="how long to plot (s)")
        ap.add_argument("--out", type=Path, default=None, help="write a PNG instead of a window")
    if tool == "echo":
        ap.add_argument("--once", action="store_true", help="print one message and exit")
        ap.add_argument("--count", type=int, default=0, help="exit after N messages (0: never)")
        ap.add_argument("--field", default="", help="print only this field, e.g. pose.position")
    if tool == "hz":
        ap.add_argument("--seconds", type=float, default=0.0, help="stop after S s (0: Ctrl-C)")
    ap.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        help="wait at most this long (s) for a publisher and the first message",
    )
    return ap


TOOLS = {"topics": _topics, "echo": _echo, "hz": _hz, "plot": _plot}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in TOOLS:
        print(f"coop live: expected one of {sorted(TOOLS)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    tool, rest = argv[0], argv[1:]
    try:
        args = _parser(tool).parse_args(rest)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    for name in ("timeout", "seconds", "wait"):
        value = getattr(args, name, 1.0)
        if not (value >= 0.0 and math.isfinite(value)):
            print(
                f"scripts/coop {tool}: error: --{name} must be >= 0, got {value}", file=sys.stderr
            )
            return EXIT_BAD_INPUT
    try:
        return TOOLS[tool](args)
    except LiveError as exc:
        print(f"scripts/coop {tool}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:  # the reader of stdout went away (scripts/coop echo T | head): done
        from coop_tools.workspace import stdout_gone

        stdout_gone()
        return 0


if __name__ == "__main__":
    sys.exit(main())
