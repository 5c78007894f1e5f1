"""Graph, type and field helpers of the live tools (:mod:`coop_tools.live`).

A topic's type is the one its publishers announce (``get_topic_names_and_types``); its class is
imported from ``<pkg>.msg``; the subscription's QoS follows the publishers' (reliable unless one
is best effort, transient local when all are, as for ``/tf_static`` and ``/run_status``). Fields
are dotted paths with optional indices: ``pose.position.x``, ``markers[0].ns``, ``effort.2``.
"""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "LiveError",
    "field_paths_ok",
    "get_field",
    "message_class",
    "message_to_text",
    "stamp_s",
    "wait_for_topic",
    "with_node",
]

_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]|(\d+)")
_INDENT = "  "


class LiveError(ValueError):
    """A topic without publisher, a type that cannot be imported, a field the type lacks."""


Spin = Callable[[float], None]


def with_node(run: Callable[[Any, Spin], int]) -> int:
    """Run ``run(node, spin)`` with an rclpy node of its own context; shut down in every path."""
    import os

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.utilities import try_shutdown

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node(f"coop_live_{os.getpid()}", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)

        def spin(timeout_s: float) -> None:
            executor.spin_once(timeout_sec=timeout_s)

        try:
            return run(node, spin)
        finally:
            executor.shutdown()
            node.destroy_node()  # type: ignore[no-untyped-call]
    finally:
        try_shutdown(context=ctx)


def wait_for_topic(node: Any, spin: Spin, topic: str, timeout_s: float) -> tuple[str, Any]:
    """``(type, QoS)`` of ``topic`` once it has a publisher, waiting at most ``timeout_s``.

    Raises:
        LiveError: no publisher within ``timeout_s``, or publishers of different types.
    """
    import os
    import time

    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    if not topic.startswith("/"):
        topic = "/" + topic
    deadline = time.monotonic() + timeout_s
    while True:
        pubs = node.get_publishers_info_by_topic(topic)
        if pubs:
            break
        if time.monotonic() > deadline:
            raise LiveError(
                f"topic {topic} has no publisher within {timeout_s:g} s "
                f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; "
                "scripts/coop topics lists the topics)"
            )
        spin(0.1)
    types = sorted({p.topic_type for p in pubs})
    if len(types) != 1:
        raise LiveError(f"topic {topic} is published with several types: {types}")
    best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in pubs)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
    qos = QoSProfile(  # type: ignore[no-untyped-call]
        depth=100,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
    return types[0], qos


def message_class(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Type``.

    Raises:
        LiveError: not of the form ``pkg/msg/Type`` or its package cannot be imported here.
    """
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise LiveError(f"type {msgtype!r} is not a message type pkg/msg/Type")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError) as exc:
        raise LiveError(f"type {msgtype} cannot be imported here ({exc})") from None


def _parts(path: str) -> list[str | int]:
    out: list[str | int] = []
    for piece in path.split("."):
        pos = 0
        for m in _PART.finditer(piece):
            if m.start() != pos:
                raise LiveError(f"field {path!r}: cannot parse {piece!r}")
            out.append(m.group(1) if m.group(1) else int(m.group(2) or m.group(3)))
            pos = m.end()
        if pos != len(piece) or not piece:
            raise LiveError(f"field {path!r}: cannot parse {piece!r}")
    return out


def _fields(msg: Any) -> list[str]:
    return (
        list(msg.get_fields_and_field_types()) if hasattr(msg, "get_fields_and_field_types") else []
    )


def get_field(msg: Any, path: str, msgtype: str) -> Any:
    """The value at ``path`` in ``msg``.

    Raises:
        LiveError: a part of ``path`` is not a field of the message there, or an index is out
            of range; the message names the path and the fields that exist.
    """
    value = msg
    for part in _parts(path):
        if isinstance(part, int):
            try:
                value = value[part]
            except (IndexError, TypeError, KeyError):
                raise LiveError(
                    f"field {path!r} of {msgtype}: index {part} is out of range"
                ) from None
            continue
        names = _fields(value)
        if part not in names:
            raise LiveError(
                f"field {path!r} is not in {msgtype}: {part!r} is not one of {names or 'nothing'}"
            )
        value = getattr(value, part)
    return value


def field_paths_ok(cls: Any, paths: Sequence[str], msgtype: str) -> None:
    """Check ``paths`` against a default message of ``cls`` (indices are checked later).

    Raises:
        LiveError: a named part is not a field.
    """
    for path in paths:
        value = cls()
        for part in _parts(path):
            if isinstance(part, int):
                try:
                    value = value[part]
                except (IndexError, TypeError, KeyError):
                    break  # a sequence that is empty here: checked on the real message
                continue
            names = _fields(value)
            if part not in names:
                raise LiveError(
                    f"field {path!r} is not in {msgtype}: {part!r} is not one of "
                    f"{names or 'nothing (not a message)'}"
                )
            value = getattr(value, part)


def stamp_s(msg: Any) -> float | None:
    """Header stamp (s), or ``/clock``'s, or None."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None) or getattr(msg, "clock", None)
    if stamp is None or not hasattr(stamp, "sec"):
        return None
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _float(x: float) -> str:
    """Shortest exact text of ``x`` that YAML reads as a float (``1.0e-17``, ``.inf``, ``.nan``)."""
    if math.isnan(x):
        return ".nan"
    if math.isinf(x):
        return ".inf" if x > 0 else "-.inf"
    text = repr(x)
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def _scalar(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float | np.floating):
        return _float(float(value))
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    return str(value)


def message_to_text(value: Any, indent: int = 0) -> str:
    """YAML-like text of a message or field value, as ``ros2 topic echo`` prints it."""
    pad = _INDENT * indent
    names = _fields(value)
    if names:
        lines = []
        for name in names:
            sub = getattr(value, name)
            if _fields(sub) or (_is_seq(sub) and len(sub) and _fields(sub[0])):
                lines.append(f"{pad}{name}:")
                lines.append(message_to_text(sub, indent + 1))
            else:
                lines.append(f"{pad}{name}: {_inline(sub)}")
        return "\n".join(lines)
    if _is_seq(value):
        if len(value) and _fields(value[0]):
            items = []
            for item in value:
                text = message_to_text(item, indent + 1)  # lines start with pad + two spaces
                items.append(pad + "- " + text[len(pad) + len(_INDENT) :])
            return "\n".join(items)
        return pad + _inline(value)
    return pad + _scalar(value)


def _is_seq(value: Any) -> bool:
    return isinstance(value, list | tuple | np.ndarray) or type(value).__name__ == "array"


def _inline(value: Any) -> str:
    if _is_seq(value):
        return "[" + ", ".join(_scalar(v) for v in list(value)) + "]"
    return _scalar(value)
