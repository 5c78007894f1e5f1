"""The exact length of a CDR-serialised ROS 2 message, read from its bytes.

``rclpy.serialization.serialize_message`` (rmw_fastrtps in Jazzy) returns the buffer Fast DDS
*estimated*, not the bytes it wrote: an empty sequence of 8-byte numbers counts its alignment
padding, so ``coop_stewart_msgs/msg/ControllerState`` of the internal-force controller (empty
``estimate`` and ``wrench``) comes back 8 bytes longer than the message, with whatever the
buffer held at the end. What DDS sends is the written length. A bag must hold what DDS sends
(rosbags, like any strict reader, refuses a message with more than 3 bytes after its end), so a
writer that serialises messages itself (the composed recorder, :mod:`coop_tools.intra`) cuts
them to :func:`exact_length`.

The walk follows the type's fields as the typestore defines them (XCDR1, the ROS 2 default):
primitives aligned to their size, strings and sequences a uint32 length aligned to 4, nested
messages in place; offsets count from the end of the 4-byte encapsulation header. It is
generated code that reads only the lengths, 1 to 4 us a message on the recorder's hot path;
:func:`coop_tools.cdr_block.layout` walks the same rules for where every number is.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable
from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

__all__ = ["HEADER", "PRIMITIVES", "exact_length", "trimmer"]

#: The primitive field types of a message and their little-endian numpy dtypes.
PRIMITIVES = {
    "bool": "?", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2",
    "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "float32": "<f4", "int64": "<i8",
    "uint64": "<u8", "float64": "<f8",
}  # fmt: skip
#: Bytes of the CDR encapsulation header; alignment counts from its end.
HEADER = 4
_SIZE = {name: np.dtype(dtype).itemsize for name, dtype in PRIMITIVES.items()}


def _lines(node: tuple[Any, Any], store: Typestore, ind: str, depth: int) -> list[str]:
    """Python statements that advance ``p`` (offset after the header) over one field."""
    kind, spec = node
    if kind == Nodetype.BASE:
        name = spec[0]
        if name in ("string", "wstring"):
            unit = "" if name == "string" else "2 * "
            return [f"{ind}p += -p % 4", f"{ind}p += 4 + {unit}u(d, {HEADER} + p)[0]"]
        size = _SIZE[name]
        return ([f"{ind}p += -p % {size}"] if size > 1 else []) + [f"{ind}p += {size}"]
    if kind == Nodetype.NAME:
        return [ln for _, f in store.fielddefs[spec][1] for ln in _lines(f, store, ind, depth)]
    sub, count = spec
    if kind == Nodetype.SEQUENCE:
        n = f"n{depth}"
        out = [f"{ind}p += -p % 4", f"{ind}{n} = u(d, {HEADER} + p)[0]", f"{ind}p += 4"]
    elif kind == Nodetype.ARRAY:
        n, out = str(count), []
    else:
        raise ValueError(f"cdr: unknown field kind {kind!r}")
    if sub[0] == Nodetype.BASE and sub[1][0] in _SIZE:  # a run of one primitive
        size = _SIZE[sub[1][0]]
        return [*out, f"{ind}if {n}:", f"{ind}    p += -p % {size} + {size} * {n}"]
    return [*out, f"{ind}for _ in range({n}):", *_lines(sub, store, ind + "    ", depth + 1)]


@functools.cache
def _walker(msgtype: str, store: Typestore) -> Callable[[bytes | memoryview], int]:
    """A function of the bytes that returns the offset (after the header) of the message's
    end: straight-line code for the type, generated once (as rosbags generates its own)."""
    body = _lines((Nodetype.NAME, msgtype), store, "    ", 0)
    src = "\n".join(["def walk(d):", "    p = 0", *body, "    return p"])
    scope: dict[str, Any] = {"u": struct.Struct("<I").unpack_from}
    exec(compile(src, f"<cdr walk of {msgtype}>", "exec"), scope)  # our own generated code
    return scope["walk"]  # type: ignore[no-any-return]


def exact_length(data: bytes | memoryview, msgtype: str, store: Typestore) -> int:
    """Bytes of the message ``data`` begins with (header included), ``msgtype`` as
    ``pkg/msg/Type``.

    Raises:
        ValueError: ``data`` is shorter than the message its lengths describe.
    """
    try:
        end = HEADER + _walker(msgtype, store)(data)
    except struct.error:
        end = len(data) + 1
    if end > len(data):
        raise ValueError(f"cdr: {msgtype} is longer than the {len(data)} bytes given")
    return end


def trimmer(store: Typestore) -> Callable[[bytes, str], bytes]:
    """``(data, msgtype) -> data`` cut to its :func:`exact_length`."""

    def trim(data: bytes, msgtype: str) -> bytes:
        n = exact_length(data, msgtype, store)
        return data if n == len(data) else data[:n]

    return trim
