"""The exact length of a CDR-serialised ROS 2 message, read from its bytes; and an encoder.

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

:func:`encoder` writes an rclpy message object by the same rules: what a container's
intra-process recorder needs without going through ``serialize_message`` at all.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

__all__ = ["HEADER", "PRIMITIVES", "encoder", "exact_length", "serialiser", "stamp_ns", "trimmer"]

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


# --------------------------------------------------------------------------------- encoding
#: struct codes of the primitives (``byte`` is a 1-byte ``bytes`` in rclpy's messages; ``char``
#: and ``wstring`` fields, and arrays of ``byte``, are not encoded: :func:`encoder` refuses).
_CODE = {
    "bool": "?", "byte": "c", "int8": "b", "uint8": "B", "int16": "h",
    "uint16": "H", "int32": "i", "uint32": "I", "float32": "f", "int64": "q", "uint64": "Q",
    "float64": "d",
}  # fmt: skip
#: The encapsulation header of little-endian XCDR1 (what rmw_fastrtps writes).
_LE_HEADER = b"\x00\x01\x00\x00"


class _Gen:
    """Straight-line Python that appends one message's CDR bytes to the bytearray ``b``.

    What is known of the offset at generation time (``mod``, ``res``: offset = res modulo mod)
    lets runs of primitives go out in one ``struct.pack`` with their padding as ``x`` codes;
    after a string or a sequence the offset is known only at run time (``len(b)``), and the
    code pads there.
    """

    def __init__(self, store: Typestore) -> None:
        self.store = store
        self.lines: list[str] = []
        self.consts: dict[str, Any] = {}
        self.fmt, self.vals, self.mod, self.res = "", list[str](), 8, 0
        self.n = 0

    def const(self, value: Any) -> str:
        name = f"c{len(self.consts)}"
        self.consts[name] = value
        return name

    def flush(self, ind: str) -> None:
        if self.fmt:
            fmt = self.const(struct.Struct("<" + self.fmt).pack)
            self.lines.append(f"{ind}b += {fmt}({', '.join(self.vals)})")
        self.fmt, self.vals = "", []

    def align(self, size: int, ind: str) -> None:
        """Pad to ``size`` (statically where the offset is known, else at run time)."""
        if size <= 1:
            return
        if size <= self.mod:
            pad = (-self.res) % size
            self.fmt += "x" * pad
            self.res = (self.res + pad) % self.mod
            return
        self.flush(ind)
        self.lines.append(f"{ind}b += Z[: (4 - len(b)) % {size}]")  # header is 4: len(b) - 4
        self.mod, self.res = size, 0

    def advance(self, nbytes: int) -> None:
        self.res = (self.res + nbytes) % self.mod

    def unknown(self, mod: int = 1) -> None:
        self.mod, self.res = mod, 0

    def var(self) -> str:
        self.n += 1
        return f"v{self.n}"

    def field(self, node: tuple[Any, Any], expr: str, ind: str) -> None:
        kind, spec = node
        if kind == Nodetype.BASE:
            name = spec[0]
            if name == "string":
                self.align(4, ind)
                self.flush(ind)
                e = self.var()
                self.lines += [
                    f"{ind}{e} = {expr}.encode()",
                    f"{ind}b += U4(len({e}) + 1)",
                    f"{ind}b += {e}",
                    f"{ind}b += NUL",
                ]
                self.unknown()
                return
            if name not in _CODE:
                raise ValueError(f"cdr: cannot encode a {name} field")
            size = _SIZE[name]
            self.align(size, ind)
            self.fmt += _CODE[name]
            self.vals.append(expr)
            self.advance(size)
            return
        if kind == Nodetype.NAME:
            for fname, f in self.store.fielddefs[spec][1]:
                self.field(f, f"{expr}.{fname}", ind)
            return
        sub, count = spec
        prim = sub[0] == Nodetype.BASE and sub[1][0] in _CODE
        if prim and sub[1][0] == "byte":
            raise ValueError("cdr: cannot encode a byte array")
        if kind == Nodetype.ARRAY and prim:
            size = _SIZE[sub[1][0]]
            self.align(size, ind)
            self.flush(ind)
            v = self.var()
            self.lines += [
                f"{ind}{v} = {expr}",
                f"{ind}if len({v}) != {count}:",
                f"{ind}    raise ValueError('cdr: {expr} must have {count} elements')",
                f"{ind}b += " + ("bytes(" + v + ")" if sub[1][0] == "bool" else f"{v}.tobytes()"),
            ]
            self.advance(size * count)
            return
        if kind == Nodetype.SEQUENCE and prim:
            size = _SIZE[sub[1][0]]
            self.align(4, ind)
            self.flush(ind)
            v = self.var()
            data = f"bytes({v})" if sub[1][0] == "bool" else f"{v}.tobytes()"
            self.lines += [f"{ind}{v} = {expr}", f"{ind}b += U4(len({v}))"]
            if size > 1:
                self.lines += [f"{ind}if {v}:", f"{ind}    b += Z[: (4 - len(b)) % {size}]"]
            self.lines.append(f"{ind}b += {data}")
            self.unknown(min(size, 4) if size in (4, 8) else 1)
            return
        if kind in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            v, item = self.var(), self.var()
            self.flush(ind)
            self.lines.append(f"{ind}{v} = {expr}")
            if kind == Nodetype.SEQUENCE:
                self.align(4, ind)
                self.flush(ind)
                self.lines.append(f"{ind}b += U4(len({v}))")
            else:
                self.lines += [
                    f"{ind}if len({v}) != {count}:",
                    f"{ind}    raise ValueError('cdr: {expr} must have {count} elements')",
                ]
            self.lines.append(f"{ind}for {item} in {v}:")
            self.unknown()
            self.field(sub, item, ind + "    ")
            self.flush(ind + "    ")
            self.unknown()
            return
        raise ValueError(f"cdr: unknown field kind {kind!r}")


@functools.cache
def encoder(msgtype: str, store: Typestore) -> Callable[[Any], bytes]:
    """``msg -> bytes``: the CDR serialisation (little-endian XCDR1, header included) of an
    rclpy message object of ``msgtype`` (``pkg/msg/Type``), the bytes DDS sends: generated
    straight-line code reading the fields the typestore defines, 2-4 times faster than
    ``rclpy.serialization.serialize_message`` here, and exact in length (see the module).
    Padding bytes are zero (as rosbags writes them; Fast DDS leaves what its buffer held).

    Raises:
        ValueError: the type has a field this encoder does not write (``char``, ``wstring``, an
            array of ``byte``).
    """
    gen = _Gen(store)
    gen.field((Nodetype.NAME, msgtype), "m", "    ")
    gen.flush("    ")
    src = "\n".join(
        ["def encode(m):", "    b = bytearray(HEADER)", *gen.lines, "    return bytes(b)"]
    )
    scope: dict[str, Any] = {
        "HEADER": _LE_HEADER,
        "Z": bytes(8),  # padding: offsets count from the end of the 4-byte header
        "NUL": b"\x00",
        "U4": struct.Struct("<I").pack,
        **gen.consts,
    }
    exec(compile(src, f"<cdr encoder of {msgtype}>", "exec"), scope)  # our own generated code
    return scope["encode"]  # type: ignore[no-any-return]


def serialiser(
    msgtype: str, store: Typestore, *, kind: Literal["rclpy", "rosbags"]
) -> Callable[[Any], bytes]:
    """``msg -> CDR bytes`` of ``msgtype`` for message objects of ``kind``: :func:`encoder`,
    else (a type it does not write) the serialiser of the messages' own library, with the same
    bytes: rclpy's ``serialize_message`` cut to :func:`exact_length` for rclpy messages,
    rosbags' ``serialize_cdr`` for the typestore's."""
    try:
        return encoder(msgtype, store)
    except ValueError:
        pass
    if kind == "rosbags":
        return lambda msg: bytes(store.serialize_cdr(msg, msgtype))
    from rclpy.serialization import serialize_message

    trim = trimmer(store)
    return lambda msg: trim(serialize_message(msg), msgtype)


def stamp_ns(data: bytes | memoryview) -> int:
    """The time (ns) a message's CDR bytes start with: the stamp of a message that starts with
    a ``std_msgs/Header``, the ``clock`` of a ``rosgraph_msgs/Clock`` (int32 sec, uint32
    nanosec after the encapsulation header), in either byte order."""
    sec, nsec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def trimmer(store: Typestore) -> Callable[[bytes, str], bytes]:
    """``(data, msgtype) -> data`` cut to its :func:`exact_length`."""

    def trim(data: bytes, msgtype: str) -> bytes:
        n = exact_length(data, msgtype, store)
        return data if n == len(data) else data[:n]

    return trim
