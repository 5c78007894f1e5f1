"""CDR bytes of a message straight from its numbers: what the nodes publish every step.

A step-tagged message of one publisher always has the same shape: the same strings (frame id,
part, grasp names, value names) and the same sequence lengths; only its numbers change. Building
an rclpy message object and letting ``publish`` convert and serialise it cost 30-150 us a message
on this project's 2-core machines (more than the math of some nodes). :class:`FixedWriter` walks
a *sample* message once and generates one ``struct`` call that writes the bytes DDS would send
(XCDR1 little endian, the ROS 2 default, with zero padding): the strings and lengths are baked
in, the numbers are the call's arguments in the order of the message's fields.
``Publisher.publish`` sends bytes as they are (``publish_raw``), and
:class:`coop_tools.intra.IntraProcess` hands them to a container's raw subscriptions unchanged.

Rules (as :func:`coop_tools.cdr.exact_length` walks them): a 4-byte encapsulation header
``00 01 00 00``; a primitive aligned to its size (8 at most) from the end of that header;
a string as a uint32 length (bytes + NUL, aligned to 4), the UTF-8 bytes and a NUL; a sequence
as a uint32 count then its elements; an array as its elements; nested messages in place.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

__all__ = ["FixedWriter", "ShapeError", "field_element"]

#: struct format of each rosidl primitive (little endian, standard sizes).
_FORMATS = {
    "boolean": "?", "octet": "B", "uint8": "B", "int8": "b", "int16": "h",
    "uint16": "H", "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "float": "f",
    "double": "d",
}  # fmt: skip
_ENCAPSULATION = b"\x00\x01\x00\x00"


class ShapeError(ValueError):
    """A sample has a field the writer cannot write (``wstring``, a type it does not know)."""


def field_element(field_type: str) -> tuple[str, str]:
    """(``sequence`` | ``array`` | ``single``, element type) of a rosidl field type string."""
    if field_type.startswith("sequence<"):
        return "sequence", field_type[len("sequence<") :].split(",")[0].rstrip(">").strip()
    if field_type.endswith("]"):
        return "array", field_type[: field_type.index("[")]
    return "single", field_type


class _Walk:
    """The struct format and argument list of a sample, field by field."""

    def __init__(self) -> None:
        self.fmt: list[str] = []
        self.args: list[str] = []  # Python expressions: consts ``c3``, slots ``v[5]``
        self.consts: list[bytes] = []
        self.names: list[str] = []
        self.offset = 0  # from the end of the encapsulation header
        self.fixed: list[list[int]] = [[0, 4]]  # byte ranges baked in (the header first)
        self.at: list[int] = []  # byte offset of each slot
        self.codes: list[str] = []  # struct code of each slot

    def _baked(self, n: int) -> None:
        """The next n bytes are baked in (a length, a string)."""
        start = 4 + self.offset
        if self.fixed[-1][1] == start:
            self.fixed[-1][1] = start + n
        else:
            self.fixed.append([start, start + n])

    def _align(self, size: int) -> None:
        pad = -self.offset % size
        if pad:
            self.fmt.append(f"{pad}x")
            self.offset += pad

    def _const_u32(self, n: int) -> None:
        self._align(4)
        self._baked(4)
        self.fmt.append("I")
        self.args.append(str(int(n)))
        self.offset += 4

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self._const_u32(len(data))
        self._baked(len(data))
        self.fmt.append(f"{len(data)}s")
        self.args.append(f"c{len(self.consts)}")
        self.consts.append(data)
        self.offset += len(data)

    def slot(self, prim: str, name: str, count: int | None = None) -> None:
        """One number (``count`` None) or ``count`` of them (``name[i]``)."""
        code = _FORMATS[prim]
        size = struct.calcsize("<" + code)
        n = 1 if count is None else count
        if n == 0:
            return
        self._align(size)
        self.fmt.append(f"{n}{code}" if n > 1 else code)
        for i in range(n):
            self.at.append(4 + self.offset + i * size)
            self.codes.append(code)
            self.args.append(f"v[{len(self.names)}]")
            self.names.append(name if count is None else f"{name}[{i}]")
        self.offset += size * n

    def message(self, msg: Any, prefix: str) -> None:
        for field, field_type in type(msg).get_fields_and_field_types().items():
            value = getattr(msg, field)
            name = f"{prefix}{field}"
            kind, elem = field_element(field_type)
            if kind == "sequence":
                self._const_u32(len(value))
            if elem in ("string", "wstring") or elem.startswith("string<"):
                if elem == "wstring":
                    raise ShapeError(f"{name}: wstring is not supported")
                for text in [value] if kind == "single" else value:
                    self.string(text)
            elif elem in _FORMATS:
                self.slot(elem, name, None if kind == "single" else len(value))
            elif "/" in elem:
                for i, sub in enumerate([value] if kind == "single" else value):
                    self.message(sub, f"{name}." if kind == "single" else f"{name}[{i}].")
            else:
                raise ShapeError(f"{name}: field type {field_type!r} is not supported")


class FixedWriter:
    """Writes messages shaped like ``sample`` (an rclpy message object): its strings and
    sequence lengths, any numbers.

    ``names`` lists the number slots (``header.stamp.sec``, ``force[3]``, ...) in the order
    :meth:`pack` takes them: the message's fields in their declared order, depth first.
    ``matches(data)`` tells whether bytes have the sample's shape (the length :meth:`pack`
    writes, the same encapsulation header, strings and sequence lengths; padding is not
    looked at); their numbers are then where :meth:`pack` writes them (``offsets``).
    """

    def __init__(self, sample: Any) -> None:
        walk = _Walk()
        walk.message(sample, "")
        self.msg_type = type(sample)
        self.names: tuple[str, ...] = tuple(walk.names)
        self._struct = struct.Struct("<4s" + "".join(walk.fmt))
        scope: dict[str, Any] = {f"c{i}": c for i, c in enumerate(walk.consts)}
        scope.update(pack=self._struct.pack, head=_ENCAPSULATION)
        n = len(walk.names)
        src = (
            f"def write(*v):\n"
            f"    if len(v) != {n}:\n"
            f"        raise TypeError(f'{self.msg_type.__name__}: {n} numbers expected, "
            f"got {{len(v)}}')\n"
            f"    return pack(head, {', '.join(walk.args)})\n"
        )
        exec(compile(src, f"<writer of {self.msg_type.__name__}>", "exec"), scope)
        self.pack: Callable[..., bytes] = scope["write"]
        self.size = self._struct.size
        #: byte offset of each slot in what :meth:`pack` writes, and its struct code, by name
        self.offsets: dict[str, int] = dict(zip(self.names, walk.at, strict=True))
        self.codes: dict[str, str] = dict(zip(self.names, walk.codes, strict=True))
        # the shape's test: the length, and every baked-in byte range (the encapsulation
        # header, the strings, the sequence lengths) equal to the sample's
        template = self.pack(*self.values(sample))
        ranges = [(a, b, template[a:b]) for a, b in walk.fixed]
        test = " and ".join(f"d[{a}:{b}] == k{i}" for i, (a, b, _) in enumerate(ranges))
        scope = {f"k{i}": r for i, (_, _, r) in enumerate(ranges)}
        exec(
            compile(f"def matches(d):\n    return len(d) == {self.size} and {test}\n",
                    f"<shape test of {self.msg_type.__name__}>", "exec"),
            scope,
        )  # fmt: skip
        self.matches: Callable[[bytes], bool] = scope["matches"]

    def index(self, name: str) -> int:
        """Position of slot ``name`` among :meth:`pack`'s arguments."""
        return self.names.index(name)

    def values(self, msg: Any) -> list[Any]:
        """The slot values of ``msg`` (shaped like the sample), in :meth:`pack`'s order."""
        out: list[Any] = []
        for name in self.names:
            obj = msg
            for part in name.replace("]", "").replace("[", ".").split("."):
                obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
            if isinstance(obj, bytes):  # an octet field: rclpy holds it as one byte
                obj = obj[0]
            out.append(obj.item() if hasattr(obj, "item") else obj)
        return out
